// Level 0 in the input's own sample type (store versions 3 and 4): stores built from 8- and
// 16-bit integer sources, scaled or not, give back exactly what the source reads as, at every
// codec and in both cutting modes; coarse μ equals a float32 build's bit for bit; the store is
// smaller; background survives; values the type cannot hold are refused by name. The 32- and
// 64-bit integers and float64 keep their own samples bit for bit (extractLevel0Native).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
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

/// A volume of native samples in memory, with the scale and offset a NIfTI scl_slope gives.
class NativeVolume : public io::VolumeSource {
  public:
    NativeVolume(const Dims3& dims, ScalarType type, double scale, double offset,
                 std::vector<uint8_t> samples)
        : io::VolumeSource("native.mem", makeInfo(dims, type, scale, offset)),
          m_samples(std::move(samples)) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t slice = size_t(m_info.dims.sliceCount()) * scalarSize(m_info.type);
        std::memcpy(out, m_samples.data() + size_t(z0) * slice, size_t(nz) * slice);
        return Status::Ok();
    }

  private:
    static VolumeInfo makeInfo(const Dims3& dims, ScalarType type, double scale, double offset) {
        VolumeInfo info;
        info.dims = dims;
        info.type = type;
        info.scale = scale;
        info.offset = offset;
        return info;
    }
    std::vector<uint8_t> m_samples;
};

/// Smooth structure plus noise over the whole range of `type`, with a run of its minimum (a
/// scan's air) in one corner.
std::vector<uint8_t> samplesOf(const Dims3& d, ScalarType type, uint32_t seed) {
    const size_t es = scalarSize(type);
    std::vector<uint8_t> out(size_t(d.count()) * es);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> noise(-0.05, 0.05);
    const bool isSigned = type == ScalarType::kInt8 || type == ScalarType::kInt16;
    const double lo = isSigned ? -std::ldexp(1.0, int(es) * 8 - 1) : 0.0;
    const double span = std::ldexp(1.0, int(es) * 8) - 1;
    size_t i = 0;
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x, ++i) {
                double t = 0.5 + 0.4 * std::sin(0.3 * x) * std::cos(0.2 * y + 0.1 * z) + noise(rng);
                if (x < 6 && y < 6) t = 0.0;
                const double v = std::round(lo + std::clamp(t, 0.0, 1.0) * span);
                const int32_t r = static_cast<int32_t>(v);
                if (es == 1) {
                    out[i] = static_cast<uint8_t>(r & 0xFF);
                } else {
                    const uint16_t u = static_cast<uint16_t>(r & 0xFFFF);
                    std::memcpy(out.data() + 2 * i, &u, 2);
                }
            }
    return out;
}

struct Built {
    io::HybonHeader header;
    std::vector<ExtractedLevel> levels;
    uint64_t fileBytes = 0;
};

Built buildAndExtract(io::VolumeSource& src, const std::string& path, const BuildOptions& o) {
    Built b;
    auto s = buildHybon(test::sharedContext(), src, path, o);
    EXPECT_TRUE(s.ok()) << s.status().toString();
    if (!s.ok()) return b;
    auto store = HybonStore::open(path);
    EXPECT_TRUE(store.ok()) << store.status().toString();
    if (!store.ok()) return b;
    b.header = (*store)->header();
    for (uint32_t l = 0; l < b.header.levels; ++l) {
        auto ex = extractLevel(*store, l);
        EXPECT_TRUE(ex.ok()) << ex.status().toString();
        if (!ex.ok()) return b;
        b.levels.push_back(std::move(ex).value());
    }
    b.fileBytes = std::filesystem::file_size(path);
    return b;
}

/// The same samples as float32 (what the engine computes in), built into a float store.
Built buildAsFloat(io::VolumeSource& src, const std::string& path, BuildOptions o) {
    std::vector<float> f(size_t(src.info().dims.count()));
    EXPECT_TRUE(src.readSlab(0, src.info().dims.z, f.data()).ok());
    auto s = test::tryBuildStore(f, src.info().dims, path, o);
    EXPECT_TRUE(s.ok()) << s.status().toString();
    Built b;
    auto store = HybonStore::open(path);
    if (!store.ok()) return b;
    b.header = (*store)->header();
    for (uint32_t l = 0; l < b.header.levels; ++l) b.levels.push_back(*extractLevel(*store, l));
    b.fileBytes = std::filesystem::file_size(path);
    return b;
}

