// The renderer's one memory budget: a store eight times the budget renders what an in-core
// renderer renders at every level, with what the renderer keeps (pool, spare tiles, cell classes,
// staging, device buffers, the source's own memory) within the budget; the scene key, the setter
// and a DTHT field counted against it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <utility>

#include "sources/hybon_source.h"
#include "support/hybon_support.h"
#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/async/executor.h"
#include "volstream/dtht/builder.h"
#include "volstream/render/renderer.h"

namespace vs::render {
namespace {

ClContext& context() { return test::sharedContext(); }

/// The largest entry the pool takes: a brick's bytes, or a tile as large as the frame with the
/// few dozen bytes of header a tile is charged with (CI once caught a lone pinned 64x64 tile at
/// 65536 + 40 bytes against a slack of its pixels alone).
uint64_t largestEntry(uint64_t brickBytes, int width, int height) {
    return std::max<uint64_t>(brickBytes, uint64_t(width) * uint64_t(height) * 16 + 256);
}

std::unique_ptr<Renderer> makeRenderer(uint64_t budget) {
    RendererOptions o;
    o.memoryBudget = budget;
    auto r = Renderer::create(context(), o);
    VS_CHECK(r.ok());
    return std::move(r).value();
}

/// The scene drawn by a budgeted and an in-core renderer, checking that the two images are the
/// same bit for bit; both frames' statistics (empty ones, and a failure, if a frame failed).
std::pair<FrameStats, FrameStats> renderBoth(Renderer& small, Renderer& large, const Scene& s) {
    const Status a = small.setScene(s), b = large.setScene(s);
    if (!a.ok() || !b.ok()) {
        ADD_FAILURE() << a.toString() << " / " << b.toString();
        return {};
    }
    const size_t n = size_t(s.image.width) * s.image.height * 4;
    std::vector<float> got(n), want(n);
    auto sa = small.render(got.data());
    auto sb = large.render(want.data());
    if (!sa.ok() || !sb.ok()) {
        ADD_FAILURE() << sa.status().toString() << " / " << sb.status().toString();
        return {};
    }
    EXPECT_TRUE(got == want) << "the budgeted renderer drew a different image";
    return {std::move(sa).value(), std::move(sb).value()};
}

TransferFunction ramp() {
    auto r = TransferFunction::fromPoints(
        {{0.0, {0, 0, 1, 0}}, {0.5, {0, 1, 0, 0.05f}}, {1.0, {1, 0, 0, 0.3f}}});
    VS_CHECK(r.ok());
    return std::move(r).value();
}

/// A smooth field on [0, 1] with structure at every scale, so that no brick is uniform.
std::vector<float> field(const Dims3& d) {
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] =
                    float(0.5 + 0.25 * std::sin(0.21 * x) * std::cos(0.17 * y) +
                          0.25 * std::sin(0.13 * z + 0.05 * x));
    return v;
}

/// A store of field(d) in `dir` with bricks of `brick` voxels; its path.
std::string fieldStore(const test::TempDir& dir, const Dims3& d, int brick) {
    hybon::BuildOptions bo;
    bo.brickSize = brick;
    test::buildStore(field(d), d, dir.file("v.hybon"), bo);
    return dir.file("v.hybon");
}

// A store at least eight times the budget, drawn at every level from three views (the last view
// again, so tiles and bricks come back after being evicted): the images equal an in-core
// renderer's bit for bit, the pool stays within what it was given (plus the entry being added),
// and what the renderer holds stays within the budget whenever a frame's own working set fits.
TEST(MemoryBudgetTest, AStoreEightTimesTheBudgetRendersAsInCoreAtEveryLevel) {
    test::TempDir dir;
    const Dims3 d{176, 144, 112};
    const std::string store = fieldStore(dir, d, 16);
    const uint64_t storeBytes = std::filesystem::file_size(store);
    const uint64_t budget = uint64_t(3) << 19;  // 1.5 MiB: over the device tables
    ASSERT_GE(storeBytes, 8 * budget) << "the store must be at least 8x the budget";

    Scene s;
    s.data.path = store;
    s.camera.autoFit = false;
    s.camera.center = {87.5, 71.5, 55.5};
    s.camera.up = {0, 0, 1};
    s.camera.fovDegrees = 40;
    s.image.width = 64, s.image.height = 56;
    s.transferFunction = ramp();
    {  // Straight down with up along the view: no image plane, refused (not drawn as noise).
        auto r = makeRenderer(budget);
        Scene down = s;
        down.camera.eye = {87.5, 71.5, 560};
        ASSERT_TRUE(r->setScene(down).ok());
        std::vector<float> img(size_t(s.image.width) * s.image.height * 4);
        auto st = r->render(img.data());
        ASSERT_FALSE(st.ok());
        EXPECT_NE(st.status().message().find("parallel"), std::string::npos);
    }
    auto small = makeRenderer(budget);
    auto large = makeRenderer(uint64_t(1) << 30);
    const std::array<std::array<double, 3>, 4> eyes{
        {{450, -220, 280}, {-300, 380, 170}, {87.5, 80, 560}, {450, -220, 280}}};
    uint64_t read = 0;
    int within = 0;  // frames whose own working set fitted the budget
    for (uint32_t level = 0; level < 4; ++level) {
        s.level.level = level;
        for (size_t v = 0; v < eyes.size(); ++v) {
            SCOPED_TRACE("level " + std::to_string(level) + ", view " + std::to_string(v));
            s.camera.eye = eyes[v];
            const auto [sa, sb] = renderBoth(*small, *large, s);
            const MemoryUse& m = sa.memory;
            EXPECT_EQ(m.budget, budget);
            const uint64_t entry = largestEntry(17 * 17 * 17 * 4, s.image.width, s.image.height);
            EXPECT_LE(m.pool, m.poolBudget + entry);
            const uint64_t rest = m.total() - m.pool;
            if (rest < budget) {
                EXPECT_EQ(m.poolBudget, budget - rest);
                EXPECT_LE(m.total(), budget + entry);
                // Mid-frame too: the first frame starts with no staging, and the pool gives up
                // what the staging takes as it grows.
                EXPECT_LE(sa.memoryPeak, budget + entry);
                ++within;
            }
            EXPECT_LE(sa.cache.peakBytes, budget + entry);
            read += sa.bytesRead;
        }
    }
    // It ran out of core: bricks were evicted and read again.
    EXPECT_GT(small->cache().stats().evictions, 0u);
    EXPECT_GT(read, storeBytes / 2);
    EXPECT_GT(within, 8) << "most frames' working sets fit the budget";
}

// A frame holds the tiles it has drawn until they are composited: out of core it composites them
// early, a staging chunk at a time, and lets go of them, so that it never holds all of them; the
// image stays the in-core renderer's bit for bit. In core the tiles are composited once (all of
// them held, as before).
TEST(MemoryBudgetTest, AFrameOutOfCoreLetsGoOfItsTilesAsItComposites) {
    test::TempDir dir;
    Scene s;
    s.data.path = fieldStore(dir, Dims3{96, 80, 72}, 8);
    s.camera.autoFit = false;
    s.camera.center = {47.5, 39.5, 35.5};
    s.camera.eye = {260, -130, 150};
    s.camera.up = {0, 0, 1};
    s.camera.fovDegrees = 40;
    s.image.width = 192, s.image.height = 160;
    s.transferFunction = ramp();
    for (const bool occlusion : {true, false}) {
        SCOPED_TRACE(occlusion ? "occlusion" : "no occlusion");
        auto make = [&](uint64_t budget) {
            RendererOptions o;
            o.memoryBudget = budget;
            o.occlusion = occlusion;
            auto r = Renderer::create(context(), o);
            VS_CHECK(r.ok());
            return std::move(r).value();
        };
        const uint64_t budget = uint64_t(4) << 20;
        auto small = make(budget);
        auto large = make(uint64_t(1) << 30);
        const auto [sa, sb] = renderBoth(*small, *large, s);
        EXPECT_EQ(sa.tileBytes, sb.tileBytes);
        EXPECT_EQ(sb.tileBytesHeld, sb.tileBytes) << "in core: composited once, at the end";
        ASSERT_GT(sa.tileBytes, 4 * (budget / 16)) << "the frame's tiles must pass the limit";
        // A sixteenth of the budget plus one batch (or chunk) of tiles, far under all of them.
        EXPECT_LT(sa.tileBytesHeld, sa.tileBytes / 2);
        EXPECT_GT(sa.tileBytesHeld, 0u);
    }
}

// A HYBON source reads ahead of staging by a window of an eighth of the pool's budget: a read
// brick stays with its future until it is staged, so a prefetch of a whole frame must not hold the
// frame's payload (a level-0 frame of an 8 GiB store once held 400 MiB past a 256 MiB budget so).
// Every brick still stages what a source without prefetch stages, in the prefetched order or not.
TEST(MemoryBudgetTest, ReadAheadStaysWithinItsWindow) {
    test::TempDir dir;
    const Dims3 d{176, 144, 112};
    hybon::BuildOptions bo;
    bo.brickSize = 16;
    test::buildStore(field(d), d, dir.file("v.hybon"), bo);
    ThreadPoolExecutor exec(2);
    SourceResources res;
    res.pool = std::make_shared<CachePool>(uint64_t(1) << 20);
    res.executor = &exec;
    auto ahead = HybonSource::open(dir.file("v.hybon"), res);
    ASSERT_TRUE(ahead.ok()) << ahead.status().toString();
    SourceResources plainRes = res;
    plainRes.pool = std::make_shared<CachePool>(uint64_t(1) << 30);
    auto plain = HybonSource::open(dir.file("v.hybon"), plainRes);
    ASSERT_TRUE(plain.ok());
    std::vector<SourceBrick> bricks;
    std::vector<Box3> boxes;
    for (int64_t bz = 0; bz < 7; ++bz)
        for (int64_t by = 0; by < 9; ++by)
            for (int64_t bx = 0; bx < 11; ++bx) {
                auto b = (*ahead)->classify(0, bx, by, bz, ~0u);
                ASSERT_TRUE(b.ok());
                if (b->kind != BrickClass::kPayload) continue;
                bricks.push_back(*b);
                Box3 box;
                box.lo = {bx * 16, by * 16, bz * 16};
                box.hi = {std::min<int64_t>(d.x, bx * 16 + 17),
                          std::min<int64_t>(d.y, by * 16 + 17),
                          std::min<int64_t>(d.z, bz * 16 + 17)};
                boxes.push_back(box);
            }
    ASSERT_GT(bricks.size(), 500u);
    std::vector<BrickKey> keys;
    for (const SourceBrick& b : bricks) keys.push_back(b.key);
    const uint64_t window = res.pool->budget() / 8, brick = 17 * 17 * 17 * 4;
    (*ahead)->prefetch(0, keys);
    EXPECT_GT((*ahead)->heldBytes(), 0u);
    EXPECT_LE((*ahead)->heldBytes(), window + brick);
    // The tenth brick first (out of order), then all in order (the tenth again, from the pool).
    std::vector<size_t> order{9};
    for (size_t i = 0; i < bricks.size(); ++i) order.push_back(i);
    std::vector<float> got(size_t(17 * 17 * 17)), want(got.size());
    for (size_t i : order) {
        SCOPED_TRACE("brick " + std::to_string(i));
        ASSERT_TRUE((*ahead)->stage(0, boxes[i], bricks[i], got.data()).ok());
        ASSERT_TRUE((*plain)->stage(0, boxes[i], bricks[i], want.data()).ok());
        ASSERT_TRUE(std::equal(got.begin(), got.begin() + boxes[i].count(), want.begin()));
        ASSERT_LE((*ahead)->heldBytes(), window + brick);
    }
    EXPECT_EQ((*ahead)->heldBytes(), 0u);
}

TEST(MemoryBudgetTest, SceneKeySetterAndStatsAgree) {
    test::TempDir dir;
    const Dims3 d{40, 36, 30};
    test::buildStore(field(d), d, dir.file("v.hybon"));
    const std::string base = R"({"data": ")" + dir.file("v.hybon") +
                             R"(", "image": {"width": 48, "height": 40},
        "transfer_function": {"points": [[0, 0,0,1,0], [1, 1,0,0,0.3]]})";
    auto scene = parseScene(base + R"(, "memory_budget": "3M"})", dir.path().string());
    ASSERT_TRUE(scene.ok()) << scene.status().toString();
    EXPECT_EQ(scene->memoryBudget, uint64_t(3) << 20);
    auto bytes = parseScene(base + R"(, "memory_budget": 1000000})", dir.path().string());
    ASSERT_TRUE(bytes.ok()) << bytes.status().toString();
    EXPECT_EQ(bytes->memoryBudget, 1000000u);
    for (const char* bad : {R"("0")", R"("-2M")", R"("lots")", "0", "-5", "true", R"("3X")"}) {
        SCOPED_TRACE(bad);
        auto r = parseScene(base + R"(, "memory_budget": )" + bad + "}", dir.path().string());
        ASSERT_FALSE(r.ok());
        EXPECT_NE(r.status().message().find("key 'memory_budget'"), std::string::npos)
            << r.status().message();
    }

    auto r = makeRenderer(uint64_t(1) << 30);
    ASSERT_TRUE(r->setScene(*scene).ok());
    EXPECT_EQ(r->memoryBudget(), uint64_t(3) << 20);
    std::vector<float> img(size_t(scene->image.width) * scene->image.height * 4);
    auto st = r->render(img.data());
    ASSERT_TRUE(st.ok()) << st.status().toString();
    EXPECT_EQ(st->memory.budget, uint64_t(3) << 20);
    EXPECT_EQ(st->memory.poolBudget + (st->memory.total() - st->memory.pool), uint64_t(3) << 20);
    EXPECT_EQ(st->cache.budgetBytes, st->memory.poolBudget);
    EXPECT_GT(st->memory.staging, 0u);
    EXPECT_GT(st->memory.device, 0u);
    const std::string json = st->toJson();
    for (const char* key : {"\"memory\"", "\"pool_budget\"", "\"spare_tiles\"", "\"cell_classes\"",
                            "\"staging\"", "\"device\"", "\"source\""})
        EXPECT_NE(json.find(key), std::string::npos) << key;

    ASSERT_TRUE(r->setMemoryBudget(uint64_t(1) << 20).ok());
    EXPECT_EQ(r->memoryBudget(), uint64_t(1) << 20);
    EXPECT_LE(r->cache().residentBytes(), r->cache().budget());
    EXPECT_FALSE(r->setMemoryBudget(0).ok());
    RendererOptions zero;
    zero.memoryBudget = 0;
    EXPECT_FALSE(Renderer::create(context(), zero).ok());
}

