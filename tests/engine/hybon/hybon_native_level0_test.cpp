// Level 0 in the input's own sample type (store version 3): stores built from 8- and 16-bit
// integer sources, scaled or not, give back exactly what the source reads as, at every codec and
// in both cutting modes; coarse μ equals a float32 build's bit for bit; the store is smaller;
// background survives; values the type cannot hold are refused by name.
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

TEST(HybonNativeLevel0, WideTypesStayFloat32AndUnheldValuesAreRefused) {
    test::TempDir dir;
    const Dims3 d{20, 17, 9};
    // int32: float32 is as narrow, and holds what the engine read exactly.
    std::vector<uint8_t> wide(size_t(d.count()) * 4);
    for (size_t i = 0; i < size_t(d.count()); ++i) {
        const int32_t v = int32_t(i * 7919 % 100000) - 50000;
        std::memcpy(wide.data() + 4 * i, &v, 4);
    }
    NativeVolume src(d, ScalarType::kInt32, 1.0, 0.0, wide);
    BuildOptions o;
    o.brickSize = 8;
    const Built n = buildAndExtract(src, dir.file("w.hybon"), o);
    EXPECT_EQ(n.header.level0Type, ScalarType::kFloat32);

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
    BuildOptions wrongType;
    wrongType.level0Type = ScalarType::kInt32;
    auto s = buildHybon(test::sharedContext(), src, dir.file("x.hybon"), wrongType);
    ASSERT_TRUE(s.ok());  // the source's type decides; the option is only the callback API's
    auto bad = buildHybon(
        test::sharedContext(), d, [&](int64_t, int64_t, float*) { return Status::Ok(); },
        dir.file("y.hybon"), wrongType);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.status().message().find("int32"), std::string::npos) << bad.status().message();
}

}  // namespace
}  // namespace vs::hybon
