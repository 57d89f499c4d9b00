// HYBON kernels alone against the C++ double reference (engine/src/hybon/reference.cpp):
// vs_hybon_downsample and vs_hybon_plane_stats on random data with background holes and on a
// real volume from ../shared/data, and the shared structs' layout as the device sees it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/context.h"
#include "volstream/cl/launch.h"
#include "volstream/hybon/reference.h"
#include "volstream/io/volume_source.h"
#include "volstream/kernels/shared/hybon.h"

namespace vs::hybon {
namespace {

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

ClContext& context() { return test::sharedContext(); }

/// A level of float μ and σ (σ empty at level 0).
struct FloatLevel {
    Dims3 dims;
    std::vector<float> mu, sigma;
};

/// Random μ in [lo, hi) with NaN holes (about 1 in 9, plus a NaN corner block in levels of 16 x 16
/// or more, so that whole brick planes are background), and σ in
/// [0, (hi - lo) / 10) above level 0 (NaN where μ is).
FloatLevel randomLevel(const Dims3& d, bool withSigma, uint32_t seed, float lo = -3.0f,
                       float hi = 40.0f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(lo, hi), s(0.0f, (hi - lo) / 10.0f);
    FloatLevel l;
    l.dims = d;
    l.mu.resize(size_t(d.count()));
    for (float& v : l.mu) v = rng() % 9 == 0 ? kNaNf : u(rng);
    if (d.x >= 16 && d.y >= 16)
        for (int64_t z = 0; z < d.z; ++z)
            for (int64_t y = 0; y < 9; ++y)
                for (int64_t x = 0; x < 9; ++x) l.mu[size_t((z * d.y + y) * d.x + x)] = kNaNf;
    if (withSigma) {
        l.sigma.resize(l.mu.size());
        for (size_t i = 0; i < l.mu.size(); ++i) l.sigma[i] = std::isnan(l.mu[i]) ? kNaNf : s(rng);
    }
    return l;
}

RefLevel toRef(const FloatLevel& l) {
    RefLevel r;
    r.dims = l.dims;
    r.mu.assign(l.mu.begin(), l.mu.end());
    r.sigma.resize(l.mu.size());
    for (size_t i = 0; i < l.mu.size(); ++i)
        r.sigma[i] = std::isnan(l.mu[i]) ? std::nan("") : (l.sigma.empty() ? 0.0 : l.sigma[i]);
    return r;
}

/// One vs_hybon_downsample launch over the whole level (every coarse slice at once).
FloatLevel deviceDownsample(const FloatLevel& fine, HybonFilter filter) {
    ClContext& ctx = context();
    const Dims3 c = io::hybonHalf(fine.dims);
    FloatLevel out;
    out.dims = c;
    auto mu = ClBuffer::fromVector(ctx, fine.mu);
    auto sigma = ClBuffer::fromVector(ctx, fine.sigma.empty() ? fine.mu : fine.sigma);
    const size_t bytes = size_t(c.count()) * sizeof(float);
    auto outMu = ClBuffer::create(ctx, bytes);
    auto outSigma = ClBuffer::create(ctx, bytes);
    EXPECT_TRUE(mu.ok() && sigma.ok() && outMu.ok() && outSigma.ok());
    if (!mu.ok() || !sigma.ok() || !outMu.ok() || !outSigma.ok()) return out;
    VsHybonDownParams p{};
    p.fineX = vs_u32(fine.dims.x);
    p.fineY = vs_u32(fine.dims.y);
    p.fineZ = vs_u32(fine.dims.z);
    p.coarseX = vs_u32(c.x);
    p.coarseY = vs_u32(c.y);
    p.hasSigma = fine.sigma.empty() ? 0u : 1u;
    p.filter = vs_u32(filter);
    p.slices = vs_u32(c.z);
    const std::string options = "-DVS_HYBON_FILTER=" + std::to_string(int(filter));
    const size_t rows = VS_HYBON_ROWS_PER_ITEM(int(filter));
    const size_t gx = ((size_t(c.x) + 7) / 8 + 7) / 8 * 8;
    const size_t gy = ((size_t(c.y) + rows - 1) / rows + 3) / 4 * 4;
    Status s = launch(ctx, KernelName{"hybon_downsample", "vs_hybon_downsample", options},
                      NDRange(gx, gy), NDRange(8, 4), *mu, *sigma, p, *outMu, *outSigma);
    EXPECT_TRUE(s.ok()) << s.toString();
    out.mu.resize(size_t(c.count()));
    out.sigma.resize(size_t(c.count()));
    EXPECT_TRUE(outMu->download(out.mu.data(), bytes).ok());
    EXPECT_TRUE(outSigma->download(out.sigma.data(), bytes).ok());
    return out;
}

/// vs_hybon_plane_stats over every slice of a level.
std::vector<VsHybonPlaneStats> devicePlaneStats(const FloatLevel& l, uint32_t brick) {
    ClContext& ctx = context();
    const Dims3 g{(l.dims.x + brick - 1) / brick, (l.dims.y + brick - 1) / brick, 1};
    std::vector<VsHybonPlaneStats> out(size_t(g.x * g.y * l.dims.z));
    auto mu = ClBuffer::fromVector(ctx, l.mu);
    auto sigma = ClBuffer::fromVector(ctx, l.sigma.empty() ? l.mu : l.sigma);
    auto res = ClBuffer::create(ctx, out.size() * sizeof(VsHybonPlaneStats));
    EXPECT_TRUE(mu.ok() && sigma.ok() && res.ok());
    if (!mu.ok() || !sigma.ok() || !res.ok()) return out;
    VsHybonStatsParams p{};
    p.dimX = vs_u32(l.dims.x);
    p.dimY = vs_u32(l.dims.y);
    p.gridX = vs_u32(g.x);
    p.gridY = vs_u32(g.y);
    p.brick = brick;
    p.slices = vs_u32(l.dims.z);
    p.hasSigma = l.sigma.empty() ? 0u : 1u;
    p.codeSigmas = io::kHybonCodeSigmas;
    Status s = launch(ctx, KernelName{"hybon_stats", "vs_hybon_plane_stats"},
                      NDRange(size_t(g.y), size_t(l.dims.z)), NDRange(1, 1), *mu, *sigma, p, *res);
    EXPECT_TRUE(s.ok()) << s.toString();
    EXPECT_TRUE(res->download(out.data(), out.size() * sizeof(VsHybonPlaneStats)).ok());
    return out;
}

/// Device coarse level against referenceDownsample of the same float inputs, within `tol` of the
/// value range (the kernel sums in double, so only float rounding of inputs/outputs remains).
void expectDownsampleMatches(const FloatLevel& fine, HybonFilter filter, double tol = 1e-6) {
    const RefLevel ref = referenceDownsample(toRef(fine), filter);
    const FloatLevel dev = deviceDownsample(fine, filter);
    ASSERT_EQ(dev.mu.size(), ref.mu.size());
    double lo = INFINITY, hi = -INFINITY;
    for (float v : fine.mu)
        if (!std::isnan(v)) lo = std::min(lo, double(v)), hi = std::max(hi, double(v));
    const double range = std::max(hi - lo, 1e-30);
    size_t checked = 0;
    for (size_t i = 0; i < ref.mu.size(); ++i) {
        if (std::isnan(ref.mu[i])) {
            ASSERT_TRUE(std::isnan(dev.mu[i]) && std::isnan(dev.sigma[i])) << "voxel " << i;
            continue;
        }
        ASSERT_NEAR(dev.mu[i], ref.mu[i], tol * range) << hybonFilterName(filter) << " voxel " << i;
        ASSERT_NEAR(dev.sigma[i], ref.sigma[i], tol * range)
            << hybonFilterName(filter) << " voxel " << i;
        ++checked;
    }
    EXPECT_GT(checked, ref.mu.size() / 2);  // the data is not mostly holes
}

void expectPlaneStatsMatch(const FloatLevel& l, uint32_t levelIndex, uint32_t brick) {
    const RefLevel ref = toRef(l);
    const auto dev = devicePlaneStats(l, brick);
    const int64_t gx = (l.dims.x + brick - 1) / brick, gy = (l.dims.y + brick - 1) / brick;
    double lo = INFINITY, hi = -INFINITY;
    for (float v : l.mu)
        if (!std::isnan(v)) lo = std::min(lo, double(v)), hi = std::max(hi, double(v));
    const double range = std::max(hi - lo, 1e-30);
    int64_t empty = 0;
    for (int64_t z = 0; z < l.dims.z; ++z)
        for (int64_t by = 0; by < gy; ++by)
            for (int64_t bx = 0; bx < gx; ++bx) {
                const VsHybonPlaneStats& d = dev[size_t((z * gy + by) * gx + bx)];
                const RefPlaneStats r =
                    referencePlaneStats(ref, levelIndex, brick, bx, by, z, io::kHybonCodeSigmas);
                const std::string where = "brick (" + std::to_string(bx) + "," +
                                          std::to_string(by) + ") z " + std::to_string(z);
                ASSERT_EQ(int64_t(d.valid), r.valid) << where;
                ASSERT_EQ(double(d.mn), r.mn) << where;
                ASSERT_EQ(double(d.mx), r.mx) << where;
                if (std::isinf(r.lo)) {
                    ++empty;
                    ASSERT_EQ(double(d.lo), r.lo) << where;
                    ASSERT_EQ(double(d.hi), r.hi) << where;
                    continue;
                }
                // Rounded outwards to float: never inside the exact span, at most an ulp out.
                ASSERT_LE(double(d.lo), r.lo) << where;
                ASSERT_GE(double(d.hi), r.hi) << where;
                ASSERT_LE(r.lo - double(d.lo), 1e-6 * std::abs(r.lo) + 1e-30) << where;
                ASSERT_LE(double(d.hi) - r.hi, 1e-6 * std::abs(r.hi) + 1e-30) << where;
                if (levelIndex == 0 && r.valid > 0) {
                    ASSERT_NEAR(d.mean, r.mean, 1e-6 * range) << where;
                    ASSERT_NEAR(d.sigma, r.sigma, 1e-6 * range) << where;
                }
            }
    (void)empty;
}

TEST(HybonKernels, LayoutOfSharedStructsOnTheDevice) {
    ClContext& ctx = context();
    std::vector<uint32_t> host;
#define VS_HOST_OFFSET(T, m) host.push_back(uint32_t(offsetof(T, m)));
    host.push_back(sizeof(VsHybonDownParams));
    VS_HYBON_DOWN_PARAMS_FIELDS(VS_HOST_OFFSET)
    host.push_back(sizeof(VsHybonStatsParams));
    VS_HYBON_STATS_PARAMS_FIELDS(VS_HOST_OFFSET)
    host.push_back(sizeof(VsHybonPlaneStats));
    VS_HYBON_PLANE_STATS_FIELDS(VS_HOST_OFFSET)
    host.push_back(sizeof(VsHybonNormalParams));
    VS_HYBON_NORMAL_PARAMS_FIELDS(VS_HOST_OFFSET)
#undef VS_HOST_OFFSET
    auto out = ClBuffer::create(ctx, host.size() * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    ASSERT_TRUE(out->fill(0xff).ok());
    Status s = launch(ctx, KernelName{"hybon_stats", "vs_hybon_layout_check"}, NDRange(1),
                      NDRange(), *out);
    ASSERT_TRUE(s.ok()) << s.toString();
    std::vector<uint32_t> dev(host.size());
    ASSERT_TRUE(out->download(dev.data(), dev.size() * sizeof(uint32_t)).ok());
    EXPECT_EQ(dev, host);
}

TEST(HybonKernels, DownsampleMatchesDoubleReferenceOnRandomData) {
    // Odd sizes, x wide enough for the 8-column vector path and its scalar edges.
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic}) {
        expectDownsampleMatches(randomLevel({45, 23, 13}, false, 3), f);  // level 0: σ = 0
        expectDownsampleMatches(randomLevel({71, 18, 9}, true, 4), f);    // coarse: μ and σ
        expectDownsampleMatches(randomLevel({1, 7, 2}, true, 5), f);
    }
}

TEST(HybonKernels, DownsampleWithoutValidCentralTapsMatchesDoubleReference) {
    // Every filter's central x tap of coarse column cx is fine x = 2 cx, the sample the one-pass
    // partials take their shift from. Background on every even x leaves no shift anywhere (the
    // two-pass fallback for every lane); on even x of the first 10 rows only, cubic's four-row
    // work-items must take their shift from a row below the coarse row it serves.
    for (int64_t rows : {int64_t(40), int64_t(10)}) {
        for (bool withSigma : {false, true}) {
            FloatLevel l = randomLevel({71, 40, 9}, withSigma, 11);
            for (int64_t z = 0; z < l.dims.z; ++z)
                for (int64_t y = 0; y < rows; ++y)
                    for (int64_t x = 0; x < l.dims.x; x += 2) {
                        const size_t i = size_t((z * l.dims.y + y) * l.dims.x + x);
                        l.mu[i] = kNaNf;
                        if (withSigma) l.sigma[i] = kNaNf;
                    }
            for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic})
                expectDownsampleMatches(l, f);
        }
    }
}

