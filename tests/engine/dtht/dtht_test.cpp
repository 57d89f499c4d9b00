// DTHT: store format, builder bound (no drift over hundreds of steps), queries against a
// from-scratch computation, edge cases, bad input, and prefetch through the BrickLoader.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "support/test_support.h"
#include "volstream/analysis/coherence.h"
#include "volstream/async/cache_pool.h"
#include "volstream/async/executor.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"
#include "volstream/io/volume_writer.h"
#include "volstream/synth/plume_series.h"

namespace vs::dtht {
namespace {

using io::DthtSetKind;

/// A smooth random field that drifts step by step, with a few voxels jumping: coherent but not
/// trivially so. Never all zeros.
struct DriftField {
    Dims3 dims;
    int64_t steps;
    uint32_t seed;
    double jumpRate = 0.02;

    void step(int64_t t, float* out) const {
        std::mt19937 rng(seed * 7919u + static_cast<uint32_t>(t));
        std::uniform_real_distribution<float> u(0.f, 1.f);
        for (int64_t z = 0; z < dims.z; ++z)
            for (int64_t y = 0; y < dims.y; ++y)
                for (int64_t x = 0; x < dims.x; ++x) {
                    const double s = std::sin(0.3 * x + 0.05 * t) * std::cos(0.2 * y - 0.03 * t) +
                                     0.5 * std::sin(0.25 * z + 0.07 * t + seed);
                    float v = static_cast<float>(10.0 + 4.0 * s);
                    if (u(rng) < jumpRate) v += 3.0f * u(rng);
                    out[(z * dims.y + y) * dims.x + x] = v;
                }
    }
    std::unique_ptr<StepSource> source() const {
        DriftField self = *this;
        return functionSource(dims, steps, [self](int64_t t, float* out) {
            self.step(t, out);
            return Status::Ok();
        });
    }
};

/// Represented fields of every step computed directly from the definition (the reference).
std::vector<std::vector<float>> referenceFields(StepSource& src, double lambda, double* lo,
                                                double* hi) {
    const size_t n = static_cast<size_t>(src.dims().count());
    std::vector<std::vector<float>> f(static_cast<size_t>(src.steps()), std::vector<float>(n));
    double mn = INFINITY, mx = -INFINITY;
    for (int64_t t = 0; t < src.steps(); ++t) {
        EXPECT_TRUE(src.read(t, f[static_cast<size_t>(t)].data()).ok());
        for (float v : f[static_cast<size_t>(t)])
            if (std::isfinite(v)) mn = std::min(mn, double(v)), mx = std::max(mx, double(v));
    }
    *lo = mn;
    *hi = mx;
    const double thr = lambda * (mx - mn);
    std::vector<std::vector<float>> c(f.size(), std::vector<float>(n));
    for (size_t v = 0; v < n; ++v) {
        float cv = NAN;
        for (size_t t = 0; t < f.size(); ++t) {
            const float fv = f[t][v];
            if (!std::isfinite(fv))
                cv = NAN;
            else if (std::isnan(cv) || std::abs(double(fv) - double(cv)) > thr)
                cv = fv;
            c[t][v] = cv;
        }
    }
    return c;
}

/// The expected active set: c_t where bin(c_t) is in [k0, k1), NaN elsewhere.
std::vector<float> expectedSet(const std::vector<float>& c, const io::DthtHeader& h, int k0,
                               int k1) {
    const analysis::EqualBins eb(h.rangeMin, h.rangeMax, h.bins);
    std::vector<float> out(c.size(), NAN);
    for (size_t i = 0; i < c.size(); ++i) {
        if (std::isnan(c[i])) continue;
        const int k = eb.binOf(c[i]);
        if (k >= k0 && k < k1) out[i] = c[i];
    }
    return out;
}

/// Number of voxels where a and b differ (NaN equals NaN); values compared bit-exactly.
int64_t mismatches(const std::vector<float>& a, const std::vector<float>& b) {
    int64_t n = 0;
    for (size_t i = 0; i < a.size(); ++i)
        if (!(std::isnan(a[i]) && std::isnan(b[i])) && a[i] != b[i]) ++n;
    return n;
}

std::shared_ptr<io::DthtReader> openStore(const std::string& path) {
    auto r = io::DthtReader::open(path);
    EXPECT_TRUE(r.ok()) << r.status().toString();
    return r.ok() ? *r : nullptr;
}

// ----------------------------------------------------------------------------- format

TEST(DthtFormat, BranchOnNeedOrderAndMasksRoundTrip) {
    for (Dims3 g : {Dims3{1, 1, 1}, Dims3{5, 3, 7}, Dims3{4, 4, 4}, Dims3{1, 9, 2}}) {
        std::vector<int64_t> order = io::bonBrickOrder(g);
        ASSERT_EQ(static_cast<int64_t>(order.size()), g.count());
        std::vector<int64_t> sorted = order;
        std::sort(sorted.begin(), sorted.end());
        for (int64_t i = 0; i < g.count(); ++i) EXPECT_EQ(sorted[static_cast<size_t>(i)], i);
        std::mt19937 rng(static_cast<uint32_t>(g.count()));
        for (int trial = 0; trial < 20; ++trial) {
            std::vector<bool> present(static_cast<size_t>(g.count()));
            std::vector<int64_t> expect;
            for (int64_t b : order) {
                present[static_cast<size_t>(b)] = rng() % 3 == 0 || g.count() == 1;
                if (present[static_cast<size_t>(b)]) expect.push_back(b);
            }
            if (expect.empty()) continue;
            const auto masks = io::bonEncodeMasks(g, present);
            auto decoded = io::bonDecodeMasks(g, masks);
            ASSERT_TRUE(decoded.ok()) << decoded.status().toString();
            EXPECT_EQ(*decoded, expect);
        }
    }
    const uint8_t zero = 0;
    EXPECT_FALSE(io::bonDecodeMasks({2, 2, 2}, std::span<const uint8_t>(&zero, 1)).ok());
}

TEST(DthtFormat, LossyCodecsAreRefused) {
    test::TempDir dir;
    io::DthtHeader h;
    h.dims = {8, 8, 8};
    h.brick = 8;
    h.bins = 2;
    h.steps = 1;
    h.rangeMax = 1;
    h.codec = io::Codec::kZfp;
    auto w = io::DthtWriter::create(dir.file("z.dtht"), h);
    ASSERT_FALSE(w.ok());
    EXPECT_NE(w.status().message().find("zfp"), std::string::npos) << w.status().message();
}

TEST(DthtFormat, LeafEncodingsRoundTripWithEveryCodecAndFrameSize) {
    test::TempDir dir;
    // 0: the writer's default (one frame a set here); 1 byte: a frame per leaf; 3000 bytes: a few
    // leaves a frame, cut at leaf boundaries.
    for (uint64_t frameTarget : {uint64_t(0), uint64_t(1), uint64_t(3000)})
        for (io::Codec codec : {io::Codec::kNone, io::Codec::kZstd, io::Codec::kLz4,
                                io::Codec::kBloscLz4, io::Codec::kBloscZstd}) {
            SCOPED_TRACE(std::string(io::codecName(codec)) + ", frame target " +
                         std::to_string(frameTarget));
            io::DthtHeader h;
            h.dims = {20, 17, 9};  // edge bricks of odd sizes
            h.brick = 16;
            h.bins = 3;
            h.steps = 1;
            h.rangeMin = 0;
            h.rangeMax = 1;
            h.codec = codec;
            h.listThreshold = 1.0 / 16;
            const std::string path = dir.file(std::string("leaf_") + io::codecName(codec) + "_" +
                                              std::to_string(frameTarget) + ".dtht");
            auto w = io::DthtWriter::create(path, h);
            ASSERT_TRUE(w.ok());
            if (frameTarget > 0) (*w)->setFrameTarget(frameTarget);
            std::mt19937 rng(5);
            // bin 0: sparse (list), bin 1: half full (bitmask), bin 2: full (dense), per brick.
            std::map<std::pair<int, int64_t>, std::pair<std::vector<uint32_t>, std::vector<float>>>
                want;
            for (int64_t b : io::bonBrickOrder(h.brickGrid())) {
                const uint32_t n = static_cast<uint32_t>(h.brickBox(b).count());
                for (int k = 0; k < 3; ++k) {
                    std::vector<uint32_t> idx;
                    std::vector<float> val;
                    for (uint32_t i = 0; i < n; ++i) {
                        const bool on = k == 2 || (k == 1 ? rng() % 2 == 0 : rng() % 50 == 0);
                        if (!on) continue;
                        idx.push_back(i);
                        val.push_back(0.25f + 0.001f * static_cast<float>(rng() % 1000));
                    }
                    ASSERT_TRUE((*w)->addLeaf(DthtSetKind::kActive, 0, k, b, idx, val).ok());
                    if (!idx.empty()) want[{k, b}] = {idx, val};
                }
            }
            ASSERT_TRUE((*w)->commit().ok());
            EXPECT_GT((*w)->leavesByEncoding[0], 0u);
            EXPECT_GT((*w)->leavesByEncoding[1], 0u);
            EXPECT_GT((*w)->leavesByEncoding[2], 0u);
            auto r = openStore(path);
            ASSERT_TRUE(r);
            size_t seen = 0;
            for (int k = 0; k < 3; ++k) {
                auto bytes = r->readSet(DthtSetKind::kActive, 0, k);
                ASSERT_TRUE(bytes.ok());
                ASSERT_TRUE(
                    r->decodeSet(DthtSetKind::kActive, 0, k, *bytes, [&](const io::DthtLeaf& l) {
                         auto it = want.find({k, l.brick});
                         ASSERT_NE(it, want.end());
                         EXPECT_EQ(l.index, it->second.first);
                         EXPECT_EQ(l.value, it->second.second);
                         ++seen;
                     }).ok());
            }
            EXPECT_EQ(seen, want.size());
            // Frames hold whole leaves: a frame per leaf at a 1-byte target, one a set by default.
            for (int k = 0; k < 3; ++k) {
                const io::DthtSetEntry& e = r->entry(DthtSetKind::kActive, 0, k);
                auto bytes = r->readSet(DthtSetKind::kActive, 0, k);
                ASSERT_TRUE(bytes.ok());
                uint32_t frames = 0;
                std::memcpy(&frames, bytes->data() + (e.bytes - e.dirBytes) + 8, 4);
                if (frameTarget == 1) {
                    EXPECT_EQ(frames, e.leaves);
                }
                if (frameTarget == 0) {
                    EXPECT_EQ(frames, 1u);
                }
                if (frameTarget == 3000 && k == 2) {
                    EXPECT_GT(frames, 1u);
                    EXPECT_LT(frames, e.leaves);
                }
            }
        }
}

TEST(DthtFormat, DamagedFramesAreRefusedNamingTheirBricks) {
    test::TempDir dir;
    io::DthtHeader h;
    h.dims = {32, 16, 8};
    h.brick = 8;  // 4 x 2 x 1 bricks
    h.bins = 1;
    h.steps = 1;
    h.rangeMax = 1;
    h.codec = io::Codec::kBloscZstd;
    const std::string path = dir.file("frames.dtht");
    {
        auto w = io::DthtWriter::create(path, h);
        ASSERT_TRUE(w.ok());
        (*w)->setFrameTarget(1);  // a frame per brick
        for (int64_t b : io::bonBrickOrder(h.brickGrid())) {
            std::vector<uint32_t> idx;
            std::vector<float> val;
            for (uint32_t i = 0; i < 512; i += 3) idx.push_back(i), val.push_back(0.5f);
            ASSERT_TRUE((*w)->addLeaf(DthtSetKind::kActive, 0, 0, b, idx, val).ok());
        }
        ASSERT_TRUE((*w)->commit().ok());
    }
    const std::string original = test::readFile(path);
    auto r = openStore(path);
    ASSERT_TRUE(r);
    const io::DthtSetEntry e = r->entry(DthtSetKind::kActive, 0, 0);
    ASSERT_EQ(e.leaves, 8u);
    auto bytes = r->readSet(DthtSetKind::kActive, 0, 0);
    ASSERT_TRUE(bytes.ok());
    const uint8_t* dir0 = bytes->data() + (e.bytes - e.dirBytes);
    uint32_t maskBytes = 0, stored0 = 0;
    std::memcpy(&maskBytes, dir0, 4);
    std::memcpy(&stored0, dir0 + 16 + maskBytes + 4, 4);  // frame 0's stored bytes
    const int64_t second = io::bonBrickOrder(h.brickGrid())[1];
    int applied = 0;
    auto decode = [&](std::vector<uint8_t> b) {
        applied = 0;
        return r->decodeSet(DthtSetKind::kActive, 0, 0, b, [&](const io::DthtLeaf&) { ++applied; });
    };
    {  // a byte of frame 1: frame 0's leaf was handed out, frame 1's brick is named
        std::vector<uint8_t> b = *bytes;
        b[stored0 + 2] ^= 0x40;
        const Status s = decode(b);
        EXPECT_EQ(s.code(), StatusCode::kCorrupt);
        EXPECT_NE(s.message().find("frame 1"), std::string::npos) << s.message();
        EXPECT_NE(s.message().find("brick " + std::to_string(second)), std::string::npos)
            << s.message();
        EXPECT_NE(s.message().find("checksum"), std::string::npos) << s.message();
        EXPECT_EQ(applied, 1);
    }
    {  // the set shortened: the read disagrees with the table
        std::vector<uint8_t> b(bytes->begin(), bytes->end() - 1);
        EXPECT_EQ(decode(b).code(), StatusCode::kCorrupt);
        EXPECT_EQ(applied, 0);
    }
    EXPECT_TRUE(decode(*bytes).ok());
    EXPECT_EQ(applied, 8);
}

TEST(DthtFormat, Version2StoresStillReadAndMatchTheirVersion3Rebuild) {
    // Fixtures written by the version-2 writer (commit 007df44) from the plume series below:
    //   volstream generate plumes -o P --dims 16,16,12 --steps 6
    //   volstream dtht build P -o plume_v2_CODEC.dtht --brick 8 --bins 12 --keyframes 4
    //                        --codec blosc-zstd | quantize
    // The same build now writes version 3 (frames); both must give every step bit for bit.
    synth::PlumeSeriesParams p;
    p.dims = {16, 16, 12};
    p.steps = 6;
    for (const bool quantize : {false, true}) {
        SCOPED_TRACE(quantize ? "quantize" : "blosc-zstd");
        const std::filesystem::path fixture =
            test::sourceDir() / "tests/engine/dtht/fixtures" /
            (quantize ? "plume_v2_quantize.dtht" : "plume_v2_blosc_zstd.dtht");
        auto old = openStore(fixture.string());
        ASSERT_TRUE(old);
        EXPECT_EQ(old->header().version, 2u);
        test::TempDir dir;
        auto src = functionSource(p.dims, p.steps, [&](int64_t t, float* out) {
            synth::plumeStep(p, static_cast<int>(t), out);
            return Status::Ok();
        });
        BuildOptions opt;
        opt.bins = 12;
        opt.brick = 8;
        opt.keyframeInterval = 4;
        opt.codec = io::Codec::kBloscZstd;
        opt.quantize = quantize;
        ASSERT_TRUE(buildDtht(*src, dir.file("v3.dtht"), opt).ok());
        auto now = openStore(dir.file("v3.dtht"));
        ASSERT_TRUE(now);
        EXPECT_EQ(now->header().version, io::kDthtVersion);
        EXPECT_EQ(now->header().rangeMin, old->header().rangeMin);
        EXPECT_EQ(now->header().rangeMax, old->header().rangeMax);
        EXPECT_LT(now->fileBytes(), old->fileBytes());
        ActiveSet a(old), b(now);
        ASSERT_TRUE(a.setRange(-INFINITY, INFINITY).ok());
        ASSERT_TRUE(b.setRange(-INFINITY, INFINITY).ok());
        std::vector<float> fa(static_cast<size_t>(p.dims.count())), fb(fa.size());
        for (int64_t t = 0; t < p.steps; ++t) {
            ASSERT_TRUE(a.setTime(t).ok());
            ASSERT_TRUE(b.setTime(t).ok());
            a.materialize(fa.data());
            b.materialize(fb.data());
            EXPECT_EQ(mismatches(fa, fb), 0) << "step " << t;
        }
    }
}

// ----------------------------------------------------------------------------- builder

TEST(DthtBuild, BoundHoldsForEveryVoxelOverThreeHundredStepsFromNrrdFiles) {
    test::TempDir dir;
    synth::PlumeSeriesParams p;
    p.dims = {20, 16, 12};
    p.steps = 300;
    p.plumes = 3;
    std::filesystem::create_directory(dir.path() / "series");
    std::vector<float> step(static_cast<size_t>(p.dims.count()));
    for (int t = 0; t < p.steps; ++t) {
        synth::plumeStep(p, t, step.data());
        char name[64];
        std::snprintf(name, sizeof name, "series/step_%03d.nrrd", t);
        ASSERT_TRUE(io::writeNrrd(dir.file(name), p.dims, step.data()).ok());
    }
    auto series = io::Series::open(dir.file("series"));
    ASSERT_TRUE(series.ok()) << series.status().toString();
    ASSERT_EQ(series->steps(), 300);
    auto src = seriesSource(*series);
    BuildOptions opt;
    opt.lambda = 0.01;
    opt.bins = 32;
    opt.brick = 8;
    opt.keyframeInterval = 50;
    const std::string store = dir.file("plume.dtht");
    auto sum = buildDtht(*src, store, opt);
    ASSERT_TRUE(sum.ok()) << sum.status().toString();
    EXPECT_GT(sum->arrowVoxels, 0u);
    EXPECT_EQ(sum->rawBytes, 300u * 20 * 16 * 12 * 4);

    auto r = openStore(store);
    ASSERT_TRUE(r);
    const double bound = opt.lambda * (r->header().rangeMax - r->header().rangeMin);
    ActiveSet set(r);
    ASSERT_TRUE(set.setRange(-1e30, 1e30).ok());
    std::vector<float> c(step.size());
    double worst = 0;
    for (int t = 0; t < p.steps; ++t) {
        if (t > 0) {
            ASSERT_TRUE(set.setTime(t).ok());
        }
        ASSERT_EQ(set.voxelCount(), p.dims.count()) << "step " << t;
        set.materialize(c.data());
        synth::plumeStep(p, t, step.data());
        for (size_t i = 0; i < c.size(); ++i) {
            const double err = std::abs(double(c[i]) - double(step[i]));
            worst = std::max(worst, err);
            ASSERT_LE(err, bound) << "step " << t << " voxel " << i;
        }
    }
    EXPECT_GT(worst, 0.0);  // λ > 0 did drop some changes
}

/// Builds `path` as a multi-file store of parts starting at `starts` (what a distributed build
/// does on several ranks, here one part after another): the global range from every part's
/// scan, each part under its name, then the index.
Status buildInParts(StepSource& src, const std::string& path, const BuildOptions& opt,
                    const std::vector<int64_t>& starts, uint64_t buildId) {
    const int64_t steps = src.steps();
    StepRange all;
    for (size_t i = 0; i < starts.size(); ++i) {
        const int64_t end = i + 1 < starts.size() ? starts[i + 1] : steps;
        VS_ASSIGN_OR_RETURN(StepRange r, scanSteps(src, starts[i], end, false, {}));
        all.lo = std::min(all.lo, r.lo);
        all.hi = std::max(all.hi, r.hi);
        all.nonFinite += r.nonFinite;
    }
    std::filesystem::create_directories(std::filesystem::path(path + ".d"));
    io::DthtHeader h;
    std::vector<std::vector<io::DthtSetEntry>> tables;
    for (size_t i = 0; i < starts.size(); ++i) {
        const int64_t end = i + 1 < starts.size() ? starts[i + 1] : steps;
        PartSpec spec;
        spec.index = static_cast<uint32_t>(i);
        spec.firstStep = starts[i];
        spec.steps = end - starts[i];
        spec.rangeMin = all.lo;
        spec.rangeMax = all.hi;
        spec.nonFinite = all.nonFinite;
        spec.buildId = buildId;
        const std::string name = io::dthtPartName(path, spec.index, buildId);
        const std::string partPath = (std::filesystem::path(path).parent_path() / name).string();
        VS_ASSIGN_OR_RETURN(PartBuildResult part, buildDthtPart(src, partPath, opt, spec));
        if (i == 0) h = part.header;
        h.parts.push_back({spec.firstStep, spec.steps, part.fileBytes, buildId, name});
        tables.push_back(std::move(part.table));
    }
    return io::writeDthtIndex(path, h, tables);
}

TEST(DthtParts, PartsMakeOneStoreWhoseQueriesKeepTheBoundAcrossEverySeam) {
    synth::PlumeSeriesParams p;
    p.dims = {20, 16, 12};
    p.steps = 30;
    p.plumes = 3;
    auto src = functionSource(p.dims, p.steps, [&](int64_t t, float* out) {
        synth::plumeStep(p, static_cast<int>(t), out);
        return Status::Ok();
    });
    for (const bool quantize : {false, true}) {
        SCOPED_TRACE(quantize ? "quantize" : "float32");
        test::TempDir dir;
        BuildOptions opt;
        opt.bins = 16;
        opt.brick = 8;
        opt.keyframeInterval = 12;  // keyframes 0, 12, 24 besides the parts' first steps
        opt.codec = io::Codec::kBloscZstd;
        opt.quantize = quantize;
        const std::string path = dir.file("parts.dtht");
        const std::vector<int64_t> starts{0, 7, 19};
        ASSERT_TRUE(buildInParts(*src, path, opt, starts, 0x1234abcdull).ok());
        ASSERT_TRUE(buildDtht(*src, dir.file("one.dtht"), opt).ok());
        auto r = openStore(path);
        ASSERT_TRUE(r);
        auto one = openStore(dir.file("one.dtht"));
        ASSERT_TRUE(one);
        ASSERT_EQ(r->header().parts.size(), 3u);
        EXPECT_EQ(r->header().rangeMin, one->header().rangeMin);
        EXPECT_EQ(r->header().rangeMax, one->header().rangeMax);
        for (int64_t t : {0, 7, 12, 19, 24}) EXPECT_TRUE(r->header().isKeyframe(t)) << t;
        EXPECT_FALSE(r->header().isKeyframe(8));
        EXPECT_EQ(r->header().keyframeAtOrBefore(11), 7);
        EXPECT_EQ(r->header().keyframeAtOrBefore(23), 19);
        const double bound = opt.lambda * (r->header().rangeMax - r->header().rangeMin);
        std::vector<float> f(static_cast<size_t>(p.dims.count())), c(f.size()), d(f.size()),
            c1(f.size());
        ActiveSet forward(r), single(one);
        ASSERT_TRUE(forward.setRange(-INFINITY, INFINITY).ok());
        ASSERT_TRUE(single.setRange(-INFINITY, INFINITY).ok());
        int64_t differs = 0;
        auto checkStep = [&](ActiveSet& set, int64_t t) {
            set.materialize(c.data());
            synth::plumeStep(p, static_cast<int>(t), f.data());
            for (size_t i = 0; i < f.size(); ++i)
                ASSERT_LE(std::abs(double(c[i]) - double(f[i])), bound)
                    << "step " << t << " voxel " << i;
            // Loading the step directly gives the same field as stepping to it.
            ActiveSet direct(r);
            ASSERT_TRUE(direct.reset(t, -INFINITY, INFINITY).ok());
            direct.materialize(d.data());
            ASSERT_EQ(mismatches(c, d), 0) << "step " << t;
        };
        for (int64_t t = 0; t < p.steps; ++t) {  // forward over both seams
            ASSERT_TRUE(forward.setTime(t).ok()) << t;
            checkStep(forward, t);
            ASSERT_TRUE(single.setTime(t).ok());
            single.materialize(c1.data());
            forward.materialize(c.data());
            differs += mismatches(c, c1);
        }
        for (int64_t t = p.steps - 1; t >= 0; --t) {  // and back
            ASSERT_TRUE(forward.setTime(t).ok()) << t;
            checkStep(forward, t);
        }
        // The field restarts at each part: it is not the single-process store's.
        EXPECT_GT(differs, 0);
        EXPECT_EQ(r->fileBytes(),
                  std::filesystem::file_size(path) + r->header().parts[0].fileBytes +
                      r->header().parts[1].fileBytes + r->header().parts[2].fileBytes);
    }
}

TEST(DthtParts, AMissingTruncatedOrForeignPartIsNamed) {
    synth::PlumeSeriesParams p;
    p.dims = {16, 16, 8};
    p.steps = 8;
    auto src = functionSource(p.dims, p.steps, [&](int64_t t, float* out) {
        synth::plumeStep(p, static_cast<int>(t), out);
        return Status::Ok();
    });
    test::TempDir dir;
    BuildOptions opt;
    opt.brick = 8;
    opt.bins = 8;
    const std::string path = dir.file("s.dtht");
    ASSERT_TRUE(buildInParts(*src, path, opt, {0, 4}, 7).ok());
    ASSERT_TRUE(openStore(path));
    const std::string part1 = dir.file(io::dthtPartName(path, 1, 7));
    const std::string bytes = test::readFile(part1);
    auto openError = [&] {
        auto o = io::DthtReader::open(path);
        EXPECT_FALSE(o.ok());
        return o.ok() ? std::string() : o.status().message();
    };
    // Missing.
    std::filesystem::remove(part1);
    std::string m = openError();
    EXPECT_NE(m.find("part 1"), std::string::npos) << m;
    // Truncated.
    test::writeFile(part1, bytes.substr(0, bytes.size() - 10));
    m = openError();
    EXPECT_NE(m.find("part 1"), std::string::npos) << m;
    EXPECT_NE(m.find("truncated"), std::string::npos) << m;
    // Another build's part under this name (a rerun that failed before its index).
    {
        test::TempDir other;
        const std::string otherPath = other.file("s.dtht");
        ASSERT_TRUE(buildInParts(*src, otherPath, opt, {0, 4}, 8).ok());
        std::string foreign = test::readFile(other.file(io::dthtPartName(otherPath, 1, 8)));
        foreign.resize(bytes.size());  // the size the index expects
        test::writeFile(part1, foreign);
    }
    m = openError();
    EXPECT_NE(m.find("another build"), std::string::npos) << m;
    // A set of step 5 claimed by part 0: the index writer refuses it.
    test::writeFile(part1, bytes);
    auto good = openStore(path);
    ASSERT_TRUE(good);
    std::vector<std::vector<io::DthtSetEntry>> tables(2);
    const size_t entries = size_t(3 * p.steps * opt.bins);
    tables[0].assign(entries, io::DthtSetEntry{});
    tables[1].assign(entries, io::DthtSetEntry{});
    tables[0][size_t(5 * opt.bins)] = good->entry(io::DthtSetKind::kActive, 4, 0);
    tables[0][size_t(5 * opt.bins)].bytes =
        std::max<uint64_t>(1, tables[0][size_t(5 * opt.bins)].bytes);
    const Status s = io::writeDthtIndex(dir.file("bad.dtht"), good->header(), tables);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.toString();
    EXPECT_NE(s.message().find("step 5"), std::string::npos) << s.message();
    EXPECT_FALSE(std::filesystem::exists(dir.file("bad.dtht")));
}

TEST(DthtBuild, LambdaZeroIsExactAndArrowsHoldOnlyChangedVoxels) {
    test::TempDir dir;
    DriftField field{{13, 11, 9}, 12, 3};
    auto src = field.source();
    BuildOptions opt;
    opt.lambda = 0;
    opt.bins = 10;
    opt.brick = 8;
    auto sum = buildDtht(*src, dir.file("l0.dtht"), opt);
    ASSERT_TRUE(sum.ok()) << sum.status().toString();
    auto r = openStore(dir.file("l0.dtht"));
    ActiveSet set(r);
    ASSERT_TRUE(set.setRange(-INFINITY, INFINITY).ok());
    std::vector<float> f(static_cast<size_t>(field.dims.count())), c(f.size()), prev(f.size());
    uint64_t changed = 0;
    for (int64_t t = 0; t < field.steps; ++t) {
        ASSERT_TRUE(set.setTime(t).ok());
        set.materialize(c.data());
        field.step(t, f.data());
        EXPECT_EQ(mismatches(c, f), 0) << "step " << t;
        if (t > 0)
            for (size_t i = 0; i < f.size(); ++i) changed += f[i] != prev[i];
        prev = f;
    }
    // Each changed voxel appears once in a forward and once in a reverse arrow.
    EXPECT_EQ(sum->arrowVoxels, 2 * changed);
}

TEST(DthtBuild, ConstantSeriesHasNoArrows) {
    test::TempDir dir;
    auto src = functionSource({9, 9, 9}, 20, [](int64_t, float* out) {
        std::fill(out, out + 729, 3.5f);
        return Status::Ok();
    });
    BuildOptions opt;
    opt.brick = 8;
    auto sum = buildDtht(*src, dir.file("c.dtht"), opt);
    ASSERT_TRUE(sum.ok()) << sum.status().toString();
    EXPECT_EQ(sum->arrowVoxels, 0u);
    EXPECT_EQ(sum->differentialBytes(), 0u);
    auto r = openStore(dir.file("c.dtht"));
    ActiveSet set(r);
    ASSERT_TRUE(set.setRange(3.5, 3.5).ok());
    EXPECT_EQ(set.voxelCount(), 729);
    auto q = set.setTime(19);
    ASSERT_TRUE(q.ok());
    EXPECT_EQ(q->bytesRead, 0u);
    EXPECT_EQ(set.voxelCount(), 729);
    ASSERT_TRUE(set.setRange(4, 5).ok());
    EXPECT_EQ(set.voxelCount(), 0);
}

TEST(DthtBuild, EveryVoxelChangingEveryStepAndASingleStep) {
    test::TempDir dir;
    const Dims3 d{10, 9, 17};
    auto src = functionSource(d, 6, [d](int64_t t, float* out) {
        for (int64_t i = 0; i < d.count(); ++i)
            out[i] = static_cast<float>((i * 7 + t * 13) % 50) + (t % 2) * 0.5f;
        return Status::Ok();
    });
    BuildOptions opt;
    opt.lambda = 0.003;
    opt.bins = 7;
    opt.brick = 8;
    auto sum = buildDtht(*src, dir.file("all.dtht"), opt);
    ASSERT_TRUE(sum.ok());
    EXPECT_EQ(sum->arrowVoxels, static_cast<uint64_t>(2 * 5 * d.count()));
    double lo, hi;
    auto c = referenceFields(*src, opt.lambda, &lo, &hi);
    auto r = openStore(dir.file("all.dtht"));
    ActiveSet set(r);
    ASSERT_TRUE(set.setRange(10, 30).ok());
    const auto [k0, k1] = set.binsFor(10, 30);
    std::vector<float> got(static_cast<size_t>(d.count()));
    for (int64_t t : {1, 2, 5, 4, 0}) {
        ASSERT_TRUE(set.setTime(t).ok());
        set.materialize(got.data());
        EXPECT_EQ(mismatches(got, expectedSet(c[static_cast<size_t>(t)], r->header(), k0, k1)), 0);
    }

    auto one = functionSource(d, 1, [d](int64_t, float* out) {
        for (int64_t i = 0; i < d.count(); ++i) out[i] = static_cast<float>(i % 11);
        return Status::Ok();
    });
    auto s1 = buildDtht(*one, dir.file("one.dtht"), opt);
    ASSERT_TRUE(s1.ok());
    auto r1 = openStore(dir.file("one.dtht"));
    ActiveSet a1(r1);
    ASSERT_TRUE(a1.setRange(0, 10).ok());
    EXPECT_EQ(a1.voxelCount(), d.count());
    EXPECT_FALSE(a1.setTime(1).ok());
}

// ----------------------------------------------------------------------------- queries

TEST(DthtQuery, RandomSequencesMatchFromScratch) {
    test::TempDir dir;
    DriftField field{{21, 18, 13}, 40, 11};
    auto src = field.source();
    for (int64_t keyframes : {int64_t(0), int64_t(7), int64_t(1)}) {
        BuildOptions opt;
        opt.lambda = 0.01;
        opt.bins = 16;
        opt.brick = 8;
        opt.keyframeInterval = keyframes;
        opt.codec = keyframes == 7 ? io::Codec::kZstd : io::Codec::kNone;
        const std::string path = dir.file("q" + std::to_string(keyframes) + ".dtht");
        ASSERT_TRUE(buildDtht(*src, path, opt).ok());
        double lo, hi;
        auto c = referenceFields(*src, opt.lambda, &lo, &hi);
        auto r = openStore(path);
        ActiveSet set(r);
        std::mt19937 rng(static_cast<uint32_t>(100 + keyframes));
        std::vector<float> got(static_cast<size_t>(field.dims.count())), before(got.size());
        double qlo = lo, qhi = lo;  // starts empty-ish: a single value
        ASSERT_TRUE(set.setRange(qlo, qhi).ok());
        for (int op = 0; op < 150; ++op) {
            set.materialize(before.data());
            const int kind = static_cast<int>(rng() % 10);
            Result<QueryStats> q = QueryStats{};
            if (kind < 5) {
                const int64_t t =
                    std::clamp<int64_t>(set.time() + (rng() % 2 ? 1 : -1), 0, field.steps - 1);
                q = set.setTime(t);
            } else if (kind < 7) {
                q = set.setTime(static_cast<int64_t>(rng() % static_cast<uint32_t>(field.steps)));
            } else if (kind < 9) {
                const double a = lo + (hi - lo) * (rng() % 1000) / 1000.0 - 1.0;
                const double b = a + (hi - lo) * (rng() % 700) / 1000.0;
                qlo = a;
                qhi = rng() % 8 == 0 ? a - 1 : b;  // sometimes an empty range
                q = set.setRange(qlo, qhi);
            } else {
                q = set.reload(set.time());
            }
            ASSERT_TRUE(q.ok()) << q.status().toString();
            set.materialize(got.data());
            const auto [k0, k1] = set.binsFor(qlo, qhi);
            const auto want = expectedSet(c[static_cast<size_t>(set.time())], r->header(), k0, k1);
            ASSERT_EQ(mismatches(got, want), 0)
                << "op " << op << " kind " << q->kind << " t " << set.time();
            int64_t count = 0;
            for (float v : want) count += !std::isnan(v);
            ASSERT_EQ(set.voxelCount(), count);
            // Every brick whose contents differ from before the call is reported as changed.
            const auto& changed = set.changedBricks();
            for (int64_t b = 0; b < r->header().brickCount(); ++b) {
                const Box3 box = r->header().brickBox(b);
                bool differs = false;
                for (int64_t z = box.lo.z; z < box.hi.z && !differs; ++z)
                    for (int64_t y = box.lo.y; y < box.hi.y && !differs; ++y)
                        for (int64_t x = box.lo.x; x < box.hi.x; ++x) {
                            const size_t i =
                                static_cast<size_t>((z * field.dims.y + y) * field.dims.x + x);
                            if (!(std::isnan(got[i]) && std::isnan(before[i])) &&
                                got[i] != before[i]) {
                                differs = true;
                                break;
                            }
                        }
                if (differs) {
                    ASSERT_TRUE(std::binary_search(changed.begin(), changed.end(), b))
                        << "brick " << b;
                }
            }
        }
    }
}

/// Voxels a query moving the active set from `a` to `b` counts as added and removed when it goes
/// through one arrow: a voxel whose value changes counts in both.
std::pair<int64_t, int64_t> arrowDelta(const std::vector<float>& a, const std::vector<float>& b) {
    int64_t added = 0, removed = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        const bool same = !std::isnan(a[i]) && !std::isnan(b[i]) && a[i] == b[i];
        removed += !std::isnan(a[i]) && !same;
        added += !std::isnan(b[i]) && !same;
    }
    return {added, removed};
}

int64_t presentCount(const std::vector<float>& a) {
    int64_t n = 0;
    for (float v : a) n += !std::isnan(v);
    return n;
}

TEST(DthtQuery, BinRecordsFollowRandomQueriesAndStatsCountWhatMoved) {
    // Hundreds of random queries, weighted towards range changes that drop bins at either end
    // (the path the bricks' bin records serve), each checked against the from-scratch field, the
    // record against the voxels, and every count against one computed from the reference
    // fields alone.
    test::TempDir dir;
    DriftField field{{19, 17, 11}, 24, 5, 0.05};
    auto src = field.source();
    BuildOptions opt;
    opt.lambda = 0.01;
    opt.bins = 12;
    opt.brick = 8;
    opt.keyframeInterval = 5;
    const std::string path = dir.file("rec.dtht");
    ASSERT_TRUE(buildDtht(*src, path, opt).ok());
    double lo, hi;
    const auto c = referenceFields(*src, opt.lambda, &lo, &hi);
    auto r = openStore(path);
    const io::DthtHeader& h = r->header();
    const int bins = h.bins;
    auto centre = [&](int k) { return h.rangeMin + (k + 0.5) * (h.rangeMax - h.rangeMin) / bins; };
    auto fieldAt = [&](int64_t t, int k0, int k1) {
        return expectedSet(c[static_cast<size_t>(t)], h, k0, k1);
    };
    // Bytes and sets a query reads to bring bins [k0, k1) in at step t from the keyframe.
    auto rollCost = [&](int64_t t, int k0, int k1, uint64_t* bytes, int64_t* sets) {
        const int64_t kf = h.keyframeAtOrBefore(t);
        auto add = [&](DthtSetKind kind, int64_t s, int k) {
            const uint64_t b = r->entry(kind, s, k).bytes;
            *bytes += b;
            *sets += b > 0;
        };
        for (int k = k0; k < k1; ++k) {
            add(DthtSetKind::kActive, kf, k);
            for (int64_t s = kf; s < t; ++s) {
                add(DthtSetKind::kForward, s, k);
                add(DthtSetKind::kReverse, s, k);
            }
        }
    };

    ActiveSet set(r);
    std::mt19937 rng(2024);
    std::vector<float> got(static_cast<size_t>(field.dims.count()));
    std::vector<float> before = fieldAt(0, 0, 0);
    ASSERT_TRUE(set.reset(0, 1, 0).ok());
    int drops = 0, wholeBrickDrops = 0;
    for (int op = 0; op < 320; ++op) {
        const int64_t t0 = set.time();
        const int k0 = set.binFirst(), k1 = set.binLast();
        const int pick = static_cast<int>(rng() % 20);
        int64_t t = t0;
        int n0 = k0, n1 = k1;
        Result<QueryStats> q = QueryStats{};
        enum { kTime, kRange, kLoad } what;
        if (pick < 5) {
            what = kTime;
            t = std::clamp<int64_t>(t0 + (rng() % 2 ? 1 : -1), 0, field.steps - 1);
        } else if (pick < 7) {
            what = kTime;
            t = static_cast<int64_t>(rng() % static_cast<uint32_t>(field.steps));
        } else if (pick < 17) {
            what = kRange;
            const int mode = static_cast<int>(rng() % 4);
            if (mode == 0 && k0 < k1) {  // narrow at the bottom by 1-3 bins
                n0 = std::min(k1, k0 + 1 + static_cast<int>(rng() % 3));
            } else if (mode == 1 && k0 < k1) {  // narrow at the top
                n1 = std::max(k0, k1 - 1 - static_cast<int>(rng() % 3));
            } else if (mode == 2) {  // everything
                n0 = 0, n1 = bins;
            } else {  // a random window, sometimes empty
                n0 = static_cast<int>(rng() % static_cast<uint32_t>(bins));
                n1 = rng() % 10 == 0
                         ? n0
                         : n0 + 1 + static_cast<int>(rng() % static_cast<uint32_t>(bins - n0));
            }
            if (n0 >= n1) n0 = n1 = 0;
        } else {
            what = kLoad;
            t = static_cast<int64_t>(rng() % static_cast<uint32_t>(field.steps));
            n0 = static_cast<int>(rng() % static_cast<uint32_t>(bins));
            n1 = std::min(bins, n0 + 1 + static_cast<int>(rng() % 6));
        }
        // Bricks wholly inside the bins about to leave (freed without a scan).
        if (what == kRange && n0 < n1 && k0 < k1 && (n0 > k0 || n1 < k1)) {
            ++drops;
            for (int64_t b : set.bricks()) {
                bool all = true;
                for (const BrickBinCount& bc : set.brick(b)->bins)
                    all = all && (bc.bin < n0 || bc.bin >= n1);
                wholeBrickDrops += all;
            }
        }
        if (what == kTime) {
            q = set.setTime(t);
        } else if (what == kRange) {
            q = n0 < n1 ? set.setRange(centre(n0), centre(n1 - 1)) : set.setRange(1, 0);
        } else {
            q = set.reset(t, centre(n0), centre(n1 - 1));
        }
        ASSERT_TRUE(q.ok()) << q.status().toString();
        ASSERT_EQ(set.time(), t);
        ASSERT_EQ(set.binFirst(), n0);
        ASSERT_EQ(set.binLast(), n1);
        set.materialize(got.data());
        const std::vector<float> want = fieldAt(t, n0, n1);
        ASSERT_EQ(mismatches(got, want), 0) << "op " << op << " kind " << q->kind;
        ASSERT_EQ(set.voxelCount(), presentCount(want));
        const Status record = set.checkBinRecord();
        ASSERT_TRUE(record.ok()) << "op " << op << ": " << record.toString();
        uint64_t recordBytes = 0, valueBytes = 0;
        for (int64_t b : set.bricks()) {
            recordBytes += set.brick(b)->bins.capacity() * sizeof(BrickBinCount);
            valueBytes += set.brick(b)->value.capacity() * sizeof(float);
        }
        ASSERT_GE(set.heldBytes(), recordBytes + valueBytes);

        // The counts, from the reference fields alone.
        int64_t added = 0, removed = 0;
        uint64_t bytes = 0;
        int64_t sets = 0;
        if (what == kRange) {
            const auto [a, d] = arrowDelta(before, want);
            added = a, removed = d;
            // Entering bins come from the stored active sets at a keyframe, else rolled.
            std::vector<std::pair<int, int>> entering;
            if (n0 < n1) {
                if (k0 >= k1 || n1 <= k0 || n0 >= k1) {
                    entering.push_back({n0, n1});
                } else {
                    if (n0 < k0) entering.push_back({n0, k0});
                    if (n1 > k1) entering.push_back({k1, n1});
                }
            }
            for (const auto& [e0, e1] : entering) rollCost(t, e0, e1, &bytes, &sets);
            // Exactly the bricks whose voxels differ are reported, and counted.
            std::vector<int64_t> differing;
            for (int64_t b = 0; b < h.brickCount(); ++b) {
                const Box3 box = h.brickBox(b);
                bool differs = false;
                for (int64_t z = box.lo.z; z < box.hi.z; ++z)
                    for (int64_t y = box.lo.y; y < box.hi.y; ++y)
                        for (int64_t x = box.lo.x; x < box.hi.x; ++x) {
                            const size_t i =
                                static_cast<size_t>((z * field.dims.y + y) * field.dims.x + x);
                            differs = differs || std::isnan(before[i]) != std::isnan(want[i]);
                        }
                if (differs) differing.push_back(b);
            }
            ASSERT_EQ(set.changedBricks(), differing) << "op " << op;
            ASSERT_EQ(q->bricksTouched, static_cast<int64_t>(differing.size()));
        } else if (what == kTime && (t == t0 || k0 >= k1)) {
            // Nothing to do or nothing active: nothing read, no voxel moves.
        } else {
            // A time change steps from the current step when that is one step or fewer steps
            // than the keyframe's; otherwise it (and every reset) loads the keyframe and rolls.
            const int64_t kf = h.keyframeAtOrBefore(t);
            const bool stepping = what == kTime && (std::abs(t - t0) == 1 ||
                                                    (t != kf && std::abs(t - t0) < (t - kf) + 1));
            const int64_t from = stepping ? t0 : kf;
            std::vector<float> at = stepping ? before : fieldAt(kf, n0, n1);
            if (stepping) {
                for (int64_t s = t0; s != t; s += t > t0 ? 1 : -1) {
                    const int64_t arrow = std::min(s, s + (t > t0 ? 1 : -1));
                    for (int k = n0; k < n1; ++k)
                        for (DthtSetKind kind : {DthtSetKind::kForward, DthtSetKind::kReverse}) {
                            const uint64_t b = r->entry(kind, arrow, k).bytes;
                            bytes += b;
                            sets += b > 0;
                        }
                }
            } else {
                removed = presentCount(before);
                added = presentCount(at);
                rollCost(t, n0, n1, &bytes, &sets);
            }
            const int way = t > from ? 1 : -1;
            for (int64_t s = from; s != t; s += way) {
                const std::vector<float> next = fieldAt(s + way, n0, n1);
                const auto [a, d] = arrowDelta(at, next);
                added += a, removed += d;
                at = next;
            }
        }
        ASSERT_EQ(q->added, added) << "op " << op << " kind " << q->kind;
        ASSERT_EQ(q->removed, removed) << "op " << op << " kind " << q->kind;
        ASSERT_EQ(q->bytesRead, bytes) << "op " << op << " kind " << q->kind;
        ASSERT_EQ(q->setsRead, sets) << "op " << op << " kind " << q->kind;
        before = want;
    }
    // The sequence did exercise both kinds of drop.
    EXPECT_GT(drops, 40);
    EXPECT_GT(wholeBrickDrops, 10);
}

TEST(DthtQuery, GradualStepReadsOnlyTheArrowsOfActiveBins) {
    test::TempDir dir;
    DriftField field{{16, 16, 16}, 10, 4};
    auto src = field.source();
    BuildOptions opt;
    opt.bins = 20;
    opt.brick = 8;
    opt.keyframeInterval = 1;
    ASSERT_TRUE(buildDtht(*src, dir.file("g.dtht"), opt).ok());
    auto r = openStore(dir.file("g.dtht"));
    ActiveSet set(r);
    ASSERT_TRUE(set.setRange(9, 11).ok());
    ASSERT_TRUE(set.setTime(3).ok());
    auto q = set.setTime(4);
    ASSERT_TRUE(q.ok());
    EXPECT_EQ(q->kind, "gradual");
    uint64_t expect = 0;
    for (int k = set.binFirst(); k < set.binLast(); ++k)
        expect += r->entry(DthtSetKind::kForward, 3, k).bytes +
                  r->entry(DthtSetKind::kReverse, 3, k).bytes;
    EXPECT_EQ(q->bytesRead, expect);
    auto d = set.reload(4);
    ASSERT_TRUE(d.ok());
    uint64_t active = 0;
    for (int k = set.binFirst(); k < set.binLast(); ++k)
        active += r->entry(DthtSetKind::kActive, 4, k).bytes;
    EXPECT_EQ(d->bytesRead, active);
    EXPECT_FALSE(set.setTime(10).ok());
    EXPECT_FALSE(set.setTime(-1).ok());
}

// ----------------------------------------------------------------------------- bad input

TEST(DthtBadInput, NonFiniteSamplesAreBackgroundOrAStrictError) {
    test::TempDir dir;
    const Dims3 d{8, 8, 8};
    auto src = functionSource(d, 4, [d](int64_t t, float* out) {
        for (int64_t i = 0; i < d.count(); ++i) out[i] = static_cast<float>(i % 17) + 0.1f * t;
        if (t == 2) out[5] = NAN, out[6] = INFINITY;
        return Status::Ok();
    });
    BuildOptions opt;
    opt.brick = 8;
    opt.strict = true;
    auto bad = buildDtht(*src, dir.file("nan.dtht"), opt);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.status().message().find("step 2"), std::string::npos) << bad.status().message();
    EXPECT_NE(bad.status().message().find("non-finite"), std::string::npos);
    EXPECT_FALSE(std::filesystem::exists(dir.file("nan.dtht")));

