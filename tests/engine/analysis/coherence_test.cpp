// analyze's numbers: numpy-compatible binning, changed-voxel counts against a brute-force count,
// non-finite samples, degenerate series, and the published coherence of real series.
#include "volstream/analysis/coherence.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>

#include "support/test_support.h"
#include "volstream/io/volume_writer.h"
#include "volstream/synth/plume_series.h"

namespace vs::analysis {
namespace {

using test::TempDir;

// Writes steps as NRRD files step_000.nrrd ... into dir.
void writeSeries(const TempDir& dir, const Dims3& dims,
                 const std::vector<std::vector<float>>& steps) {
    for (size_t t = 0; t < steps.size(); ++t) {
        char name[32];
        std::snprintf(name, sizeof name, "step_%03zu.nrrd", t);
        ASSERT_TRUE(io::writeNrrd(dir.file(name), dims, steps[t].data()).ok());
    }
}

TEST(EqualBins, MatchesNumpyEdgesIncludingTheClosedLastBin) {
    EqualBins b(0.0, 1.0, 10);
    EXPECT_EQ(b.binOf(0.0), 0);
    EXPECT_EQ(b.binOf(1.0), 9);  // the last bin is closed
    EXPECT_EQ(b.binOf(0.1), 1);  // 0.1 equals edge 1 exactly (0 + 1 * 0.1)
    EXPECT_EQ(b.binOf(0.3), 2);  // edge 3 is 3 * 0.1 = 0.30000000000000004 > 0.3, as in numpy
    EXPECT_EQ(b.binOf(std::nextafter(0.1, 0.0)), 0);
    EXPECT_EQ(b.binOf(-1e-12), -1);
    EXPECT_EQ(b.binOf(1.0000001), -1);
    EXPECT_EQ(b.binOf(std::numeric_limits<double>::quiet_NaN()), -1);
    EXPECT_EQ(b.binOf(std::numeric_limits<double>::infinity()), -1);
}

TEST(EqualBins, EveryValueLandsBetweenItsEdges) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-3.7, 1234.5);
    EqualBins b(-3.7, 1234.5, 100);
    for (int i = 0; i < 200000; ++i) {
        const double v = u(rng);
        const int k = b.binOf(v);
        ASSERT_GE(k, 0);
        ASSERT_LT(k, 100);
        ASSERT_GE(v, b.edge(k));
        if (k < 99) {
            ASSERT_LT(v, b.edge(k + 1));
        }
    }
}

TEST(EqualBins, DegenerateRangeBehavesLikeNumpy) {
    EqualBins b(5.0, 5.0, 4);  // numpy widens to [4.5, 5.5]
    EXPECT_EQ(b.binOf(5.0), 2);
}

TEST(Coherence, CountsMatchABruteForceCountOnRandomSteps) {
    TempDir dir;
    const Dims3 dims{13, 7, 5};
    std::mt19937 rng(3);
    std::normal_distribution<float> step(0.f, 0.02f);
    std::vector<std::vector<float>> steps(6, std::vector<float>(static_cast<size_t>(dims.count())));
    for (auto& v : steps[0]) v = std::uniform_real_distribution<float>(2.f, 9.f)(rng);
    for (size_t t = 1; t < steps.size(); ++t)
        for (size_t i = 0; i < steps[t].size(); ++i)
            steps[t][i] = steps[t - 1][i] + step(rng) * 10.f;
    writeSeries(dir, dims, steps);
    auto series = io::Series::open(dir.path().string());
    ASSERT_TRUE(series.ok()) << series.status().toString();
    CoherenceOptions opts;
    opts.lambdas = {0.0, 0.003, 0.01, 0.03};
    opts.bins = 17;
    auto r = analyzeCoherence(*series, opts);
    ASSERT_TRUE(r.ok()) << r.status().toString();

    double lo = INFINITY, hi = -INFINITY;
    for (auto& s : steps)
        for (float v : s) lo = std::min(lo, double(v)), hi = std::max(hi, double(v));
    EXPECT_EQ(r->rangeMin, lo);
    EXPECT_EQ(r->rangeMax, hi);
    EqualBins bins(lo, hi, 17);
    for (int64_t t = 0; t < 6; ++t) {
        std::vector<int64_t> h(17, 0);
        for (float v : steps[static_cast<size_t>(t)]) ++h[static_cast<size_t>(bins.binOf(v))];
        for (int k = 0; k < 17; ++k) EXPECT_EQ(r->histogramAt(t, k), h[static_cast<size_t>(k)]);
        if (t == 0) continue;
        for (size_t l = 0; l < opts.lambdas.size(); ++l) {
            int64_t c = 0;
            for (size_t i = 0; i < steps[0].size(); ++i)
                c += std::fabs(double(steps[t][i]) - double(steps[t - 1][i])) >
                     opts.lambdas[l] * (hi - lo);
            EXPECT_EQ(r->changedAt(t, l), c) << "t=" << t << " lambda=" << opts.lambdas[l];
        }
    }
    // Changed-in-bin sums to the changed count for every step and λ (no voxel is out of range).
    for (int64_t t = 1; t < 6; ++t)
        for (size_t l = 0; l < opts.lambdas.size(); ++l) {
            int64_t s = 0;
            for (int k = 0; k < 17; ++k) s += r->changedInBinAt(t, l, k);
            EXPECT_EQ(s, r->changedAt(t, l));
        }
}

