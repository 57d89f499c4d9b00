// `volstream bench --quick` as a user runs it on inputs of their own (a tiny generated series and
// volume, not the defaults): every knob's CSV with the common columns and one row per value, PNGs
// that OpenImageIO reads, finite numbers, and checks that fail when the measured thing breaks
// (λ bounds the DTHT error, zstd shrinks a compressible store, the Gaussian at σ = 0 is the mean).
// Timings are printed by the command, never asserted here.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>
#include <vector>

#include "cli_runner.h"
#include "volstream/io/image_io.h"

namespace vs::test {
namespace {

const char* kHeader =
    "knob,value,level,mode,error_metric,error,error2_metric,error2,build_s,store_bytes,"
    "peak_bytes,rss_added_bytes,cost_metric,cost_ms,cost_bytes,baseline_metric,baseline_ms,"
    "baseline_bytes";

/// A CSV as rows of named cells.
struct Csv {
    std::vector<std::string> columns;
    std::vector<std::map<std::string, std::string>> rows;
    double num(size_t row, const std::string& col) const {
        const std::string& s = rows.at(row).at(col);
        return s.empty() ? NAN : std::stod(s);
    }
};

std::vector<std::string> splitLine(const std::string& line) {
    std::vector<std::string> out;
    std::stringstream ss(line);
    std::string item;
    while (std::getline(ss, item, ',')) out.push_back(item);
    if (!line.empty() && line.back() == ',') out.emplace_back();
    return out;
}

Csv readCsv(const std::string& path) {
    Csv c;
    std::stringstream ss(readFile(path));
    std::string line;
    std::getline(ss, line);
    c.columns = splitLine(line);
    while (std::getline(ss, line)) {
        const std::vector<std::string> cells = splitLine(line);
        EXPECT_EQ(cells.size(), c.columns.size()) << path << ": " << line;
        std::map<std::string, std::string> row;
        for (size_t i = 0; i < cells.size() && i < c.columns.size(); ++i)
            row[c.columns[i]] = cells[i];
        c.rows.push_back(row);
    }
    return c;
}

class BenchCli : public ::testing::Test {
  protected:
    static void SetUpTestSuite() {
        s_dir = new TempDir();
        // Tiny, odd-sized inputs that are not the bench's defaults.
        RunResult g = runCli(
            "generate plumes -o " + s_dir->file("series") + " --dims 24,20,16 --steps 6 --seed 7",
            *s_dir);
        ASSERT_EQ(g.exitCode, 0) << g.err;
        s_run = new RunResult(runCli("bench --quick --out " + s_dir->file("out") + " --series " +
                                         s_dir->file("series") + " --volume " +
                                         s_dir->file("series") + "/plume_003.nrrd --crop 24",
                                     *s_dir));
    }
    static void TearDownTestSuite() {
        delete s_run;
        delete s_dir;
        s_run = nullptr;
        s_dir = nullptr;
    }
    static Csv knob(const std::string& name) {
        return readCsv(s_dir->file("out/" + name + ".csv"));
    }
    static TempDir* s_dir;
    static RunResult* s_run;
};
TempDir* BenchCli::s_dir = nullptr;
RunResult* BenchCli::s_run = nullptr;

// Quick values per knob; HYBON levels of 24x20x16 (6 levels): 0-3 studied, 0-3 rendered.
const std::map<std::string, size_t> kRows = {
    {"dtht_lambda", 3},  {"dtht_bins", 2},    {"dtht_keyframes", 3}, {"dtht_codec", 3},
    {"hybon_level", 12}, {"hybon_filter", 3}, {"hybon_epsilon", 3},  {"hybon_brick", 2},
    {"hybon_codec", 3},  {"render_level", 8}};

TEST_F(BenchCli, WritesEveryKnobAsCsvAndPng) {
    ASSERT_EQ(s_run->exitCode, 0) << s_run->err;
    EXPECT_NE(s_run->out.find("outputs in " + s_dir->file("out")), std::string::npos) << s_run->out;
    for (const auto& [name, rows] : kRows) {
        SCOPED_TRACE(name);
        const std::string csv = s_dir->file("out/" + name + ".csv");
        ASSERT_TRUE(std::filesystem::exists(csv));
        EXPECT_EQ(readFile(csv).substr(0, readFile(csv).find('\n')), kHeader);
        const Csv c = readCsv(csv);
        EXPECT_EQ(c.rows.size(), rows);
        for (size_t r = 0; r < c.rows.size(); ++r) {
            EXPECT_EQ(c.rows[r].at("knob"), name);
            EXPECT_FALSE(c.rows[r].at("error_metric").empty());
            EXPECT_TRUE(std::isfinite(c.num(r, "error")));
            EXPECT_GE(c.num(r, "error"), 0.0);
            // Every cell that holds a number holds a finite one.
            for (const std::string& col : c.columns) {
                const std::string& v = c.rows[r].at(col);
                if (v.empty() || col.find("metric") != std::string::npos || col == "knob" ||
                    col == "value" || col == "mode")
                    continue;
                EXPECT_TRUE(std::isfinite(std::stod(v))) << col << " = " << v;
            }
        }
        // One progress line per knob.
        EXPECT_NE(s_run->out.find("] " + name + ": "), std::string::npos);
        Result<io::RgbaImage> png = io::readRgbaImage(s_dir->file("out/" + name + ".png"));
        ASSERT_TRUE(png.ok()) << png.status().message();
        EXPECT_GT(png->width, 100);
        EXPECT_GT(png->height, 100);
    }
    // The scratch stores are gone; the generated-data folder is not made for user inputs.
    EXPECT_FALSE(std::filesystem::exists(s_dir->file("out/.bench-work")));
    EXPECT_FALSE(std::filesystem::exists(s_dir->file("out/data")));
}

TEST_F(BenchCli, DthtErrorIsBoundedByLambda) {
    ASSERT_EQ(s_run->exitCode, 0) << s_run->err;
    const Csv c = knob("dtht_lambda");
    std::vector<std::string> values;
    for (size_t r = 0; r < c.rows.size(); ++r) {
        values.push_back(c.rows[r].at("value"));
        const double lambda = std::stod(c.rows[r].at("value"));
        EXPECT_EQ(c.rows[r].at("error_metric"), "max_abs_error_over_range");
        EXPECT_LE(c.num(r, "error"), lambda * (1 + 1e-6)) << "lambda " << lambda;
        EXPECT_LE(c.num(r, "error2"), c.num(r, "error"));  // RMS <= max
        EXPECT_GT(c.num(r, "store_bytes"), 0);
        EXPECT_GT(c.num(r, "baseline_bytes"), 0);  // direct loading reads every step's sets
    }
    // Memory is measured (the resident-set peak of each build) where Linux lets a process reset
    // its high-water mark, as it does here and in CI; elsewhere the cell is empty, not made up.
    std::FILE* f = std::fopen("/proc/self/clear_refs", "w");
    bool measurable = f && std::fputs("5", f) >= 0;
    if (f) measurable = std::fclose(f) == 0 && measurable;
    if (measurable) {
        for (const char* name : {"dtht_lambda", "hybon_filter"}) {
            const Csv k = knob(name);
            for (size_t r = 0; r < k.rows.size(); ++r) {
                EXPECT_FALSE(k.rows[r].at("rss_added_bytes").empty()) << name << " row " << r;
                EXPECT_GE(k.num(r, "rss_added_bytes"), 0) << name << " row " << r;
            }
        }
    }
    EXPECT_EQ(values, (std::vector<std::string>{"0.003", "0.01", "0.03"}));
    // Keyframes and codecs change costs, never what a step represents.
    for (const char* name : {"dtht_keyframes", "dtht_codec"}) {
        const Csv k = knob(name);
        for (size_t r = 0; r < k.rows.size(); ++r) EXPECT_LE(k.num(r, "error"), 0.01 * (1 + 1e-6));
    }
    const Csv kf = knob("dtht_keyframes");
    ASSERT_EQ(kf.rows.size(), 3u);
    EXPECT_EQ(kf.rows[0].at("value"), "first");
    EXPECT_EQ(kf.rows[2].at("value"), "all");
    EXPECT_LT(kf.num(0, "store_bytes"), kf.num(2, "store_bytes"));  // fewer keyframes, fewer bytes
    // More bins select a value range more tightly.
    const Csv bins = knob("dtht_bins");
    ASSERT_EQ(bins.rows.size(), 2u);
    EXPECT_LE(bins.num(1, "error"), bins.num(0, "error"));
}

TEST_F(BenchCli, HybonErrorsAgainstTheFullHistogram) {
    ASSERT_EQ(s_run->exitCode, 0) << s_run->err;
    const Csv c = knob("hybon_level");
    std::map<std::pair<int, std::string>, size_t> at;
    for (size_t r = 0; r < c.rows.size(); ++r)
        at[{std::stoi(c.rows[r].at("level")), c.rows[r].at("mode")}] = r;
    ASSERT_EQ(at.size(), 12u);
    // Level 0 is the data: the mean summary is its histogram, and the Gaussian at σ = 0 is the
    // mean exactly (distribution and colour).
    EXPECT_EQ(c.num(at[{0, "mean"}], "error"), 0.0);
    EXPECT_EQ(c.num(at[{0, "gaussian"}], "error"), c.num(at[{0, "mean"}], "error"));
    EXPECT_EQ(c.num(at[{0, "gaussian"}], "error2"), c.num(at[{0, "mean"}], "error2"));
    for (int l = 0; l <= 3; ++l) EXPECT_EQ(c.num(at[{l, "histogram"}], "error"), 0.0);
    // Coarse levels lose something, and the Gaussian keeps more of the distribution than the mean.
    for (int l = 1; l <= 3; ++l) {
        EXPECT_GT(c.num(at[{l, "mean"}], "error"), 0.0) << "level " << l;
        EXPECT_LT(c.num(at[{l, "gaussian"}], "error"), c.num(at[{l, "mean"}], "error"));
    }
    // Lossless codecs: level 0 is the input exactly; zstd does not grow a smooth volume's store.
    const Csv codec = knob("hybon_codec");
    ASSERT_EQ(codec.rows.size(), 3u);
    ASSERT_EQ(codec.rows[0].at("value"), "none");
    ASSERT_EQ(codec.rows[1].at("value"), "zstd");
    for (size_t r = 0; r < 3; ++r) EXPECT_EQ(codec.num(r, "error"), 0.0);
    EXPECT_LE(codec.num(1, "store_bytes"), codec.num(0, "store_bytes"));
    const Csv dcodec = knob("dtht_codec");
    EXPECT_LE(dcodec.num(1, "store_bytes"), dcodec.num(0, "store_bytes"));
    // ε = 0 keeps every voxel; a larger ε never makes the store bigger.
    const Csv eps = knob("hybon_epsilon");
    EXPECT_EQ(eps.num(0, "error"), 0.0);
    EXPECT_LE(eps.num(2, "store_bytes"), eps.num(0, "store_bytes"));
    // Rendered: level 0 against itself is 0 in both modes (they draw the same image there).
    const Csv img = knob("render_level");
    ASSERT_EQ(img.rows.size(), 8u);
    EXPECT_EQ(img.num(0, "error"), 0.0);
    EXPECT_EQ(img.num(1, "error"), 0.0);
    EXPECT_GT(img.num(7, "error"), 0.0);
}

TEST(BenchCliErrors, MissingVolumeIsAClearError) {
    TempDir dir;
    RunResult r = runCli(
        "bench --quick --out " + dir.file("out") + " --volume " + dir.file("no_such.nrrd"), dir);
    expectOneLineError(r, "no_such.nrrd");
    // Inputs are checked before anything is written.
    EXPECT_FALSE(std::filesystem::exists(dir.file("out")));
}

TEST(BenchCliErrors, UnwritableOutIsAClearError) {
    TempDir dir;
    writeFile(dir.file("a_file"), "not a folder");
    RunResult r = runCli("bench --quick --out " + dir.file("a_file") + "/out", dir);
    expectOneLineError(r, "a_file");
}

TEST(BenchCliErrors, ASingleStepIsNotASeries) {
    TempDir dir;
    RunResult g = runCli("generate plumes -o " + dir.file("one") + " --dims 8,8,8 --steps 1", dir);
    ASSERT_EQ(g.exitCode, 0) << g.err;
    RunResult r =
        runCli("bench --quick --out " + dir.file("out") + " --series " + dir.file("one"), dir);
    expectOneLineError(r, "at least 2 time steps");
    EXPECT_FALSE(std::filesystem::exists(dir.file("out")));
}

TEST(BenchCliErrors, CropOutsideTheGroundTruthRangeIsRefused) {
    TempDir dir;
    RunResult r = runCli("bench --quick --out " + dir.file("out") + " --crop 200", dir);
    expectOneLineError(r, "--crop");
}

}  // namespace
}  // namespace vs::test