    opt.strict = false;
    opt.lambda = 0;
    auto ok = buildDtht(*src, dir.file("nan.dtht"), opt);
    ASSERT_TRUE(ok.ok());
    EXPECT_EQ(ok->nonFinite, 2);
    auto r = openStore(dir.file("nan.dtht"));
    ActiveSet set(r);
    ASSERT_TRUE(set.setRange(-INFINITY, INFINITY).ok());
    ASSERT_TRUE(set.setTime(2).ok());
    EXPECT_EQ(set.voxelCount(), d.count() - 2);
    std::vector<float> c(static_cast<size_t>(d.count()));
    set.materialize(c.data());
    EXPECT_TRUE(std::isnan(c[5]) && std::isnan(c[6]));
    ASSERT_TRUE(set.setTime(3).ok());
    EXPECT_EQ(set.voxelCount(), d.count());
}

TEST(DthtBadInput, MismatchedAndMissingStepsAreClearErrors) {
    test::TempDir dir;
    std::vector<float> v(1000, 1.0f);
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<float>(i % 13);
    std::filesystem::create_directory(dir.path() / "mixed");
    ASSERT_TRUE(io::writeNrrd(dir.file("mixed/a0.nrrd"), {10, 10, 10}, v.data()).ok());
    ASSERT_TRUE(io::writeNrrd(dir.file("mixed/a1.nrrd"), {10, 10, 9}, v.data()).ok());
    auto s = io::Series::open(dir.file("mixed"));
    if (s.ok()) {
        auto src = seriesSource(*s);
        auto b = buildDtht(*src, dir.file("m.dtht"), {});
        ASSERT_FALSE(b.ok());
        EXPECT_NE(b.status().message().find("a1.nrrd"), std::string::npos) << b.status().message();
    } else {
        EXPECT_NE(s.status().message().find("a1.nrrd"), std::string::npos) << s.status().message();
    }
    EXPECT_FALSE(std::filesystem::exists(dir.file("m.dtht")));

    ASSERT_TRUE(io::writeNrrd(dir.file("b0.nrrd"), {10, 10, 10}, v.data()).ok());
    test::writeFile(dir.file("list.txt"), "b0.nrrd\nmissing_step.nrrd\n");
    auto l = io::Series::open(dir.file("list.txt"));
    std::string msg;
    if (l.ok()) {
        auto src = seriesSource(*l);
        auto b = buildDtht(*src, dir.file("l.dtht"), {});
        ASSERT_FALSE(b.ok());
        msg = b.status().message();
    } else {
        msg = l.status().message();
    }
    EXPECT_NE(msg.find("missing_step.nrrd"), std::string::npos) << msg;
    EXPECT_FALSE(std::filesystem::exists(dir.file("l.dtht")));
}

