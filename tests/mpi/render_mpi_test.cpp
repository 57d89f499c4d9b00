// `mpirun -n K volstream render`: at K = 2, 3, 4 the composited image equals the single-process
// one (RMSE of premultiplied RGBA under 1e-3) for views along, against and across the split axis,
// mean and Gaussian modes, an isosurface and a coloured background; a rank that fails, or ranks
// that disagree on the scene, make mpirun exit non-zero with the rank named and no image written.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "apps/cli_runner.h"
#include "support/test_support.h"
#include "volstream/io/image_io.h"

namespace vs::test {
namespace {

using Outcome = RunResult;

std::string cli() { return VOLSTREAM_CLI; }
/// mpirun as root in CI containers, more ranks than cores.
std::string mpirun(int ranks) {
    return std::string(VOLSTREAM_MPIEXEC) + " --allow-run-as-root --oversubscribe -n " +
           std::to_string(ranks) + " ";
}

double rmse(const io::RgbaImage& a, const io::RgbaImage& b) {
    double sum = 0;
    for (size_t i = 0; i < a.rgba.size(); ++i) {
        const double d = double(a.rgba[i]) - double(b.rgba[i]);
        sum += d * d;
    }
    return std::sqrt(sum / double(a.rgba.size()));
}

class RenderMpi : public ::testing::Test {
  protected:
    static void SetUpTestSuite() {
        s_dir = new TempDir();
        Outcome g = runShell(
            cli() + " generate plumes -o " + s_dir->file("p") + " --dims 64,64,64 --steps 1",
            *s_dir);
        ASSERT_EQ(g.exitCode, 0) << g.err;
        Outcome h = runShell(cli() + " hybon build " + s_dir->file("p") + "/plume_000.nrrd -o " +
                                 s_dir->file("v.hybon") + " --brick 16",
                             *s_dir);
        ASSERT_EQ(h.exitCode, 0) << h.err;
    }
    static void TearDownTestSuite() {
        delete s_dir;
        s_dir = nullptr;
    }
    static std::string scene(const std::string& extra, const std::string& store = "",
                             const std::string& background = "[0, 0, 0, 0]") {
        return R"({"data": ")" + (store.empty() ? s_dir->file("v.hybon") : store) +
               R"(", "image": {"width": 64, "height": 48, "background": )" + background + R"(},
          "transfer_function": {"points": [[0, 0, 0, 1, 0], [0.3, 0.2, 0.8, 0.4, 0.05],
                                           [1, 1, 0.5, 0, 0.35]]})" +
               extra + "}";
    }
    /// The single-process image and the one at each K, compared.
    static void expectSame(const std::string& name, const std::string& extra,
                           std::initializer_list<int> ranks,
                           const std::string& background = "[0, 0, 0, 0]") {
        TempDir dir;
        const std::string s = dir.file(name + ".json");
        writeFile(s, scene(extra, "", background));
        Outcome one = runShell(
            cli() + " render " + s + " -o " + dir.file("one.png") + " --exr " + dir.file("one.exr"),
            dir);
        ASSERT_EQ(one.exitCode, 0) << one.err;
        auto ref = io::readRgbaImage(dir.file("one.exr"));
        ASSERT_TRUE(ref.ok()) << ref.status().message();
        double maxAlpha = 0;
        for (size_t i = 3; i < ref->rgba.size(); i += 4)
            maxAlpha = std::max<double>(maxAlpha, ref->rgba[i]);
        EXPECT_GT(maxAlpha, 0.2) << name << ": the reference draws next to nothing";
        for (int k : ranks) {
            const std::string out = dir.file("k" + std::to_string(k));
            Outcome m = runShell(mpirun(k) + cli() + " render " + s + " -o " + out + ".png --exr " +
                                     out + ".exr --stats " + out + ".json",
                                 dir);
            ASSERT_EQ(m.exitCode, 0) << name << " at " << k << " ranks: " << m.err;
            auto img = io::readRgbaImage(out + ".exr");
            ASSERT_TRUE(img.ok()) << img.status().message();
            ASSERT_EQ(img->rgba.size(), ref->rgba.size());
            EXPECT_LT(rmse(*img, *ref), 1e-3) << name << " at " << k << " ranks";
            auto j = nlohmann::json::parse(readFile(out + ".json"));
            ASSERT_TRUE(j.contains("mpi")) << name;
            EXPECT_EQ(j["mpi"]["ranks"], k);
            EXPECT_EQ(j["mpi"]["rank_render_ms"].size(), size_t(k));
            EXPECT_EQ(j["mpi"]["rank_composite_ms"].size(), size_t(k));
            // The ranks' bricks together are the single-process frame's.
            int64_t bricks = 0;
            for (auto& b : j["mpi"]["rank_bricks_visited"]) bricks += b.get<int64_t>();
            EXPECT_EQ(bricks, j["bricks_visited"].get<int64_t>());
        }
    }
    static TempDir* s_dir;
};
TempDir* RenderMpi::s_dir = nullptr;

