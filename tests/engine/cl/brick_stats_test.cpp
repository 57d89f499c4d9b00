// vs_brick_stats against the C++ double reference: odd dims, brick sizes, bins, NaN/Inf, slabs.
#include "volstream/analysis/brick_stats.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "cl_test_env.h"

namespace vs {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

/// Random values spilling 10% past [lo, hi] on both sides, with NaN, +-Inf and the exact range
/// ends injected at fixed-seed positions.
std::vector<float> makeVolume(const Dims3& d, float lo, float hi, uint32_t seed) {
    const float pad = 0.1f * (hi - lo);
    std::vector<float> v =
        test::randomFloats(static_cast<size_t>(d.count()), lo - pad, hi + pad, seed);
    std::mt19937 rng(seed ^ 0x9e3779b9u);
    std::uniform_int_distribution<size_t> pos(0, v.size() - 1);
    const size_t specials = std::max<size_t>(1, v.size() / 50);
    const float kinds[] = {kNaN, kInf, -kInf, lo, hi, -kNaN};
    for (size_t i = 0; i < specials; ++i) v[pos(rng)] = kinds[i % 6];
    return v;
}

void expectSame(const BrickStatsSet& got, const BrickStatsSet& want, const std::string& what) {
    ASSERT_EQ(got.bricks.size(), want.bricks.size()) << what;
    ASSERT_EQ(got.grid, want.grid) << what;
    for (size_t i = 0; i < want.bricks.size(); ++i) {
        const BrickStats& g = got.bricks[i];
        const BrickStats& w = want.bricks[i];
        ASSERT_EQ(g.box.lo, w.box.lo) << what << " brick " << i;
        ASSERT_EQ(g.box.hi, w.box.hi) << what << " brick " << i;
        ASSERT_EQ(g.min, w.min) << what << " brick " << i;
        ASSERT_EQ(g.max, w.max) << what << " brick " << i;
        ASSERT_EQ(g.nonFinite, w.nonFinite) << what << " brick " << i;
        ASSERT_EQ(g.outside, w.outside) << what << " brick " << i;
        auto gh = got.histogram(i), wh = want.histogram(i);
        for (size_t b = 0; b < gh.size(); ++b)
            ASSERT_EQ(gh[b], wh[b]) << what << " brick " << i << " bin " << b;
    }
}

struct Case {
    Dims3 dims;
    int brick;
    int bins;
};

TEST(BrickStatsTest, MatchesReferenceOnOddDimsBricksAndBins) {
    VS_REQUIRE_CL(ctx);
    const Case cases[] = {
        {{33, 17, 5}, 8, 32},    {{33, 17, 5}, 16, 100}, {{33, 17, 5}, 32, 256},
        {{1, 1, 1}, 8, 32},      {{1, 1, 1}, 32, 100},   {{70, 64, 40}, 8, 100},
        {{70, 64, 40}, 16, 256}, {{70, 64, 40}, 32, 32}, {{64, 64, 64}, 16, 32},
        {{9, 130, 3}, 128, 7},
    };
    uint32_t seed = 1000;
    for (const Case& c : cases) {
        const float lo = -3.0f + 0.25f * (seed % 4), hi = 5.5f;
        std::vector<float> data = makeVolume(c.dims, lo, hi, ++seed);
        BrickStatsParams p;
        p.brickSize = c.brick;
        p.bins = c.bins;
        p.lo = lo;
        p.hi = hi;
        const std::string what =
            toString(c.dims) + " B" + std::to_string(c.brick) + " b" + std::to_string(c.bins);
        auto ref = computeBrickStatsReference(data.data(), c.dims, p);
        ASSERT_TRUE(ref.ok()) << ref.status().toString();
        auto dev = computeBrickStats(ctx, data.data(), c.dims, p);
        ASSERT_TRUE(dev.ok()) << what << ": " << dev.status().toString();
        expectSame(*dev, *ref, what);
        // The injected specials and the random spill must have reached the counters.
        int64_t nonFinite = 0, outside = 0, binned = 0;
        for (size_t i = 0; i < dev->bricks.size(); ++i) {
            nonFinite += dev->bricks[i].nonFinite;
            outside += dev->bricks[i].outside;
            int64_t sum = 0;
            for (uint32_t h : dev->histogram(i)) sum += h;
            EXPECT_EQ(sum, dev->bricks[i].binned()) << what << " brick " << i;
            binned += sum;
        }
        EXPECT_EQ(nonFinite + outside + binned, c.dims.count()) << what;
        if (c.dims.count() > 1000) {
            EXPECT_GT(nonFinite, 0) << what;
            EXPECT_GT(outside, 0) << what;
        }
    }
}

TEST(BrickStatsTest, SlabsAndWorkGroupSizesDoNotChangeTheResult) {
    VS_REQUIRE_CL(ctx);
    const Dims3 dims{45, 38, 77};
    std::vector<float> data = makeVolume(dims, 0.0f, 1.0f, 4242);
    BrickStatsParams p;
    p.brickSize = 16;
    p.bins = 64;
    auto ref = computeBrickStatsReference(data.data(), dims, p);
    ASSERT_TRUE(ref.ok());
    // One brick layer per slab: 5 slabs, the last one partial (77 = 4 * 16 + 13).
    p.slabBytes = 1;
    for (int wg : {0, 1, 16, 64, 256}) {
        for (int rows : {0, 1, 4, 16}) {
            p.workGroupSize = wg;
            p.rowThreads = rows;
            auto dev = computeBrickStats(ctx, data.data(), dims, p);
            ASSERT_TRUE(dev.ok()) << dev.status().toString();
            EXPECT_EQ(dev->slabs, 5);
            expectSame(*dev, *ref, "wg " + std::to_string(wg) + " rows " + std::to_string(rows));
        }
    }
    p.workGroupSize = 0;
    p.rowThreads = 0;
    p.allowInPlace = false;  // the upload path GPUs take
    for (int rows : {0, 1, 16}) {
        p.rowThreads = rows;
        auto dev = computeBrickStats(ctx, data.data(), dims, p);
        ASSERT_TRUE(dev.ok()) << dev.status().toString();
        expectSame(*dev, *ref, "uploaded slabs, rows " + std::to_string(rows));
    }
    p.rowThreads = 0;
    p.slabBytes = uint64_t(45) * 38 * 16 * 4 * 2;  // two layers per slab
    auto two = computeBrickStats(ctx, data.data(), dims, p);
    ASSERT_TRUE(two.ok());
    EXPECT_EQ(two->slabs, 3);
    expectSame(*two, *ref, "two layers per slab");
}

TEST(BrickStatsTest, StreamingVariantMatchesAndPropagatesReaderErrors) {
    VS_REQUIRE_CL(ctx);
    const Dims3 dims{31, 40, 50};
    std::vector<float> data = makeVolume(dims, -10.0f, 10.0f, 99);
    BrickStatsParams p;
    p.brickSize = 8;
    p.bins = 50;
    p.lo = -10.0f;
    p.hi = 10.0f;
    p.slabBytes = uint64_t(31) * 40 * 8 * 4 * 2;
    auto ref = computeBrickStatsReference(data.data(), dims, p);
    ASSERT_TRUE(ref.ok());
    std::vector<int64_t> asked;
    SlabReader reader = [&](int64_t z0, int64_t nz, float* out) {
        asked.push_back(z0);
        std::memcpy(out, data.data() + z0 * dims.sliceCount(),
                    static_cast<size_t>(nz * dims.sliceCount()) * sizeof(float));
        return Status();
    };
    auto dev = computeBrickStatsStreaming(ctx, dims, reader, p);
    ASSERT_TRUE(dev.ok()) << dev.status().toString();
    expectSame(*dev, *ref, "streaming");
    EXPECT_EQ(asked, (std::vector<int64_t>{0, 16, 32, 48}));
    p.allowInPlace = false;
    auto uploaded = computeBrickStatsStreaming(ctx, dims, reader, p);
    ASSERT_TRUE(uploaded.ok()) << uploaded.status().toString();
    expectSame(*uploaded, *ref, "streaming, uploaded");
    p.allowInPlace = true;

    SlabReader failing = [&](int64_t z0, int64_t, float*) {
        return z0 >= 32 ? ioError("vol.raw: short read") : Status();
    };
    auto bad = computeBrickStatsStreaming(ctx, dims, failing, p);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.status().code(), StatusCode::kIoError);
    EXPECT_NE(bad.status().message().find("slab z 32..48"), std::string::npos)
        << bad.status().message();
    EXPECT_NE(bad.status().message().find("vol.raw: short read"), std::string::npos);
}

