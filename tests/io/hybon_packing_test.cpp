// The packed payload layout of HYBON version 3 (io/hybon_packing.h): every raw value of every
// packable type comes back bit for bit through the reader's own conversion, scaled or not;
// background is its raw value; σ codes keep half a step of each plane's largest σ; the header
// carries the packing; damage and unheld values are errors.
#include "volstream/io/hybon_packing.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "volstream/io/hybon_format.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

HybonPacking packingOf(ScalarType type, double scale, double offset, bool sigmaU16,
                       std::optional<double> background = std::nullopt) {
    HybonHeader h;
    h.level0Type = type;
    h.level0Scale = scale;
    h.level0Offset = offset;
    h.sigmaForm = sigmaU16 ? HybonSigmaForm::kU16PerPlane : HybonSigmaForm::kFloat32;
    if (background) {
        h.flags |= kHybonHasBackground;
        h.background = *background;
    }
    auto p = HybonPacking::fromHeader(h);
    EXPECT_TRUE(p.ok()) << p.status().toString();
    return *p;
}

TEST(HybonPacking, EveryRawValueComesBackThroughTheReadersConversion) {
    struct Scaling {
        double scale, offset;
    };
    for (ScalarType t :
         {ScalarType::kUInt8, ScalarType::kInt8, ScalarType::kUInt16, ScalarType::kInt16})
        for (Scaling sc : {Scaling{1, 0}, Scaling{0.5, -1024}, Scaling{-3.25, 7},
                           Scaling{1e-6, 1000}, Scaling{1e7, 0}}) {
            SCOPED_TRACE(std::string(scalarTypeName(t)) + " * " + std::to_string(sc.scale) + " + " +
                         std::to_string(sc.offset));
            const HybonPacking p = packingOf(t, sc.scale, sc.offset, true);
            const size_t es = scalarSize(t), count = size_t(1) << (8 * es);
            // Every raw value, as the reader converts it.
            std::vector<uint8_t> raw(count * es);
            for (size_t i = 0; i < count; ++i) {
                const uint16_t v = uint16_t(i);
                std::memcpy(raw.data() + i * es, &v, es);
            }
            std::vector<float> values(count);
            convertSamples(t, raw.data(), int64_t(count), sc.scale, sc.offset, values.data());
            const Dims3 shape{int64_t(count), 1, 1};
            std::vector<uint8_t> packed(p.bytes(shape, 0));
            EXPECT_EQ(packed.size(), count * es);
            ASSERT_TRUE(p.packPlane(0, count, values.data(), nullptr, nullptr, packed.data()).ok());
            std::vector<float> back(count);
            ASSERT_TRUE(p.unpack(packed.data(), packed.size(), shape, 0,
                                 reinterpret_cast<uint8_t*>(back.data()), count * 4)
                            .ok());
            EXPECT_EQ(std::memcmp(back.data(), values.data(), count * 4), 0);
        }
}

TEST(HybonPacking, BackgroundIsItsRawValueAndUnheldValuesAreNamed) {
    const HybonPacking p = packingOf(ScalarType::kInt16, 0.5, -10, false, -10.0);
    std::vector<float> mu = {-10.0f + 0.5f, kNaN, 100.0f, -10.0f + 1.5f};
    std::vector<uint8_t> packed(p.planeBytes(mu.size(), 0));
    ASSERT_TRUE(p.packPlane(0, mu.size(), mu.data(), nullptr, nullptr, packed.data()).ok());
    int16_t raw[4];
    std::memcpy(raw, packed.data(), 8);
    EXPECT_EQ(raw[0], 1);
    EXPECT_EQ(raw[1], 0);  // the background's raw value
    EXPECT_EQ(raw[2], 220);
    std::vector<float> back(4);
    ASSERT_TRUE(p.unpack(packed.data(), packed.size(), {4, 1, 1}, 0,
                         reinterpret_cast<uint8_t*>(back.data()), 16)
                    .ok());
    EXPECT_EQ(back[0], mu[0]);
    EXPECT_TRUE(std::isnan(back[1]));
    EXPECT_EQ(back[2], 100.0f);

    // A value no raw value gives, one the background would swallow, and NaN without a background.
    for (float bad : {100.25f, -10.0f}) {
        mu[3] = bad;
        const Status s = p.packPlane(0, mu.size(), mu.data(), nullptr, nullptr, packed.data());
        ASSERT_FALSE(s.ok());
        EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
        EXPECT_NE(s.message().find("int16"), std::string::npos) << s.message();
    }
    const HybonPacking plain = packingOf(ScalarType::kUInt8, 1, 0, false);
    const float nan1[1] = {kNaN};
    const Status s = plain.packPlane(0, 1, nan1, nullptr, nullptr, packed.data());
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("no background"), std::string::npos) << s.message();
    const float big[1] = {256.0f};
    EXPECT_FALSE(plain.packPlane(0, 1, big, nullptr, nullptr, packed.data()).ok());
}

