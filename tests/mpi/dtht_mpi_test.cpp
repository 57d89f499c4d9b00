// `mpirun -n K volstream dtht build` (issue 19 item 2): at K = 2, 3, 4 the distributed store is
// one index and K parts; every step a single process queries from it, stepping forward and back
// across the seams or loading directly, is within λ·range of the input, for lossless and
// quantized values. A rank that fails makes every rank exit non-zero with the rank named and
// leaves no store and no part; a rank killed mid-build leaves no store either; a rerun replaces
// the store and clears what a killed build left;
// commands that are not distributed refuse to run on several ranks.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "apps/cli_runner.h"
#include "mpi_support.h"
#include "support/test_support.h"
#include "volstream/dtht/active_set.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/image_io.h"
#include "volstream/io/volume_source.h"

namespace vs::test {
namespace {

namespace fs = std::filesystem;

class DthtMpi : public ::testing::Test {
  protected:
    static constexpr int kSteps = 13;
    static void SetUpTestSuite() {
        s_dir = new TempDir();
        RunResult g = runShell(cli() + " generate plumes -o " + s_dir->file("p") +
                                   " --dims 24,20,16 --steps " + std::to_string(kSteps),
                               *s_dir);
        ASSERT_EQ(g.exitCode, 0) << g.err;
    }
    static void TearDownTestSuite() {
        delete s_dir;
        s_dir = nullptr;
    }
    static std::string step(int t) {
        char name[32];
        std::snprintf(name, sizeof name, "/plume_%03d.nrrd", t);
        return s_dir->file("p") + name;
    }
    static std::vector<float> input(int t) {
        auto src = io::openVolume(step(t));
        EXPECT_TRUE(src.ok()) << src.status().toString();
        std::vector<float> f(size_t((*src)->info().dims.count()));
        EXPECT_TRUE((*src)->readSlab(0, (*src)->info().dims.z, f.data()).ok());
        return f;
    }
    static TempDir* s_dir;
};
TempDir* DthtMpi::s_dir = nullptr;

TEST_F(DthtMpi, DistributedStoresKeepTheBoundOnEveryStepAcrossTheSeams) {
    std::vector<std::vector<float>> f;
    for (int t = 0; t < kSteps; ++t) f.push_back(input(t));
    TempDir dir;
    for (int ranks : {2, 3, 4}) {
        for (const char* codec : {"blosc-zstd", "quantize"}) {
            SCOPED_TRACE(std::to_string(ranks) + " ranks, " + codec);
            const std::string out = dir.file("s" + std::to_string(ranks) + codec + ".dtht");
            RunResult b =
                runShell(mpirun(ranks) + cli() + " dtht build " + s_dir->file("p") + " -o " + out +
                             " --brick 8 --bins 16 --keyframes 5 --codec " + codec,
                         dir);
            ASSERT_EQ(b.exitCode, 0) << b.err;
            EXPECT_NE(b.out.find("rank " + std::to_string(ranks - 1) + ": steps"),
                      std::string::npos)
                << b.out;
            auto opened = io::DthtReader::open(out);
            ASSERT_TRUE(opened.ok()) << opened.status().toString();
            std::shared_ptr<io::DthtReader> r = *opened;
            ASSERT_EQ(r->header().parts.size(), size_t(ranks));
            const double bound = 0.01 * (r->header().rangeMax - r->header().rangeMin);
            dtht::ActiveSet walk(r);
            ASSERT_TRUE(walk.setRange(-INFINITY, INFINITY).ok());
            std::vector<float> c(f[0].size()), d(c.size());
            auto check = [&](int t) {
                walk.materialize(c.data());
                for (size_t i = 0; i < c.size(); ++i)
                    ASSERT_LE(std::abs(double(c[i]) - double(f[size_t(t)][i])), bound)
                        << "step " << t << " voxel " << i;
                dtht::ActiveSet direct(r);
                ASSERT_TRUE(direct.reset(t, -INFINITY, INFINITY).ok());
                direct.materialize(d.data());
                for (size_t i = 0; i < c.size(); ++i) ASSERT_EQ(c[i], d[i]) << "step " << t;
            };
            for (int t = 0; t < kSteps; ++t) {
                ASSERT_TRUE(walk.setTime(t).ok()) << t;
                check(t);
            }
            for (int t = kSteps - 1; t >= 0; --t) {
                ASSERT_TRUE(walk.setTime(t).ok()) << t;
                check(t);
            }
            RunResult info = runShell(cli() + " info " + out + " --json", dir);
            ASSERT_EQ(info.exitCode, 0) << info.err;
            EXPECT_NE(info.out.find("part-000" + std::to_string(ranks - 1)), std::string::npos)
                << info.out;
            // The CLI plays it across the seams in one process.
            RunResult play = runShell(cli() + " dtht play " + out + " --range 0.2:0.8", dir);
            EXPECT_EQ(play.exitCode, 0) << play.err;
        }
    }
}

TEST_F(DthtMpi, AFailingRankFailsEveryRankAndLeavesNoStoreAndNoPart) {
    TempDir dir;
    fs::create_directory(dir.file("bad"));
    for (int t = 0; t < kSteps; ++t)
        fs::copy_file(step(t), dir.file("bad") + step(t).substr(s_dir->file("p").size()));
    // Step 9 lies in rank 2's range at 3 ranks (steps 8-12): a NaN sample there, which --strict
    // refuses, is found by rank 2 alone while it scans.
    const std::string victim = dir.file("bad/plume_009.nrrd");
    {
        std::string bytes = readFile(victim);
        const size_t data = bytes.find("\n\n") + 2;
        const uint32_t nan = 0x7fc00000u;
        std::memcpy(bytes.data() + data + 4 * 100, &nan, 4);
        writeFile(victim, bytes);
    }
    const std::string out = dir.file("x.dtht");
    RunResult b = runShell(
        mpirun(3) + cli() + " dtht build " + dir.file("bad") + " -o " + out + " --brick 8 --strict",
        dir);
    EXPECT_NE(b.exitCode, 0);
    EXPECT_NE(b.err.find("rank 2"), std::string::npos) << b.err;
    EXPECT_NE(b.err.find("plume_009"), std::string::npos) << b.err;
    // A step no rank can open (cut short): every rank fails at open, the first one is named.
    fs::resize_file(victim, fs::file_size(victim) / 2);
    RunResult c = runShell(
        mpirun(2) + cli() + " dtht build " + dir.file("bad") + " -o " + out + " --brick 8", dir);
    EXPECT_NE(c.exitCode, 0);
    EXPECT_NE(c.err.find("rank 0"), std::string::npos) << c.err;
    EXPECT_NE(c.err.find("truncated"), std::string::npos) << c.err;
    EXPECT_FALSE(fs::exists(out));
    size_t left = 0;
    if (fs::exists(out + ".d"))
        for (const auto& e : fs::directory_iterator(out + ".d")) left += !e.path().empty();
    EXPECT_EQ(left, 0u) << "files left in " << out << ".d";
}

TEST_F(DthtMpi, ARerunReplacesTheStoreAndClearsWhatAKilledBuildLeft) {
    TempDir dir;
    const std::string out = dir.file("y.dtht");
    const std::string build =
        cli() + " dtht build " + s_dir->file("p") + " -o " + out + " --brick 8 --bins 8";
    ASSERT_EQ(runShell(mpirun(3) + build, dir).exitCode, 0);
    // What a killed build leaves: a part's temporary and a complete part of another build.
    writeFile(out + ".d/.part-0001-00000000000000aa.tmp-99999-0", "partial");
    writeFile(out + ".d/part-0007-00000000000000bb", "old");
    writeFile(dir.file(".y.dtht.tmp-99999-0"), "partial index");
    RunResult again = runShell(mpirun(2) + build, dir);
    ASSERT_EQ(again.exitCode, 0) << again.err;
    auto r = io::DthtReader::open(out);
    ASSERT_TRUE(r.ok()) << r.status().toString();
    EXPECT_EQ((*r)->header().parts.size(), 2u);
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(out + ".d"))
        names.push_back(e.path().filename().string());
    EXPECT_EQ(names.size(), 2u) << "stale parts or temporaries remain";
    EXPECT_FALSE(fs::exists(dir.file(".y.dtht.tmp-99999-0")));
}

TEST_F(DthtMpi, DistributedRenderOfAPartedStoreStepsAcrossItsSeamsAsOneProcessDoes) {
    // A store built at 2 ranks (seam between steps 5 and 6), rendered over steps 3..8 by one
    // process and by 3 ranks: every step's image and the final EXR alike.
    TempDir dir;
    const std::string store = dir.file("r.dtht");
    ASSERT_EQ(runShell(mpirun(2) + cli() + " dtht build " + s_dir->file("p") + " -o " + store +
                           " --brick 8 --bins 16",
                       dir)
                  .exitCode,
              0);
    writeFile(dir.file("s.json"), R"({"data": {"dtht": ")" + store +
                                      R"(", "time": 0, "range": [0.2, 1.2]},
        "image": {"width": 64, "height": 48, "background": [0.1, 0.2, 0.3, 1]},
        "transfer_function": {"points": [[0, 0, 0, 1, 0], [0.3, 0.2, 0.8, 0.4, 0.05],
                                         [1, 1, 0.5, 0, 0.35]]}})");
    const std::string args = " render " + dir.file("s.json") + " --steps 3:8 -o ";
    RunResult one = runShell(cli() + args + dir.file("one.png --exr ") + dir.file("one.exr"), dir);
    ASSERT_EQ(one.exitCode, 0) << one.err;
    RunResult three = runShell(
        mpirun(3) + cli() + args + dir.file("three.png --exr ") + dir.file("three.exr"), dir);
    ASSERT_EQ(three.exitCode, 0) << three.err;
    auto compare = [&](const std::string& a, const std::string& b, double tol) {
        auto x = io::readRgbaImage(a), y = io::readRgbaImage(b);
        ASSERT_TRUE(x.ok() && y.ok()) << a << " " << b;
        ASSERT_EQ(x->rgba.size(), y->rgba.size());
        double sum = 0, alpha = 0;
        for (size_t i = 0; i < x->rgba.size(); ++i) {
            sum += (double(x->rgba[i]) - y->rgba[i]) * (double(x->rgba[i]) - y->rgba[i]);
            if (i % 4 == 3) alpha = std::max(alpha, double(x->rgba[i]));
        }
        EXPECT_LT(std::sqrt(sum / double(x->rgba.size())), tol) << a;
        EXPECT_GT(alpha, 0.5) << a << " draws next to nothing";
    };
    for (int t = 3; t <= 8; ++t) {
        char name[32];
        std::snprintf(name, sizeof name, "_t%04d.png", t);
        compare(dir.file(std::string("one") + name), dir.file(std::string("three") + name),
                2.0 / 255);
    }
    compare(dir.file("one.exr"), dir.file("three.exr"), 1e-3);
}

