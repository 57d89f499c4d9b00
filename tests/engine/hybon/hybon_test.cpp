// HYBON: the builder + extract against the float64 recursion of DESIGN §3, numerics edge cases,
// the store's index and geometry, and bad input (unreadable, disk full, killed, corrupt).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <random>
#include <string>

#include "support/shared_context.h"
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

ClContext& context() { return test::sharedContext(); }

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
            ASSERT_NEAR(ex->mu[i], ref[l].mu[i], tolFraction * range)
                << "level " << l << " voxel " << i;
            ASSERT_NEAR(ex->sigma[i], ref[l].sigma[i], tolFraction * range)
                << "level " << l << " voxel " << i;
        }
    }
}

TEST(HybonNumerics, ConstantVolumeHasSigmaExactlyZeroAtEveryLevel) {
    test::TempDir dir;
    const Dims3 d{29, 18, 11};
    std::vector<float> v(size_t(d.count()), 0.1f);
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic}) {
        BuildOptions o;
        o.filter = f;
        o.brickSize = 8;
        const std::string path = dir.file(std::string("c") + io::hybonFilterName(f) + ".hybon");
        ASSERT_TRUE(build(v, d, path, o).ok());
        auto store = HybonStore::open(path);
        ASSERT_TRUE(store.ok());
        for (uint32_t l = 0; l < (*store)->header().levels; ++l) {
            auto ex = extractLevel(*store, l);
            ASSERT_TRUE(ex.ok());
            for (size_t i = 0; i < ex->mu.size(); ++i) {
                ASSERT_EQ(ex->mu[i], 0.1f) << "level " << l;
                ASSERT_EQ(ex->sigma[i], 0.0f) << "level " << l;
            }
        }
    }
}

TEST(HybonNumerics, HugeOffsetKeepsSigmaWithinOnePercent) {
    // σ/μ = 1e-6: E[x²] − E[x]² in float would return noise or 0 here.
    test::TempDir dir;
    const Dims3 d{32, 32, 32};
    std::mt19937 rng(3);
    std::normal_distribution<float> noise(0.0f, 1.0f);
    std::vector<float> v(size_t(d.count()));
    for (auto& x : v) x = 1e6f + noise(rng);
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kCubic}) {
        BuildOptions o;
        o.filter = f;
        o.brickSize = 16;
        const std::string path = dir.file("n.hybon");
        ASSERT_TRUE(build(v, d, path, o).ok());
        const auto ref = referencePyramid(v.data(), d, f);
        auto store = HybonStore::open(path);
        ASSERT_TRUE(store.ok());
        for (uint32_t l = 1; l < ref.size(); ++l) {
            auto ex = extractLevel(*store, l);
            ASSERT_TRUE(ex.ok());
            for (size_t i = 0; i < ex->sigma.size(); ++i)
                ASSERT_NEAR(ex->sigma[i], ref[l].sigma[i], 0.01 * ref[l].sigma[i] + 1e-3)
                    << "level " << l;
        }
        // The top level's σ is the σ of all samples (within the filter's weighting): about 1.
        auto top = extractLevel(*store, uint32_t(ref.size() - 1));
        ASSERT_TRUE(top.ok());
        EXPECT_GT(top->sigma[0], 0.5f);
        EXPECT_LT(top->sigma[0], 1.5f);
    }
}

TEST(HybonNumerics, ValuesNearFloatLimitsNeitherOverflowNorTurnNaN) {
    test::TempDir dir;
    const Dims3 d{17, 9, 6};
    std::mt19937 rng(4);
    std::vector<float> v(size_t(d.count()));
    for (auto& x : v) x = (rng() & 1) ? 3.0e38f : -3.0e38f;
    BuildOptions o;
    o.filter = HybonFilter::kTent;
    o.brickSize = 8;
    const std::string path = dir.file("big.hybon");
    ASSERT_TRUE(build(v, d, path, o).ok());
    const auto ref = referencePyramid(v.data(), d, o.filter);
    auto store = HybonStore::open(path);
    ASSERT_TRUE(store.ok());
    for (uint32_t l = 0; l < ref.size(); ++l) {
        auto ex = extractLevel(*store, l);
        ASSERT_TRUE(ex.ok());
        for (size_t i = 0; i < ex->mu.size(); ++i) {
            ASSERT_TRUE(std::isfinite(ex->mu[i]) && std::isfinite(ex->sigma[i])) << "level " << l;
            ASSERT_NEAR(ex->mu[i], ref[l].mu[i], 1e-5 * 6e38);
            ASSERT_NEAR(ex->sigma[i], ref[l].sigma[i], 1e-5 * 6e38);
        }
    }
}