TEST(HybonPacking, SigmaCodesKeepHalfAStepOfThePlanesLargest) {
    const HybonPacking p = packingOf(ScalarType::kFloat32, 1, 0, true);
    std::mt19937 rng(3);
    for (double top : {0.0, 1e-30, 1.0, 3.7e4, 1e8, 3e38}) {
        const size_t n = 33 * 33;
        std::vector<float> mu(n), sigma(n);
        std::uniform_real_distribution<double> u(0, 1);
        for (size_t i = 0; i < n; ++i) {
            mu[i] = float(u(rng));
            sigma[i] = float(top * u(rng) * u(rng));  // most far below the top
        }
        sigma[5] = float(top);
        sigma[6] = kNaN;
        sigma[7] = INFINITY;
        sigma[8] = 0.0f;
        std::vector<uint8_t> packed(p.planeBytes(n, 2));
        EXPECT_EQ(packed.size(), n * 6 + 4);
        ASSERT_TRUE(p.packPlane(2, n, mu.data(), sigma.data(), nullptr, packed.data()).ok());
        std::vector<float> back(2 * n);
        ASSERT_TRUE(p.unpack(packed.data(), packed.size(), {33, 33, 1}, 2,
                             reinterpret_cast<uint8_t*>(back.data()), back.size() * 4)
                        .ok());
        EXPECT_EQ(std::memcmp(back.data(), mu.data(), n * 4), 0);
        const double step = double(float(top)) / kHybonSigmaSteps;
        for (size_t i = 0; i < n; ++i) {
            const float s = back[n + i];
            if (i == 6) {
                EXPECT_TRUE(std::isnan(s));
            } else if (i == 7) {
                EXPECT_TRUE(std::isinf(s));
            } else {
                ASSERT_TRUE(std::isfinite(s)) << top;
                ASSERT_GE(s, 0.0f);
                ASSERT_LE(std::abs(double(s) - double(sigma[i])),
                          step * 0.5 * (1 + 1e-6) + std::abs(double(sigma[i])) * 0x1p-24)
                    << "top " << top << " voxel " << i;
            }
        }
        EXPECT_EQ(back[n + 8], 0.0f);
    }
}

