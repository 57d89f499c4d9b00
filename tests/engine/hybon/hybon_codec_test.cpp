// HYBON stores with the blosc and zfp codecs: lossless ones extract exactly what codec none
// does; zfp keeps every μ and σ of every level within its tolerance, on float and integer input,
// keeps background bricks lossless, and a damaged payload is an error naming its brick.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "support/hybon_support.h"
#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/store.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/volume_source.h"

namespace vs::hybon {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

std::vector<float> smoothNoisy(const Dims3& d, uint32_t seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.0f, 0.5f);
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] =
                    float(50.0 * std::sin(0.21 * x + 0.1 * z) * std::cos(0.17 * y)) + noise(rng);
    return v;
}

std::shared_ptr<HybonStore> openStore(const std::string& path) {
    auto s = HybonStore::open(path);
    EXPECT_TRUE(s.ok()) << s.status().toString();
    return s.ok() ? *s : nullptr;
}

/// Every level of `lossy` against `exact`: the same background, every μ and σ within `tol`.
/// Returns the largest error seen.
double expectWithin(const std::string& exact, const std::string& lossy, double tol) {
    auto a = openStore(exact), b = openStore(lossy);
    if (!a || !b) return INFINITY;
    EXPECT_EQ(a->header().levels, b->header().levels);
    double worst = 0;
    for (uint32_t l = 0; l < a->header().levels; ++l) {
        auto ea = extractLevel(a, l), eb = extractLevel(b, l);
        EXPECT_TRUE(ea.ok() && eb.ok());
        if (!ea.ok() || !eb.ok()) return INFINITY;
        EXPECT_EQ(ea->mu.size(), eb->mu.size());
        for (size_t i = 0; i < ea->mu.size(); ++i) {
            if (std::isnan(ea->mu[i]) != std::isnan(eb->mu[i])) {
                ADD_FAILURE() << "background differs at level " << l << " voxel " << i;
                return INFINITY;
            }
            if (std::isnan(ea->mu[i])) continue;
            const double em = std::fabs(double(ea->mu[i]) - double(eb->mu[i]));
            const double es = std::fabs(double(ea->sigma[i]) - double(eb->sigma[i]));
            EXPECT_LE(em, tol) << "mu, level " << l << " voxel " << i;
            EXPECT_LE(es, tol) << "sigma, level " << l << " voxel " << i;
            EXPECT_GE(eb->sigma[i], 0.0f);
            worst = std::max({worst, em, es});
            if (em > tol || es > tol) return worst;
        }
    }
    return worst;
}

void expectSameLevels(const std::string& x, const std::string& y) {
    auto a = openStore(x), b = openStore(y);
    ASSERT_TRUE(a && b);
    for (uint32_t l = 0; l < a->header().levels; ++l) {
        auto ea = extractLevel(a, l), eb = extractLevel(b, l);
        ASSERT_TRUE(ea.ok() && eb.ok());
        ASSERT_EQ(ea->mu.size(), eb->mu.size());
        EXPECT_EQ(std::memcmp(ea->mu.data(), eb->mu.data(), ea->mu.size() * 4), 0) << l;
        EXPECT_EQ(std::memcmp(ea->sigma.data(), eb->sigma.data(), ea->sigma.size() * 4), 0) << l;
    }
}

uint64_t countFlag(const std::string& path, uint16_t flag) {
    auto s = openStore(path);
    uint64_t n = 0;
    if (s)
        for (const auto& r : s->file().records()) n += (r.flags & flag) ? 1 : 0;
    return n;
}

/// Writes `samples` as a headerless file and returns the options that open it as `type`.
template <typename T>
io::OpenOptions writeRaw(const std::string& path, const std::vector<T>& samples, const Dims3& d,
                         ScalarType type) {
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(samples.data()),
            std::streamsize(samples.size() * sizeof(T)));
    io::OpenOptions oo;
    oo.raw = true;
    oo.rawDims = d;
    oo.rawType = type;
    return oo;
}

TEST(HybonCodecs, BloscStoresExtractExactlyWhatCodecNoneDoes) {
    test::TempDir dir;
    const Dims3 d{37, 20, 18};
    auto v = smoothNoisy(d, 1);
    for (size_t i = 0; i < v.size(); i += 13) v[i] = kNaN;
    BuildOptions o;
    o.brickSize = 8;
    test::buildStore(v, d, dir.file("none.hybon"), o);
    for (io::Codec c : {io::Codec::kBloscLz4, io::Codec::kBloscZstd}) {
        o.codec = c;
        const std::string p = dir.file(std::string(io::codecName(c)) + ".hybon");
        test::buildStore(v, d, p, o);
        expectSameLevels(dir.file("none.hybon"), p);
        EXPECT_EQ(openStore(p)->header().codec, c);
        o.planeByPlane = true;  // the staging path too
        test::buildStore(v, d, p + ".planes", o);
        expectSameLevels(dir.file("none.hybon"), p + ".planes");
        o.planeByPlane = false;
    }
}

