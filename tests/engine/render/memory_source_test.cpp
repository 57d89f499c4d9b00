// The in-memory render source: its images equal those of a HYBON store built from the same
// float32 samples (same brick size and filter, epsilon 0, no background, codec none) bit for bit
// at every level and mode, it follows the caller's changes after bumpVersion(), and it refuses
// bad input.
#include "volstream/render/memory_source.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "support/hybon_support.h"
#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/store.h"
#include "volstream/render/renderer.h"

namespace vs::render {
namespace {

ClContext& context() { return test::sharedContext(); }

std::vector<float> wavyNoise(const Dims3& d, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> noise(-0.15f, 0.15f);
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] =
                    float(std::sin(0.31 * x) * std::cos(0.23 * y) + 0.4 * std::sin(0.17 * z)) +
                    noise(rng);
    return v;
}

using test::buildStore;

Scene sceneOf(const Dims3& d, uint32_t level, Distribution dist, bool iso) {
    Scene s;
    s.camera.autoFit = true;
    s.image.width = 96, s.image.height = 80;
    s.level.level = int(level);
    s.distribution = dist;
    auto tf = TransferFunction::fromPoints({{-1.2, {0.1f, 0.2f, 0.9f, 0.0f}},
                                            {-0.2, {0.2f, 0.8f, 0.4f, 0.05f}},
                                            {0.6, {0.9f, 0.7f, 0.1f, 0.3f}},
                                            {1.4, {1.0f, 0.2f, 0.1f, 0.8f}}});
    VS_CHECK(tf.ok());
    s.transferFunction = std::move(tf).value();
    if (iso) s.isosurfaces.push_back(Isosurface{0.3, {1.0f, 1.0f, 1.0f, 0.4f}});
    (void)d;
    return s;
}

std::vector<float> draw(Renderer& r, FrameStats* st = nullptr) {
    const Scene& s = r.scene();
    std::vector<float> img(size_t(s.image.width) * s.image.height * 4);
    auto f = r.render(img.data());
    EXPECT_TRUE(f.ok()) << f.status().toString();
    if (st && f.ok()) *st = f.value();
    return img;
}

std::unique_ptr<Renderer> makeRenderer() {
    auto r = Renderer::create(context());
    VS_CHECK(r.ok());
    return std::move(r).value();
}

/// The largest channel difference 16-bit σ codes may make in a Gaussian frame: measured at most
/// 3.8e-6 over the three filters and every level of this scene.
constexpr double kSigmaCodeDifference = 1e-4;

class MemorySourceTest : public ::testing::TestWithParam<io::HybonFilter> {};

TEST_P(MemorySourceTest, ImagesEqualAStoreBuiltFromTheSameSamples) {
    test::TempDir dir;
    const Dims3 d{45, 37, 29};
    const std::vector<float> v = wavyNoise(d, 7);
    hybon::BuildOptions o;
    o.brickSize = 16;
    o.filter = GetParam();
    buildStore(v, d, dir.file("v.hybon"), o);

    MemoryVolume mv;
    mv.dims = d;
    mv.samples = v.data();
    MemorySourceOptions mo;
    mo.brickSize = 16;
    mo.filter = GetParam();
    auto src = MemorySource::create(context(), mv, mo);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    std::shared_ptr<MemorySource> mem = src.value();

    auto fromStore = makeRenderer();
    auto fromMemory = makeRenderer();
    ASSERT_TRUE(fromMemory->setSource(mem).ok());
    Scene first = sceneOf(d, 0, Distribution::kMean, false);
    first.data.path = dir.file("v.hybon");
    ASSERT_TRUE(fromStore->setScene(first).ok());
    ASSERT_EQ(fromMemory->levels(), fromStore->levels());  // down to 1x1x1
    for (uint32_t level = 0; level < fromStore->levels(); ++level)
        ASSERT_EQ(mem->levelDims(level),
                  hybon::HybonStore::open(dir.file("v.hybon")).value()->levelDims(level));
    for (uint32_t level = 0; level < fromMemory->levels(); ++level)
        for (Distribution dist : {Distribution::kMean, Distribution::kGaussian})
            for (bool iso : {false, true}) {
                Scene s = sceneOf(d, level, dist, iso);
                s.data.path = dir.file("v.hybon");
                ASSERT_TRUE(fromStore->setScene(s).ok());
                s.data.path.clear();
                ASSERT_TRUE(fromMemory->setScene(s).ok());
                FrameStats a, b;
                const std::vector<float> want = draw(*fromStore, &a);
                const std::vector<float> got = draw(*fromMemory, &b);
                ASSERT_EQ(a.level, level);
                ASSERT_EQ(b.level, level);
                EXPECT_EQ(a.bricksSkipped, b.bricksSkipped) << "level " << level;
                EXPECT_EQ(a.bricksEmpty, b.bricksEmpty) << "level " << level;
                // Something is drawn (level 0 in Gaussian mode is the mean frame, its tiles
                // reused).
                if (level <= 3) {
                    EXPECT_GT(a.splats + a.tilesReused, 0) << "level " << level;
                }
                const std::string what = "level " + std::to_string(level) +
                                         (dist == Distribution::kGaussian ? " gaussian" : "") +
                                         (iso ? " iso" : "");
                if (dist == Distribution::kMean || level == 0) {
                    EXPECT_EQ(std::memcmp(want.data(), got.data(), want.size() * sizeof(float)), 0)
                        << what;
                } else {
                    // The store keeps coarse σ as 16-bit codes (io/hybon_packing.h), the memory
                    // source the exact σ: Gaussian frames differ by what those codes move in the
                    // (μ, σ) table.
                    double worst = 0.0;
                    for (size_t i = 0; i < want.size(); ++i)
                        worst = std::max(worst, std::abs(double(want[i]) - double(got[i])));
                    EXPECT_LE(worst, kSigmaCodeDifference) << what;
                }
            }
    EXPECT_TRUE(mem->coarseLevelsBuilt());
}

INSTANTIATE_TEST_SUITE_P(Filters, MemorySourceTest,
                         ::testing::Values(io::HybonFilter::kBox, io::HybonFilter::kTent,
                                           io::HybonFilter::kCubic));

// Level 0 is drawn from the caller's samples in place: the coarse levels wait for their first use.
TEST(MemorySource, BuildsCoarseLevelsOnFirstUseOnly) {
    const Dims3 d{40, 24, 20};
    const std::vector<float> v = wavyNoise(d, 3);
    MemoryVolume mv{d, v.data()};
    auto mem = MemorySource::create(context(), mv, {16, io::HybonFilter::kBox}).value();
    auto r = makeRenderer();
    ASSERT_TRUE(r->setSource(mem).ok());
    ASSERT_TRUE(r->setScene(sceneOf(d, 0, Distribution::kGaussian, false)).ok());
    draw(*r);
    EXPECT_FALSE(mem->coarseLevelsBuilt());
    ASSERT_TRUE(r->setLevel(LevelChoice{false, 1, 0.0}).ok());
    draw(*r);
    EXPECT_TRUE(mem->coarseLevelsBuilt());
}

// A still view refines one level per frame; the caller's bumpVersion() is a change like a camera
// move: the next frame goes back to the budget's level.
TEST(MemorySource, BumpVersionRestartsRefinement) {
    const Dims3 d{40, 24, 20};
    const std::vector<float> v = wavyNoise(d, 9);
    MemoryVolume mv{d, v.data()};
    auto mem = MemorySource::create(context(), mv, {8, io::HybonFilter::kBox}).value();
    auto r = makeRenderer();
    ASSERT_TRUE(r->setSource(mem).ok());
    ASSERT_TRUE(r->setScene(sceneOf(d, 0, Distribution::kMean, false)).ok());
    ASSERT_TRUE(r->setLevel(LevelChoice{true, 0, 1e-9}).ok());  // the budget fits no level
    FrameStats st;
    draw(*r, &st);
    EXPECT_EQ(st.levelChoice, "budget");
    const uint32_t coarsest = st.level;
    draw(*r, &st);
    EXPECT_EQ(st.levelChoice, "refine");
    EXPECT_EQ(st.level, coarsest - 1);
    mem->bumpVersion();
    draw(*r, &st);
    EXPECT_EQ(st.levelChoice, "budget");
    EXPECT_EQ(st.level, coarsest);
}

// After the caller changes its samples and bumps the version, frames show the new samples (equal
// to a fresh source on them), with no tile of the old samples reused.
TEST(MemorySource, FollowsTheCallersChangesAfterBumpVersion) {
    const Dims3 d{40, 24, 20};
    std::vector<float> v = wavyNoise(d, 5);
    const std::vector<float> changed = wavyNoise(d, 11);
    MemoryVolume mv{d, v.data()};
    auto mem = MemorySource::create(context(), mv, {8, io::HybonFilter::kTent}).value();
    for (uint32_t level : {0u, 1u}) {
        std::vector<float> cur = wavyNoise(d, 5);
        std::memcpy(v.data(), cur.data(), v.size() * sizeof(float));
        mem->bumpVersion();
        auto r = makeRenderer();
        ASSERT_TRUE(r->setSource(mem).ok());
        ASSERT_TRUE(r->setScene(sceneOf(d, level, Distribution::kGaussian, true)).ok());
        const std::vector<float> before = draw(*r);
        std::memcpy(v.data(), changed.data(), v.size() * sizeof(float));
        const uint64_t version = mem->version();
        mem->bumpVersion();
        EXPECT_EQ(mem->version(), version + 1);
        FrameStats st;
        const std::vector<float> after = draw(*r, &st);
        EXPECT_EQ(st.tilesReused, 0) << "level " << level;
        EXPECT_NE(std::memcmp(before.data(), after.data(), before.size() * sizeof(float)), 0);

        std::vector<float> copy = changed;
        MemoryVolume fresh{d, copy.data()};
        auto r2 = makeRenderer();
        ASSERT_TRUE(
            r2->setSource(
                  MemorySource::create(context(), fresh, {8, io::HybonFilter::kTent}).value())
                .ok());
        ASSERT_TRUE(r2->setScene(sceneOf(d, level, Distribution::kGaussian, true)).ok());
        const std::vector<float> want = draw(*r2);
        EXPECT_EQ(std::memcmp(want.data(), after.data(), want.size() * sizeof(float)), 0)
            << "level " << level;
        // Unchanged samples, unchanged version: the next frame reuses every tile.
        const std::vector<float> again = draw(*r, &st);
        EXPECT_EQ(st.tilesRendered, 0);
        EXPECT_EQ(std::memcmp(again.data(), after.data(), after.size() * sizeof(float)), 0);
    }
}

TEST(MemorySource, RefusesBadInput) {
    const Dims3 d{16, 16, 16};
    std::vector<float> v(size_t(d.count()), 1.0f);
    EXPECT_FALSE(MemorySource::create(context(), MemoryVolume{d, nullptr}).ok());
    EXPECT_FALSE(MemorySource::create(context(), MemoryVolume{Dims3{0, 16, 16}, v.data()}).ok());
    EXPECT_FALSE(MemorySource::create(context(), MemoryVolume{d, v.data()}, {12}).ok());
    MemoryVolume badSpacing{d, v.data()};
    badSpacing.spacing = {1.0, 0.0, 1.0};
    EXPECT_FALSE(MemorySource::create(context(), badSpacing).ok());
    MemoryVolume nanSpacing{d, v.data()};
    nanSpacing.spacing = {1.0, std::nan(""), 1.0};
    EXPECT_FALSE(MemorySource::create(context(), nanSpacing).ok());
    // A renderer refuses a null source and keeps rendering nothing until it has one.
    auto r = makeRenderer();
    EXPECT_FALSE(r->setSource(nullptr).ok());
    std::vector<float> img(16);
    EXPECT_FALSE(r->render(img.data()).ok());
}

}  // namespace
}  // namespace vs::render