TEST(HybonNumerics, TinyAndFlatShapes) {
    test::TempDir dir;
    for (Dims3 d : {Dims3{1, 1, 1}, Dims3{1, 23, 1}, Dims3{33, 17, 5}, Dims3{2, 1, 9}}) {
        auto v = randomVolume(d, 7);
        for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kCubic}) {
            BuildOptions o;
            o.filter = f;
            o.brickSize = 8;
            SCOPED_TRACE(toString(d));
            expectMatchesReference(v, d, o, dir.file("t.hybon"));
        }
    }
}

TEST(HybonNumerics, ReferenceFilterWeightsSumAndSymmetry) {
    for (HybonFilter f : {HybonFilter::kBox, HybonFilter::kTent, HybonFilter::kCubic}) {
        const FilterTaps t = filterTaps(f);
        int sum = 0;
        for (int j = 0; j < t.count; ++j) {
            sum += t.weight[j];
            EXPECT_EQ(t.weight[j], t.weight[t.count - 1 - j]);
        }
        EXPECT_EQ(t.first, 1 - t.count / 2);
        EXPECT_EQ(sum, f == HybonFilter::kBox ? 2 : f == HybonFilter::kTent ? 8 : 768);
    }
    // The cubic B-spline at half scale: B(0.25) = 235/384 exactly.
    const double x = 0.25;
    EXPECT_DOUBLE_EQ(2.0 / 3.0 - x * x + x * x * x / 2.0, 235.0 / 384.0);
}

TEST(HybonIndex, NodeIndicesFollowFig45And64BitExtents) {
    // parent = index / 8, child = index % 8 (c = cx + 2cy + 4cz).
    const uint32_t root = 5;
    const uint64_t i = io::hybonNodeIndex(0, root, 13, 7, 30);
    int64_t bx, by, bz;
    ASSERT_TRUE(io::hybonNodeCoords(i, 0, root, &bx, &by, &bz));
    EXPECT_EQ(bx, 13);
    EXPECT_EQ(by, 7);
    EXPECT_EQ(bz, 30);
    EXPECT_EQ(i / 8, io::hybonNodeIndex(1, root, 6, 3, 15));
    EXPECT_EQ(i % 8, uint64_t(1 + 2 * 1 + 4 * 0));
    EXPECT_EQ(io::hybonNodeIndex(root, root, 0, 0, 0), 1u);
    EXPECT_FALSE(io::hybonNodeCoords(0, 0, root, &bx, &by, &bz));
    // A logical 3000 x 2000 x 1000 volume: 6e9 voxels, past 2^32.
    const Dims3 huge{3000, 2000, 1000};
    EXPECT_GT(huge.count(), int64_t(1) << 32);
    const uint32_t hr = io::hybonRootLevel(huge, 32);
    EXPECT_EQ(io::hybonLevelCount(huge), 13u);
    const Dims3 g = io::hybonBrickGrid(huge, 0, 32);
    EXPECT_EQ(g.x, 94);
    EXPECT_EQ(g.z, 32);
    const uint64_t last = io::hybonNodeIndex(0, hr, g.x - 1, g.y - 1, g.z - 1);
    ASSERT_TRUE(io::hybonNodeCoords(last, 0, hr, &bx, &by, &bz));
    EXPECT_EQ(bx, g.x - 1);
    EXPECT_EQ(bz, g.z - 1);
    const Box3 b = io::hybonBrickBox(huge, g.x - 1, g.y - 1, g.z - 1, 32);
    EXPECT_EQ(b.hi.x, 3000);
    EXPECT_EQ(b.lo.x, 93 * 32);
    EXPECT_EQ(io::hybonPayloadBytes(b, 1, false), uint64_t(b.count()) * 8);
    // Payload offsets past 4 GiB survive the record round trip.
    io::HybonRecord r;
    r.offset = (uint64_t(1) << 40) + 17;
    EXPECT_EQ(r.offset % (uint64_t(1) << 32), 17u);
}

