// DTHT with quantized (error-bounded) values: the total bound on every voxel of hundreds of
// steps, the same ĉ by arrows and by direct loads, bad input, corrupt payloads, the real series.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "support/test_support.h"
#include "volstream/analysis/coherence.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"
#include "volstream/synth/plume_series.h"

namespace vs::dtht {
namespace {

/// A drifting field with jumps and a few voxels that go NaN now and then (background must never
/// enter the quantizer, and must come back as absent).
struct Field {
    Dims3 dims{20, 18, 17};
    int64_t steps = 200;
    uint32_t seed = 3;

    float value(int64_t x, int64_t y, int64_t z, int64_t t) const {
        const int64_t i = (z * dims.y + y) * dims.x + x;
        if (i % 97 == 5 && t % 9 < 3) return NAN;
        // A cheap integer hash (splitmix-like) stands in for a per-voxel generator.
        uint64_t h =
            (static_cast<uint64_t>(t) << 32) ^ static_cast<uint64_t>(i) ^ (uint64_t(seed) << 56);
        h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;
        h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
        h ^= h >> 31;
        const double s = std::sin(0.3 * x + 0.05 * t) * std::cos(0.2 * y - 0.03 * t) +
                         0.5 * std::sin(0.25 * z + 0.07 * t + seed);
        double v = 100.0 + 4.0 * s;
        if (h % 50 == 0) v += 3.0 * static_cast<double>((h >> 8) % 1000) / 1000.0;
        return static_cast<float>(v);
    }
    void step(int64_t t, float* out) const {
        for (int64_t z = 0; z < dims.z; ++z)
            for (int64_t y = 0; y < dims.y; ++y)
                for (int64_t x = 0; x < dims.x; ++x)
                    out[(z * dims.y + y) * dims.x + x] = value(x, y, z, t);
    }
    std::unique_ptr<StepSource> source() const {
        Field self = *this;
        return functionSource(dims, steps, [self](int64_t t, float* out) {
            self.step(t, out);
            return Status::Ok();
        });
    }
};

std::shared_ptr<io::DthtReader> openStore(const std::string& path) {
    auto r = io::DthtReader::open(path);
    EXPECT_TRUE(r.ok()) << r.status().toString();
    return r.ok() ? *r : nullptr;
}

BuildOptions quantized(double lambda, std::optional<io::Tolerance> tol = std::nullopt) {
    BuildOptions o;
    o.lambda = lambda;
    o.bins = 37;
    o.brick = 8;
    o.quantize = true;
    o.codec = io::defaultLosslessCodec();
    o.tolerance = tol;
    return o;
}

/// Voxels of step t (f) against a query's field (ĉ): the worst |f − ĉ| over finite f, and how
/// many voxels disagree on being background.
struct Check {
    double worst = 0;
    int64_t backgroundMismatch = 0;
};
Check check(const std::vector<float>& f, const std::vector<float>& c) {
    Check r;
    for (size_t i = 0; i < f.size(); ++i) {
        if (std::isnan(f[i]) != std::isnan(c[i])) {
            ++r.backgroundMismatch;
            continue;
        }
        if (!std::isnan(f[i])) r.worst = std::max(r.worst, std::abs(double(f[i]) - double(c[i])));
    }
    return r;
}

bool bitEqual(const std::vector<float>& a, const std::vector<float>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), 4 * a.size()) == 0;
}

// ----------------------------------------------------------------------------- quantizer