TEST(HybonNativeLevel0, IntegerSourcesComeBackExactlyAtEveryCodecAndMode) {
    test::TempDir dir;
    const Dims3 d{37, 29, 23};
    struct Scaling {
        double scale, offset;
    };
    int seed = 1;
    for (ScalarType type :
         {ScalarType::kUInt8, ScalarType::kInt8, ScalarType::kUInt16, ScalarType::kInt16})
        for (Scaling sc : {Scaling{1.0, 0.0}, Scaling{0.5, -1024.0}, Scaling{1e-4, 1000.0}})
            for (io::Codec codec : {io::Codec::kNone, io::Codec::kBloscZstd, io::Codec::kZfp})
                for (bool planes : {false, true}) {
                    SCOPED_TRACE(std::string(scalarTypeName(type)) + " scale " +
                                 std::to_string(sc.scale) + " codec " + io::codecName(codec) +
                                 (planes ? " plane by plane" : " by layers"));
                    NativeVolume src(d, type, sc.scale, sc.offset, samplesOf(d, type, seed++));
                    std::vector<float> truth(size_t(d.count()));
                    ASSERT_TRUE(src.readSlab(0, d.z, truth.data()).ok());
                    BuildOptions o;
                    o.brickSize = 16;
                    o.codec = codec;
                    o.planeByPlane = planes;
                    if (codec == io::Codec::kZfp) o.tolerance = 0.01 * sc.scale * 255;
                    const Built n = buildAndExtract(src, dir.file("n.hybon"), o);
                    const Built f = buildAsFloat(src, dir.file("f.hybon"), o);
                    ASSERT_FALSE(n.levels.empty());
                    ASSERT_EQ(n.levels.size(), f.levels.size());
                    EXPECT_EQ(n.header.version, io::kHybonVersion);
                    EXPECT_EQ(n.header.level0Type, type);
                    EXPECT_EQ(f.header.level0Type, ScalarType::kFloat32);
                    const std::vector<float>& l0 = n.levels[0].mu;
                    ASSERT_EQ(l0.size(), truth.size());
                    if (codec == io::Codec::kZfp) {
                        for (size_t i = 0; i < truth.size(); ++i)
                            ASSERT_LE(std::abs(double(l0[i]) - truth[i]), o.tolerance) << i;
                        continue;
                    }
                    EXPECT_EQ(std::memcmp(l0.data(), truth.data(), truth.size() * 4), 0);
                    for (size_t l = 1; l < n.levels.size(); ++l)
                        EXPECT_EQ(std::memcmp(n.levels[l].mu.data(), f.levels[l].mu.data(),
                                              n.levels[l].mu.size() * 4),
                                  0)
                            << "level " << l;
                    // Level 0 shrinks by the sample's size; both stores pack σ the same way.
                    EXPECT_LT(n.fileBytes, f.fileBytes);
                }
}

TEST(HybonNativeLevel0, BackgroundIsTheBackgroundsRawValue) {
    test::TempDir dir;
    const Dims3 d{33, 20, 18};
    for (bool scaled : {false, true}) {
        const double scale = scaled ? 2.0 : 1.0, offset = scaled ? -100.0 : 0.0;
        NativeVolume src(d, ScalarType::kUInt8, scale, offset, samplesOf(d, ScalarType::kUInt8, 5));
        std::vector<float> truth(size_t(d.count()));
        ASSERT_TRUE(src.readSlab(0, d.z, truth.data()).ok());
        BuildOptions o;
        o.brickSize = 8;
        o.codec = io::Codec::kZstd;
        o.background = truth[0];  // the corner's minimum
        const Built n = buildAndExtract(src, dir.file("b.hybon"), o);
        ASSERT_FALSE(n.levels.empty());
        EXPECT_EQ(n.header.level0Type, ScalarType::kUInt8);
        EXPECT_GT(n.header.backgroundSamples, 0u);
        size_t bg = 0;
        for (size_t i = 0; i < truth.size(); ++i) {
            if (truth[i] == truth[0]) {
                ++bg;
                ASSERT_TRUE(std::isnan(n.levels[0].mu[i])) << i;
                ASSERT_TRUE(std::isnan(n.levels[0].sigma[i])) << i;
            } else {
                ASSERT_EQ(n.levels[0].mu[i], truth[i]) << i;
            }
        }
        EXPECT_EQ(bg, n.header.backgroundSamples);
    }
}