TEST(Coherence, NonFiniteSamplesAreCountedButNeverBinned) {
    TempDir dir;
    const Dims3 dims{4, 4, 2};
    std::vector<std::vector<float>> steps(2, std::vector<float>(32, 1.0f));
    steps[0][3] = 0.0f;
    steps[1][3] = 2.0f;  // changes by the whole range
    steps[0][5] = std::numeric_limits<float>::quiet_NaN();
    steps[1][5] = 1.0f;  // NaN -> finite: |1 - NaN| is NaN, not counted (as numpy)
    steps[1][6] = std::numeric_limits<float>::infinity();  // finite -> Inf: counted (as numpy)
    writeSeries(dir, dims, steps);
    auto series = io::Series::open(dir.path().string());
    ASSERT_TRUE(series.ok()) << series.status().toString();
    CoherenceOptions opts;
    opts.lambdas = {0.1};
    opts.bins = 4;
    auto r = analyzeCoherence(*series, opts);
    ASSERT_TRUE(r.ok()) << r.status().toString();
    EXPECT_EQ(r->rangeMin, 0.0);
    EXPECT_EQ(r->rangeMax, 2.0);
    EXPECT_EQ(r->stepStats[0].nan, 1);
    EXPECT_EQ(r->stepStats[1].posInf, 1);
    EXPECT_EQ(r->changedAt(1, 0), 2);
    int64_t binned0 = 0, binned1 = 0;
    for (int k = 0; k < 4; ++k) binned0 += r->histogramAt(0, k), binned1 += r->histogramAt(1, k);
    EXPECT_EQ(binned0, 31);
    EXPECT_EQ(binned1, 31);
}

TEST(Coherence, ConstantAndSingleStepSeries) {
    TempDir dir;
    const Dims3 dims{3, 2, 1};
    std::vector<std::vector<float>> steps(3, std::vector<float>(6, 7.5f));
    writeSeries(dir, dims, steps);
    auto series = io::Series::open(dir.path().string());
    ASSERT_TRUE(series.ok());
    auto r = analyzeCoherence(*series, {});
    ASSERT_TRUE(r.ok()) << r.status().toString();
    for (int64_t t = 1; t < 3; ++t)
        for (size_t l = 0; l < 3; ++l) EXPECT_EQ(r->changedAt(t, l), 0);
    int64_t total = 0;
    for (int k = 0; k < r->bins; ++k) total += r->histogramAt(0, k);
    EXPECT_EQ(total, 6);

    TempDir one;
    writeSeries(one, dims, {steps[0]});
    auto s1 = io::Series::open(one.path().string());
    ASSERT_TRUE(s1.ok());
    auto r1 = analyzeCoherence(*s1, {});
    ASSERT_TRUE(r1.ok());
    EXPECT_TRUE(r1->changed.empty());
    TempDir csv;
    EXPECT_TRUE(writeCoherenceCsv(*r1, csv.file("c.csv")).ok());
    EXPECT_EQ(test::readFile(csv.file("c.csv")), "t,lambda,changed_voxels,total_voxels\n");
}

TEST(Coherence, AllNonFiniteSeriesIsAClearError) {
    TempDir dir;
    std::vector<std::vector<float>> steps(
        2, std::vector<float>(8, std::numeric_limits<float>::quiet_NaN()));
    writeSeries(dir, {2, 2, 2}, steps);
    auto series = io::Series::open(dir.path().string());
    ASSERT_TRUE(series.ok());
    auto r = analyzeCoherence(*series, {});
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("no finite samples"), std::string::npos);
}

TEST(Coherence, BadOptionsAreRefused) {
    TempDir dir;
    writeSeries(dir, {2, 2, 2}, {std::vector<float>(8, 1.f)});
    auto series = io::Series::open(dir.path().string());
    ASSERT_TRUE(series.ok());
    CoherenceOptions o;
    o.bins = 0;
    EXPECT_EQ(analyzeCoherence(*series, o).status().code(), StatusCode::kInvalidArgument);
    o.bins = 10;
    o.lambdas = {-0.1};
    EXPECT_EQ(analyzeCoherence(*series, o).status().code(), StatusCode::kInvalidArgument);
}