TEST(DthtQuantizer, CentresStayInTheirBinWithinTheTolerance) {
    auto q = io::DthtQuantizer::make(-3.0, 5.0, 10, 0.013);
    ASSERT_TRUE(q.ok()) << q.status().toString();
    const analysis::EqualBins bins(-3.0, 5.0, 10);
    EXPECT_EQ(q->subcells(), 31u);  // ceil(0.8 / 0.026)
    EXPECT_EQ(q->codeBytes(), 1u);
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(-3.f, 5.f);
    for (int i = 0; i < 20000; ++i) {
        const float v = u(rng);
        const int k = bins.binOf(v);
        const uint32_t cell = q->cellOf(v, k);
        const float c = q->centre(cell, k);
        EXPECT_EQ(bins.binOf(c), k);
        EXPECT_LE(std::abs(double(c) - double(v)), 0.013);
        EXPECT_EQ(q->encode(c, k), cell);  // the grid's own values round-trip
    }
    // Off-grid values escape; codes are wider when cells are many.
    EXPECT_EQ(q->encode(0.123456f, bins.binOf(0.123456f)), q->escapeCode());
    EXPECT_EQ(io::DthtQuantizer::make(0, 1, 1, 1e-4)->codeBytes(), 2u);
    EXPECT_EQ(io::DthtQuantizer::make(0, 1, 1, 1e-6)->codeBytes(), 4u);
    for (double bad : {0.0, -1.0, double(NAN), double(INFINITY), 1e-12})
        EXPECT_FALSE(io::DthtQuantizer::make(0, 1, 1, bad).ok()) << bad;
}

// ----------------------------------------------------------------------------- bound

TEST(DthtQuantized, BoundOnEveryVoxelOfEveryStepAndTheSameValueByEveryPath) {
    test::TempDir dir;
    const Field field;
    const double lambda = 0.02;
    auto src = field.source();
    auto built = buildDtht(*src, dir.file("q.dtht"), quantized(lambda));
    ASSERT_TRUE(built.ok()) << built.status().toString();
    const double range = built->rangeMax - built->rangeMin;
    EXPECT_DOUBLE_EQ(built->tolerance, 0.5 * lambda * range);  // the default split
    // Keyframes change where active sets are stored, never the values: a second store.
    BuildOptions kfo = quantized(lambda);
    kfo.keyframeInterval = 16;
    auto src2 = field.source();
    ASSERT_TRUE(buildDtht(*src2, dir.file("kf.dtht"), kfo).ok());

    auto store = openStore(dir.file("q.dtht"));
    auto kfStore = openStore(dir.file("kf.dtht"));
    ASSERT_TRUE(store && kfStore);
    EXPECT_EQ(store->header().valueCoding, io::DthtValueCoding::kQuantized);
    EXPECT_EQ(store->header().version, io::kDthtVersion);
    const double bound = lambda * range;

    ActiveSet gradual(store), direct(store), keyed(kfStore);
    ASSERT_TRUE(gradual.reset(0, -INFINITY, INFINITY).ok());
    const size_t n = static_cast<size_t>(field.dims.count());
    std::vector<float> f(n), a(n), b(n);
    std::set<float> values;
    double worst = 0;
    for (int64_t t = 0; t < field.steps; ++t) {
        if (t > 0) {
            ASSERT_TRUE(gradual.setTime(t).ok()) << t;
        }
        field.step(t, f.data());
        gradual.materialize(a.data());
        const Check c = check(f, a);
        ASSERT_EQ(c.backgroundMismatch, 0) << "step " << t;
        ASSERT_LE(c.worst, bound) << "step " << t;
        worst = std::max(worst, c.worst);
        for (size_t i = 0; i < n; i += 97) values.insert(a[i]);
        // Direct loads (rolled from step 0) and keyframe loads give the same floats bit for bit.
        if (t % 25 == 0 || t == field.steps - 1) {
            ASSERT_TRUE(direct.reset(t, -INFINITY, INFINITY).ok());
            direct.materialize(b.data());
            ASSERT_TRUE(bitEqual(a, b)) << "direct load of step " << t;
            ASSERT_TRUE(keyed.reset(t, -INFINITY, INFINITY).ok());
            keyed.materialize(b.data());
            ASSERT_TRUE(bitEqual(a, b)) << "keyframe store at step " << t;
        }
    }
    EXPECT_GT(worst, 0.0);  // it is lossy
    ASSERT_TRUE(gradual.checkBinRecord().ok());
    // Abrupt jumps back and forth through the arrows, against the same keyframe store.
    for (int64_t t : {150, 3, 121, 122, 60, 199, 0}) {
        ASSERT_TRUE(gradual.setTime(t).ok());
        ASSERT_TRUE(keyed.reset(t, -INFINITY, INFINITY).ok());
        gradual.materialize(a.data());
        keyed.materialize(b.data());
        ASSERT_TRUE(bitEqual(a, b)) << "jump to " << t;
    }
    // Set membership stays exact: a range query holds exactly the voxels whose ĉ is in its bins.
    const double lo = built->rangeMin + 0.3 * range, hi = built->rangeMin + 0.6 * range;
    ASSERT_TRUE(gradual.setTime(77).ok());
    gradual.materialize(a.data());
    ASSERT_TRUE(direct.reset(77, lo, hi).ok());
    direct.materialize(b.data());
    const analysis::EqualBins eb(built->rangeMin, built->rangeMax, 37);
    const auto [k0, k1] = direct.binsFor(lo, hi);
    for (size_t i = 0; i < n; ++i) {
        const bool in = !std::isnan(a[i]) && eb.binOf(a[i]) >= k0 && eb.binOf(a[i]) < k1;
        ASSERT_EQ(in, !std::isnan(b[i])) << i;
        if (in) {
            ASSERT_EQ(a[i], b[i]);
        }
    }
    ASSERT_TRUE(direct.checkBinRecord().ok());
}