TEST(HybonCodecs, ZfpKeepsTheToleranceAtEveryLevel) {
    test::TempDir dir;
    const Dims3 d{40, 36, 33};
    auto v = smoothNoisy(d, 2);
    // A NaN corner: the bricks it touches hold background and must stay lossless.
    for (int64_t z = 0; z < 6; ++z)
        for (int64_t y = 0; y < 6; ++y)
            for (int64_t x = 0; x < 6; ++x) v[size_t((z * d.y + y) * d.x + x)] = kNaN;
    BuildOptions o;
    o.brickSize = 16;
    o.codec = io::Codec::kBloscLz4;
    test::buildStore(v, d, dir.file("exact.hybon"), o);
    for (bool planes : {false, true}) {
        o.codec = io::Codec::kZfp;
        o.tolerance = 0.05;
        o.planeByPlane = planes;
        const std::string p = dir.file(planes ? "zfp_planes.hybon" : "zfp.hybon");
        test::buildStore(v, d, p, o);
        auto s = openStore(p);
        ASSERT_TRUE(s);
        EXPECT_EQ(s->header().codec, io::Codec::kZfp);
        EXPECT_EQ(s->header().tolerance, 0.05);
        EXPECT_EQ(s->header().losslessCodec, io::defaultLosslessCodec());
        const double worst = expectWithin(dir.file("exact.hybon"), p, 0.05);
        EXPECT_GT(worst, 0.0);                                   // it is lossy
        EXPECT_GT(countFlag(p, io::kHybonLosslessPayload), 0u);  // the NaN corner's bricks
    }
    // Normals are kept exactly beside lossy μ and σ.
    o.planeByPlane = false;
    o.normals = true;
    test::buildStore(v, d, dir.file("zfp_normals.hybon"), o);
    expectWithin(dir.file("exact.hybon"), dir.file("zfp_normals.hybon"), 0.05);
}