TEST(Coherence, CsvFilesHaveTheDocumentedHeadersAndRows) {
    TempDir dir;
    const Dims3 dims{8, 8, 4};
    synth::PlumeSeriesParams p;
    p.dims = dims;
    p.steps = 4;
    std::vector<std::vector<float>> steps(4, std::vector<float>(static_cast<size_t>(dims.count())));
    for (int t = 0; t < 4; ++t) synth::plumeStep(p, t, steps[static_cast<size_t>(t)].data());
    writeSeries(dir, dims, steps);
    auto series = io::Series::open(dir.path().string());
    ASSERT_TRUE(series.ok());
    CoherenceOptions o;
    o.lambdas = {0.003, 0.01};
    o.bins = 5;
    auto r = analyzeCoherence(*series, o);
    ASSERT_TRUE(r.ok());
    TempDir out;
    ASSERT_TRUE(writeCoherenceCsv(*r, out.file("c.csv")).ok());
    ASSERT_TRUE(writeHistogramCsv(*r, out.file("h.csv")).ok());
    const std::string c = test::readFile(out.file("c.csv"));
    EXPECT_EQ(c.substr(0, c.find('\n')), "t,lambda,changed_voxels,total_voxels");
    EXPECT_NE(c.find("\n1,0.003,"), std::string::npos);
    EXPECT_EQ(std::count(c.begin(), c.end(), '\n'), 1 + 3 * 2);
    const std::string h = test::readFile(out.file("h.csv"));
    EXPECT_EQ(h.substr(0, h.find('\n')), "t,bin,count");
    EXPECT_EQ(std::count(h.begin(), h.end(), '\n'), 1 + 4 * 5);
    // A CSV path in a missing directory fails cleanly and leaves nothing behind.
    EXPECT_EQ(writeCoherenceCsv(*r, out.file("no/such/dir/c.csv")).code(), StatusCode::kIoError);
}

// The sidecar of a real series lists, per step pair, the share of voxels changing by more than
// 0.3%, 1% and 3% of the range (to 4 decimals). Our counts must reproduce every one of them.
void checkAgainstSidecar(const std::filesystem::path& folder, const nlohmann::json& tc) {
    auto series = io::Series::open(folder.string());
    ASSERT_TRUE(series.ok()) << series.status().toString();
    CoherenceOptions o;
    o.lambdas = {0.003, 0.01, 0.03};
    o.bins = 100;
    auto r = analyzeCoherence(*series, o);
    ASSERT_TRUE(r.ok()) << r.status().toString();
    EXPECT_DOUBLE_EQ(r->rangeMin, tc["global_min"].get<double>());
    EXPECT_DOUBLE_EQ(r->rangeMax, tc["global_max"].get<double>());
    EXPECT_EQ(r->voxelsPerStep, tc["voxels_per_step"].get<int64_t>());
    const char* keys[] = {"pct_gt_0.3", "pct_gt_1", "pct_gt_3"};
    int checked = 0;
    for (size_t p = 0; p < tc["pairs"].size(); ++p) {
        const auto& pair = tc["pairs"][p];
        const int64_t t = static_cast<int64_t>(p) + 1;
        for (size_t l = 0; l < 3; ++l) {
            const double pct = 100.0 * static_cast<double>(r->changedAt(t, l)) / r->voxelsPerStep;
            EXPECT_NEAR(pct, pair[keys[l]].get<double>(), 0.00005 + 1e-9)
                << folder << " pair " << p << " " << keys[l];
            ++checked;
        }
    }
    EXPECT_GT(checked, 0);
}

TEST(CoherenceRealData, ViscousFingersMatchesItsSidecar) {
    VS_REQUIRE_SHARED_DATA(data);
    const auto folder = data / "ttk_viscous_fingers_run01";
    std::ifstream f(folder / "dataset.json");
    const auto j = nlohmann::json::parse(f);
    checkAgainstSidecar(folder, j["temporal_coherence"]);
}

TEST(CoherenceRealData, IsabelMatchesItsSidecar) {
    VS_REQUIRE_SHARED_DATA(data);
    const auto folder = data / "ttk_isabel_velmag";
    std::ifstream f(folder / "dataset.json");
    const auto j = nlohmann::json::parse(f);
    checkAgainstSidecar(folder, j["temporal_coherence"]["all_listed_pairs"]);
}

}  // namespace
}  // namespace vs::analysis
