// `volstream render` as a user runs it: a generated volume -> hybon build -> scene -> PNG, EXR,
// stats JSON and progressive levels; a DTHT scene; and bad scenes / outputs as one-line errors
// that leave no partial image behind.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_runner.h"

namespace vs::test {
namespace {

class RenderCli : public ::testing::Test {
  protected:
    static void SetUpTestSuite() {
        s_dir = new TempDir();
        RunResult g =
            runCli("generate plumes -o " + s_dir->file("p") + " --dims 40,36,24 --steps 3", *s_dir);
        ASSERT_EQ(g.exitCode, 0) << g.err;
        RunResult h = runCli("hybon build " + s_dir->file("p") + "/plume_000.nrrd -o " +
                                 s_dir->file("v.hybon") + " --brick 16",
                             *s_dir);
        ASSERT_EQ(h.exitCode, 0) << h.err;
        RunResult t = runCli("dtht build " + s_dir->file("p") + " -o " + s_dir->file("s.dtht") +
                                 " --brick 8 --bins 16",
                             *s_dir);
        ASSERT_EQ(t.exitCode, 0) << t.err;
    }
    static void TearDownTestSuite() {
        delete s_dir;
        s_dir = nullptr;
    }
    static std::string scene(const std::string& data, const std::string& extra = "") {
        return R"({"data": )" + data + R"(, "image": {"width": 64, "height": 48},
          "transfer_function": {"points": [[0, 0, 0, 1, 0], [1, 1, 0.5, 0, 0.3]]})" +
               extra + "}";
    }
    static TempDir* s_dir;
};
TempDir* RenderCli::s_dir = nullptr;

// Out of core as a user judges it: a store nine times the budget rendered at every level, one
// process per frame, each process' peak resident set within the budget plus the fixed overhead
// (the same process drawing the coarsest level, one brick). A frame once held all its tiles and a
// copy of them past the budget, and a first frame's staging came on top of a full pool.
TEST(RenderCliOutOfCore, TheResidentSetStaysWithinTheBudgetPlusTheFixedOverhead) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    GTEST_SKIP()
        << "the sanitizers' shadow memory and quarantine make the resident set meaningless";
#endif
    TempDir dir;
    ASSERT_EQ(runCli("generate plumes -o " + dir.file("p") + " --dims 256,256,128 --steps 1", dir)
                  .exitCode,
              0);
    RunResult b = runCli("hybon build " + dir.file("p") + "/plume_000.nrrd -o " +
                             dir.file("v.hybon") + " --brick 32 --codec none",
                         dir);
    ASSERT_EQ(b.exitCode, 0) << b.err;
    const uint64_t budget = uint64_t(4) << 20;
    ASSERT_GE(std::filesystem::file_size(dir.file("v.hybon")), 8 * budget);
    auto stats = [&](int level) {  // the frame's --stats
        writeFile(dir.file("s.json"), R"({"data": ")" + dir.file("v.hybon") + R"(",
          "image": {"width": 1024, "height": 1024}, "level": )" +
                                          std::to_string(level) + R"(,
          "transfer_function": {"points": [[0, 0, 0, 1, 0], [0.2, 0, 0.5, 1, 0.02],
                                           [1, 1, 0.5, 0, 0.3]]}})");
        RunResult r = runCli("render " + dir.file("s.json") + " -o " + dir.file("o.png") +
                                 " --memory-budget 4M --stats " + dir.file("st.json"),
                             dir);
        EXPECT_EQ(r.exitCode, 0) << r.err;
        return nlohmann::json::parse(readFile(dir.file("st.json")));
    };
    // 256x256x128 in 32^3 bricks: level 3 is one brick.
    const uint64_t overhead = stats(3)["process_peak_rss"].get<uint64_t>();
    ASSERT_GT(overhead, 0u);
    // The allocator's own slack, and a frame's device and image buffers the caller's side keeps.
    const uint64_t slack = uint64_t(8) << 20;
    for (int level = 2; level >= 0; --level) {
        SCOPED_TRACE("level " + std::to_string(level));
        const auto j = stats(level);
        const uint64_t rss = j["process_peak_rss"].get<uint64_t>();
        EXPECT_LE(rss, overhead + budget + slack)
            << "peak RSS " << (rss >> 20) << " MiB, overhead " << (overhead >> 20) << " MiB";
        EXPECT_GT(j["memory_peak"].get<uint64_t>(), 0u);
    }
}