// A DTHT scene's materialised field is memory the source holds: it counts against the budget.
TEST(MemoryBudgetTest, TheDthtFieldCountsAgainstTheBudget) {
    test::TempDir dir;
    const Dims3 d{32, 32, 24};
    auto src = dtht::functionSource(d, 3, [d](int64_t t, float* out) {
        for (int64_t i = 0; i < d.count(); ++i) out[i] = float((i % 97) * 0.01 + 0.1 * t);
        return Status::Ok();
    });
    dtht::BuildOptions o;
    o.brick = 8;
    o.bins = 8;
    ASSERT_TRUE(dtht::buildDtht(*src, dir.file("s.dtht"), o).ok());
    Scene s;
    s.data.kind = SceneData::Kind::kDtht;
    s.data.path = dir.file("s.dtht");
    s.data.time = 1;
    s.camera.autoFit = true;
    s.image.width = s.image.height = 32;
    s.transferFunction = ramp();
    s.memoryBudget = uint64_t(2) << 20;
    auto r = makeRenderer(uint64_t(1) << 30);
    ASSERT_TRUE(r->setScene(s).ok());
    std::vector<float> img(32 * 32 * 4);
    auto st = r->render(img.data());
    ASSERT_TRUE(st.ok()) << st.status().toString();
    EXPECT_GE(st->memory.source, uint64_t(d.count()) * sizeof(float));
    EXPECT_EQ(st->memory.poolBudget, (uint64_t(2) << 20) - (st->memory.total() - st->memory.pool));
}