TEST(DthtQuantized, ExplicitToleranceAndPercentGrammar) {
    test::TempDir dir;
    Field field;
    field.steps = 30;
    // (L, T): several cells a bin, and (2%) one cell a bin, where leaves store no codes at all.
    for (const auto& [lambda, text] :
         {std::pair{0.01, "0.3%"}, std::pair{0.01, "0.01"}, std::pair{0.05, "2%"}}) {
        auto tol = io::parseTolerance(text);
        ASSERT_TRUE(tol.ok());
        auto src = field.source();
        auto built = buildDtht(*src, dir.file("t.dtht"), quantized(lambda, *tol));
        ASSERT_TRUE(built.ok()) << built.status().toString();
        const double range = built->rangeMax - built->rangeMin;
        EXPECT_DOUBLE_EQ(built->tolerance, tol->resolve(built->rangeMin, built->rangeMax));
        auto store = openStore(dir.file("t.dtht"));
        EXPECT_DOUBLE_EQ(store->header().tolerance, built->tolerance);
        ActiveSet set(store), direct(store);
        ASSERT_TRUE(set.reset(0, -INFINITY, INFINITY).ok());
        std::vector<float> f(static_cast<size_t>(field.dims.count())), a(f.size()), b(f.size());
        for (int64_t t = 0; t < field.steps; ++t) {
            ASSERT_TRUE(set.setTime(t).ok());
            field.step(t, f.data());
            set.materialize(a.data());
            const Check c = check(f, a);
            ASSERT_EQ(c.backgroundMismatch, 0);
            ASSERT_LE(c.worst, lambda * range) << text << " step " << t;
        }
        ASSERT_TRUE(direct.reset(field.steps - 1, -INFINITY, INFINITY).ok());
        direct.materialize(b.data());
        EXPECT_TRUE(bitEqual(a, b)) << text;
    }
}

// ----------------------------------------------------------------------------- bad input

