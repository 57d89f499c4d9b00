// Brick regions (distributed rendering's per-rank share): slabs of a grid drawn apart and blended
// in Renderer::slabsFrontToBack order equal the whole frame, for views from either side of the
// split and from inside it, mean and Gaussian; a DTHT source then holds only its region's field,
// across time steps; an empty region draws nothing; bad calls refuse.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/dtht/builder.h"
#include "volstream/render/memory_source.h"
#include "volstream/render/renderer.h"

namespace vs::render {
namespace {

std::vector<float> field(const Dims3& d) {
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] =
                    float(std::sin(0.29 * x) * std::cos(0.21 * y) + 0.5 * std::sin(0.19 * z));
    return v;
}

Scene sceneFrom(const std::array<double, 3>& eye, uint32_t level, Distribution dist) {
    Scene s;
    s.camera.autoFit = false;
    s.camera.eye = eye;
    s.camera.center = {23.5, 19.5, 17.5};
    s.camera.up = {0, 0, 1};
    s.camera.fovDegrees = 40;
    s.image.width = 64, s.image.height = 48;
    s.level.level = int(level);
    s.distribution = dist;
    auto tf = TransferFunction::fromPoints({{-1.2, {0.1f, 0.2f, 0.9f, 0.0f}},
                                            {0.0, {0.2f, 0.8f, 0.4f, 0.1f}},
                                            {1.4, {1.0f, 0.6f, 0.1f, 0.5f}}});
    VS_CHECK(tf.ok());
    s.transferFunction = std::move(tf).value();
    return s;
}

std::vector<float> draw(Renderer& r, FrameStats* st = nullptr) {
    std::vector<float> img(size_t(r.scene().image.width) * r.scene().image.height * 4);
    auto f = r.render(img.data());
    EXPECT_TRUE(f.ok()) << f.status().toString();
    if (st && f.ok()) *st = *f;
    return img;
}

struct Case {
    std::array<double, 3> eye;
    uint32_t level;
    Distribution dist;
};

TEST(BrickRegion, SlabsBlendedInOrderEqualTheWholeFrame) {
    const Dims3 d{48, 40, 36};  // 3 x 3 x 3 bricks of 16 at level 0
    const std::vector<float> v = field(d);
    auto mem = MemorySource::create(test::sharedContext(), MemoryVolume{d, v.data()},
                                    {16, io::HybonFilter::kBox});
    ASSERT_TRUE(mem.ok()) << mem.status().toString();
    for (const Case& c :
         {Case{{-90, 25, 30}, 0, Distribution::kMean}, Case{{140, -30, 50}, 0, Distribution::kMean},
          Case{{20, -90, 40}, 1, Distribution::kGaussian}}) {
        auto made = Renderer::create(test::sharedContext());
        ASSERT_TRUE(made.ok());
        Renderer& r = **made;
        ASSERT_TRUE(r.setSource(*mem).ok());
        ASSERT_TRUE(r.setScene(sceneFrom(c.eye, c.level, c.dist)).ok());
        const std::vector<float> whole = draw(r);
        auto grid = r.brickGrid(c.level);
        ASSERT_TRUE(grid.ok());
        const std::array<int64_t, 3> g{grid->x, grid->y, grid->z};
        std::vector<BrickRegion> slabs(2);
        for (int k = 0; k < 2; ++k) {
            slabs[size_t(k)].hi = g;
            slabs[size_t(k)].lo[0] = g[0] * k / 2;
            slabs[size_t(k)].hi[0] = g[0] * (k + 1) / 2;
        }
        std::vector<std::vector<float>> part(2);
        int64_t bricks = 0;
        for (int k = 0; k < 2; ++k) {
            r.setBrickRegion(slabs[size_t(k)]);
            FrameStats st;
            part[size_t(k)] = draw(r, &st);
            bricks += st.bricksVisited;
        }
        auto order = r.slabsFrontToBack(slabs, 0);
        ASSERT_TRUE(order.ok()) << order.status().toString();
        ASSERT_EQ(order->size(), 2u);
        const std::vector<float>& front = part[(*order)[0]];
        const std::vector<float>& back = part[(*order)[1]];
        double sum = 0, maxAlpha = 0;
        for (size_t p = 0; p < whole.size() / 4; ++p)
            for (int ch = 0; ch < 4; ++ch) {
                const double o = front[4 * p + ch] + (1.0 - front[4 * p + 3]) * back[4 * p + ch];
                sum += (o - whole[4 * p + ch]) * (o - whole[4 * p + ch]);
                maxAlpha = std::max<double>(maxAlpha, whole[4 * p + 3]);
            }
        EXPECT_GT(maxAlpha, 0.2);
        EXPECT_LT(std::sqrt(sum / double(whole.size())), 1e-3) << "eye " << c.eye[0];
        r.setBrickRegion(std::nullopt);
        FrameStats all;
        draw(r, &all);
        EXPECT_EQ(bricks, all.bricksVisited);
    }
}

// A DTHT store drawn by two renderers, each holding only its slab's field (as two ranks do):
// blended, every step equals the whole frame, stepping forward and back, and each holds about
// half the field.
TEST(BrickRegion, DthtSourcesHoldOnlyTheirRegionAcrossSteps) {
    test::TempDir dir;
    const Dims3 d{96, 40, 36};  // 12 bricks of 8 along the split axis
    auto src = dtht::functionSource(d, 5, [d](int64_t t, float* out) {
        for (int64_t z = 0; z < d.z; ++z)
            for (int64_t y = 0; y < d.y; ++y)
                for (int64_t x = 0; x < d.x; ++x) {
                    const double cx = 30.0 + 9.0 * double(t);  // a blob crossing the split
                    const double r2 =
                        (x - cx) * (x - cx) + (y - 20.0) * (y - 20.0) + (z - 18.0) * (z - 18.0);
                    out[(z * d.y + y) * d.x + x] =
                        float(0.4 * std::sin(0.2 * z) * std::cos(0.17 * y) + std::exp(-r2 / 30.0));
                }
        return Status::Ok();
    });
    dtht::BuildOptions o;
    o.brick = 8;
    o.bins = 24;
    ASSERT_TRUE(dtht::buildDtht(*src, dir.file("s.dtht"), o).ok());
    Scene s = sceneFrom({-90, 25, 30}, 0, Distribution::kMean);
    s.data.kind = SceneData::Kind::kDtht;
    s.data.path = dir.file("s.dtht");
    auto made = [&] {
        auto r = Renderer::create(test::sharedContext());
        VS_CHECK(r.ok());
        VS_CHECK((*r)->setScene(s).ok());
        return std::move(r).value();
    };
    auto whole = made();
    auto grid = whole->brickGrid(0);
    ASSERT_TRUE(grid.ok());
    std::vector<BrickRegion> slabs(2);
    std::vector<std::unique_ptr<Renderer>> ranks;
    for (int k = 0; k < 2; ++k) {
        slabs[size_t(k)].hi = {grid->x, grid->y, grid->z};
        slabs[size_t(k)].lo[0] = grid->x * k / 2;
        slabs[size_t(k)].hi[0] = grid->x * (k + 1) / 2;
        ranks.push_back(made());
        ranks.back()->setBrickRegion(slabs[size_t(k)]);
    }
    for (int64_t t : {0, 1, 2, 3, 2, 4}) {
        SCOPED_TRACE("step " + std::to_string(t));
        ASSERT_TRUE(whole->setTime(t).ok());
        FrameStats all;
        const std::vector<float> want = draw(*whole, &all);
        std::vector<std::vector<float>> part;
        uint64_t held = 0;
        for (auto& r : ranks) {
            ASSERT_TRUE(r->setTime(t).ok());
            FrameStats st;
            part.push_back(draw(*r, &st));
            EXPECT_EQ(st.time, t);
            held += st.memory.source;
            // A slab and its overlap brick layer (7 of 12 bricks along x, or 6): its field and
            // active bricks; the sets' bytes, read whole, are the same on both.
            EXPECT_LT(double(st.memory.source), 0.8 * double(all.memory.source));
        }
        EXPECT_LT(double(held), 1.45 * double(all.memory.source));
        auto order = ranks[0]->slabsFrontToBack(slabs, 0);
        ASSERT_TRUE(order.ok());
        const std::vector<float>& front = part[(*order)[0]];
        const std::vector<float>& back = part[(*order)[1]];
        double sum = 0, maxAlpha = 0;
        for (size_t p = 0; p < want.size() / 4; ++p)
            for (int ch = 0; ch < 4; ++ch) {
                const double v = front[4 * p + ch] + (1.0 - front[4 * p + 3]) * back[4 * p + ch];
                sum += (v - want[4 * p + ch]) * (v - want[4 * p + ch]);
                maxAlpha = std::max<double>(maxAlpha, want[4 * p + 3]);
            }
        EXPECT_GT(maxAlpha, 0.1);
        EXPECT_LT(std::sqrt(sum / double(want.size())), 1e-3);
    }
    // Back to every brick: the whole field again, the whole frame again.
    ranks[0]->setBrickRegion(std::nullopt);
    FrameStats again;
    EXPECT_EQ(draw(*ranks[0], &again), draw(*whole));
    EXPECT_EQ(again.bricksVisited, again.bricksTotal - again.bricksEmpty - again.bricksCulled);
}

TEST(BrickRegion, EmptyRegionDrawsNothingAndBadCallsRefuse) {
    const Dims3 d{32, 32, 32};
    const std::vector<float> v = field(d);
    auto mem = MemorySource::create(test::sharedContext(), MemoryVolume{d, v.data()},
                                    {16, io::HybonFilter::kBox});
    ASSERT_TRUE(mem.ok());
    auto made = Renderer::create(test::sharedContext());
    ASSERT_TRUE(made.ok());
    Renderer& r = **made;
    EXPECT_FALSE(r.brickGrid(0).ok());  // no data yet
    ASSERT_TRUE(r.setSource(*mem).ok());
    ASSERT_TRUE(r.setScene(sceneFrom({-60, 16, 16}, 0, Distribution::kMean)).ok());
    EXPECT_FALSE(r.slabsFrontToBack({BrickRegion{}}, 0).ok());  // no frame yet
    EXPECT_FALSE(r.brickGrid(9).ok());
    r.setBrickRegion(BrickRegion{{2, 0, 0}, {2, 2, 2}});
    FrameStats st;
    const std::vector<float> img = draw(r, &st);
    EXPECT_EQ(st.bricksVisited, 0);
    for (float x : img) EXPECT_EQ(x, 0.0f);
    EXPECT_FALSE(r.slabsFrontToBack({BrickRegion{}}, 3).ok());
}

}  // namespace
}  // namespace vs::render