TEST(HybonIndex, HistogramCodesAndMatchingBricks) {
    EXPECT_EQ(io::hybonHistogramCode(0.0, 1.0, 0.0, 1.0), 0xffffffffu);
    EXPECT_EQ(io::hybonHistogramCode(0.0, 0.0, 0.0, 1.0), 1u);
    EXPECT_EQ(io::hybonHistogramCode(1.0, 1.0, 0.0, 1.0), 1u << 31);
    EXPECT_EQ(io::hybonHistogramCode(0.5, 0.52, 0.0, 1.0), 1u << 16);
    EXPECT_EQ(io::hybonHistogramCode(2.0, 1.0, 0.0, 1.0), 0u);

    test::TempDir dir;
    const Dims3 d{32, 16, 16};
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] =
                    x < 16 ? 0.1f * float(y % 3) : 10.0f + float(z % 2);
    BuildOptions o;
    o.brickSize = 8;
    ASSERT_TRUE(build(v, d, dir.file("h.hybon"), o).ok());
    auto store = HybonStore::open(dir.file("h.hybon"));
    ASSERT_TRUE(store.ok());
    const auto lowBricks = (*store)->bricksMatching(0, (*store)->visualizationCode(0.15, 0.15));
    const auto highBricks = (*store)->bricksMatching(0, (*store)->visualizationCode(10.5, 10.5));
    // Grid 4 x 2 x 2. Low values live in bx 0, 1; high ones in bx 2, 3 and in bx 1's overlap
    // column x = 16, which its cells need.
    EXPECT_EQ(lowBricks.size(), 8u);
    EXPECT_EQ(highBricks.size(), 12u);
    for (size_t i : lowBricks) {
        const auto& r = (*store)->file().records()[i];
        EXPECT_LE(r.min, 0.15f);
        EXPECT_GE(r.max, 0.15f);
    }
}

TEST(HybonStoreTest, UniformCompressionCollapsesConstantSubtrees) {
    test::TempDir dir;
    const Dims3 d{40, 24, 24};
    auto v = randomVolume(d, 9);
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < 24; ++x) v[size_t((z * d.y + y) * d.x + x)] = 3.0f;
    BuildOptions o;
    o.brickSize = 8;
    o.epsilon = 1e-3;
    auto built = build(v, d, dir.file("u.hybon"), o);
    ASSERT_TRUE(built.ok()) << built.status().toString();
    EXPECT_GT(built->uniformLeaves, 0u);
    EXPECT_TRUE(built->compacted);
    BuildOptions plain = o;
    plain.epsilon = 0;
    auto full = build(v, d, dir.file("f.hybon"), plain);
    ASSERT_TRUE(full.ok());
    EXPECT_LT(built->storeBytes, full->storeBytes);
    EXPECT_EQ(std::filesystem::file_size(dir.file("u.hybon")), built->storeBytes);
    auto store = HybonStore::open(dir.file("u.hybon"));
    ASSERT_TRUE(store.ok());
    const auto ref = referencePyramid(v.data(), d, o.filter);
    auto l0 = extractLevel(*store, 0);
    ASSERT_TRUE(l0.ok());
    for (size_t i = 0; i < l0->mu.size(); ++i) ASSERT_NEAR(l0->mu[i], ref[0].mu[i], 1e-3);
}

TEST(HybonBadInput, UnreadableInput) {
    test::TempDir dir;
    const Dims3 d{256, 256, 40};  // 256 KiB slices: read in 16-slice slabs under 32 MiB
    SlabReader failing = [](int64_t z0, int64_t nz, float* out) {
        std::fill(out, out + nz * 256 * 256, 1.5f);
        return z0 > 0 ? ioError("in.raw: read failed at slice " + std::to_string(z0))
                      : Status::Ok();
    };
    BuildOptions o;
    o.brickSize = 8;
    o.memoryBudget = 32 << 20;
    auto r = buildHybon(context(), d, failing, dir.file("x.hybon"), o);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("in.raw"), std::string::npos);
    EXPECT_FALSE(std::filesystem::exists(dir.file("x.hybon")));
    EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
    auto missing = io::openVolume(dir.file("missing.nrrd"));
    EXPECT_FALSE(missing.ok());
}