TEST(DthtQuantized, RefusesBadTolerancesAndLossyPayloadCodecs) {
    test::TempDir dir;
    Field field;
    field.steps = 3;
    auto expectError = [&](BuildOptions o, const std::string& needle) {
        auto src = field.source();
        auto r = buildDtht(*src, dir.file("bad.dtht"), o);
        ASSERT_FALSE(r.ok()) << needle;
        EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().toString();
        EXPECT_EQ(r.status().message().find('\n'), std::string::npos);
        EXPECT_FALSE(std::filesystem::exists(dir.file("bad.dtht")));
    };
    expectError(quantized(0.01, io::Tolerance{1.0, true}), "must be below lambda x range");
    expectError(quantized(0.01, io::Tolerance{100.0, false}), "must be below lambda x range");
    BuildOptions lossless;
    lossless.tolerance = io::Tolerance{0.1, true};
    expectError(lossless, "needs a quantized store");
    BuildOptions zfp = quantized(0.01);
    zfp.codec = io::Codec::kZfp;
    expectError(zfp, "must be lossless");
    // The grammar refuses negative, zero and NaN tolerances with one line naming the flag.
    for (const char* text : {"-0.1", "0", "nan", "-1%"}) {
        auto t = io::parseTolerance(text);
        ASSERT_FALSE(t.ok()) << text;
        EXPECT_NE(t.status().message().find("--tolerance"), std::string::npos);
    }
}

TEST(DthtQuantized, AllNaNAndConstantSeriesBuild) {
    test::TempDir dir;
    const Dims3 d{9, 8, 7};
    auto nan = functionSource(d, 4, [&](int64_t, float* out) {
        std::fill(out, out + d.count(), NAN);
        return Status::Ok();
    });
    auto built = buildDtht(*nan, dir.file("nan.dtht"), quantized(0.01));
    ASSERT_TRUE(built.ok()) << built.status().toString();
    EXPECT_EQ(built->nonFinite, 4 * d.count());
    auto store = openStore(dir.file("nan.dtht"));
    ASSERT_TRUE(store);
    ActiveSet set(store);
    ASSERT_TRUE(set.reset(2, -INFINITY, INFINITY).ok());
    EXPECT_EQ(set.voxelCount(), 0);

    auto flat = functionSource(d, 4, [&](int64_t, float* out) {
        std::fill(out, out + d.count(), 2.5f);
        return Status::Ok();
    });
    built = buildDtht(*flat, dir.file("flat.dtht"), quantized(0.01));
    ASSERT_TRUE(built.ok()) << built.status().toString();
    store = openStore(dir.file("flat.dtht"));
    ActiveSet flatSet(store);
    ASSERT_TRUE(flatSet.reset(3, -INFINITY, INFINITY).ok());
    std::vector<float> a(static_cast<size_t>(d.count()));
    flatSet.materialize(a.data());
    for (float v : a) ASSERT_EQ(v, 2.5f);  // nothing to quantize: exact
}

TEST(DthtQuantized, CorruptAndTruncatedPayloadsNameTheLeaf) {
    test::TempDir dir;
    Field field;
    field.steps = 6;
    auto src = field.source();
    BuildOptions o = quantized(0.01);
    o.codec = io::Codec::kNone;  // codes lie in the file as written
    ASSERT_TRUE(buildDtht(*src, dir.file("q.dtht"), o).ok());
    auto store = openStore(dir.file("q.dtht"));
    ASSERT_TRUE(store);
    // The first non-empty forward arrow: damage one byte of its first leaf.
    int bin = -1;
    for (int k = 0; k < store->header().bins && bin < 0; ++k)
        if (store->entry(io::DthtSetKind::kForward, 2, k).bytes > 0) bin = k;
    ASSERT_GE(bin, 0);
    const io::DthtSetEntry e = store->entry(io::DthtSetKind::kForward, 2, bin);
    std::string bytes = test::readFile(dir.file("q.dtht"));
    bytes[static_cast<size_t>(e.offset)] ^= 0x5a;
    test::writeFile(dir.file("bad.dtht"), bytes);
    auto bad = openStore(dir.file("bad.dtht"));
    ASSERT_TRUE(bad);
    auto raw = bad->readSet(io::DthtSetKind::kForward, 2, bin);
    ASSERT_TRUE(raw.ok());
    Status s = bad->decodeSet(io::DthtSetKind::kForward, 2, bin, *raw, [](const io::DthtLeaf&) {});
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("brick"), std::string::npos) << s.toString();
    EXPECT_NE(s.message().find("forward arrow 2->3"), std::string::npos) << s.toString();
    ActiveSet set(bad);
    auto q = set.reset(3, -INFINITY, INFINITY);
    ASSERT_FALSE(q.ok());
    EXPECT_NE(q.status().message().find("brick"), std::string::npos);

    // Truncated: the set table no longer ends the file.
    test::writeFile(dir.file("short.dtht"), bytes.substr(0, bytes.size() / 2));
    auto shortStore = io::DthtReader::open(dir.file("short.dtht"));
    ASSERT_FALSE(shortStore.ok());
    EXPECT_NE(shortStore.status().message().find("truncated"), std::string::npos);
}

