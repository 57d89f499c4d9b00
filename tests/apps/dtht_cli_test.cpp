// `volstream dtht build | extract | play` and `info` on a store, as a user runs them: outputs
// checked against the represented field recomputed here from the original steps, and one clear
// error line, a non-zero exit and no output left behind for each kind of bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "apps/cli_runner.h"
#include "support/test_support.h"
#include "volstream/io/volume_source.h"
#include "volstream/io/volume_writer.h"

namespace vs {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

using test::expectOneLineError;
using test::RunResult;
RunResult run(const std::string& args, const TempDir& dir) { return test::runCli(args, dir); }

std::vector<std::string> entries(const fs::path& dir) {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
}

std::vector<float> readVolume(const std::string& path, Dims3* dims = nullptr) {
    auto src = io::openVolume(path);
    EXPECT_TRUE(src.ok()) << src.status().toString();
    if (!src.ok()) return {};
    const Dims3 d = (*src)->info().dims;
    if (dims) *dims = d;
    std::vector<float> v(static_cast<size_t>(d.count()));
    EXPECT_TRUE((*src)->readSlab(0, d.z, v.data()).ok());
    return v;
}

// Equal-width bins as the store defines them (numpy.histogram's edges, the last bin closed).
int binOf(double v, double lo, double hi, int bins) {
    if (!(v >= lo && v <= hi)) return -1;
    const double step = (hi - lo) / bins;
    auto edge = [&](int i) { return i == bins ? hi : lo + i * step; };
    int k = static_cast<int>((v - lo) * (bins / (hi - lo)));
    if (k >= bins) k = bins - 1;
    if (v < edge(k))
        --k;
    else if (k != bins - 1 && v >= edge(k + 1))
        ++k;
    return k;
}

struct CsvRow {
    int64_t step = 0, bytes = 0, added = 0, removed = 0;
    double ms = 0;
};

std::vector<CsvRow> parseCsv(const std::string& text, std::string* header) {
    std::istringstream in(text);
    std::string line;
    std::getline(in, line);
    *header = line;
    std::vector<CsvRow> rows;
    while (std::getline(in, line)) {
        CsvRow r;
        char c1, c2, c3, c4;
        std::istringstream ls(line);
        ls >> r.step >> c1 >> r.bytes >> c2 >> r.added >> c3 >> r.removed >> c4 >> r.ms;
        EXPECT_TRUE(ls && c1 == ',' && c2 == ',' && c3 == ',' && c4 == ',') << line;
        rows.push_back(r);
    }
    return rows;
}

constexpr int kSteps = 8;
constexpr int kBins = 20;
constexpr double kLambda = 0.01;
const Dims3 kDims{24, 20, 10};

// One generated series and one store (keyframes every 3 steps, so extract and direct play at
// steps 1, 2, 4, 5, 7 roll arrows forward from a keyframe), shared by the tests below.
class DthtCli : public ::testing::Test {
  protected:
    static void SetUpTestSuite() {
        s_dir = std::make_unique<TempDir>();
        RunResult g = run("generate plumes -o " + s_dir->file("p") + " --dims 24,20,10 --steps " +
                              std::to_string(kSteps),
                          *s_dir);
        ASSERT_EQ(g.exitCode, 0) << g.err;
        s_store = s_dir->file("s.dtht");
        s_build =
            run("dtht build " + s_dir->file("p") + " -o " + s_store + " --lambda 0.01 --bins " +
                    std::to_string(kBins) + " --brick 8 --keyframes 3",
                *s_dir);
        ASSERT_EQ(s_build.exitCode, 0) << s_build.err;
        RunResult info = run("info " + s_store + " --json", *s_dir);
        ASSERT_EQ(info.exitCode, 0) << info.err;
        s_info = nlohmann::json::parse(info.out);
        for (int t = 0; t < kSteps; ++t) {
            char name[64];
            std::snprintf(name, sizeof name, "p/plume_%03d.nrrd", t);
            s_f.push_back(readVolume(s_dir->file(name)));
        }
        // The represented field c_t (DESIGN §4), recomputed independently of the builder.
        const double threshold = kLambda * (s_info["value_range"][1].get<double>() -
                                            s_info["value_range"][0].get<double>());
        s_c.push_back(s_f[0]);
        for (int t = 1; t < kSteps; ++t) {
            std::vector<float> c = s_c.back();
            for (size_t i = 0; i < c.size(); ++i)
                if (std::abs(double(s_f[t][i]) - double(c[i])) > threshold) c[i] = s_f[t][i];
            s_c.push_back(std::move(c));
        }
    }
    static void TearDownTestSuite() {
        s_f.clear();
        s_c.clear();
        s_dir.reset();
    }