/// The process' resident set in bytes (/proc/self/statm), 0 where unknown.
uint64_t residentBytes() {
    std::ifstream f("/proc/self/statm");
    uint64_t pages = 0, resident = 0;
    if (!(f >> pages >> resident)) return 0;
    return resident * 4096;
}

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr int kSoakFrames = 60;  // the sanitizers' quarantine makes the resident set meaningless
constexpr bool kCheckResident = false;
#else
constexpr int kSoakFrames = 2000;
constexpr bool kCheckResident = true;
#endif

// Long use under a small budget: frames with a random camera, transfer function, level,
// distribution and DTHT step, alternating between a HYBON and a DTHT renderer. After every frame
// the pool is within what it was given plus one entry, the whole within the budget plus one entry
// whenever a frame's working set fits; and the resident set after the first frames stays flat.
TEST(MemoryBudgetTest, LongUseStaysWithinTheBudgetAndTheResidentSetStaysFlat) {
    test::TempDir dir;
    const Dims3 d{64, 48, 40};
    hybon::BuildOptions bo;
    bo.brickSize = 16;
    test::buildStore(field(d), d, dir.file("v.hybon"), bo);
    auto series = dtht::functionSource(d, 6, [d](int64_t t, float* out) {
        const std::vector<float> f = field(d);
        for (int64_t i = 0; i < d.count(); ++i) out[i] = f[size_t(i)] + 0.02f * float(t);
        return Status::Ok();
    });
    dtht::BuildOptions dopt;
    dopt.brick = 16;
    dopt.bins = 16;
    ASSERT_TRUE(dtht::buildDtht(*series, dir.file("s.dtht"), dopt).ok());

    const uint64_t budget = uint64_t(1) << 20;
    constexpr int kSide = 64;  // 64x64 frames
    auto hy = makeRenderer(budget);
    auto dt = makeRenderer(budget);
    Scene hs;
    hs.data.path = dir.file("v.hybon");
    Scene ds = hs;
    ds.data.path = dir.file("s.dtht");
    ds.data.kind = SceneData::Kind::kDtht;
    for (Scene* s : {&hs, &ds}) {
        s->image.width = s->image.height = kSide;
        s->camera.autoFit = false;
        s->camera.center = {31.5, 23.5, 19.5};
        s->camera.up = {0, 0, 1};
        s->transferFunction = ramp();
    }
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<float> img(kSide * kSide * 4);
    uint64_t residentAfterWarmUp = 0, residentPeak = 0;
    const uint64_t entry = largestEntry(17 * 17 * 17 * 8, kSide, kSide);
    for (int frame = 0; frame < kSoakFrames; ++frame) {
        const bool useDtht = frame % 3 == 2;
        Scene& s = useDtht ? ds : hs;
        Renderer& r = useDtht ? *dt : *hy;
        const double a = 6.283 * u(rng), e = 1.2 * (u(rng) - 0.5), dist = 110 + 120 * u(rng);
        s.camera.eye = {31.5 + dist * std::cos(a) * std::cos(e),
                        23.5 + dist * std::sin(a) * std::cos(e), 19.5 + dist * std::sin(e)};
        const double lo = 0.6 * u(rng), hi = lo + 0.1 + 0.3 * u(rng);
        auto tf = TransferFunction::fromPoints(
            {{lo, {0, 0, 1, 0}}, {hi, {1, 0.5f, 0, float(0.05 + 0.4 * u(rng))}}});
        ASSERT_TRUE(tf.ok());
        s.transferFunction = *tf;
        if (useDtht) {
            s.data.time = int64_t(u(rng) * 6);
        } else {
            s.level.level = int(u(rng) * 4);
            s.distribution = u(rng) < 0.5 ? Distribution::kMean : Distribution::kGaussian;
        }
        ASSERT_TRUE(r.setScene(s).ok());
        if (useDtht) {
            ASSERT_TRUE(r.setTime(s.data.time).ok());
        }
        auto st = r.render(img.data());
        ASSERT_TRUE(st.ok()) << "frame " << frame << ": " << st.status().toString();
        const MemoryUse& m = st->memory;
        ASSERT_LE(m.pool, m.poolBudget + entry) << "frame " << frame;
        if (m.total() - m.pool < budget) {
            ASSERT_LE(m.total(), budget + entry) << "frame " << frame;
        }
        if (frame == kSoakFrames / 5) residentAfterWarmUp = residentBytes();
        if (frame > kSoakFrames / 5) residentPeak = std::max(residentPeak, residentBytes());
    }
    if (kCheckResident && residentAfterWarmUp > 0) {
        // Two budgets of slack for the allocator's own caching; a leak of a tile or a brick per
        // frame would pass it within the run.
        EXPECT_LE(residentPeak, residentAfterWarmUp + 2 * budget)
            << "the resident set grew from " << residentAfterWarmUp << " to " << residentPeak;
    }
}

}  // namespace
}  // namespace vs::render