TEST(DthtBadInput, CorruptOrTruncatedStoreNamesTheBrick) {
    test::TempDir dir;
    DriftField field{{16, 16, 8}, 5, 9};
    auto src = field.source();
    BuildOptions opt;
    opt.bins = 4;
    opt.brick = 8;
    const std::string path = dir.file("s.dtht");
    ASSERT_TRUE(buildDtht(*src, path, opt).ok());
    std::string bytes = test::readFile(path);
    {
        auto r = openStore(path);
        ASSERT_TRUE(r);
        const auto& e = r->entry(DthtSetKind::kActive, 0, 1);
        ASSERT_GT(e.bytes, 0u);
        std::string damaged = bytes;
        damaged[static_cast<size_t>(e.offset) + 3] ^= 0x5a;  // inside the first leaf's payload
        test::writeFile(dir.file("bad.dtht"), damaged);
    }
    auto r = openStore(dir.file("bad.dtht"));
    ASSERT_TRUE(r);  // the header and table are intact
    ActiveSet set(r);
    auto q = set.setRange(-INFINITY, INFINITY);
    ASSERT_FALSE(q.ok());
    EXPECT_EQ(q.status().code(), StatusCode::kCorrupt);
    EXPECT_NE(q.status().message().find("brick"), std::string::npos) << q.status().message();
    EXPECT_NE(q.status().message().find("active set step 0 bin 1"), std::string::npos)
        << q.status().message();
    EXPECT_NE(q.status().message().find("bad.dtht"), std::string::npos);

    test::writeFile(dir.file("short.dtht"), bytes.substr(0, bytes.size() - 100));
    auto t = io::DthtReader::open(dir.file("short.dtht"));
    ASSERT_FALSE(t.ok());
    EXPECT_NE(t.status().message().find("truncated"), std::string::npos) << t.status().message();
    test::writeFile(dir.file("tiny.dtht"), bytes.substr(0, 100));
    EXPECT_EQ(io::DthtReader::open(dir.file("tiny.dtht")).status().code(), StatusCode::kCorrupt);
    std::string hdr = bytes;
    hdr[20] ^= 1;
    test::writeFile(dir.file("hdr.dtht"), hdr);
    EXPECT_NE(io::DthtReader::open(dir.file("hdr.dtht")).status().message().find("header checksum"),
              std::string::npos);
}