TEST_F(RenderCli, WritesImagesAndStats) {
    TempDir dir;
    writeFile(dir.file("scene.json"), scene("\"" + s_dir->file("v.hybon") + "\"",
                                            R"(, "level": 1, "distribution": "gaussian",
                       "isosurfaces": [{"value": 0.5, "color": [1, 1, 1, 0.4]}])"));
    RunResult r = runCli("render " + dir.file("scene.json") + " -o " + dir.file("out.png") +
                             " --exr " + dir.file("out.exr") + " --stats " + dir.file("st.json") +
                             " --repeat 3 --progressive",
                         dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const std::string png = readFile(dir.file("out.png"));
    ASSERT_GT(png.size(), 8u);
    EXPECT_EQ(png.substr(1, 3), "PNG");
    EXPECT_TRUE(std::filesystem::exists(dir.file("out.exr")));
    EXPECT_TRUE(std::filesystem::exists(dir.file("out_level1.png")));  // progressive: 1 and coarser
    EXPECT_TRUE(std::filesystem::exists(dir.file("out_level2.png")));
    EXPECT_FALSE(std::filesystem::exists(dir.file("out_level0.png")));
    auto j = nlohmann::json::parse(readFile(dir.file("st.json")));
    for (const char* key : {"frame_ms", "passes", "kernels_built", "bricks_visited",
                            "bricks_skipped", "splats", "tiles_reused", "pass_ms"})
        EXPECT_TRUE(j.contains(key)) << key;
    EXPECT_EQ(j["level"], 1);
    EXPECT_EQ(j["distribution"], "gaussian");
    EXPECT_EQ(j["opacity_floor"], 0.0);
    EXPECT_FALSE(j["device"].get<std::string>().empty());
    // The tool pins PoCL's workers unless the environment says otherwise.
    const char* pin = std::getenv("POCL_AFFINITY");
    EXPECT_EQ(j["pocl_affinity"], pin ? pin : "1");
    // Every repeat's frame time, in order; frame_ms is their median.
    ASSERT_TRUE(j.contains("frame_ms_each"));
    std::vector<double> each = j["frame_ms_each"].get<std::vector<double>>();
    ASSERT_EQ(each.size(), 3u);
    std::sort(each.begin(), each.end());
    EXPECT_DOUBLE_EQ(j["frame_ms"].get<double>(), each[1]);
    // The stats are the last frame's: the repeats reuse every tile of the first, splatting nothing.
    EXPECT_EQ(j["tiles_reused"], j["bricks_visited"]);
    EXPECT_EQ(j["splats"], 0);
    // --cold drops the tiles before each repeat: every frame splats again.
    RunResult cold = runCli("render " + dir.file("scene.json") + " -o " + dir.file("c.png") +
                                " --stats " + dir.file("cold.json") + " --repeat 2 --cold",
                            dir);
    ASSERT_EQ(cold.exitCode, 0) << cold.err;
    auto c = nlohmann::json::parse(readFile(dir.file("cold.json")));
    EXPECT_EQ(c["tiles_reused"], 0);
    EXPECT_GT(c["splats"].get<int64_t>(), 0);
    bool isoKernel = false;
    for (const auto& k : j["kernels_built"])
        isoKernel |= k.get<std::string>() == "vs_render_splat_x8_iso";
    EXPECT_TRUE(isoKernel);
}

TEST_F(RenderCli, RendersADthtStep) {
    TempDir dir;
    writeFile(dir.file("scene.json"), scene(R"({"dtht": ")" + s_dir->file("s.dtht") +
                                            R"(", "time": 2, "range": [0.2, 1]})"));
    RunResult r = runCli("render " + dir.file("scene.json") + " -o " + dir.file("d.png") +
                             " --stats " + dir.file("st.json"),
                         dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(readFile(dir.file("st.json")));
    EXPECT_GT(j["bricks_visited"].get<int64_t>(), 0);
    EXPECT_EQ(j["level"], 0);
}

TEST_F(RenderCli, StepsWriteAFramePerStepAndBadRangesAreRefused) {
    TempDir dir;
    writeFile(dir.file("scene.json"), scene(R"({"dtht": ")" + s_dir->file("s.dtht") +
                                            R"(", "time": 0, "range": [0.2, 1]})"));
    RunResult r =
        runCli("render " + dir.file("scene.json") + " --steps 2:0 -o " + dir.file("d.png"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    for (const char* f : {"d_t0002.png", "d_t0001.png", "d_t0000.png", "d.png"})
        EXPECT_TRUE(std::filesystem::exists(dir.file(f))) << f;
    for (const char* bad : {"2:x", "x", "1:", ":2", "1:2:3"}) {
        RunResult b = runCli(
            "render " + dir.file("scene.json") + " --steps " + bad + " -o " + dir.file("e.png"),
            dir);
        EXPECT_NE(b.exitCode, 0) << bad;
        EXPECT_NE(b.err.find("--steps"), std::string::npos) << bad << ": " << b.err;
    }
}

// --memory-budget overrides the scene's memory_budget; the stats report the budget and its parts.
TEST_F(RenderCli, MemoryBudgetFromTheSceneOrTheCommandLine) {
    TempDir dir;
    writeFile(dir.file("scene.json"),
              scene("\"" + s_dir->file("v.hybon") + "\"", R"(, "memory_budget": "3M")"));
    RunResult r = runCli("render " + dir.file("scene.json") + " -o " + dir.file("a.png") +
                             " --stats " + dir.file("a.json"),
                         dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto a = nlohmann::json::parse(readFile(dir.file("a.json")));
    EXPECT_EQ(a["memory"]["budget"].get<uint64_t>(), uint64_t(3) << 20);
    r = runCli("render " + dir.file("scene.json") + " -o " + dir.file("b.png") + " --stats " +
                   dir.file("b.json") + " --memory-budget 1.5M",
               dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto b = nlohmann::json::parse(readFile(dir.file("b.json")));
    const auto& m = b["memory"];
    EXPECT_EQ(m["budget"].get<uint64_t>(), uint64_t(3) << 19);
    EXPECT_EQ(m["total"].get<uint64_t>(),
              m["pool"].get<uint64_t>() + m["spare_tiles"].get<uint64_t>() +
                  m["cell_classes"].get<uint64_t>() + m["staging"].get<uint64_t>() +
                  m["device"].get<uint64_t>() + m["source"].get<uint64_t>());
    EXPECT_EQ(b["cache"]["budget_bytes"], m["pool_budget"]);
    // The same image either way: the budget changes what is kept, not what is drawn.
    EXPECT_EQ(readFile(dir.file("a.png")), readFile(dir.file("b.png")));
    expectOneLineError(runCli("render " + dir.file("scene.json") + " -o " + dir.file("c.png") +
                                  " --memory-budget lots",
                              dir),
                       "--memory-budget");
}

TEST_F(RenderCli, StraightAlphaFramesWriteTheSameImages) {
    TempDir dir;
    writeFile(dir.file("scene.json"), scene("\"" + s_dir->file("v.hybon") + "\""));
    const std::string base = "render " + dir.file("scene.json") + " --repeat 2 --cold";
    RunResult r = runCli(base + " -o " + dir.file("p.png"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    r = runCli(base + " -o " + dir.file("s.png") + " --alpha straight", dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    // Only the timed frames change form; the file holds the same image either way.
    EXPECT_EQ(readFile(dir.file("p.png")), readFile(dir.file("s.png")));
    expectOneLineError(runCli(base + " -o " + dir.file("x.png") + " --alpha pre", dir), "--alpha");
}

TEST_F(RenderCli, BadScenesAndOutputsAreOneLineErrors) {
    TempDir dir;
    expectOneLineError(runCli("render " + dir.file("none.json") + " -o " + dir.file("x.png"), dir),
                       "none.json");
    writeFile(dir.file("broken.json"), "{\"data\": ");
    expectOneLineError(
        runCli("render " + dir.file("broken.json") + " -o " + dir.file("x.png"), dir),
        "broken.json");
    writeFile(dir.file("missing.json"), scene("\"" + dir.file("nope.hybon") + "\""));
    expectOneLineError(
        runCli("render " + dir.file("missing.json") + " -o " + dir.file("x.png"), dir),
        "nope.hybon");
    writeFile(dir.file("ok.json"), scene("\"" + s_dir->file("v.hybon") + "\""));
    expectOneLineError(
        runCli("render " + dir.file("ok.json") + " -o " + dir.file("no/such/dir/x.png"), dir),
        "x.png");
    expectOneLineError(
        runCli("render " + dir.file("ok.json") + " -o " + dir.file("x.png") + " --repeat 0", dir),
        "--repeat");
    // Nothing half-written was left in the folder.
    for (const auto& e : std::filesystem::directory_iterator(dir.path()))
        EXPECT_EQ(e.path().extension(), ".json") << e.path();
}

}  // namespace
}  // namespace vs::test