TEST(BrickStatsTest, HardValues) {
    VS_REQUIRE_CL(ctx);
    // One brick of edge cases: range ends, neighbours of the edges, huge magnitudes, a brick of
    // only non-finite samples next to it.
    const Dims3 dims{16, 8, 8};
    std::vector<float> data(static_cast<size_t>(dims.count()));
    BrickStatsParams p;
    p.brickSize = 8;
    p.bins = 10;
    p.lo = -1.0f;
    p.hi = 1.0f;
    std::vector<float> edges = brickStatsEdges(p.lo, p.hi, p.bins);
    std::vector<float> values = {
        p.lo,   p.hi,   std::nextafter(p.hi, 2.0f),        std::nextafter(p.lo, -2.0f),
        0.0f,   -0.0f,  std::numeric_limits<float>::max(), -std::numeric_limits<float>::max(),
        1e-30f, -1e-30f};
    for (float e : edges) {
        values.push_back(e);
        values.push_back(std::nextafter(e, -kInf));
        values.push_back(std::nextafter(e, kInf));
    }
    for (int64_t z = 0; z < 8; ++z)
        for (int64_t y = 0; y < 8; ++y)
            for (int64_t x = 0; x < 16; ++x) {
                size_t i = static_cast<size_t>(x + 16 * (y + 8 * z));
                size_t k = static_cast<size_t>(x + 8 * (y + 8 * z));
                data[i] = x < 8 ? values[k % values.size()] : (k % 3 == 0 ? kNaN : kInf);
            }
    auto ref = computeBrickStatsReference(data.data(), dims, p);
    auto dev = computeBrickStats(ctx, data.data(), dims, p);
    ASSERT_TRUE(ref.ok() && dev.ok()) << dev.status().toString();
    expectSame(*dev, *ref, "hard values");
    EXPECT_EQ(dev->bricks[0].min, -std::numeric_limits<float>::max());
    EXPECT_EQ(dev->bricks[0].max, std::numeric_limits<float>::max());
    EXPECT_EQ(dev->bricks[1].nonFinite, 512u);
    EXPECT_EQ(dev->bricks[1].min, kInf);  // no finite sample
    EXPECT_EQ(dev->bricks[1].max, -kInf);
}

