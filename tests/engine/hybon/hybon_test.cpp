// HYBON: the builder + extract against the float64 recursion of DESIGN §3, numerics edge cases,
// the store's index and geometry, and bad input (unreadable, disk full, killed, corrupt).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <random>

#include "support/test_support.h"
#include "volstream/cl/context.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/reference.h"
#include "volstream/hybon/store.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/volume_writer.h"

namespace vs::hybon {
namespace {

using io::HybonFilter;

ClContext& context() {
    static std::unique_ptr<ClContext> ctx = [] {
        auto r = ClContext::create();
        if (!r.ok()) {
            ADD_FAILURE() << r.status().toString();
            return std::unique_ptr<ClContext>();
        }
        return std::move(r).value();
    }();
    VS_CHECK(ctx != nullptr);
    return *ctx;
}

SlabReader memoryReader(const std::vector<float>& v, const Dims3& d) {
    return [&v, d](int64_t z0, int64_t nz, float* out) {
        std::memcpy(out, v.data() + size_t(z0 * d.sliceCount()),
                    size_t(nz * d.sliceCount()) * sizeof(float));
        return Status::Ok();
    };
}

std::vector<float> randomVolume(const Dims3& d, uint32_t seed, float lo = -5.0f, float hi = 20.0f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(lo, hi);
    std::vector<float> v(size_t(d.count()));
    for (auto& x : v) x = u(rng);
    return v;
}

Result<BuildSummary> build(const std::vector<float>& v, const Dims3& d, const std::string& out,
                           BuildOptions o = {}) {
    return buildHybon(context(), d, memoryReader(v, d), out, o);
}

/// Extracts every level and compares it with the float64 recursion (tolerance relative to the
/// value range, as the issue states).
void expectMatchesReference(const std::vector<float>& v, const Dims3& d, const BuildOptions& o,
                            const std::string& path, double tolFraction = 1e-5) {
    auto built = build(v, d, path, o);
    ASSERT_TRUE(built.ok()) << built.status().toString();
    const auto ref = referencePyramid(v.data(), d, o.filter, o.background);
    auto store = HybonStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status().toString();
    const double range = std::max(1e-30, built->valueMax - built->valueMin);
    ASSERT_EQ((*store)->header().levels, ref.size());
    for (uint32_t l = 0; l < ref.size(); ++l) {
        auto ex = extractLevel(*store, l);
        ASSERT_TRUE(ex.ok()) << ex.status().toString();
        ASSERT_EQ(ex->dims, ref[l].dims);
        for (size_t i = 0; i < ex->mu.size(); ++i) {
            if (std::isnan(ref[l].mu[i])) {
                ASSERT_TRUE(std::isnan(ex->mu[i])) << "level " << l << " voxel " << i;
                ASSERT_TRUE(std::isnan(ex->sigma[i]));
                continue;
            }
            ASSERT_NEAR(ex->mu[i], ref[l].mu[i], tolFraction * range) << "level " << l << " voxel " << i;
            ASSERT_NEAR(ex->sigma[i], ref[l].sigma[i], tolFraction * range)
                << "level " << l << " voxel " << i;
        }
    }
}

class HybonFilterTest : public ::testing::TestWithParam<HybonFilter> {};

TEST_P(HybonFilterTest, OddSizesMatchFloat64Recursion) {
    test::TempDir dir;
    const Dims3 d{37, 21, 19};
    auto v = randomVolume(d, 11);
    BuildOptions o;
    o.filter = GetParam();
    o.brickSize = 8;
    expectMatchesReference(v, d, o, dir.file("a.hybon"));
}

TEST_P(HybonFilterTest, BackgroundAndNaNMatchFloat64Recursion) {
    test::TempDir dir;
    const Dims3 d{33, 17, 5};
    auto v = randomVolume(d, 12);
    std::mt19937 rng(5);
    for (size_t i = 0; i < v.size(); ++i) {
        if (rng() % 7 == 0) v[i] = 0.0f;  // background
        if (rng() % 11 == 0) v[i] = std::numeric_limits<float>::quiet_NaN();
        if (rng() % 97 == 0) v[i] = std::numeric_limits<float>::infinity();
    }
    // A whole background corner, so that some bricks are background leaves.
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < 9; ++y)
            for (int64_t x = 0; x < 9; ++x) v[size_t((z * d.y + y) * d.x + x)] = 0.0f;
    BuildOptions o;
    o.filter = GetParam();
    o.brickSize = 8;
    o.background = 0.0;
    for (io::Codec c : {io::Codec::kNone, io::Codec::kZstd}) {
        o.codec = c;
        expectMatchesReference(v, d, o, dir.file(std::string("b") + io::codecName(c) + ".hybon"));
    }
}

INSTANTIATE_TEST_SUITE_P(Filters, HybonFilterTest,
                         ::testing::Values(HybonFilter::kBox, HybonFilter::kTent,
                                           HybonFilter::kCubic),
                         [](const auto& info) { return io::hybonFilterName(info.param); });

}  // namespace
}  // namespace vs::hybon