/// Samples of a wide type that float32 does not hold: integers far past 2^24 (down to the type's
/// extremes, and the type's whole span) and doubles that differ below float32's precision, with
/// non-finite and out-of-float32-range doubles in one corner.
std::vector<uint8_t> wideSamplesOf(const Dims3& d, ScalarType type, uint32_t seed) {
    const size_t es = scalarSize(type);
    std::vector<uint8_t> out(size_t(d.count()) * es);
    std::mt19937_64 rng(seed);
    size_t i = 0;
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x, ++i) {
                const double t = 0.5 + 0.45 * std::sin(0.3 * x) * std::cos(0.2 * y + 0.1 * z);
                const uint64_t noise = rng() % 1000;
                uint8_t* at = out.data() + i * es;
                switch (type) {
                    case ScalarType::kInt32: {
                        const int32_t v = int32_t((t - 0.5) * 4.2e9) + int32_t(noise);
                        std::memcpy(at, &v, 4);
                        break;
                    }
                    case ScalarType::kUInt32: {
                        const uint32_t v = uint32_t(t * 4.2e9) + uint32_t(noise);
                        std::memcpy(at, &v, 4);
                        break;
                    }
                    case ScalarType::kInt64: {
                        int64_t v = int64_t((t - 0.5) * 1.8e19) + int64_t(noise);
                        if (i == 1) v = INT64_MIN;
                        if (i == 2) v = INT64_MAX;
                        std::memcpy(at, &v, 8);
                        break;
                    }
                    case ScalarType::kUInt64: {
                        uint64_t v = uint64_t(t * 1.8e19) + noise;
                        if (i == 1) v = UINT64_MAX;
                        std::memcpy(at, &v, 8);
                        break;
                    }
                    default: {
                        double v = t + 1e-12 * double(noise);
                        if (i == 1) v = NAN;
                        if (i == 2) v = INFINITY;
                        if (i == 3) v = 1e300;  // past float32: infinite there, non-finite
                        if (i == 4) v = -1e300;
                        std::memcpy(at, &v, 8);
                        break;
                    }
                }
            }
    return out;
}

TEST(HybonNativeLevel0, WideTypesKeepTheirOwnSamplesExactly) {
    test::TempDir dir;
    const Dims3 d{37, 22, 19};
    int seed = 11;
    for (ScalarType type : {ScalarType::kInt32, ScalarType::kUInt32, ScalarType::kInt64,
                            ScalarType::kUInt64, ScalarType::kFloat64})
        for (io::Codec codec : {io::Codec::kNone, io::Codec::kZstd, io::Codec::kBloscZstd})
            for (bool planes : {false, true}) {
                // A scaled type (NIfTI's scl_slope) keeps its raw samples, scale and offset.
                const bool scaled = (seed % 3) == 0;
                SCOPED_TRACE(std::string(scalarTypeName(type)) + " codec " + io::codecName(codec) +
                             (planes ? " plane by plane" : " by layers") +
                             (scaled ? " scaled" : ""));
                const std::vector<uint8_t> samples = wideSamplesOf(d, type, uint32_t(seed++));
                NativeVolume src(d, type, scaled ? 0.25 : 1.0, scaled ? -7.0 : 0.0, samples);
                std::vector<float> truth(size_t(d.count()));
                ASSERT_TRUE(src.readSlab(0, d.z, truth.data()).ok());
                for (float& v : truth)
                    if (!std::isfinite(v)) v = NAN;  // what the builder makes of them
                BuildOptions o;
                o.brickSize = 16;
                o.codec = codec;
                o.planeByPlane = planes;
                const Built n = buildAndExtract(src, dir.file("n.hybon"), o);
                const Built f = buildAsFloat(src, dir.file("f.hybon"), o);
                ASSERT_FALSE(n.levels.empty());
                ASSERT_EQ(n.levels.size(), f.levels.size());
                EXPECT_EQ(n.header.version, io::kHybonVersion);
                EXPECT_EQ(n.header.level0Type, type);
                EXPECT_EQ(n.header.level0Scale, scaled ? 0.25 : 1.0);
                EXPECT_EQ(n.header.level0Offset, scaled ? -7.0 : 0.0);
                // The store keeps the input's samples bit for bit.
                auto store = HybonStore::open(dir.file("n.hybon"));
                ASSERT_TRUE(store.ok());
                auto native = extractLevel0Native(**store);
                ASSERT_TRUE(native.ok()) << native.status().toString();
                EXPECT_EQ(native->type, type);
                ASSERT_EQ(native->samples.size(), samples.size());
                EXPECT_EQ(std::memcmp(native->samples.data(), samples.data(), samples.size()), 0);
                // The engine reads the float32 they convert to, as a float32 build of them does,
                // and every coarse level is that build's bit for bit.
                const std::vector<float>& l0 = n.levels[0].mu;
                ASSERT_EQ(l0.size(), truth.size());
                for (size_t i = 0; i < truth.size(); ++i) {
                    if (std::isnan(truth[i]))
                        ASSERT_TRUE(std::isnan(l0[i])) << i;
                    else
                        ASSERT_EQ(l0[i], truth[i]) << i;
                }
                for (size_t l = 1; l < n.levels.size(); ++l) {
                    EXPECT_EQ(std::memcmp(n.levels[l].mu.data(), f.levels[l].mu.data(),
                                          n.levels[l].mu.size() * 4),
                              0)
                        << "level " << l;
                    EXPECT_EQ(std::memcmp(n.levels[l].sigma.data(), f.levels[l].sigma.data(),
                                          n.levels[l].sigma.size() * 4),
                              0)
                        << "level " << l;
                }
                EXPECT_EQ(n.header.nonFiniteSamples, f.header.nonFiniteSamples);
                EXPECT_EQ(n.header.valueMin, f.header.valueMin);
                EXPECT_EQ(n.header.valueMax, f.header.valueMax);
            }
}