TEST(BrickStatsTest, BinRuleAndEdges) {
    EXPECT_EQ(brickStatsBin(0.0f, 0.0f, 1.0f, 4), 0);
    EXPECT_EQ(brickStatsBin(0.25f, 0.0f, 1.0f, 4), 1);  // an exact edge opens the next bin
    EXPECT_EQ(brickStatsBin(std::nextafter(0.25f, 0.0f), 0.0f, 1.0f, 4), 0);
    EXPECT_EQ(brickStatsBin(1.0f, 0.0f, 1.0f, 4), 3);  // hi goes to the last bin
    EXPECT_EQ(brickStatsBin(1.0000001f, 0.0f, 1.0f, 4), -1);
    EXPECT_EQ(brickStatsBin(-1e-9f, 0.0f, 1.0f, 4), -1);
    EXPECT_EQ(brickStatsBin(kNaN, 0.0f, 1.0f, 4), -1);
    EXPECT_EQ(brickStatsBin(kInf, -kInf, kInf, 4), -1);
    // Tiny magnitudes next to a large lo: v - lo rounds to 1.0 in double, the exact rule
    // still sees v < 0 (bin 4) or v > 0 (bin 5).
    EXPECT_EQ(brickStatsBin(-1e-30f, -1.0f, 1.0f, 10), 4);
    EXPECT_EQ(brickStatsBin(-0.0f, -1.0f, 1.0f, 10), 5);
    EXPECT_EQ(brickStatsBin(1e-30f, -1.0f, 1.0f, 10), 5);
    EXPECT_EQ(brickStatsBin(-std::numeric_limits<float>::denorm_min(), -1.0f, 1.0f, 10), 4);
    EXPECT_EQ(brickStatsBin(3.0e38f, -3.0e38f, 3.2e38f, 256),
              247);  // 6e38 * 256 / 6.2e38; no overflow
    // Where double arithmetic is exact anyway (similar magnitudes), the two agree.
    {
        std::mt19937 rng(5);
        std::uniform_real_distribution<float> dist(-2.0f, 3.0f);
        for (int i = 0; i < 200000; ++i) {
            const float v = dist(rng);
            const double t = (double(v) + 2.0) * 37 / 5.0;
            const int want = std::min(36, static_cast<int>(std::floor(t)));
            ASSERT_EQ(brickStatsBin(v, -2.0f, 3.0f, 37), want) << v;
        }
    }
    for (int bins : {1, 3, 32, 100, 256}) {
        const float lo = -7.3f, hi = 1234.5f;
        std::vector<float> e = brickStatsEdges(lo, hi, bins);
        ASSERT_EQ(e.size(), size_t(bins) + 1);
        for (int k = 1; k < bins; ++k) {
            ASSERT_LT(e[k - 1], e[k]);
            ASSERT_EQ(brickStatsBin(e[k], lo, hi, bins), k);
            ASSERT_EQ(brickStatsBin(std::nextafter(e[k], -kInf), lo, hi, bins), k - 1);
        }
    }
    // A range two floats wide: every inner edge collapses onto hi.
    const float lo = 1.0f, hi = std::nextafter(1.0f, 2.0f);
    std::vector<float> e = brickStatsEdges(lo, hi, 8);
    EXPECT_EQ(brickStatsBin(lo, lo, hi, 8), 0);
    EXPECT_EQ(brickStatsBin(hi, lo, hi, 8), 7);
    for (int k = 1; k < 8; ++k) EXPECT_EQ(e[k], hi);
}