TEST(HybonPacking, HeaderCarriesThePackingAndDamageIsAnError) {
    HybonHeader h;
    h.dims = {40, 30, 20};
    h.levels = hybonLevelCount(h.dims);
    h.level0Type = ScalarType::kInt16;
    h.level0Scale = 0.25;
    h.level0Offset = -3;
    h.sigmaForm = HybonSigmaForm::kU16PerPlane;
    auto b = encodeHybonHeader(h);
    auto back = decodeHybonHeader(b.data(), b.size(), "p.hybon");
    ASSERT_TRUE(back.ok()) << back.status().toString();
    EXPECT_EQ(back->level0Type, ScalarType::kInt16);
    EXPECT_EQ(back->level0Scale, 0.25);
    EXPECT_EQ(back->level0Offset, -3);
    EXPECT_EQ(back->sigmaForm, HybonSigmaForm::kU16PerPlane);
    // The native level-0 types are version 4's: a version-3 header naming one is damaged.
    for (ScalarType wide : {ScalarType::kInt32, ScalarType::kUInt64, ScalarType::kFloat64}) {
        h.level0Type = wide;
        b = encodeHybonHeader(h);
        auto r = decodeHybonHeader(b.data(), b.size(), "p.hybon");
        ASSERT_TRUE(r.ok()) << r.status().toString();
        EXPECT_EQ(r->level0Type, wide);
        auto p = HybonPacking::fromHeader(*r);
        ASSERT_TRUE(p.ok());
        EXPECT_TRUE(p->level0Native());
        h.version = 3;
        b = encodeHybonHeader(h);
        r = decodeHybonHeader(b.data(), b.size(), "p.hybon");
        ASSERT_FALSE(r.ok());
        EXPECT_EQ(r.status().code(), StatusCode::kCorrupt);
        EXPECT_NE(r.status().message().find("version-3"), std::string::npos);
        h.version = kHybonVersion;
    }
    h.level0Type = ScalarType::kUInt8;
    h.level0Scale = 0;
    b = encodeHybonHeader(h);
    EXPECT_EQ(decodeHybonHeader(b.data(), b.size(), "p.hybon").status().code(),
              StatusCode::kCorrupt);

    // Sections for a codec: every plane's parts gathered by kind, and back.
    const HybonPacking p = packingOf(ScalarType::kUInt8, 1, 0, true);
    EXPECT_TRUE(p.sectionsForCodec());
    EXPECT_EQ(p.codecElementSize(0), 1u);
    EXPECT_EQ(p.codecElementSize(3), 4u);
    {
        const Dims3 shape{3, 2, 2};
        std::vector<uint8_t> planes(p.bytes(shape, 1)), sections(planes.size()),
            restored(planes.size());
        for (size_t i = 0; i < planes.size(); ++i) planes[i] = uint8_t(i);
        p.toSections(planes.data(), shape, 1, sections.data());
        // Plane 1's μ (24 + 0) follows plane 0's μ; then both steps, then both σ code planes.
        const size_t plane = 6 * 4 + 4 + 6 * 2;
        EXPECT_EQ(sections[24], planes[plane]);
        EXPECT_EQ(sections[48], planes[24]);
        EXPECT_EQ(sections[52], planes[plane + 24]);
        EXPECT_EQ(sections[56], planes[28]);
        p.fromSections(sections.data(), shape, 1, restored.data());
        EXPECT_EQ(restored, planes);
    }
    EXPECT_FALSE(p.identity());
    // Level 0 of an integer type goes in as planar-predictor residuals: a ramp is all but zero.
    for (ScalarType t : {ScalarType::kUInt8, ScalarType::kInt16}) {
        const HybonPacking q = packingOf(t, 1, 0, true);
        const Dims3 shape{9, 7, 3};
        const size_t es = scalarSize(t), n = size_t(shape.count());
        std::vector<uint8_t> planes(q.bytes(shape, 0)), sections(planes.size()),
            restored(planes.size());
        std::mt19937 r(9);
        for (size_t i = 0; i < n; ++i) {
            const int64_t x = int64_t(i) % 9, y = int64_t(i) / 9 % 7;
            const uint16_t v = uint16_t(3 * x + 5 * y + (t == ScalarType::kInt16 ? 40000 : 0));
            std::memcpy(planes.data() + i * es, &v, es);
        }
        q.toSections(planes.data(), shape, 0, sections.data());
        size_t nonZero = 0;
        for (uint8_t byte : sections) nonZero += byte != 0;
        EXPECT_LE(nonZero, size_t(3 * (9 + 7) * es))
            << "only the first row and column predict badly";
        q.fromSections(sections.data(), shape, 0, restored.data());
        EXPECT_EQ(restored, planes);
        // And random samples (wrap-around everywhere) come back too.
        for (uint8_t& byte : planes) byte = uint8_t(r());
        q.toSections(planes.data(), shape, 0, sections.data());
        q.fromSections(sections.data(), shape, 0, restored.data());
        EXPECT_EQ(restored, planes);
    }

    // A packed payload of the wrong size, and a σ step that is no step.
    std::vector<uint8_t> packed(p.bytes({4, 4, 2}, 1), 0);
    std::vector<float> out(4 * 4 * 2 * 2);
    auto* o = reinterpret_cast<uint8_t*>(out.data());
    EXPECT_TRUE(p.unpack(packed.data(), packed.size(), {4, 4, 2}, 1, o, out.size() * 4).ok());
    EXPECT_EQ(p.unpack(packed.data(), packed.size() - 1, {4, 4, 2}, 1, o, out.size() * 4).code(),
              StatusCode::kCorrupt);
    for (float step : {-1.0f, kNaN, INFINITY}) {
        std::memcpy(packed.data() + 16 * 4, &step, 4);  // after plane 0's μ
        EXPECT_EQ(p.unpack(packed.data(), packed.size(), {4, 4, 2}, 1, o, out.size() * 4).code(),
                  StatusCode::kCorrupt)
            << step;
    }
}

}  // namespace
}  // namespace vs::io