// The split axis is x (4 brick layers at level 0, 2 at level 1, so at level 1 some ranks draw
// nothing at 3 and 4 ranks). Each rank count runs where it tests something new: mpirun's start
// and PoCL's per rank dominate the test's time.
TEST_F(RenderMpi, FrontViewAlongTheSplitAxisMeanMode) {
    expectSame("front", R"(, "camera": {"eye": [-150, 31.5, 31.5], "center": [31.5, 31.5, 31.5],
                                         "up": [0, 0, 1], "fov": 40})",
               {2, 4});
}

TEST_F(RenderMpi, ObliqueViewGaussianModeOverABackground) {
    // The default camera looks from +x: the ranks blend in reverse order.
    expectSame("oblique", R"(, "level": 1, "distribution": "gaussian")", {3}, "[0.1, 0.2, 0.3, 1]");
}

TEST_F(RenderMpi, OrthographicTopViewWithAnIsosurface) {
    // Looking down z: the eye's x lies inside the volume, slabs on both sides of it.
    expectSame("iso", R"(, "camera": {"eye": [31.5, 20, 200], "center": [31.5, 31.5, 31.5],
                                       "up": [0, 1, 0], "ortho_height": 80},
                         "isosurfaces": [{"value": 0.5, "color": [1, 1, 1, 0.5]}])",
               {2});
}

TEST_F(RenderMpi, PerspectiveEyeInsideTheSplitRangeGaussianIsosurface) {
    expectSame("inside", R"(, "camera": {"eye": [40, -120, 60], "center": [31.5, 31.5, 31.5],
                                          "up": [0, 0, 1], "fov": 35},
                            "level": 1, "distribution": "gaussian",
                            "isosurfaces": [{"value": 0.4, "color": [1, 0.8, 0.6, 0.4]}])",
               {4});
}

TEST_F(RenderMpi, RepeatColdRendersEveryFrameAgain) {
    TempDir dir;
    writeFile(dir.file("s.json"), scene(""));
    Outcome r =
        runShell(mpirun(2) + cli() + " render " + dir.file("s.json") + " -o " +
                     dir.file("out.png") + " --repeat 2 --cold --stats " + dir.file("st.json"),
                 dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(readFile(dir.file("st.json")));
    EXPECT_EQ(j["frame_ms_each"].size(), 2u);
    EXPECT_GT(j["tiles_rendered"].get<int64_t>(), 0);  // the last frame drew its tiles again
    EXPECT_EQ(j["tiles_reused"].get<int64_t>(), 0);
}

TEST_F(RenderMpi, AFailingRankStopsEveryRankAndNamesIt) {
    TempDir dir;
    writeFile(dir.file("good.json"), scene(""));
    writeFile(dir.file("bad.json"), scene("", dir.file("missing.hybon")));
    // Rank 1 cannot open its store; rank 0 could, and must not wait for it in a collective.
    for (const auto& [first, second, failed] :
         {std::array<std::string, 3>{"good.json", "bad.json", "rank 1"},
          std::array<std::string, 3>{"bad.json", "good.json", "rank 0"}}) {
        const std::string png = dir.file("out.png");
        Outcome r =
            runShell(std::string(VOLSTREAM_MPIEXEC) + " --allow-run-as-root --oversubscribe -n 1 " +
                         cli() + " render " + dir.file(first) + " -o " + png + " : -n 1 " + cli() +
                         " render " + dir.file(second) + " -o " + png,
                     dir);
        EXPECT_NE(r.exitCode, 0) << r.err;
        EXPECT_NE(r.err.find("volstream: error: " + failed + ": "), std::string::npos) << r.err;
        EXPECT_NE(r.err.find("missing.hybon"), std::string::npos) << r.err;
        EXPECT_FALSE(std::filesystem::exists(png));
    }
}

TEST_F(RenderMpi, RanksWithDifferentScenesRefuse) {
    TempDir dir;
    writeFile(dir.file("a.json"), scene(""));
    writeFile(dir.file("b.json"), scene(R"(, "level": 1)"));
    const std::string png = dir.file("out.png");
    Outcome r =
        runShell(std::string(VOLSTREAM_MPIEXEC) + " --allow-run-as-root --oversubscribe -n 1 " +
                     cli() + " render " + dir.file("a.json") + " -o " + png + " : -n 1 " + cli() +
                     " render " + dir.file("b.json") + " -o " + png,
                 dir);
    EXPECT_NE(r.exitCode, 0) << r.err;
    EXPECT_NE(r.err.find("rank 1 has another scene file than rank 0"), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(png));
}

TEST_F(RenderMpi, OptionsNotYetDistributedAreRefused) {
    TempDir dir;
    writeFile(dir.file("s.json"), scene(""));
    Outcome r = runShell(mpirun(2) + cli() + " render " + dir.file("s.json") + " -o " +
                             dir.file("out.png") + " --progressive",
                         dir);
    EXPECT_NE(r.exitCode, 0);
    EXPECT_NE(r.err.find("under mpirun"), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir.file("out.png")));
}

}  // namespace
}  // namespace vs::test