TEST(HybonCodecs, ZfpOnIntegerInputBoundsDataUnits) {
    test::TempDir dir;
    const Dims3 d{30, 27, 19};
    std::mt19937 rng(4);
    std::vector<int16_t> samples(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                samples[size_t((z * d.y + y) * d.x + x)] =
                    int16_t(1000 * std::sin(0.2 * x) + 300 * std::cos(0.3 * y) + int(rng() % 5));
    const std::string raw = dir.file("ct.raw");
    const io::OpenOptions oo = writeRaw(raw, samples, d, ScalarType::kInt16);
    BuildOptions o;
    o.brickSize = 8;
    for (double tol : {0.5, 4.0}) {
        auto src = io::openVolume(raw, oo);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        o.codec = io::Codec::kNone;
        o.tolerance = 0;
        ASSERT_TRUE(buildHybon(test::sharedContext(), **src, dir.file("exact.hybon"), o).ok());
        auto src2 = io::openVolume(raw, oo);
        ASSERT_TRUE(src2.ok());
        o.codec = io::Codec::kZfp;
        o.tolerance = tol;
        ASSERT_TRUE(buildHybon(test::sharedContext(), **src2, dir.file("zfp.hybon"), o).ok());
        expectWithin(dir.file("exact.hybon"), dir.file("zfp.hybon"), tol);
    }
}

TEST(HybonCodecs, ZfpRefusesIntegersFloat32CannotHoldAndKeepsTheBoundBelowThem) {
    // int32 samples up to 2^24 - 1 are exact in float32: zfp keeps the bound against the
    // integers. One sample of 2^24 + 1 (float32 rounds it to 2^24): refused in lossy mode, by
    // value and voxel; lossless codecs store what the engine reads, as before.
    test::TempDir dir;
    const Dims3 d{16, 12, 10};
    std::vector<int32_t> samples(size_t(d.count()));
    for (size_t i = 0; i < samples.size(); ++i)
        samples[i] = int32_t(16777215 - int64_t(i % 97) * 1000 - int64_t(i / 160) * 37);
    const std::string raw = dir.file("big.raw");
    const io::OpenOptions oo = writeRaw(raw, samples, d, ScalarType::kInt32);
    BuildOptions o;
    o.brickSize = 8;
    o.codec = io::Codec::kZfp;
    o.tolerance = 100.0;
    {
        auto src = io::openVolume(raw, oo);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        ASSERT_TRUE(buildHybon(test::sharedContext(), **src, dir.file("zfp.hybon"), o).ok());
        auto store = openStore(dir.file("zfp.hybon"));
        ASSERT_TRUE(store);
        auto level0 = extractLevel(store, 0);
        ASSERT_TRUE(level0.ok());
        ASSERT_EQ(level0->mu.size(), samples.size());
        double worst = 0;
        for (size_t i = 0; i < samples.size(); ++i)
            worst = std::max(worst, std::abs(double(level0->mu[i]) - double(samples[i])));
        EXPECT_LE(worst, 100.0);
    }
    samples[777] = 16777217;
    writeRaw(raw, samples, d, ScalarType::kInt32);
    auto src = io::openVolume(raw, oo);
    ASSERT_TRUE(src.ok());
    auto bad = buildHybon(test::sharedContext(), **src, dir.file("bad.hybon"), o);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
    const std::string m = bad.status().message();
    EXPECT_NE(m.find("2^24"), std::string::npos) << m;
    EXPECT_NE(m.find("(9,0,4)"), std::string::npos) << m;  // 777 = 9 + 16 * (0 + 12 * 4)
    EXPECT_FALSE(std::filesystem::exists(dir.file("bad.hybon")));
    o.codec = io::Codec::kBloscZstd;
    o.tolerance = 0;
    auto src2 = io::openVolume(raw, oo);
    ASSERT_TRUE(src2.ok());
    EXPECT_TRUE(buildHybon(test::sharedContext(), **src2, dir.file("ok.hybon"), o).ok());
}

TEST(HybonCodecs, ZfpOnAllBackgroundAndConstantVolumes) {
    test::TempDir dir;
    const Dims3 d{20, 20, 20};
    BuildOptions o;
    o.brickSize = 8;
    o.codec = io::Codec::kZfp;
    o.tolerance = 0.01;
    std::vector<float> nan(size_t(d.count()), kNaN);
    test::buildStore(nan, d, dir.file("nan.hybon"), o);
    auto s = openStore(dir.file("nan.hybon"));
    ASSERT_TRUE(s);
    auto l0 = extractLevel(s, 0);
    ASSERT_TRUE(l0.ok());
    for (float m : l0->mu) EXPECT_TRUE(std::isnan(m));
    std::vector<float> constant(size_t(d.count()), 3.25f);
    o.codec = io::Codec::kNone;
    o.tolerance = 0;
    test::buildStore(constant, d, dir.file("c_exact.hybon"), o);
    o.codec = io::Codec::kZfp;
    o.tolerance = 0.01;
    test::buildStore(constant, d, dir.file("c_zfp.hybon"), o);
    expectWithin(dir.file("c_exact.hybon"), dir.file("c_zfp.hybon"), 0.01);
}

TEST(HybonCodecs, DamagedCompressedPayloadNamesTheBrick) {
    test::TempDir dir;
    const Dims3 d{24, 24, 24};
    auto v = smoothNoisy(d, 5);
    BuildOptions o;
    o.brickSize = 8;
    for (io::Codec c : {io::Codec::kBloscLz4, io::Codec::kZfp}) {
        o.codec = c;
        o.tolerance = c == io::Codec::kZfp ? 0.1 : 0.0;
        const std::string p = dir.file(std::string(io::codecName(c)) + ".hybon");
        test::buildStore(v, d, p, o);
        auto s = openStore(p);
        ASSERT_TRUE(s);
        const auto& recs = s->file().records();
        size_t i = 0;
        while (i < recs.size() && !recs[i].hasPayload()) ++i;
        ASSERT_LT(i, recs.size());
        const io::HybonRecord r = recs[i];
        s.reset();
        {
            std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
            f.seekp(std::streamoff(r.offset + r.storedBytes / 2));
            const char x = 0x55;
            f.write(&x, 1);
        }
        auto damaged = openStore(p);
        ASSERT_TRUE(damaged);
        auto b = damaged->readBrick(i);
        ASSERT_FALSE(b.ok());
        EXPECT_EQ(b.status().code(), StatusCode::kCorrupt);
        EXPECT_NE(b.status().message().find("level 0 brick"), std::string::npos)
            << b.status().message();
    }
}

TEST(HybonCodecs, ToleranceOptionsAreChecked) {
    BuildOptions o;
    o.codec = io::Codec::kZfp;
    EXPECT_EQ(validateBuildOptions({8, 8, 8}, o).code(), StatusCode::kInvalidArgument);
    o.tolerance = -1;
    EXPECT_EQ(validateBuildOptions({8, 8, 8}, o).code(), StatusCode::kInvalidArgument);
    o.tolerance = std::nan("");
    EXPECT_EQ(validateBuildOptions({8, 8, 8}, o).code(), StatusCode::kInvalidArgument);
    o.tolerance = 0.1;
    EXPECT_TRUE(validateBuildOptions({8, 8, 8}, o).ok());
    o.codec = io::Codec::kZstd;
    EXPECT_EQ(validateBuildOptions({8, 8, 8}, o).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vs::hybon
