// `volstream info`, `dtht build` and `hybon build` on the real WRF NetCDF file: --array and
// --time-axis reach the reader from every command, a 4D variable is a series, and the reader's
// errors are one line. Skips visibly when ../shared/data is absent.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_runner.h"
#include "support/test_support.h"

namespace vs::test {
namespace {

namespace fs = std::filesystem;

#define VS_REQUIRE_WRF(file)                                        \
    VS_REQUIRE_SHARED_DATA(root);                                   \
    const fs::path file = root / "wrf_ci_test" / "ci_test_file.nc"; \
    if (!fs::exists(file)) GTEST_SKIP() << file << " not found in ../shared/data"

TEST(ArrayFormatsCli, InfoOnWrfVariables) {
    VS_REQUIRE_WRF(wrf);
    TempDir dir;
    std::ifstream in(wrf.parent_path() / "dataset.json");
    const auto meta = nlohmann::json::parse(in);
    RunResult r = runCli("info --json --array T '" + wrf.string() + "'", dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["format"], "netcdf");
    EXPECT_EQ(j["array"], "T");
    EXPECT_EQ(j["dims"], nlohmann::json({48, 48, 14}));
    EXPECT_EQ(j["type"], "float32");
    EXPECT_EQ(j["time_steps"], 4);
    const auto& t = meta["temporal_coherence"]["T"];
    EXPECT_NEAR(j["value_range"][0].get<double>(), t["global_min"].get<double>(), 1e-5);
    EXPECT_NEAR(j["value_range"][1].get<double>(), t["global_max"].get<double>(), 1e-5);

    // The vertical axis as time: 14 steps of 48 x 48 x 4 (Time becomes z).
    r = runCli("info --json --array U --time-axis bottom_top '" + wrf.string() + "'", dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dims"], nlohmann::json({49, 48, 4}));
    EXPECT_EQ(j["time_steps"], 14);

    expectOneLineError(runCli("info '" + wrf.string() + "'", dir), "choose one with --array");
    expectOneLineError(runCli("info --array T --time-axis none '" + wrf.string() + "'", dir),
                       "4 spatial axes");
    expectOneLineError(runCli("info --array NOPE '" + wrf.string() + "'", dir),
                       "no variable named \"NOPE\"");
}

TEST(ArrayFormatsCli, StoresBuildFromAWrfVariable) {
    VS_REQUIRE_WRF(wrf);
    TempDir dir;
    RunResult r = runCli("dtht build --array QVAPOR '" + wrf.string() + "' -o " +
                             dir.file("q.dtht") + " --lambda 0.01 --bins 16",
                         dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    r = runCli("info --json " + dir.file("q.dtht"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_EQ(nlohmann::json::parse(r.out)["time_steps"], 4) << r.out;

    r = runCli("hybon build --array P '" + wrf.string() + "' -o " + dir.file("p.hybon"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_TRUE(fs::exists(dir.file("p.hybon")));
}

}  // namespace
}  // namespace vs::test