TEST(HybonKernels, DownsampleKeepsSigmaOfHugeOffsets) {
    // μ near 1e6 with spread 1e-2 (DESIGN §3): E[x²] − E[x]² would lose σ entirely.
    FloatLevel l = randomLevel({40, 20, 10}, true, 6, 1e6f - 0.02f, 1e6f + 0.02f);
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic})
        expectDownsampleMatches(l, f, 1e-3);
}

TEST(HybonKernels, PlaneStatsMatchDoubleReferenceOnRandomData) {
    for (uint32_t b : {8u, 16u}) {
        expectPlaneStatsMatch(randomLevel({45, 37, 11}, false, 7), 0, b);
        expectPlaneStatsMatch(randomLevel({45, 37, 11}, true, 8), 1, b);
        expectPlaneStatsMatch(randomLevel({300, 9, 3}, false, 9), 0, b);  // > 16 bricks per row
        expectPlaneStatsMatch(randomLevel({3, 5, 2}, true, 10), 2, b);
    }
}

TEST(HybonKernels, KernelsMatchDoubleReferenceOnRealVolume) {
    VS_REQUIRE_SHARED_DATA(data);
    const auto path = data / "hydrogen_atom" / "hydrogen.vti";
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not found";
    auto src = io::openVolume(path.string());
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const Dims3 d = (*src)->info().dims;
    FloatLevel l0;
    l0.dims = d;
    l0.mu.resize(size_t(d.count()));
    ASSERT_TRUE((*src)->readSlab(0, d.z, l0.mu.data()).ok());
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic})
        expectDownsampleMatches(l0, f);
    expectPlaneStatsMatch(l0, 0, 16);
    // Level 1 as the device makes it, with its σ, through both kernels again.
    const FloatLevel l1 = deviceDownsample(l0, HybonFilter::kTent);
    expectDownsampleMatches(l1, HybonFilter::kTent);
    expectPlaneStatsMatch(l1, 1, 8);
}

}  // namespace
}  // namespace vs::hybon
