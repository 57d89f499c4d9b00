// buildLevelsInMemory: every level bit for bit what extractLevel reads back from the store that
// buildHybon writes from the same samples (same windows, same kernels); σ above level 0 within
// what its 16-bit codes keep (io/hybon_packing.h).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/cl/context.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/store.h"
#include "volstream/io/hybon_packing.h"

namespace vs::hybon {
namespace {

using io::HybonFilter;

std::vector<float> randomVolume(const Dims3& d, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-5.0f, 20.0f);
    std::vector<float> v(size_t(d.count()));
    for (auto& x : v) x = u(rng);
    return v;
}

/// Builds a store from `v` and compares every extracted level with buildLevelsInMemory.
/// `bitwise`: memcmp of both μ arrays; else NaN where the other has NaN, equal elsewhere. σ: NaN
/// where the other has NaN, else within half a code step of a plane whose largest σ is at most
/// the level's.
void expectSigmaWithinItsCodes(const std::vector<float>& exact, const std::vector<float>& stored,
                               uint32_t level) {
    float top = 0.0f;
    for (float s : exact)
        if (std::isfinite(s)) top = std::max(top, s);
    const double bound = double(top) / io::kHybonSigmaSteps * 0.5 * (1 + 1e-6);
    double worst = 0.0;  // beyond the half ulp that rounding c * s to float32 adds
    for (size_t i = 0; i < exact.size(); ++i) {
        ASSERT_EQ(std::isnan(exact[i]), std::isnan(stored[i])) << "level " << level << " " << i;
        if (std::isnan(exact[i])) continue;
        if (level == 0) {
            ASSERT_EQ(exact[i], stored[i]) << "level 0 voxel " << i;
        }
        worst = std::max(worst, std::abs(double(exact[i]) - double(stored[i])) -
                                    std::abs(double(exact[i])) * 0x1p-24);
    }
    EXPECT_LE(worst, bound) << "level " << level << ": sigma off by " << worst;
}

void expectLevelsMatchStore(const std::vector<float>& v, const Dims3& d, const BuildOptions& o,
                            const std::string& path, bool bitwise) {
    auto built = buildHybon(
        test::sharedContext(), d,
        [&](int64_t z0, int64_t nz, float* out) {
            std::memcpy(out, v.data() + size_t(z0 * d.sliceCount()),
                        size_t(nz * d.sliceCount()) * sizeof(float));
            return Status::Ok();
        },
        path, o);
    ASSERT_TRUE(built.ok()) << built.status().toString();
    auto levels = buildLevelsInMemory(test::sharedContext(), d, v.data(), o);
    ASSERT_TRUE(levels.ok()) << levels.status().toString();
    auto store = HybonStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status().toString();
    ASSERT_EQ(levels->size(), (*store)->header().levels);
    for (uint32_t l = 0; l < levels->size(); ++l) {
        const LevelArrays& mem = (*levels)[l];
        auto ex = extractLevel(*store, l);
        ASSERT_TRUE(ex.ok()) << ex.status().toString();
        ASSERT_EQ(mem.dims, ex->dims) << "level " << l;
        ASSERT_EQ(mem.mu.size(), ex->mu.size());
        ASSERT_EQ(mem.sigma.size(), ex->sigma.size());
        if (bitwise) {
            EXPECT_EQ(std::memcmp(mem.mu.data(), ex->mu.data(), mem.mu.size() * sizeof(float)), 0)
                << "level " << l;
            expectSigmaWithinItsCodes(mem.sigma, ex->sigma, l);
            if (l == 0) {
                for (float s : mem.sigma) ASSERT_EQ(s, 0.0f);
            }
            continue;
        }
        for (size_t i = 0; i < mem.mu.size(); ++i) {
            ASSERT_EQ(std::isnan(mem.mu[i]), std::isnan(ex->mu[i])) << "level " << l << " " << i;
            if (std::isnan(mem.mu[i])) continue;
            ASSERT_EQ(mem.mu[i], ex->mu[i]) << "level " << l << " voxel " << i;
        }
        expectSigmaWithinItsCodes(mem.sigma, ex->sigma, l);
    }
}

TEST(HybonLevelsInMemory, EqualExtractedStoreBitForBit) {
    test::TempDir dir;
    const Dims3 d{45, 37, 29};
    const std::vector<float> v = randomVolume(d, 11);
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic})
        for (uint32_t brick : {8u, 16u}) {
            SCOPED_TRACE(std::string(io::hybonFilterName(f)) + " brick " + std::to_string(brick));
            BuildOptions o;
            o.filter = f;
            o.brickSize = brick;
            expectLevelsMatchStore(v, d, o, dir.file("s.hybon"), true);
        }
}

TEST(HybonLevelsInMemory, EqualExtractedStoreWithThinSlabsInPlaneMode) {
    // Slices of 1.7 MB make slabs of two slices, so every level's window slides through many
    // pushes; the store is cut plane by plane.
    test::TempDir dir;
    const Dims3 d{700, 600, 13};
    const std::vector<float> v = randomVolume(d, 12);
    BuildOptions o;
    o.filter = HybonFilter::kCubic;
    o.brickSize = 16;
    o.planeByPlane = true;
    expectLevelsMatchStore(v, d, o, dir.file("p.hybon"), true);
}

TEST(HybonLevelsInMemory, BackgroundAndNonFiniteSamplesAreNaNLikeTheStore) {
    test::TempDir dir;
    const Dims3 d{45, 37, 29};
    std::vector<float> v = randomVolume(d, 13);
    // A background corner region (whole bricks at level 0) and scattered non-finite samples.
    for (int64_t z = 0; z < 20; ++z)
        for (int64_t y = 0; y < 20; ++y)
            for (int64_t x = 0; x < 20; ++x) v[size_t((z * d.y + y) * d.x + x)] = 7.0f;
    for (size_t i = 5; i < v.size(); i += 97) v[i] = std::nanf("");
    v[1000] = INFINITY;
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent}) {
        BuildOptions o;
        o.filter = f;
        o.brickSize = 8;
        o.background = 7.0;
        o.codec = io::Codec::kZstd;  // the store's codec changes nothing extracted
        expectLevelsMatchStore(v, d, o, dir.file("b.hybon"), false);
    }
}

TEST(HybonLevelsInMemory, RefusesBadOptions) {
    const Dims3 d{8, 8, 8};
    std::vector<float> v(size_t(d.count()), 1.0f);
    BuildOptions o;
    o.brickSize = 12;
    EXPECT_FALSE(buildLevelsInMemory(test::sharedContext(), d, v.data(), o).ok());
}

}  // namespace
}  // namespace vs::hybon