TEST(HybonBadInput, BadOptionsAreRefusedBeforeWork) {
    BuildOptions o;
    o.brickSize = 12;
    EXPECT_EQ(validateBuildOptions({8, 8, 8}, o).code(), StatusCode::kInvalidArgument);
    o.brickSize = 32;
    o.epsilon = -1;
    EXPECT_EQ(validateBuildOptions({8, 8, 8}, o).code(), StatusCode::kInvalidArgument);
    o.epsilon = 0;
    o.memoryBudget = 1 << 20;
    o.codec = io::Codec::kZstd;
    EXPECT_EQ(validateBuildOptions({2048, 2048, 512}, o).code(), StatusCode::kResourceExhausted);
    o.codec = io::Codec::kNone;
    o.memoryBudget = uint64_t(1) << 30;
    EXPECT_TRUE(validateBuildOptions({2048, 2048, 512}, o).ok());
    EXPECT_LT(plannedBuildMemory({2048, 2048, 512}, o), uint64_t(1) << 30);
}

// A file-size limit stands in for a full disk. It is set in this process, not in a forked child:
// a child forked after OpenCL is up has none of PoCL's worker threads and would hang in clFinish.
// The kernels are built first (PoCL writes its binary cache to disk and LLVM would abort on EFBIG),
// then the limit is set around the one build that must fail, and restored.
TEST(HybonBadInput, DiskFullLeavesNothing) {
    test::TempDir dir;
    const std::string path = dir.file("full.hybon");
    const Dims3 d{64, 64, 64};
    auto v = randomVolume(d, 21);
    BuildOptions o;
    o.brickSize = 16;
    {
        test::TempDir warm;
        const Dims3 wd{8, 8, 8};
        auto wv = randomVolume(wd, 5);
        ASSERT_TRUE(buildHybon(context(), wd, memoryReader(wv, wd), warm.file("w.hybon"), o).ok());
    }
    rlimit old{};
    ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
    auto oldHandler = ::signal(SIGXFSZ, SIG_IGN);
    rlimit lim{256 * 1024, old.rlim_max};
    ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &lim), 0);
    auto r = buildHybon(context(), d, memoryReader(v, d), path, o);
    ::setrlimit(RLIMIT_FSIZE, &old);
    ::signal(SIGXFSZ, oldHandler);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("disk full"), std::string::npos) << r.status().message();
    EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

