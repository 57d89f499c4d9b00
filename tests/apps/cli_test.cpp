// The volstream tool as a user runs it: outputs of info/analyze/generate, and one clear error
// line plus a non-zero exit for each kind of bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "apps/cli_runner.h"
#include "support/test_support.h"
#include "volstream/io/volume_writer.h"

namespace vs {
namespace {

using test::TempDir;

using test::expectOneLineError;
using test::RunResult;
RunResult run(const std::string& args, const TempDir& dir) { return test::runCli(args, dir); }

std::string writeVolume(const TempDir& dir, const std::string& name, const Dims3& dims,
                        float base) {
    std::vector<float> v(static_cast<size_t>(dims.count()));
    for (size_t i = 0; i < v.size(); ++i) v[i] = base + static_cast<float>(i % 17);
    const std::string path = dir.file(name);
    EXPECT_TRUE(io::writeNrrd(path, dims, v.data()).ok());
    return path;
}

TEST(Cli, InfoJsonReportsShapeRangeAndNonFinite) {
    TempDir dir;
    std::vector<float> v(4 * 3 * 2);
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<float>(i) - 5.f;
    v[7] = std::numeric_limits<float>::quiet_NaN();
    v[8] = -std::numeric_limits<float>::infinity();
    ASSERT_TRUE(io::writeNrrd(dir.file("a.nrrd"), {4, 3, 2}, v.data(), {{0.5, 1, 2}}).ok());
    RunResult r = run("info --json " + dir.file("a.nrrd"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dims"], nlohmann::json({4, 3, 2}));
    EXPECT_EQ(j["type"], "float32");
    EXPECT_EQ(j["time_steps"], 1);
    EXPECT_EQ(j["nan"], 1);
    EXPECT_EQ(j["neg_inf"], 1);
    EXPECT_EQ(j["value_range"][0], -5.0);
    EXPECT_EQ(j["value_range"][1], 18.0);
    EXPECT_EQ(j["spacing"][0], 0.5);
    EXPECT_EQ(j["bytes"]["raw"], 96);
}

TEST(Cli, InfoOnASeriesListsEveryStep) {
    TempDir dir;
    TempDir scratch;
    writeVolume(dir, "s_2.nrrd", {3, 3, 3}, 2);
    writeVolume(dir, "s_10.nrrd", {3, 3, 3}, 10);
    writeVolume(dir, "s_1.nrrd", {3, 3, 3}, 1);
    RunResult r = run("info --json " + dir.path().string(), scratch);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    ASSERT_EQ(j["time_steps"], 3);
    // Natural order: 1, 2, 10.
    EXPECT_EQ(j["steps"][0]["min"], 1.0);
    EXPECT_EQ(j["steps"][1]["min"], 2.0);
    EXPECT_EQ(j["steps"][2]["min"], 10.0);
    EXPECT_EQ(j["value_range"][1], 26.0);
}

TEST(Cli, GenerateThenAnalyzeWritesCsvAndPlot) {
    TempDir dir;
    RunResult g = run("generate plumes -o " + dir.file("p") + " --dims 24,20,10 --steps 5", dir);
    ASSERT_EQ(g.exitCode, 0) << g.err;
    RunResult a = run("analyze " + dir.file("p") + " --lambda 0.003,0.01 --bins 10 --csv " +
                          dir.file("out") + " --plot " + dir.file("plot.png"),
                      dir);
    ASSERT_EQ(a.exitCode, 0) << a.err;
    const std::string c = test::readFile(dir.file("out_coherence.csv"));
    EXPECT_EQ(c.substr(0, c.find('\n')), "t,lambda,changed_voxels,total_voxels");
    EXPECT_EQ(std::count(c.begin(), c.end(), '\n'), 1 + 4 * 2);
    const std::string h = test::readFile(dir.file("out_histogram.csv"));
    EXPECT_EQ(std::count(h.begin(), h.end(), '\n'), 1 + 5 * 10);
    const std::string png = test::readFile(dir.file("plot.png"));
    ASSERT_GT(png.size(), 8u);
    EXPECT_EQ(png.substr(1, 3), "PNG");
}

TEST(CliBadInput, MissingFile) {
    TempDir dir;
    expectOneLineError(run("info " + dir.file("nope.nrrd"), dir), "nope.nrrd");
}

TEST(CliBadInput, RawDimsThatDoNotMatchTheFileSize) {
    TempDir dir;
    test::writeFile(dir.file("v.raw"), std::string(1000, '\1'));
    expectOneLineError(run("info " + dir.file("v.raw") + " --dims 10,10,3 --type uint8", dir),
                       "v.raw");
}

TEST(CliBadInput, UnknownRawType) {
    TempDir dir;
    test::writeFile(dir.file("v.raw"), std::string(8, '\1'));
    expectOneLineError(run("info " + dir.file("v.raw") + " --dims 2,2,2 --type complex128", dir),
                       "complex128");
}

TEST(CliBadInput, TruncatedData) {
    TempDir dir;
    const std::string path = writeVolume(dir, "t.nrrd", {8, 8, 8}, 0);
    std::string bytes = test::readFile(path);
    test::writeFile(path, bytes.substr(0, bytes.size() - 100));
    expectOneLineError(run("info " + path, dir), "t.nrrd");
}

TEST(CliBadInput, HeaderThatLiesAboutTheSize) {
    TempDir dir;
    test::writeFile(dir.file("lie.nrrd"),
                    "NRRD0004\ntype: float\ndimension: 3\nsizes: 1000 1000 1000\nencoding: raw\n"
                    "endian: little\n\n" +
                        std::string(64, '\0'));
    expectOneLineError(run("info " + dir.file("lie.nrrd"), dir), "lie.nrrd");
}

TEST(CliBadInput, SeriesWhoseStepsDifferInShape) {
    TempDir dir, scratch;
    writeVolume(dir, "a_0.nrrd", {4, 4, 4}, 0);
    writeVolume(dir, "a_1.nrrd", {4, 4, 3}, 0);
    expectOneLineError(
        run("analyze " + dir.path().string() + " --csv " + scratch.file("x"), scratch), "a_1.nrrd");
    EXPECT_FALSE(std::filesystem::exists(scratch.file("x_coherence.csv")));
}

TEST(CliBadInput, BadLambdaList) {
    TempDir dir;
    writeVolume(dir, "a_0.nrrd", {2, 2, 2}, 0);
    expectOneLineError(
        run("analyze " + dir.file("a_0.nrrd") + " --lambda 0.01,abc --csv " + dir.file("x"), dir),
        "abc");
}

}  // namespace
}  // namespace vs