TEST(DthtBadInput, DiskFullAndKilledBuildLeaveNothingUnderTheFinalName) {
    test::TempDir dir;
    const std::string path = dir.file("full.dtht");
    DriftField field{{24, 24, 24}, 12, 2};
    for (int mode = 0; mode < 2; ++mode) {
        const pid_t pid = ::fork();
        ASSERT_GE(pid, 0);
        if (pid == 0) {
            std::unique_ptr<StepSource> src;
            if (mode == 0) {
                ::signal(SIGXFSZ, SIG_IGN);
                rlimit lim{64 * 1024, 64 * 1024};
                ::setrlimit(RLIMIT_FSIZE, &lim);
                src = field.source();
            } else {
                // Killed mid-build: the source kills the process while reading step 6.
                DriftField f = field;
                src = functionSource(f.dims, f.steps, [f](int64_t t, float* out) {
                    if (t == 6) ::kill(::getpid(), SIGKILL);
                    f.step(t, out);
                    return Status::Ok();
                });
            }
            BuildOptions opt;
            opt.brick = 8;
            opt.keyframeInterval = 1;
            opt.lambda = 0;
            auto s = buildDtht(*src, path, opt);
            const bool ok = !s.ok() &&
                            s.status().message().find("disk full") != std::string::npos &&
                            s.status().message().find("full.dtht") != std::string::npos;
            ::_exit(ok ? 0 : 1);
        }
        int status = 0;
        ::waitpid(pid, &status, 0);
        if (mode == 0) {
            ASSERT_TRUE(WIFEXITED(status));
            EXPECT_EQ(WEXITSTATUS(status), 0);
        } else {
            EXPECT_TRUE(WIFSIGNALED(status));
        }
        EXPECT_FALSE(std::filesystem::exists(path)) << "mode " << mode;
    }
}