TEST(BrickStatsTest, DegenerateRangeOnDevice) {
    VS_REQUIRE_CL(ctx);
    const Dims3 dims{10, 10, 10};
    const float lo = 1.0f, hi = std::nextafter(1.0f, 2.0f);
    std::vector<float> data(1000);
    for (size_t i = 0; i < data.size(); ++i) data[i] = i % 3 == 0 ? lo : (i % 3 == 1 ? hi : 3.0f);
    BrickStatsParams p;
    p.brickSize = 8;
    p.bins = 8;
    p.lo = lo;
    p.hi = hi;
    auto ref = computeBrickStatsReference(data.data(), dims, p);
    auto dev = computeBrickStats(ctx, data.data(), dims, p);
    ASSERT_TRUE(ref.ok() && dev.ok()) << dev.status().toString();
    expectSame(*dev, *ref, "two-float range");
}

TEST(BrickStatsTest, RejectsBadParameters) {
    VS_REQUIRE_CL(ctx);
    std::vector<float> data(64, 1.0f);
    const Dims3 dims{4, 4, 4};
    auto expectInvalid = [&](BrickStatsParams p, const char* needle) {
        auto r = computeBrickStats(ctx, data.data(), dims, p);
        ASSERT_FALSE(r.ok()) << needle;
        EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status().message();
        EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().message();
    };
    BrickStatsParams p;
    p.brickSize = 12;
    expectInvalid(p, "brick size 12");
    p.brickSize = 256;
    expectInvalid(p, "brick size 256");
    p = {};
    p.bins = 0;
    expectInvalid(p, "0 bins");
    p.bins = 5000;
    expectInvalid(p, "5000 bins");
    p = {};
    p.lo = 2.0f;
    p.hi = 1.0f;
    expectInvalid(p, "histogram range");
    p.lo = kNaN;
    expectInvalid(p, "histogram range");
    p = {};
    p.workGroupSize = 48;
    expectInvalid(p, "not a power of two");
    p = {};
    p.rowThreads = 3;
    expectInvalid(p, "row threads 3");
    auto empty = computeBrickStats(ctx, data.data(), Dims3{0, 4, 4}, BrickStatsParams{});
    ASSERT_FALSE(empty.ok());
    EXPECT_NE(empty.status().message().find("0x4x4"), std::string::npos);
    EXPECT_FALSE(computeBrickStats(ctx, nullptr, dims, BrickStatsParams{}).ok());
    EXPECT_FALSE(computeBrickStatsReference(data.data(), Dims3{4, 4, -1}, BrickStatsParams{}).ok());
    BrickStatsParams huge;
    huge.brickSize = 8;
    huge.bins = 4096;
    EXPECT_EQ(validateBrickStatsParams(Dims3{1 << 16, 1 << 16, 1 << 10}, huge).code(),
              StatusCode::kResourceExhausted);
}