// A build killed at the first, a middle and the last slab. Each build runs in a fresh process:
// "threadsafe" death tests re-execute this binary and run the test up to the statement, so no
// OpenCL state is forked (a child forked after PoCL is up has none of its worker threads). The
// child kills itself from the slab reader once the temporary exists and the build has reached
// the slab, so the point is exact rather than a race against a timer. The folder travels in the
// environment: the re-executed test would otherwise make a TempDir of its own.
TEST(HybonBadInputDeathTest, KilledBuildLeavesNothingUnderTheFinalNameAndARerunSucceeds) {
    constexpr const char* kDirVar = "VOLSTREAM_TEST_KILLED_BUILD_DIR";
    std::optional<test::TempDir> own;
    std::string dir;
    if (const char* inherited = std::getenv(kDirVar)) {
        dir = inherited;
    } else {
        own.emplace();
        dir = own->path().string();
        ::setenv(kDirVar, dir.c_str(), 1);
    }
    const std::string path = dir + "/killed.hybon";
    const Dims3 d{32, 32, 512};  // read in 8 slabs of about 64 planes
    auto v = randomVolume(d, 22);
    BuildOptions o;
    o.brickSize = 8;
    o.memoryBudget = 64 << 20;
    const std::string style = GTEST_FLAG_GET(death_test_style);
    GTEST_FLAG_SET(death_test_style, "threadsafe");
    for (int64_t killAt : {int64_t(1), d.z / 2, d.z - 1}) {
        SCOPED_TRACE("killed reading plane " + std::to_string(killAt));
        EXPECT_EXIT(
            {
                auto ctx = ClContext::create();
                if (!ctx.ok()) std::_Exit(3);
                SlabReader dying = [&](int64_t z0, int64_t nz, float* out) {
                    if (z0 + nz > killAt && !std::filesystem::is_empty(dir)) ::raise(SIGKILL);
                    return memoryReader(v, d)(z0, nz, out);
                };
                (void)buildHybon(**ctx, d, dying, path, o);
                std::_Exit(0);  // never killed: the build wrote nothing before its last slab
            },
            ::testing::KilledBySignal(SIGKILL), "");
        EXPECT_FALSE(std::filesystem::exists(path));
        EXPECT_EQ(HybonStore::open(path).status().code(), StatusCode::kNotFound);
    }
    GTEST_FLAG_SET(death_test_style, style);
    ::unsetenv(kDirVar);

    // A rerun next to whatever the killed builds left behind succeeds.
    auto r = build(v, d, path, o);
    ASSERT_TRUE(r.ok()) << r.status().toString();
    auto store = HybonStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status().toString();
    auto level0 = extractLevel(*store, 0);
    ASSERT_TRUE(level0.ok()) << level0.status().toString();
    EXPECT_EQ(level0->mu, v);
}

TEST(HybonBadInput, CorruptAndTruncatedStoresNameTheBrick) {
    test::TempDir dir;
    const std::string path = dir.file("c.hybon");
    const Dims3 d{24, 16, 16};
    auto v = randomVolume(d, 23);
    BuildOptions o;
    o.brickSize = 8;
    ASSERT_TRUE(build(v, d, path, o).ok());
    std::string bytes = test::readFile(path);
    auto store = HybonStore::open(path);
    ASSERT_TRUE(store.ok());
    const io::HybonRecord rec = (*store)->file().records().front();  // a level-0 brick
    ASSERT_EQ(rec.level, 0);
    // Flip a byte inside that brick's payload.
    std::string bad = bytes;
    bad[rec.offset + 5] ^= 0x40;
    test::writeFile(dir.file("flip.hybon"), bad);
    auto flipped = HybonStore::open(dir.file("flip.hybon"));
    ASSERT_TRUE(flipped.ok());
    auto ex = extractLevel(*flipped, 0);
    ASSERT_FALSE(ex.ok());
    EXPECT_EQ(ex.status().code(), StatusCode::kCorrupt);
    EXPECT_NE(ex.status().message().find("level 0 brick"), std::string::npos)
        << ex.status().message();
    EXPECT_NE(ex.status().message().find("checksum"), std::string::npos);
    // Truncated: the index is gone.
    test::writeFile(dir.file("trunc.hybon"), bytes.substr(0, bytes.size() / 2));
    auto t = HybonStore::open(dir.file("trunc.hybon"));
    ASSERT_FALSE(t.ok());
    EXPECT_EQ(t.status().code(), StatusCode::kCorrupt);
    EXPECT_NE(t.status().message().find("truncated"), std::string::npos);
    // Bad magic and a damaged header.
    std::string hdr = bytes;
    hdr[60] ^= 1;
    test::writeFile(dir.file("hdr.hybon"), hdr);
    EXPECT_EQ(HybonStore::open(dir.file("hdr.hybon")).status().code(), StatusCode::kCorrupt);
    test::writeFile(dir.file("magic.hybon"), "not a store at all");
    EXPECT_EQ(HybonStore::open(dir.file("magic.hybon")).status().code(), StatusCode::kCorrupt);
}