TEST_F(DthtMpi, ARankKilledMidBuildLeavesNoStoreAndTheRerunClearsItsFiles) {
    // A series long enough (about a second of building per rank here) to kill a rank while the
    // parts are being written: mpirun stops every rank, nothing appears under the final name,
    // and the next build removes what the killed one left in the parts folder.
    TempDir dir;
    RunResult g = runShell(
        cli() + " generate plumes -o " + dir.file("big") + " --dims 64,64,64 --steps 40", dir);
    ASSERT_EQ(g.exitCode, 0) << g.err;
    const std::string out = dir.file("k.dtht");
    const std::string build = cli() + " dtht build " + dir.file("big") + " -o " + out;
    if (!killARankMidBuild(build, out, dir))
        GTEST_SKIP() << "the build finished before a rank could be killed, 3 times";
    expectTheRerunClearsTheKilledBuild(build, out, dir);
    EXPECT_TRUE(io::DthtReader::open(out).ok());
}

TEST_F(DthtMpi, CommandsThatAreNotDistributedRefuseSeveralRanks) {
    TempDir dir;
    const std::string out = dir.file("v");
    RunResult r = runShell(mpirun(2) + cli() + " export " + step(0) + " -o " + out, dir);
    EXPECT_NE(r.exitCode, 0);
    EXPECT_NE(r.err.find("does not run distributed"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace vs::test
