// Payload codecs (codec.h), the zfp brick payload and header version of the HYBON format, and the
// tolerance grammar: round trips, bounds, and truncated or corrupt input refused.
#include "volstream/io/codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "volstream/io/hybon_format.h"
#include "volstream/io/tolerance.h"

namespace vs::io {
namespace {

constexpr Codec kLossless[] = {Codec::kNone, Codec::kZstd, Codec::kLz4, Codec::kBloscLz4,
                               Codec::kBloscZstd};

std::vector<float> smoothField(const Dims3& s, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> noise(-0.01f, 0.01f);
    std::vector<float> v(size_t(s.count()));
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y)
            for (int64_t x = 0; x < s.x; ++x)
                v[size_t((z * s.y + y) * s.x + x)] =
                    float(100.0 * std::sin(0.3 * x) * std::cos(0.2 * y) + 7.0 * z) + noise(rng);
    return v;
}

std::vector<uint8_t> bytesOf(const std::vector<float>& v) {
    std::vector<uint8_t> b(v.size() * 4);
    std::memcpy(b.data(), v.data(), b.size());
    return b;
}

TEST(Codec, NamesRoundTrip) {
    for (uint8_t c = 0; c <= kMaxCodec; ++c) {
        auto parsed = parseCodec(codecName(static_cast<Codec>(c)));
        ASSERT_TRUE(parsed.ok());
        EXPECT_EQ(static_cast<uint8_t>(*parsed), c);
    }
    EXPECT_FALSE(parseCodec("brotli").ok());
    EXPECT_TRUE(codecIsLossy(Codec::kZfp));
    EXPECT_FALSE(codecIsLossy(defaultLosslessCodec()));
}

TEST(Codec, LosslessCodecsRoundTripEveryKindOfPayload) {
    std::mt19937 rng(3);
    std::vector<std::vector<uint8_t>> payloads;
    std::vector<float> random(5000);
    for (float& f : random) f = std::uniform_real_distribution<float>(-1e6f, 1e6f)(rng);
    payloads.push_back(bytesOf(random));
    std::vector<float> withNaN = smoothField({17, 9, 5}, 1);
    for (size_t i = 0; i < withNaN.size(); i += 7)
        withNaN[i] = std::numeric_limits<float>::quiet_NaN();
    payloads.push_back(bytesOf(withNaN));
    payloads.push_back(bytesOf(std::vector<float>(33 * 33 * 33, 42.5f)));  // a constant brick
    payloads.push_back(std::vector<uint8_t>(1001, 0));                     // odd size, zeros
    payloads.push_back({});
    for (Codec c : kLossless)
        for (const auto& p : payloads) {
            std::vector<uint8_t> enc{0xAB};  // encodePayload appends
            ASSERT_TRUE(encodePayload(c, p.data(), p.size(), enc).ok()) << codecName(c);
            EXPECT_EQ(enc[0], 0xAB);
            std::vector<uint8_t> dec(p.size());
            ASSERT_TRUE(
                decodePayload(c, enc.data() + 1, enc.size() - 1, dec.data(), dec.size()).ok())
                << codecName(c) << " " << p.size();
            EXPECT_EQ(dec, p) << codecName(c);
        }
}

TEST(Codec, BloscShufflePaysOnSmoothFloats) {
    const auto p = bytesOf(smoothField({33, 33, 33}, 2));
    std::vector<uint8_t> blosc, lz4;
    ASSERT_TRUE(encodePayload(Codec::kBloscLz4, p.data(), p.size(), blosc).ok());
    ASSERT_TRUE(encodePayload(Codec::kLz4, p.data(), p.size(), lz4).ok());
    EXPECT_LT(blosc.size(), lz4.size());
}

TEST(Codec, TruncatedOrCorruptBloscIsAnError) {
    const auto p = bytesOf(smoothField({20, 20, 20}, 4));
    for (Codec c : {Codec::kBloscLz4, Codec::kBloscZstd}) {
        std::vector<uint8_t> enc;
        ASSERT_TRUE(encodePayload(c, p.data(), p.size(), enc).ok());
        std::vector<uint8_t> dec(p.size());
        for (size_t cut : {size_t(0), size_t(5), size_t(15), enc.size() / 2, enc.size() - 1}) {
            Status s = decodePayload(c, enc.data(), cut, dec.data(), dec.size());
            EXPECT_EQ(s.code(), StatusCode::kCorrupt) << codecName(c) << " cut at " << cut;
        }
        // A payload of another decoded size than the brick's.
        EXPECT_EQ(decodePayload(c, enc.data(), enc.size(), dec.data(), dec.size() - 4).code(),
                  StatusCode::kCorrupt);
        // Damaged header fields (sizes, flags): an error, never a crash.
        for (size_t at = 0; at < 16; ++at) {
            auto bad = enc;
            bad[at] ^= 0x5A;
            (void)decodePayload(c, bad.data(), bad.size(), dec.data(), dec.size());
        }
        std::mt19937 rng(9);
        for (int trial = 0; trial < 50; ++trial) {
            auto bad = enc;
            bad[16 + rng() % (bad.size() - 16)] ^= uint8_t(1 + rng() % 255);
            (void)decodePayload(c, bad.data(), bad.size(), dec.data(), dec.size());
        }
    }
}

TEST(Codec, ZfpFieldKeepsTheToleranceAndRefusesDamage) {
    for (const Dims3 s : {Dims3{33, 33, 33}, Dims3{5, 3, 2}, Dims3{1, 1, 1}}) {
        const auto f = smoothField(s, 5);
        for (double tol : {1.0, 0.01}) {
            std::vector<uint8_t> enc;
            ASSERT_TRUE(encodeZfpField(f.data(), s, tol, enc).ok());
            std::vector<float> dec(f.size());
            ASSERT_TRUE(decodeZfpField(enc.data(), enc.size(), s, tol, dec.data()).ok());
            double worst = 0;
            for (size_t i = 0; i < f.size(); ++i)
                worst = std::max(worst, std::fabs(double(dec[i]) - double(f[i])));
            EXPECT_LE(worst, tol) << toString(s);
            if (enc.size() > 8) {
                EXPECT_EQ(decodeZfpField(enc.data(), enc.size() - 8, s, tol, dec.data()).code(),
                          StatusCode::kCorrupt);
            }
            auto longer = enc;
            longer.resize(enc.size() + 8, 0);
            EXPECT_EQ(decodeZfpField(longer.data(), longer.size(), s, tol, dec.data()).code(),
                      StatusCode::kCorrupt);
            std::mt19937 rng(11);
            for (int trial = 0; trial < 30; ++trial) {
                auto bad = enc;
                bad[rng() % bad.size()] ^= uint8_t(1 + rng() % 255);
                (void)decodeZfpField(bad.data(), bad.size(), s, tol, dec.data());
            }
        }
    }
    std::vector<uint8_t> enc;
    const float one = 1.0f;
    EXPECT_FALSE(encodeZfpField(&one, {1, 1, 1}, 0.0, enc).ok());
    EXPECT_FALSE(encodeZfpField(&one, {1, 1, 1}, -1.0, enc).ok());
    EXPECT_FALSE(encodeZfpField(&one, {1, 1, 1}, std::nan(""), enc).ok());
    EXPECT_FALSE(encodePayload(Codec::kZfp, &one, 4, enc).ok());
}

/// A raw HYBON payload of `shape` at `level` (μ, σ above level 0, normals) from smooth fields.
std::vector<uint8_t> rawPayload(const Dims3& s, uint32_t level, bool normals) {
    const auto mu = smoothField(s, 6);
    const auto sigma = smoothField(s, 7);
    const size_t plane = size_t(s.x * s.y);
    std::vector<uint8_t> raw(hybonPayloadBytes(Box3{{0, 0, 0}, {s.x, s.y, s.z}}, level, normals));
    uint8_t* p = raw.data();
    for (int64_t z = 0; z < s.z; ++z) {
        std::memcpy(p, mu.data() + size_t(z) * plane, plane * 4);
        p += plane * 4;
        if (level > 0) {
            std::vector<float> sg(plane);
            for (size_t i = 0; i < plane; ++i)
                sg[i] = std::fabs(sigma[size_t(z) * plane + i]) * 0.01f;  // small σ near 0
            std::memcpy(p, sg.data(), plane * 4);
            p += plane * 4;
        }
        if (normals) {
            for (size_t i = 0; i < plane; ++i) {
                const uint16_t code = uint16_t(i * 31 + size_t(z));
                std::memcpy(p + 2 * i, &code, 2);
            }
            p += plane * 2;
        }
    }
    return raw;
}

TEST(HybonZfpPayload, EveryVoxelWithinTheToleranceAtEveryLevel) {
    const Dims3 s{9, 9, 9};
    for (uint32_t level : {0u, 1u})
        for (bool normals : {false, true}) {
            const auto raw = rawPayload(s, level, normals);
            const double tol = 0.05;
            std::vector<uint8_t> enc;
            auto ok = encodeHybonZfpPayload(raw.data(), s, level, normals, tol, enc);
            ASSERT_TRUE(ok.ok());
            ASSERT_TRUE(*ok);
            std::vector<uint8_t> dec(raw.size());
            ASSERT_TRUE(decodeHybonZfpPayload(enc.data(), enc.size(), s, level, normals, tol,
                                              dec.data(), dec.size())
                            .ok());
            const size_t plane = size_t(s.x * s.y);
            const size_t planeBytes = plane * ((level ? 8 : 4) + (normals ? 2 : 0));
            for (int64_t z = 0; z < s.z; ++z) {
                const uint8_t* a = raw.data() + size_t(z) * planeBytes;
                const uint8_t* b = dec.data() + size_t(z) * planeBytes;
                const size_t floats = plane * (level ? 2 : 1);
                for (size_t i = 0; i < floats; ++i) {
                    float va, vb;
                    std::memcpy(&va, a + 4 * i, 4);
                    std::memcpy(&vb, b + 4 * i, 4);
                    ASSERT_LE(std::fabs(double(va) - double(vb)), tol);
                    if (level > 0 && i >= plane) {
                        ASSERT_GE(vb, 0.0f);  // σ stays non-negative
                    }
                }
                if (normals) {  // normals are kept exactly
                    EXPECT_EQ(std::memcmp(a + floats * 4, b + floats * 4, plane * 2), 0);
                }
            }
            // Truncated or extended: corrupt.
            EXPECT_EQ(decodeHybonZfpPayload(enc.data(), enc.size() - 1, s, level, normals, tol,
                                            dec.data(), dec.size())
                          .code(),
                      StatusCode::kCorrupt);
            auto longer = enc;
            longer.push_back(0);
            EXPECT_EQ(decodeHybonZfpPayload(longer.data(), longer.size(), s, level, normals, tol,
                                            dec.data(), dec.size())
                          .code(),
                      StatusCode::kCorrupt);
            for (size_t cut = 0; cut < enc.size(); cut += 13)
                EXPECT_FALSE(decodeHybonZfpPayload(enc.data(), cut, s, level, normals, tol,
                                                   dec.data(), dec.size())
                                 .ok());
        }
}

TEST(HybonZfpPayload, BackgroundBricksStayLossless) {
    const Dims3 s{8, 8, 8};
    auto raw = rawPayload(s, 0, false);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::memcpy(raw.data() + 4 * 17, &nan, 4);
    std::vector<uint8_t> enc{1, 2, 3};
    auto ok = encodeHybonZfpPayload(raw.data(), s, 0, false, 0.1, enc);
    ASSERT_TRUE(ok.ok());
    EXPECT_FALSE(*ok);
    EXPECT_EQ(enc, (std::vector<uint8_t>{1, 2, 3}));  // left as it was
}

TEST(Tolerance, Grammar) {
    auto abs = parseTolerance("0.25");
    ASSERT_TRUE(abs.ok());
    EXPECT_FALSE(abs->percent);
    EXPECT_DOUBLE_EQ(abs->resolve(-10, 10), 0.25);
    auto pct = parseTolerance("0.5%");
    ASSERT_TRUE(pct.ok());
    EXPECT_TRUE(pct->percent);
    EXPECT_DOUBLE_EQ(pct->resolve(-100, 100), 1.0);
    EXPECT_EQ(pct->toString(), "0.5%");
    ASSERT_TRUE(parseTolerance("2e-3").ok());
    for (const char* bad : {"", "%", "-1", "-0.5%", "0", "0%", "nan", "NaN%", "inf", "1e999", " 1",
                            "1 ", "1%%", "abc", "0x10", "150%", "1,5"}) {
        auto r = parseTolerance(bad, "--tolerance");
        ASSERT_FALSE(r.ok()) << "'" << bad << "'";
        EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
        EXPECT_NE(r.status().message().find("--tolerance"), std::string::npos);
        EXPECT_EQ(r.status().message().find('\n'), std::string::npos);
    }
}

TEST(HybonHeader, OtherVersionsGiveOneLineNamingBoth) {
    HybonHeader h;
    h.dims = {20, 20, 20};
    h.levels = hybonLevelCount(h.dims);
    h.codec = Codec::kZfp;
    h.losslessCodec = Codec::kBloscLz4;
    h.tolerance = 0.125;
    auto b = encodeHybonHeader(h);
    auto back = decodeHybonHeader(b.data(), b.size(), "s.hybon");
    ASSERT_TRUE(back.ok()) << back.status().message();
    EXPECT_EQ(back->codec, Codec::kZfp);
    EXPECT_EQ(back->losslessCodec, Codec::kBloscLz4);
    EXPECT_EQ(back->tolerance, 0.125);
    auto withVersion = [&](uint32_t v, Codec c) {
        HybonHeader o = h;
        o.version = v;
        o.codec = c;
        o.losslessCodec = Codec::kNone;
        o.tolerance = 0;
        return encodeHybonHeader(o);
    };
    // Version 1 (same layout, lossless codecs up to lz4) is still read.
    auto v1 = withVersion(1, Codec::kLz4);
    auto r1 = decodeHybonHeader(v1.data(), v1.size(), "old.hybon");
    ASSERT_TRUE(r1.ok()) << r1.status().message();
    EXPECT_EQ(r1->codec, Codec::kLz4);
    auto v1blosc = withVersion(1, Codec::kBloscLz4);
    EXPECT_EQ(decodeHybonHeader(v1blosc.data(), v1blosc.size(), "x").status().code(),
              StatusCode::kCorrupt);
    for (uint32_t v : {0u, kHybonVersion + 1, 77u}) {
        auto bv = withVersion(v, Codec::kNone);
        auto r = decodeHybonHeader(bv.data(), bv.size(), "new.hybon");
        ASSERT_FALSE(r.ok());
        EXPECT_EQ(r.status().code(), StatusCode::kUnsupported);
        const std::string m = r.status().message();
        EXPECT_NE(m.find("new.hybon"), std::string::npos) << m;
        EXPECT_NE(m.find("version " + std::to_string(v)), std::string::npos) << m;
        EXPECT_NE(m.find(std::to_string(kHybonVersion)), std::string::npos) << m;
        EXPECT_EQ(m.find('\n'), std::string::npos);
    }
    // A lossy codec without a tolerance, or a lossless one with one, is a damaged header.
    HybonHeader z = h;
    z.tolerance = 0;
    auto bz = encodeHybonHeader(z);
    EXPECT_EQ(decodeHybonHeader(bz.data(), bz.size(), "x").status().code(), StatusCode::kCorrupt);
    z = h;
    z.codec = Codec::kZstd;
    bz = encodeHybonHeader(z);
    EXPECT_EQ(decodeHybonHeader(bz.data(), bz.size(), "x").status().code(), StatusCode::kCorrupt);
    z = h;
    z.losslessCodec = Codec::kZfp;
    bz = encodeHybonHeader(z);
    EXPECT_EQ(decodeHybonHeader(bz.data(), bz.size(), "x").status().code(), StatusCode::kCorrupt);
}

}  // namespace
}  // namespace vs::io
