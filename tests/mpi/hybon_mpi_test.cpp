// `mpirun -n K volstream hybon build` (issue 19 item 1): at K = 2, 3, 4 the distributed store is
// one index and K parts, and `hybon extract` of it in one process equals the single-process
// build's extract at every level, bit for bit, for every filter, with uniform collapse and
// background, normals, zfp at a share of the range, a gzip uint16 input (whose prefix each rank
// inflates) and an int32 input kept native. A rank that fails makes every rank exit non-zero with
// the rank named and leaves no store and no part; a rank killed mid-build leaves no store; a
// rerun replaces the store and clears what the killed build left; a parted store renders as the
// single one does, in one process and on 3 ranks.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "apps/cli_runner.h"
#include "mpi_support.h"
#include "support/test_support.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/image_io.h"
#include "volstream/io/volume_writer.h"

namespace vs::test {
namespace {

namespace fs = std::filesystem;

/// The data after a NRRD's header (the header names the store it came from).
std::string nrrdData(const std::string& path) {
    const std::string b = readFile(path);
    return b.substr(b.find("\n\n") + 2);
}

class HybonMpi : public ::testing::Test {
  protected:
    static constexpr int64_t kX = 41, kY = 37, kZ = 230;
    static void SetUpTestSuite() {
        s_dir = new TempDir();
        // Smooth structure, noise, a flat block and a background corner (-5).
        std::vector<float> f(size_t(kX * kY * kZ));
        std::vector<uint16_t> u(f.size());
        std::vector<int32_t> w(f.size());
        std::mt19937 rng(5);
        std::normal_distribution<float> noise(0.0f, 0.02f);
        size_t i = 0;
        for (int64_t z = 0; z < kZ; ++z)
            for (int64_t y = 0; y < kY; ++y)
                for (int64_t x = 0; x < kX; ++x, ++i) {
                    float v =
                        std::sin(0.13f * float(x)) * std::cos(0.09f * float(y) + 0.04f * float(z));
                    if (z > 150 && x < 20)
                        v = 0.5f;
                    else
                        v += noise(rng);
                    if (x < 6 && y < 6) v = -5.0f;
                    f[i] = v;
                    u[i] = uint16_t(std::lround((v + 5.0f) * 4000.0f));
                    w[i] = int32_t(60000000 + std::lround(v * 1e6));
                }
        ASSERT_TRUE(io::writeNrrd(s_dir->file("f.nrrd"), {kX, kY, kZ}, f.data()).ok());
        ASSERT_TRUE(
            io::writeNrrd(s_dir->file("w.nrrd"), {kX, kY, kZ}, ScalarType::kInt32, w.data()).ok());
        // uint16, gzip-encoded: ranks inflate the prefix up to their slab.
        const std::string raw(reinterpret_cast<const char*>(u.data()), u.size() * 2);
        writeFile(s_dir->file("u.nrrd"),
                  "NRRD0004\ntype: uint16\ndimension: 3\nsizes: " + std::to_string(kX) + " " +
                      std::to_string(kY) + " " + std::to_string(kZ) +
                      "\nencoding: gzip\nendian: little\n\n" + gzipBytes(raw));
    }
    static void TearDownTestSuite() {
        delete s_dir;
        s_dir = nullptr;
    }
    /// Builds INPUT with ARGS in one process and at 2, 3 and 4 ranks; every level of every
    /// distributed store extracts to the single-process store's bytes.
    static void expectSameAtEveryRankCount(const std::string& input, const std::string& args,
                                           const TempDir& dir) {
        const std::string single = dir.file("single.hybon");
        RunResult one = runShell(cli() + " hybon build " + input + " -o " + single + args, dir);
        ASSERT_EQ(one.exitCode, 0) << one.err;
        auto opened = io::HybonFile::open(single);
        ASSERT_TRUE(opened.ok()) << opened.status().toString();
        const uint32_t levels = (*opened)->header().levels;
        auto extract = [&](const std::string& store, uint32_t level, const std::string& prefix) {
            RunResult e = runShell(cli() + " hybon extract " + store + " --level " +
                                       std::to_string(level) + " -o " + prefix,
                                   dir);
            EXPECT_EQ(e.exitCode, 0) << e.err;
        };
        for (uint32_t l = 0; l < levels; ++l) extract(single, l, dir.file("s" + std::to_string(l)));
        for (int ranks : {2, 3, 4}) {
            SCOPED_TRACE(args + " at " + std::to_string(ranks) + " ranks");
            const std::string out = dir.file("p" + std::to_string(ranks) + ".hybon");
            RunResult b = runShell(
                mpirun(ranks) + cli() + " hybon build " + input + " -o " + out + args, dir);
            ASSERT_EQ(b.exitCode, 0) << b.err;
            EXPECT_NE(b.out.find("rank " + std::to_string(ranks - 1) + ": slices"),
                      std::string::npos)
                << b.out;
            auto f = io::HybonFile::open(out);
            ASSERT_TRUE(f.ok()) << f.status().toString();
            ASSERT_EQ((*f)->parts().size(), size_t(ranks));
            for (uint32_t l = 0; l < levels; ++l) {
                const std::string p = dir.file("p" + std::to_string(l));
                extract(out, l, p);
                const std::string s = dir.file("s" + std::to_string(l));
                EXPECT_TRUE(nrrdData(s + "_mu.nrrd") == nrrdData(p + "_mu.nrrd")) << "level " << l;
                EXPECT_TRUE(nrrdData(s + "_sigma.nrrd") == nrrdData(p + "_sigma.nrrd"))
                    << "level " << l;
            }
        }
    }
    static TempDir* s_dir;
};
TempDir* HybonMpi::s_dir = nullptr;

TEST_F(HybonMpi, EveryFilterEqualsTheSingleProcessBuildBitForBit) {
    TempDir dir;
    for (const char* args : {" --brick 16 --filter box", " --brick 16 --filter tent --codec zstd",
                             " --brick 8 --filter cubic --epsilon 0.01 --background -5"})
        expectSameAtEveryRankCount(s_dir->file("f.nrrd"), args, dir);
}

TEST_F(HybonMpi, NormalsZfpGzipAndNativeInputsToo) {
    TempDir dir;
    expectSameAtEveryRankCount(s_dir->file("f.nrrd"), " --brick 16 --filter tent --normals", dir);
    expectSameAtEveryRankCount(s_dir->file("f.nrrd"),
                               " --brick 16 --codec zfp --tolerance 0.5% --background -5", dir);
    expectSameAtEveryRankCount(s_dir->file("u.nrrd"), " --brick 16 --filter tent", dir);
    expectSameAtEveryRankCount(s_dir->file("w.nrrd"), " --brick 16 --filter cubic", dir);
    // The int32 samples themselves, as the input holds them.
    RunResult n = runShell(
        cli() + " hybon extract " + dir.file("p3.hybon") + " --native -o " + dir.file("n"), dir);
    ASSERT_EQ(n.exitCode, 0) << n.err;
    EXPECT_TRUE(nrrdData(dir.file("n_mu.nrrd")) == nrrdData(s_dir->file("w.nrrd")));
    RunResult info = runShell(cli() + " info " + dir.file("p3.hybon") + " --json", dir);
    ASSERT_EQ(info.exitCode, 0) << info.err;
    EXPECT_NE(info.out.find("part-0002-"), std::string::npos) << info.out;
}

TEST_F(HybonMpi, AFailingRankFailsEveryRankAndLeavesNoStoreAndNoPart) {
    TempDir dir;
    // A gzip input damaged near its end: the ranks whose slices lie past the damage fail while
    // inflating (the last at 3 ranks, maybe the one before it); rank 0 reads clean samples.
    std::string bytes = readFile(s_dir->file("u.nrrd"));
    for (size_t k = bytes.size() - 400; k < bytes.size() - 300; ++k) bytes[k] ^= 0x55;
    writeFile(dir.file("bad.nrrd"), bytes);
    const std::string out = dir.file("x.hybon");
    RunResult b = runShell(
        mpirun(3) + cli() + " hybon build " + dir.file("bad.nrrd") + " -o " + out + " --brick 16",
        dir);
    EXPECT_NE(b.exitCode, 0);
    EXPECT_TRUE(b.err.find("rank 2") != std::string::npos ||
                b.err.find("rank 1") != std::string::npos)
        << b.err;
    EXPECT_NE(b.err.find("bad.nrrd"), std::string::npos) << b.err;
    EXPECT_FALSE(fs::exists(out));
    size_t left = 0;
    if (fs::exists(out + ".d"))
        for (const auto& e : fs::directory_iterator(out + ".d")) left += !e.path().empty();
    EXPECT_EQ(left, 0u) << "files left in " << out << ".d";
    // More ranks than brick layers: refused before anything is written, by every rank.
    RunResult many = runShell(
        mpirun(3) + cli() + " hybon build " + s_dir->file("f.nrrd") + " -o " + out + " --brick 128",
        dir);
    EXPECT_NE(many.exitCode, 0);
    EXPECT_NE(many.err.find("brick layers"), std::string::npos) << many.err;
    EXPECT_FALSE(fs::exists(out));
}

TEST_F(HybonMpi, ARerunReplacesTheStoreAndClearsWhatAKilledBuildLeft) {
    TempDir dir;
    const std::string out = dir.file("y.hybon");
    const std::string build =
        cli() + " hybon build " + s_dir->file("f.nrrd") + " -o " + out + " --brick 16";
    ASSERT_EQ(runShell(mpirun(3) + build, dir).exitCode, 0);
    writeFile(out + ".d/.part-0001-00000000000000aa.tmp-99999-0", "partial");
    writeFile(out + ".d/part-0007-00000000000000bb", "old");
    writeFile(dir.file(".y.hybon.tmp-99999-0"), "partial index");
    RunResult again = runShell(mpirun(2) + build, dir);
    ASSERT_EQ(again.exitCode, 0) << again.err;
    auto f = io::HybonFile::open(out);
    ASSERT_TRUE(f.ok()) << f.status().toString();
    EXPECT_EQ((*f)->parts().size(), 2u);
    size_t names = 0;
    for (const auto& e : fs::directory_iterator(out + ".d")) names += !e.path().empty();
    EXPECT_EQ(names, 2u) << "stale parts or temporaries remain";
    EXPECT_FALSE(fs::exists(dir.file(".y.hybon.tmp-99999-0")));
    // One rank writes one file, as a build without mpirun does.
    RunResult one = runShell(mpirun(1) + build, dir);
    ASSERT_EQ(one.exitCode, 0) << one.err;
    auto g = io::HybonFile::open(out);
    ASSERT_TRUE(g.ok());
    EXPECT_TRUE((*g)->parts().empty());
}

TEST_F(HybonMpi, ARankKilledMidBuildLeavesNoStoreAndTheRerunClearsItsFiles) {
    TempDir dir;
    // About a second of building per rank here: 160^3 float32.
    const int64_t n = 160;
    std::vector<float> v(size_t(n * n * n));
    for (size_t i = 0; i < v.size(); ++i) v[i] = std::sin(0.001f * float(i % 100003));
    ASSERT_TRUE(io::writeNrrd(dir.file("big.nrrd"), {n, n, n}, v.data()).ok());
    const std::string out = dir.file("k.hybon");
    const std::string build =
        cli() + " hybon build " + dir.file("big.nrrd") + " -o " + out + " --codec zstd";
    if (!killARankMidBuild(build, out, dir))
        GTEST_SKIP() << "the build finished before a rank could be killed, 3 times";
    expectTheRerunClearsTheKilledBuild(build, out, dir);
    EXPECT_TRUE(io::HybonFile::open(out).ok());
}

TEST_F(HybonMpi, APartedStoreRendersAsTheSingleStoreDoes) {
    TempDir dir;
    const std::string args = " --brick 16 --filter tent";
    ASSERT_EQ(runShell(cli() + " hybon build " + s_dir->file("f.nrrd") + " -o " +
                           dir.file("one.hybon") + args,
                       dir)
                  .exitCode,
              0);
    ASSERT_EQ(runShell(mpirun(3) + cli() + " hybon build " + s_dir->file("f.nrrd") + " -o " +
                           dir.file("three.hybon") + args,
                       dir)
                  .exitCode,
              0);
    auto scene = [&](const std::string& store, const std::string& name) {
        writeFile(dir.file(name), R"({"data": ")" + store + R"(", "level": 1,
            "image": {"width": 64, "height": 48, "background": [0.1, 0.2, 0.3, 1]},
            "transfer_function": {"points": [[-1, 0, 0, 1, 0], [0, 0.2, 0.8, 0.4, 0.1],
                                             [1, 1, 0.5, 0, 0.5]]}})");
    };
    scene(dir.file("one.hybon"), "one.json");
    scene(dir.file("three.hybon"), "three.json");
    auto render = [&](const std::string& launcher, const std::string& json,
                      const std::string& exr) {
        RunResult r = runShell(launcher + cli() + " render " + dir.file(json) + " -o " +
                                   dir.file(exr + ".png") + " --exr " + dir.file(exr + ".exr"),
                               dir);
        EXPECT_EQ(r.exitCode, 0) << r.err;
    };
    render("", "one.json", "a");
    render("", "three.json", "b");
    render(mpirun(3), "three.json", "c");
    auto a = io::readRgbaImage(dir.file("a.exr")), b = io::readRgbaImage(dir.file("b.exr")),
         c = io::readRgbaImage(dir.file("c.exr"));
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    EXPECT_EQ(a->rgba, b->rgba) << "one process: the parted store draws another image";
    double sum = 0;
    size_t drawn = 0;
    for (size_t i = 0; i < a->rgba.size(); ++i) {
        sum += (double(a->rgba[i]) - c->rgba[i]) * (double(a->rgba[i]) - c->rgba[i]);
        drawn += std::abs(a->rgba[i] - a->rgba[i % 4]) > 0.05f;  // off the corner's colour
    }
    EXPECT_LT(std::sqrt(sum / double(a->rgba.size())), 1e-3);
    EXPECT_GT(drawn, a->rgba.size() / 20) << "the scene draws next to nothing";
}

}  // namespace
}  // namespace vs::test