TEST(HybonNativeLevel0, WideBackgroundAndNormalsAndLossyStores) {
    test::TempDir dir;
    const Dims3 d{33, 20, 18};
    std::vector<uint8_t> wide(size_t(d.count()) * 8);
    for (size_t i = 0; i < size_t(d.count()); ++i) {
        // A corner of background (-1) in a field of large int64 values.
        const int64_t x = int64_t(i) % d.x, y = (int64_t(i) / d.x) % d.y;
        const int64_t v = x < 6 && y < 6 ? -1 : (int64_t(1) << 40) + int64_t(i * 7919 % 100003);
        std::memcpy(wide.data() + 8 * i, &v, 8);
    }
    NativeVolume src(d, ScalarType::kInt64, 1.0, 0.0, wide);
    BuildOptions o;
    o.brickSize = 8;
    o.codec = io::Codec::kBloscLz4;
    o.background = -1.0;
    o.normals = true;
    const Built n = buildAndExtract(src, dir.file("b.hybon"), o);
    ASSERT_FALSE(n.levels.empty());
    EXPECT_EQ(n.header.level0Type, ScalarType::kInt64);
    EXPECT_EQ(n.header.backgroundSamples, uint64_t(6 * 6 * d.z));
    for (size_t i = 0; i < size_t(d.count()); ++i) {
        int64_t v;
        std::memcpy(&v, wide.data() + 8 * i, 8);
        if (v == -1)
            ASSERT_TRUE(std::isnan(n.levels[0].mu[i])) << i;
        else
            ASSERT_EQ(n.levels[0].mu[i], float(v)) << i;
    }
    // Background leaves (the corner bricks) come back as the background's raw value.
    auto store = HybonStore::open(dir.file("b.hybon"));
    ASSERT_TRUE(store.ok());
    auto native = extractLevel0Native(**store);
    ASSERT_TRUE(native.ok()) << native.status().toString();
    EXPECT_EQ(native->samples, wide);

    // zfp codes float32: a wide type's level 0 stays float32 there, and wide integers within
    // float32's exact range build within the bound.
    std::vector<uint8_t> small(size_t(d.count()) * 4);
    for (size_t i = 0; i < size_t(d.count()); ++i) {
        const int64_t x = int64_t(i) % d.x, y = (int64_t(i) / d.x) % d.y;
        const uint32_t v = uint32_t(100000 + 20000 * std::sin(0.1 * x) * std::cos(0.13 * y));
        std::memcpy(small.data() + 4 * i, &v, 4);
    }
    NativeVolume smallSrc(d, ScalarType::kUInt32, 1.0, 0.0, small);
    BuildOptions lossy;
    lossy.brickSize = 8;
    lossy.codec = io::Codec::kZfp;
    lossy.tolerance = 10.0;
    const Built z = buildAndExtract(smallSrc, dir.file("z.hybon"), lossy);
    EXPECT_EQ(z.header.level0Type, ScalarType::kFloat32);
    auto zs = HybonStore::open(dir.file("z.hybon"));
    ASSERT_TRUE(zs.ok());
    auto none = extractLevel0Native(**zs);  // zfp bricks have no native samples
    ASSERT_FALSE(none.ok());
    EXPECT_NE(none.status().message().find("zfp"), std::string::npos) << none.status().message();
    for (size_t i = 0; i < size_t(d.count()); ++i) {
        uint32_t v;
        std::memcpy(&v, small.data() + 4 * i, 4);
        ASSERT_LE(std::abs(double(z.levels[0].mu[i]) - double(v)), lossy.tolerance) << i;
    }
}