    static double rangeMin() { return s_info["value_range"][0].get<double>(); }
    static double rangeMax() { return s_info["value_range"][1].get<double>(); }

    static std::unique_ptr<TempDir> s_dir;
    static std::string s_store;
    static RunResult s_build;
    static nlohmann::json s_info;
    static std::vector<std::vector<float>> s_f, s_c;
};

std::unique_ptr<TempDir> DthtCli::s_dir;
std::string DthtCli::s_store;
RunResult DthtCli::s_build;
nlohmann::json DthtCli::s_info;
std::vector<std::vector<float>> DthtCli::s_f, DthtCli::s_c;

TEST_F(DthtCli, BuildPrintsASummaryAndInfoJsonDescribesTheStore) {
    EXPECT_NE(s_build.out.find("active sets"), std::string::npos) << s_build.out;
    EXPECT_NE(s_build.out.find("differentials"), std::string::npos) << s_build.out;
    EXPECT_NE(s_build.out.find("of raw"), std::string::npos) << s_build.out;
    // Only the store is left beside the series: no temporary file.
    EXPECT_EQ(entries(s_dir->path()), (std::vector<std::string>{"p", "s.dtht"}));

    const nlohmann::json& j = s_info;
    EXPECT_EQ(j["format"], "dtht");
    EXPECT_EQ(j["dims"], nlohmann::json({24, 20, 10}));
    EXPECT_EQ(j["time_steps"], kSteps);
    EXPECT_EQ(j["bins"], kBins);
    EXPECT_EQ(j["brick"], 8);
    EXPECT_EQ(j["lambda"], kLambda);
    EXPECT_EQ(j["keyframes"], "3");
    EXPECT_EQ(j["codec"], "none");
    EXPECT_EQ(j["lossy"], false);
    EXPECT_TRUE(j["tolerance"].is_null());
    EXPECT_EQ(j["sample_types"]["values"], "float32");
    ASSERT_EQ(j["bytes"]["per_step"].size(), size_t(kSteps));
    uint64_t perStep = 0;
    for (const auto& b : j["bytes"]["per_step"]) perStep += b.get<uint64_t>();
    EXPECT_EQ(perStep, j["bytes"]["active_sets"].get<uint64_t>() +
                           j["bytes"]["forward_arrows"].get<uint64_t>() +
                           j["bytes"]["reverse_arrows"].get<uint64_t>());
    EXPECT_EQ(j["bytes"]["file"], fs::file_size(s_store));
    EXPECT_EQ(j["bytes"]["raw_float32"], double(kDims.count()) * 4 * kSteps);
    // Active sets at keyframes 0, 3, 6 hold every voxel once.
    EXPECT_EQ(j["voxels"]["active_sets"], 3 * kDims.count());
    // Each arrow's removals are the reverse arrow's additions, so both hold the changed voxels.
    EXPECT_GT(j["voxels"]["forward_arrows"].get<int64_t>(), 0);
    EXPECT_EQ(j["voxels"]["forward_arrows"], j["voxels"]["reverse_arrows"]);
    // The generated data really stays within the range the store reports.
    float lo = INFINITY, hi = -INFINITY;
    for (const auto& f : s_f)
        for (float v : f) lo = std::min(lo, v), hi = std::max(hi, v);
    EXPECT_EQ(double(lo), rangeMin());
    EXPECT_EQ(double(hi), rangeMax());
}

TEST_F(DthtCli, ExtractIsTheRepresentedFieldInsideTheBinsAndNanOutside) {
    const double span = rangeMax() - rangeMin();
    const double bound = kLambda * span;
    struct Case {
        int t;
        double lo, hi;
    };
    // A keyframe, steps rolled from keyframes 3 and 6, and another window.
    for (const Case& cs :
         {Case{0, 0.2, 0.6}, Case{4, 0.2, 0.6}, Case{7, 0.2, 0.6}, Case{5, 0.1, 0.35}}) {
        SCOPED_TRACE("t=" + std::to_string(cs.t));
        const std::string out = s_dir->file("e.nrrd");
        char range[64];
        std::snprintf(range, sizeof range, "%.17g:%.17g", cs.lo, cs.hi);
        RunResult r = run("dtht extract " + s_store + " --time " + std::to_string(cs.t) +
                              " --range " + range + " -o " + out,
                          *s_dir);
        ASSERT_EQ(r.exitCode, 0) << r.err;
        Dims3 dims;
        const std::vector<float> e = readVolume(out, &dims);
        fs::remove(out);
        ASSERT_EQ(dims, kDims);
        const int k0 = binOf(cs.lo, rangeMin(), rangeMax(), kBins);
        const int k1 = binOf(cs.hi, rangeMin(), rangeMax(), kBins);
        const std::vector<float>& c = s_c[static_cast<size_t>(cs.t)];
        const std::vector<float>& f = s_f[static_cast<size_t>(cs.t)];
        int64_t active = 0, inactive = 0, bad = 0;
        for (size_t i = 0; i < e.size(); ++i) {
            const int k = binOf(c[i], rangeMin(), rangeMax(), kBins);
            const bool want = k >= k0 && k <= k1;
            if (std::isnan(e[i])) {
                ++inactive;
                bad += want;
            } else {
                ++active;
                bad += !want || e[i] != c[i] || std::abs(double(e[i]) - double(f[i])) > bound;
            }
        }
        EXPECT_EQ(bad, 0);
        EXPECT_GT(active, 100);  // a real test: both kinds of voxel occur
        EXPECT_GT(inactive, 100);
        EXPECT_NE(r.out.find(std::to_string(active) + " active voxels"), std::string::npos)
            << r.out;
    }
    // Without --range every voxel is active and within the bound of the original step.
    RunResult r =
        run("dtht extract " + s_store + " --time 7 -o " + s_dir->file("all.nrrd"), *s_dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const std::vector<float> e = readVolume(s_dir->file("all.nrrd"));
    fs::remove(s_dir->file("all.nrrd"));
    ASSERT_EQ(e.size(), s_f[7].size());
    int64_t bad = 0, changedSinceStart = 0;
    for (size_t i = 0; i < e.size(); ++i) {
        bad += !(std::abs(double(e[i]) - double(s_f[7][i])) <= bound) || e[i] != s_c[7][i];
        changedSinceStart += e[i] != s_f[0][i];
    }
    EXPECT_EQ(bad, 0);
    EXPECT_GT(changedSinceStart, 0);
}

TEST_F(DthtCli, PlayWritesOneCsvRowPerStepInBothModesAndTheyAgree) {
    const std::string range = "0.2:0.6";
    std::vector<CsvRow> rows[2];
    const char* modes[2] = {"differential", "direct"};
    for (int m = 0; m < 2; ++m) {
        const std::string csv = s_dir->file(std::string(modes[m]) + ".csv");
        RunResult r = run(
            "dtht play " + s_store + " --range " + range + " --mode " + modes[m] + " --csv " + csv,
            *s_dir);
        ASSERT_EQ(r.exitCode, 0) << r.err;
        EXPECT_NE(r.out.find("total (8 steps, mode " + std::string(modes[m])), std::string::npos)
            << r.out;
        std::string header;
        rows[m] = parseCsv(test::readFile(csv), &header);
        fs::remove(csv);
        EXPECT_EQ(header, "step,bytes_read,voxels_added,voxels_removed,ms");
        ASSERT_EQ(rows[m].size(), size_t(kSteps));
        for (int t = 0; t < kSteps; ++t) {
            EXPECT_EQ(rows[m][t].step, t);
            EXPECT_GE(rows[m][t].ms, 0.0);
        }
        EXPECT_EQ(rows[m][0].removed, 0);
        EXPECT_GT(rows[m][0].added, 0);
    }
    // Both modes hold the same active set size after each step: the running sums of added minus
    // removed agree (a direct reload also counts the voxels its roll from the keyframe moves).
    int64_t count = 0, countDirect = 0;
    for (int t = 0; t < kSteps; ++t) {
        count += rows[0][t].added - rows[0][t].removed;
        countDirect += rows[1][t].added - rows[1][t].removed;
        EXPECT_EQ(count, countDirect) << "step " << t;
        if (t % 3 == 0) {
            EXPECT_EQ(rows[1][t].added, count) << "keyframe " << t;
        }
        if (t > 0) {
            // A reload drops the whole previous set.
            EXPECT_GE(rows[1][t].removed, count - rows[0][t].added + rows[0][t].removed);
            // The direct reload reads at least the arrows the differential update reads.
            EXPECT_GT(rows[1][t].bytes, rows[0][t].bytes) << "step " << t;
            EXPECT_GT(rows[0][t].bytes, 0);
        }
    }
    // And that size is the one extract finds from scratch at the last step.
    RunResult e = run("dtht extract " + s_store + " --time 7 --range " + range + " -o " +
                          s_dir->file("last.nrrd"),
                      *s_dir);
    ASSERT_EQ(e.exitCode, 0) << e.err;
    const std::vector<float> v = readVolume(s_dir->file("last.nrrd"));
    fs::remove(s_dir->file("last.nrrd"));
    EXPECT_EQ(count, std::count_if(v.begin(), v.end(), [](float x) { return !std::isnan(x); }));
}

TEST_F(DthtCli, PlayFollowsAStepListAndBackwardRanges) {
    const std::string csv = s_dir->file("list.csv");
    RunResult r =
        run("dtht play " + s_store + " --range 0:1 --steps 0,1,2,6,5 --csv " + csv, *s_dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    std::string header;
    std::vector<CsvRow> rows = parseCsv(test::readFile(csv), &header);
    ASSERT_EQ(rows.size(), 5u);
    const int64_t want[] = {0, 1, 2, 6, 5};
    for (size_t i = 0; i < 5; ++i) EXPECT_EQ(rows[i].step, want[i]);
    // The whole range is active: every step holds every voxel.
    int64_t count = 0;
    for (const CsvRow& row : rows) {
        count += row.added - row.removed;
        EXPECT_EQ(count, kDims.count());
    }
    r = run("dtht play " + s_store + " --range 0.1:0.5 --from 7 --to 0 --csv " + csv, *s_dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    rows = parseCsv(test::readFile(csv), &header);
    ASSERT_EQ(rows.size(), size_t(kSteps));
    for (int i = 0; i < kSteps; ++i) EXPECT_EQ(rows[i].step, kSteps - 1 - i);
    fs::remove(csv);
}

TEST_F(DthtCli, QuantizedStoreKeepsTheTotalBoundAndInfoReportsTheSplit) {
    TempDir out;
    const std::string store = out.file("q.dtht");
    RunResult b = run("dtht build " + s_dir->file("p") + " -o " + store +
                          " --lambda 0.01 --bins 20 --brick 8 --codec quantize --tolerance 0.4%",
                      out);
    ASSERT_EQ(b.exitCode, 0) << b.err;
    EXPECT_NE(b.out.find("quantized values"), std::string::npos) << b.out;
    RunResult info = run("info " + store + " --json", out);
    ASSERT_EQ(info.exitCode, 0) << info.err;
    const nlohmann::json j = nlohmann::json::parse(info.out);
    const double range = j["value_range"][1].get<double>() - j["value_range"][0].get<double>();
    EXPECT_EQ(j["codec"], "quantize");
    EXPECT_EQ(j["payload_codec"], "blosc-zstd");
    EXPECT_EQ(j["lossy"], true);
    EXPECT_EQ(j["version"], 3);
    EXPECT_NEAR(j["tolerance"].get<double>(), 0.004 * range, 1e-12 * range);
    EXPECT_NEAR(j["tolerance_fraction"].get<double>(), 0.004, 1e-12);
    EXPECT_NEAR(j["split"]["temporal_threshold"].get<double>(), 0.01 * range, 1e-12 * range);
    EXPECT_NEAR(j["split"]["bound"].get<double>(), 0.01 * range, 1e-12 * range);
    // Every voxel of every step within the total bound of what was read.
    for (int t = 0; t < kSteps; ++t) {
        RunResult e = run(
            "dtht extract " + store + " --time " + std::to_string(t) + " -o " + out.file("e.nrrd"),
            out);
        ASSERT_EQ(e.exitCode, 0) << e.err;
        const std::vector<float> v = readVolume(out.file("e.nrrd"));
        ASSERT_EQ(v.size(), s_f[t].size());
        for (size_t i = 0; i < v.size(); ++i)
            ASSERT_LE(std::abs(double(v[i]) - double(s_f[t][i])), 0.01 * range)
                << "step " << t << " voxel " << i;
    }
    RunResult text = run("info " + store, out);
    ASSERT_EQ(text.exitCode, 0) << text.err;
    EXPECT_NE(text.out.find("quantize + blosc-zstd"), std::string::npos) << text.out;
}

TEST_F(DthtCli, BadTolerancesAreOneLine) {
    TempDir out;
    const std::string base = "dtht build " + s_dir->file("p") + " -o " + out.file("x.dtht") +
                             " --lambda 0.01 --bins 20 --brick 8";
    expectOneLineError(run(base + " --codec quantize --tolerance=-0.1", out), "--tolerance");
    expectOneLineError(run(base + " --codec quantize --tolerance nan", out), "--tolerance");
    expectOneLineError(run(base + " --codec quantize --tolerance 1%", out), "below lambda");
    expectOneLineError(run(base + " --codec zstd --tolerance 0.5%", out), "--tolerance");
    expectOneLineError(run(base + " --tolerance 0.5%", out), "--tolerance");
    expectOneLineError(run(base + " --codec zfp", out), "quantize");
    EXPECT_TRUE(entries(out.path()).empty());
}

// ------------------------------------------------------------------------- bad input

TEST_F(DthtCli, MissingStore) {
    TempDir out;
    expectOneLineError(
        run("dtht extract " + out.file("nope.dtht") + " --time 0 -o " + out.file("x.nrrd"), out),
        "nope.dtht");
    expectOneLineError(
        run("dtht play " + out.file("nope.dtht") + " --range 0:1 --csv " + out.file("x.csv"), out),
        "nope.dtht");
    expectOneLineError(run("info " + out.file("nope.dtht"), out), "nope.dtht");
    EXPECT_TRUE(entries(out.path()).empty());
}

TEST_F(DthtCli, MissingSeries) {
    TempDir out;
    expectOneLineError(run("dtht build " + out.file("nothere") + " -o " + out.file("x.dtht"), out),
                       "nothere");
    EXPECT_TRUE(entries(out.path()).empty());
}

TEST_F(DthtCli, TruncatedOrCorruptStore) {
    TempDir out;
    const std::string bytes = test::readFile(s_store);
    ASSERT_GT(bytes.size(), 1000u);
    for (size_t keep : {size_t(100), size_t(300), bytes.size() / 2, bytes.size() - 1}) {
        SCOPED_TRACE("kept " + std::to_string(keep) + " bytes");
        test::writeFile(out.file("t.dtht"), bytes.substr(0, keep));
        expectOneLineError(
            run("dtht extract " + out.file("t.dtht") + " --time 0 -o " + out.file("x.nrrd"), out),
            "t.dtht");
        expectOneLineError(run("info " + out.file("t.dtht") + " --json", out), "t.dtht");
        EXPECT_FALSE(fs::exists(out.file("x.nrrd")));
    }
    // Damaged payload bytes in the middle: found by a checksum when the set is read.
    std::string damaged = bytes;
    for (size_t i = damaged.size() / 3; i < damaged.size() / 3 + 8; ++i) damaged[i] ^= 0x5a;
    test::writeFile(out.file("c.dtht"), damaged);
    // Direct play over everything reads every stored set.
    RunResult r = run("dtht play " + out.file("c.dtht") + " --range=-1e9:1e9 --mode direct", out);
    expectOneLineError(r, "c.dtht");
    EXPECT_NE(r.err.find("checksum"), std::string::npos) << r.err;
    EXPECT_EQ(entries(out.path()), (std::vector<std::string>{"c.dtht", "t.dtht"}));
}

TEST_F(DthtCli, MalformedRange) {
    TempDir out;
    for (const char* bad : {"0.2-0.5", "abc:1", "0.2:", ":0.5", "0.1:0.2x"}) {
        SCOPED_TRACE(bad);
        const std::string quoted = std::string("'") + bad + "'";
        expectOneLineError(run("dtht extract " + s_store + " --time 1 --range " + quoted + " -o " +
                                   out.file("x.nrrd"),
                               out),
                           "--range");
        expectOneLineError(
            run("dtht play " + s_store + " --range " + quoted + " --csv " + out.file("x.csv"), out),
            "--range");
    }
    EXPECT_TRUE(entries(out.path()).empty());
}

TEST_F(DthtCli, TimeOutOfRange) {
    TempDir out;
    for (const char* t : {"8", "-1", "100000"}) {
        SCOPED_TRACE(t);
        RunResult r =
            run("dtht extract " + s_store + " --time " + t + " -o " + out.file("x.nrrd"), out);
        expectOneLineError(r, "s.dtht");
        EXPECT_NE(r.err.find("0..7"), std::string::npos) << r.err;
    }
    expectOneLineError(
        run("dtht play " + s_store + " --range 0:1 --from 0 --to 8 --csv " + out.file("x.csv"),
            out),
        "step 8");
    expectOneLineError(
        run("dtht play " + s_store + " --range 0:1 --steps 0,1,9 --csv " + out.file("x.csv"), out),
        "step 9");
    EXPECT_TRUE(entries(out.path()).empty());
}

TEST(DthtCliBadInput, StepFilesOfDifferentShape) {
    TempDir in, out;
    const auto write = [&](const std::string& name, Dims3 d, float base) {
        std::vector<float> v(static_cast<size_t>(d.count()));
        for (size_t i = 0; i < v.size(); ++i) v[i] = base + static_cast<float>(i % 13);
        ASSERT_TRUE(io::writeNrrd(in.file(name), d, v.data()).ok());
    };
    write("a_0.nrrd", {6, 5, 4}, 0);
    write("a_1.nrrd", {6, 5, 4}, 1);
    write("a_2.nrrd", {6, 5, 3}, 2);
    expectOneLineError(run("dtht build " + in.path().string() + " -o " + out.file("x.dtht"), out),
                       "a_2.nrrd");
    EXPECT_TRUE(entries(out.path()).empty());
}

TEST(DthtCliBadInput, BadBuildOptions) {
    TempDir in, out;
    std::vector<float> v(4 * 4 * 4);
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<float>(i % 7);
    ASSERT_TRUE(io::writeNrrd(in.file("a_0.nrrd"), {4, 4, 4}, v.data()).ok());
    ASSERT_TRUE(io::writeNrrd(in.file("a_1.nrrd"), {4, 4, 4}, v.data()).ok());
    const std::string base = "dtht build " + in.path().string() + " -o " + out.file("x.dtht");
    expectOneLineError(run(base + " --keyframes sometimes", out), "--keyframes");
    expectOneLineError(run(base + " --lambda 2", out), "lambda");
    expectOneLineError(run(base + " --codec brotli", out), "brotli");
    EXPECT_TRUE(entries(out.path()).empty());
}

}  // namespace
}  // namespace vs