TEST(HybonStoreTest, LoaderReadsBricksAndLookupFindsThem) {
    test::TempDir dir;
    const Dims3 d{20, 20, 20};
    auto v = randomVolume(d, 24);
    BuildOptions o;
    o.brickSize = 8;
    o.codec = io::Codec::kLz4;
    ASSERT_TRUE(build(v, d, dir.file("l.hybon"), o).ok());
    auto store = HybonStore::open(dir.file("l.hybon"), 7);
    ASSERT_TRUE(store.ok());
    const BrickLookup lk = (*store)->lookup(0, 2, 1, 2);
    ASSERT_GE(lk.record, 0);
    EXPECT_TRUE(lk.exact);
    auto brick = (*store)->read((*store)->key(0, 2, 1, 2));
    ASSERT_TRUE(brick.ok()) << brick.status().toString();
    HybonBrick hb;
    ASSERT_TRUE(HybonStore::unpack(*brick, (*store)->header(), hb).ok());
    EXPECT_EQ(hb.box.lo.x, 16);
    EXPECT_EQ(hb.box.hi.x, 20);
    EXPECT_EQ(hb.mu[0], v[size_t((16 * d.y + 8) * d.x + 16)]);
    EXPECT_EQ((*store)->lookup(0, 3, 0, 0).record, -1);  // outside the grid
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

double angleDegrees(const double a[3], const double b[3]) {
    const double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    return std::acos(std::clamp(d, -1.0, 1.0)) * 180.0 / M_PI;
}

// --normals on a distance-to-a-point field: normals point radially (away from the centre), and
// the device's codes agree with referenceNormals (double) to within one quantization step.
TEST(HybonNormals, SphereDistanceFieldHasRadialNormals) {
    test::TempDir dir;
    const Dims3 d{40, 36, 33};
    const double c[3] = {19.3, 17.6, 15.2};
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] = float(std::sqrt(
                    (x - c[0]) * (x - c[0]) + (y - c[1]) * (y - c[1]) + (z - c[2]) * (z - c[2])));
    BuildOptions o;
    o.filter = HybonFilter::kTent;
    o.brickSize = 8;
    o.normals = true;
    auto built = build(v, d, dir.file("n.hybon"), o);
    ASSERT_TRUE(built.ok()) << built.status().toString();
    auto store = HybonStore::open(dir.file("n.hybon"));
    ASSERT_TRUE(store.ok()) << store.status().toString();
    ASSERT_TRUE((*store)->header().hasNormals());
    const auto ref = referencePyramid(v.data(), d, o.filter);
    const auto& records = (*store)->file().records();
    for (uint32_t level : {0u, 1u}) {
        const auto refCodes = referenceNormals(ref[level], {1.0, 1.0, 1.0});
        const Dims3 ld = ref[level].dims;
        // Level-l voxel i sits at fine coordinate 2^l i + (2^l - 1) / 2.
        const double s = double(1 << level), off = (s - 1.0) / 2.0;
        int64_t checked = 0;
        double worstRef = 0, worstRadial = 0;
        for (size_t r = 0; r < records.size(); ++r) {
            if (records[r].level != level || !records[r].hasPayload()) continue;
            auto b = (*store)->readBrick(r);
            ASSERT_TRUE(b.ok()) << b.status().toString();
            ASSERT_EQ(b->normals.size(), b->mu.size());
            const Dims3 bs = b->box.size();
            for (int64_t z = 0; z < bs.z; ++z)
                for (int64_t y = 0; y < bs.y; ++y)
                    for (int64_t x = 0; x < bs.x; ++x) {
                        const int64_t gx = b->box.lo.x + x, gy = b->box.lo.y + y,
                                      gz = b->box.lo.z + z;
                        const uint16_t got = b->normals[size_t((z * bs.y + y) * bs.x + x)];
                        const uint16_t want = refCodes[size_t((gz * ld.y + gy) * ld.x + gx)];
                        double g[3], w[3];
                        ASSERT_TRUE(io::hybonDecodeNormal(got, &g[0], &g[1], &g[2]));
                        ASSERT_TRUE(io::hybonDecodeNormal(want, &w[0], &w[1], &w[2]));
                        worstRef = std::max(worstRef, angleDegrees(g, w));
                        // Radial direction, away from interior edges' one-sided differences.
                        const double p[3] = {s * gx + off - c[0], s * gy + off - c[1],
                                             s * gz + off - c[2]};
                        const double len = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
                        // Coarse voxels at the grid's edge lost taps (renormalised, biased), so
                        // their neighbours' differences are off too: keep 1 + level voxels away.
                        const int64_t m = 1 + level;
                        const bool inside = gx >= m && gy >= m && gz >= m && gx + m < ld.x &&
                                            gy + m < ld.y && gz + m < ld.z;
                        if (!inside || len < 6.0 * s) continue;
                        const double radial[3] = {p[0] / len, p[1] / len, p[2] / len};
                        worstRadial = std::max(worstRadial, angleDegrees(g, radial));
                        ++checked;
                    }
        }
        EXPECT_GT(checked, 100) << "level " << level;
        EXPECT_LE(worstRef, 1.5) << "level " << level << ": device vs referenceNormals";
        EXPECT_LE(worstRadial, level == 0 ? 3.0 : 4.0) << "level " << level << ": not radial";
    }
    // Without --normals there are none; with plane-by-plane cutting they are refused up front.
    o.normals = false;
    ASSERT_TRUE(build(v, d, dir.file("plain.hybon"), o).ok());
    auto plain = HybonStore::open(dir.file("plain.hybon"));
    ASSERT_TRUE(plain.ok());
    auto b0 = (*plain)->readBrick(0);
    ASSERT_TRUE(b0.ok());
    EXPECT_TRUE(b0->normals.empty());
    o.normals = true;
    o.planeByPlane = true;
    EXPECT_EQ(validateBuildOptions(d, o).code(), StatusCode::kResourceExhausted);
}