// ----------------------------------------------------------------------------- prefetch

/// Forwards to a DthtSetStore and logs every key read, in order.
class RecordingStore final : public BrickStore {
  public:
    explicit RecordingStore(std::shared_ptr<DthtSetStore> inner) : m_inner(std::move(inner)) {}
    Result<Brick> read(const BrickKey& key) override {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            m_log.push_back(key);
        }
        return m_inner->read(key);
    }
    uint64_t byteSizeHint(const BrickKey& key) const override { return m_inner->byteSizeHint(key); }
    std::vector<BrickKey> log() const {
        std::lock_guard<std::mutex> lock(m_mutex);
        return m_log;
    }

  private:
    std::shared_ptr<DthtSetStore> m_inner;
    mutable std::mutex m_mutex;
    std::vector<BrickKey> m_log;
};

TEST(DthtPrefetch, NextArrowsComeFromTheCacheAndStaleRequestsAreCancelled) {
    test::TempDir dir;
    DriftField field{{24, 24, 16}, 12, 6};
    auto src = field.source();
    BuildOptions opt;
    opt.bins = 12;
    opt.brick = 8;
    const std::string path = dir.file("p.dtht");
    ASSERT_TRUE(buildDtht(*src, path, opt).ok());
    double lo, hi;
    auto c = referenceFields(*src, opt.lambda, &lo, &hi);
    auto reader = openStore(path);
    auto store = std::make_shared<RecordingStore>(std::make_shared<DthtSetStore>(reader, 1));
    auto cache = std::make_shared<CachePool>(64 << 20);
    ManualExecutor exec;
    auto loader = std::make_shared<BrickLoader>(store, cache, exec);
    ActiveSetOptions ao;
    ao.loader = loader;
    ao.runPending = [&exec] { return exec.runOne(); };  // queries read through the loader
    ActiveSet set(reader, ao);
    ASSERT_TRUE(set.setRange(8, 12).ok());
    ASSERT_TRUE(set.setTime(5).ok());
    const size_t demandReads = store->log().size();
    EXPECT_GT(demandReads, 0u);
    const int k0 = set.binFirst(), k1 = set.binLast();
    auto keyOf = [&](DthtSetKind kind, int64_t t, int k) {
        return dthtSetKey(1, kind, t, k, opt.bins);
    };
    // Reaching step 5 read the arrows 4<->5 through the loader, so stepping back needs no read;
    // forget them so that the backward prefetch below has something to request.
    for (int k = k0; k < k1; ++k)
        if (reader->entry(DthtSetKind::kForward, 4, k).bytes > 0) {
            EXPECT_EQ(loader->residency(keyOf(DthtSetKind::kForward, 4, k)), Residency::kHost);
        }
    cache->clear();

    // Forward: arrows 5->6 of the active bins, removals (reverse) first.
    std::vector<BrickKey> forwardKeys;
    uint64_t forwardBytes = 0;
    for (DthtSetKind kind : {DthtSetKind::kReverse, DthtSetKind::kForward})
        for (int k = k0; k < k1; ++k)
            if (reader->entry(kind, 5, k).bytes > 0) {
                forwardKeys.push_back(keyOf(kind, 5, k));
                forwardBytes += reader->entry(kind, 5, k).bytes;
            }
    ASSERT_GE(forwardKeys.size(), 3u);
    // A budget that admits only part of them.
    const uint64_t firstTwo = reader
                                  ->entry(static_cast<DthtSetKind>(forwardKeys[0].level), 5,
                                          static_cast<int>(forwardKeys[0].index % opt.bins))
                                  .bytes +
                              reader
                                  ->entry(static_cast<DthtSetKind>(forwardKeys[1].level), 5,
                                          static_cast<int>(forwardKeys[1].index % opt.bins))
                                  .bytes;
    PrefetchStats ps = set.prefetch(+1, firstTwo);
    EXPECT_EQ(ps.requested, 2);
    EXPECT_LE(ps.bytes, firstTwo);
    EXPECT_GT(ps.skippedForBudget, 0);
    // The direction flips before any read ran: those requests are stale.
    PrefetchStats back = set.prefetch(-1, forwardBytes * 4);
    EXPECT_EQ(back.cancelled, 2);
    EXPECT_GT(back.requested, 0);
    // And flips again with the full budget.
    PrefetchStats fwd = set.prefetch(+1, forwardBytes);
    EXPECT_EQ(fwd.requested, static_cast<int64_t>(forwardKeys.size()));
    EXPECT_EQ(fwd.cancelled, back.requested);
    exec.runAll();
    const auto all = store->log();
    const std::vector<BrickKey> log(all.begin() + static_cast<ptrdiff_t>(demandReads), all.end());
    EXPECT_EQ(log, forwardKeys);  // nothing stale was read, in priority order
    for (const auto& k : forwardKeys) EXPECT_EQ(loader->residency(k), Residency::kHost);

    auto q = set.setTime(6);
    ASSERT_TRUE(q.ok());
    EXPECT_EQ(q->bytesRead, 0u);
    EXPECT_EQ(q->bytesCached, forwardBytes);
    std::vector<float> got(c[0].size());
    set.materialize(got.data());
    EXPECT_EQ(mismatches(got, expectedSet(c[6], reader->header(), k0, k1)), 0);

    // A range change makes prefetches for bins that left stale.
    set.prefetch(+1, forwardBytes * 8);
    const int64_t outstanding = set.prefetchesOutstanding();
    EXPECT_GT(outstanding, 0);
    ASSERT_TRUE(set.setRange(-100, -50).ok());
    EXPECT_EQ(set.prefetchesOutstanding(), 0);
    const size_t before = store->log().size();
    exec.runAll();
    EXPECT_EQ(store->log().size(), before);             // cancelled before they ran
    EXPECT_EQ(set.prefetch(+1, 1 << 30).requested, 0);  // nothing active, nothing to fetch
}

}  // namespace
}  // namespace vs::dtht