TEST(HybonNativeLevel0, UnheldValuesAndMismatchedOptionsAreRefused) {
    test::TempDir dir;
    const Dims3 d{20, 17, 9};
    // The callback API with a type its samples are not values of: one error naming the sample.
    std::vector<float> v(size_t(d.count()), 3.0f);
    v[777] = 3.5f;
    for (bool planes : {false, true}) {
        BuildOptions bad;
        bad.brickSize = 8;
        bad.level0Type = ScalarType::kUInt8;
        bad.planeByPlane = planes;
        bad.codec = planes ? io::Codec::kNone : io::Codec::kLz4;
        auto s = test::tryBuildStore(v, d, dir.file("bad.hybon"), bad);
        ASSERT_FALSE(s.ok());
        EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
        EXPECT_NE(s.status().message().find("3.5"), std::string::npos) << s.status().message();
        EXPECT_FALSE(std::filesystem::exists(dir.file("bad.hybon")));
        // NaN with no background value to stand for it.
        v[777] = NAN;
        s = test::tryBuildStore(v, d, dir.file("bad.hybon"), bad);
        ASSERT_FALSE(s.ok());
        EXPECT_NE(s.status().message().find("no background"), std::string::npos)
            << s.status().message();
        v[777] = 3.5f;
    }
    // A native level 0 needs native samples: float slabs cannot give an int32's back.
    BuildOptions wrongType;
    wrongType.level0Type = ScalarType::kInt32;
    auto bad = buildHybon(
        test::sharedContext(), d, [&](int64_t, int64_t, float*) { return Status::Ok(); },
        dir.file("y.hybon"), wrongType);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.status().message().find("int32"), std::string::npos) << bad.status().message();
    // Native slabs of another type, or with a lossy codec.
    NativeSlabs in;
    in.type = ScalarType::kInt64;
    in.read = [](int64_t, int64_t, void*) { return Status::Ok(); };
    bad = buildHybon(test::sharedContext(), d, in, dir.file("y.hybon"), wrongType);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.status().message().find("int64"), std::string::npos) << bad.status().message();
    in.type = ScalarType::kInt32;
    wrongType.codec = io::Codec::kZfp;
    wrongType.tolerance = 1.0;
    bad = buildHybon(test::sharedContext(), d, in, dir.file("y.hybon"), wrongType);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.status().message().find("lossless"), std::string::npos) << bad.status().message();
    // A failing native read fails the build and leaves nothing.
    wrongType.codec = io::Codec::kZstd;
    wrongType.tolerance = 0.0;
    in.read = [](int64_t z0, int64_t, void*) {
        return z0 > 0 ? ioError("disk gone") : Status::Ok();
    };
    BuildOptions small = wrongType;
    small.memoryBudget = uint64_t(64) << 20;
    bad = buildHybon(test::sharedContext(), Dims3{64, 64, 200}, in, dir.file("y.hybon"), small);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.status().message().find("disk gone"), std::string::npos);
    EXPECT_FALSE(std::filesystem::exists(dir.file("y.hybon")));
}

}  // namespace
}  // namespace vs::hybon