// Run with --gtest_also_run_disabled_tests: times a 256³ volume (device and host) and prints the
// kernel report. Checks correctness only; timings are printed, never asserted.
TEST(BrickStatsTest, DISABLED_Timing256) {
    VS_REQUIRE_CL(ctx);
    const Dims3 dims{256, 256, 256};
    std::vector<float> data = makeVolume(dims, 0.0f, 1.0f, 256);
    const char* sweep = std::getenv("VS_TIMING_SWEEP");
    for (int brick : {16, 32, 64})
        for (int wg : sweep ? std::vector<int>{16, 64, 256} : std::vector<int>{0})
            for (int rows : sweep ? std::vector<int>{1, 32} : std::vector<int>{0}) {
                BrickStatsParams p;
                p.brickSize = brick;
                p.bins = 256;
                p.workGroupSize = wg;
                p.rowThreads = rows;
                std::printf("wg %d rows %d: ", wg, rows);
                // Warm-up: builds the program and touches the buffers once.
                ASSERT_TRUE(computeBrickStats(ctx, data.data(), dims, p).ok());
                ctx.profiler().reset();
                constexpr int kRuns = 3;
                auto t0 = std::chrono::steady_clock::now();
                Result<BrickStatsSet> dev = Status(StatusCode::kInternal, "not run");
                for (int r = 0; r < kRuns; ++r) dev = computeBrickStats(ctx, data.data(), dims, p);
                double hostMs =
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                        .count() /
                    kRuns;
                ASSERT_TRUE(dev.ok());
                auto kernel = ctx.profiler().timing("vs_brick_stats");
                auto upload = ctx.profiler().timing("[upload]");
                ASSERT_TRUE(kernel.ok() && upload.ok());
                auto t1 = std::chrono::steady_clock::now();
                auto ref = computeBrickStatsReference(data.data(), dims, p);
                double refMs =
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1)
                        .count();
                expectSame(*dev, *ref, "256^3");
                const double bytes = double(dims.count()) * 4;
                const double kernelMs = kernel->deviceMs / kRuns;
                std::printf(
                    "B=%d bins=256: host %.1f ms/run, kernel %.1f ms (%.2f GB/s read), upload %.1f "
                    "ms, "
                    "reference %.1f ms, slabs %lld\n",
                    brick, hostMs, kernelMs, bytes / (kernelMs * 1e6), upload->deviceMs / kRuns,
                    refMs, static_cast<long long>(dev->slabs));
                auto all = ctx.profiler().timings();
                ASSERT_TRUE(all.ok());
                std::printf("%s", formatTimingReport(*all).c_str());
            }
}

}  // namespace
}  // namespace vs