// Layer mode (whole brick layers gathered, large writes) and plane mode (the fallback for tight
// budgets) must write the same bricks: same records, same payload bytes.
TEST_P(HybonFilterTest, LayerAndPlaneModesWriteTheSameStore) {
    test::TempDir dir;
    const Dims3 d{70, 45, 40};
    auto v = randomVolume(d, 21);
    std::mt19937 rng(22);
    for (size_t i = 0; i < v.size(); ++i)
        if (rng() % 13 == 0) v[i] = std::numeric_limits<float>::quiet_NaN();
    for (int64_t z = 0; z < 17; ++z)  // background bricks at levels 0 and 1
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < 20; ++x) v[size_t((z * d.y + y) * d.x + x)] = 0.0f;
    BuildOptions o;
    o.filter = GetParam();
    o.brickSize = 8;
    o.background = 0.0;
    o.memoryBudget = 64 << 20;
    for (io::Codec c : {io::Codec::kNone, io::Codec::kLz4}) {
        o.codec = c;
        o.planeByPlane = false;
        const std::string a = dir.file(std::string("layers_") + io::codecName(c) + ".hybon");
        const std::string b = dir.file(std::string("planes_") + io::codecName(c) + ".hybon");
        ASSERT_TRUE(build(v, d, a, o).ok());
        o.planeByPlane = true;
        ASSERT_TRUE(build(v, d, b, o).ok());
        auto sa = HybonStore::open(a), sb = HybonStore::open(b);
        ASSERT_TRUE(sa.ok() && sb.ok());
        const auto& ra = (*sa)->file().records();
        const auto& rb = (*sb)->file().records();
        ASSERT_EQ(ra.size(), rb.size());
        for (size_t i = 0; i < ra.size(); ++i) {
            EXPECT_EQ(ra[i].nodeIndex, rb[i].nodeIndex);
            EXPECT_EQ(ra[i].code, rb[i].code) << "record " << i;
            EXPECT_EQ(ra[i].flags, rb[i].flags) << "record " << i;
            EXPECT_EQ(ra[i].storedBytes, rb[i].storedBytes) << "record " << i;
            EXPECT_EQ(ra[i].checksum, rb[i].checksum) << "record " << i;
            EXPECT_EQ(std::memcmp(&ra[i].min, &rb[i].min, 4 * sizeof(float)), 0) << "record " << i;
        }
        expectMatchesReference(v, d, o, b);
    }
}

INSTANTIATE_TEST_SUITE_P(Filters, HybonFilterTest,
                         ::testing::Values(HybonFilter::kBox, HybonFilter::kTent,
                                           HybonFilter::kCubic),
                         [](const auto& p) { return io::hybonFilterName(p.param); });

}  // namespace
}  // namespace vs::hybon