TEST(DthtQuantized, OlderVersionsReadAndUnknownOnesAreNamed) {
    test::TempDir dir;
    // A version-1 store is a version-2 store with float32 values (bytes 81 and 184.. zero): the
    // version-2 fixture of dtht_test.cpp (plume series, 16x16x12 x 6, blosc-zstd) relabelled.
    const std::string v2 = test::readFile(
        (test::sourceDir() / "tests/engine/dtht/fixtures/plume_v2_blosc_zstd.dtht").string());
    auto withVersion = [&](std::string b, uint32_t v) {
        std::memcpy(b.data() + 8, &v, 4);
        const uint64_t sum = io::checksum64(b.data(), 248);
        std::memcpy(b.data() + 248, &sum, 8);
        return b;
    };
    test::writeFile(dir.file("v1.dtht"), withVersion(v2, 1));
    auto v1 = openStore(dir.file("v1.dtht"));
    ASSERT_TRUE(v1);
    EXPECT_EQ(v1->header().version, 1u);
    EXPECT_EQ(v1->header().valueCoding, io::DthtValueCoding::kFloat32);
    ActiveSet set(v1);
    ASSERT_TRUE(set.reset(3, -INFINITY, INFINITY).ok());
    synth::PlumeSeriesParams p;
    p.dims = {16, 16, 12};
    p.steps = 6;
    std::vector<float> f(static_cast<size_t>(p.dims.count())), a(f.size());
    set.materialize(a.data());
    synth::plumeStep(p, 3, f.data());
    EXPECT_LE(check(f, a).worst, 0.01 * (v1->header().rangeMax - v1->header().rangeMin));

    // A version-3 store labelled 2 has the other directory layout: refused as corrupt, no crash.
    Field field;
    field.steps = 4;
    BuildOptions o;
    o.brick = 8;
    auto src = field.source();
    ASSERT_TRUE(buildDtht(*src, dir.file("v3.dtht"), o).ok());
    const std::string v3 = test::readFile(dir.file("v3.dtht"));
    test::writeFile(dir.file("v3as2.dtht"), withVersion(v3, 2));
    auto mislabelled = openStore(dir.file("v3as2.dtht"));
    ASSERT_TRUE(mislabelled);
    ActiveSet bad(mislabelled);
    const Status s = bad.reset(0, -INFINITY, INFINITY).status();
    EXPECT_EQ(s.code(), StatusCode::kCorrupt) << s.toString();

    test::writeFile(dir.file("v9.dtht"), withVersion(v3, 9));
    auto v9 = io::DthtReader::open(dir.file("v9.dtht"));
    ASSERT_FALSE(v9.ok());
    const std::string m = v9.status().message();
    EXPECT_NE(m.find("version 9"), std::string::npos) << m;
    EXPECT_NE(m.find("versions 1 to 3"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos);
}

TEST(DthtQuantized, HostileHeadersAreRefusedBeforeUse) {
    test::TempDir dir;
    Field field;
    field.steps = 3;
    auto src = field.source();
    ASSERT_TRUE(buildDtht(*src, dir.file("q.dtht"), quantized(0.01)).ok());
    const std::string bytes = test::readFile(dir.file("q.dtht"));
    auto patched = [&](size_t at, const void* v, size_t n) {
        std::string b = bytes;
        std::memcpy(b.data() + at, v, n);
        const uint64_t sum = io::checksum64(b.data(), 248);
        std::memcpy(b.data() + 248, &sum, 8);
        test::writeFile(dir.file("h.dtht"), b);
        auto r = io::DthtReader::open(dir.file("h.dtht"));
        EXPECT_FALSE(r.ok());
        return r.ok() ? std::string() : r.status().message();
    };
    for (double tol : {-1.0, 0.0, double(NAN), 1e-300}) {
        const std::string m = patched(184, &tol, 8);
        EXPECT_NE(m.find("h.dtht: header"), std::string::npos) << tol << ": " << m;
    }
    const uint8_t coding = 7;
    EXPECT_NE(patched(81, &coding, 1).find("unknown value coding"), std::string::npos);
    // Float32 values with a tolerance: the header contradicts itself.
    const uint8_t exact = 0;
    EXPECT_NE(patched(81, &exact, 1).find("tolerance without quantized"), std::string::npos);
}

// ----------------------------------------------------------------------------- real series

TEST(DthtQuantized, ViscousFingersHoldTheBound) {
    VS_REQUIRE_SHARED_DATA(data);
    const auto folder = data / "ttk_viscous_fingers_run01";
    if (!std::filesystem::exists(folder / "dataset.json")) GTEST_SKIP() << folder << " not found";
    // Every 4th step of the first 60 keeps the test fast while steps still change a lot.
    test::TempDir dir;
    {
        std::ofstream list(dir.file("list.txt"));
        std::vector<std::filesystem::path> files;
        for (const auto& e : std::filesystem::directory_iterator(folder))
            if (e.path().extension() == ".vti") files.push_back(e.path());
        std::sort(files.begin(), files.end());
        ASSERT_GE(files.size(), 60u);
        for (size_t i = 0; i < 60; i += 4) list << files[i].string() << "\n";
    }
    auto series = io::Series::open(dir.file("list.txt"));
    ASSERT_TRUE(series.ok()) << series.status().toString();
    auto reference = io::Series::open(dir.file("list.txt"));
    auto src = seriesSource(std::move(*series));
    BuildOptions o = quantized(0.01);
    o.bins = 100;
    o.brick = 32;
    auto built = buildDtht(*src, dir.file("vf.dtht"), o);
    ASSERT_TRUE(built.ok()) << built.status().toString();
    auto store = openStore(dir.file("vf.dtht"));
    const double bound = 0.01 * (built->rangeMax - built->rangeMin);
    ActiveSet gradual(store), direct(store);
    ASSERT_TRUE(gradual.reset(0, -INFINITY, INFINITY).ok());
    auto refSrc = seriesSource(std::move(*reference));
    std::vector<float> f(static_cast<size_t>(refSrc->dims().count())), a(f.size()), b(f.size());
    for (int64_t t = 0; t < refSrc->steps(); ++t) {
        ASSERT_TRUE(gradual.setTime(t).ok());
        ASSERT_TRUE(refSrc->read(t, f.data()).ok());
        gradual.materialize(a.data());
        const Check c = check(f, a);
        ASSERT_EQ(c.backgroundMismatch, 0);
        ASSERT_LE(c.worst, bound) << "step " << t;
        if (t % 5 == 4) {
            ASSERT_TRUE(direct.reset(t, -INFINITY, INFINITY).ok());
            direct.materialize(b.data());
            ASSERT_TRUE(bitEqual(a, b)) << "step " << t;
        }
    }
}

}  // namespace
}  // namespace vs::dtht
