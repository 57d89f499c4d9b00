// A HYBON build in parts (volstream/hybon/parts.h), its ranks run one after another in this
// process with the bytes they would exchange handed over in memory (tests/mpi runs the same under
// mpirun): at 2, 3 and 4 ranks, every filter, with and without uniform collapse, background,
// normals, a codec, plane mode and a native level 0, every level of the result equals the
// single-process store's bit for bit, and so does every record but its place. Then the store's
// damage: a part missing, truncated, from another build or named unsafely, each named.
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
#include "volstream/hybon/parts.h"
#include "volstream/hybon/store.h"
#include "volstream/io/hybon_format.h"

namespace vs::hybon {
namespace {

namespace fs = std::filesystem;

/// Smooth structure, noise, a flat block (uniform subtrees with ε > 0) and a background corner.
std::vector<float> fieldOf(const Dims3& d, uint32_t seed) {
    std::vector<float> v(size_t(d.count()));
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.0f, 0.02f);
    size_t i = 0;
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x, ++i) {
                float f =
                    std::sin(0.11f * float(x)) * std::cos(0.07f * float(y) + 0.05f * float(z));
                if (z > d.z / 2 && x < d.x / 2)
                    f = 0.25f;  // flat
                else
                    f += noise(rng);
                if (x < 5 && y < 5) f = -9.0f;  // background where the options say so
                v[i] = f;
            }
    return v;
}

/// What every rank would do under mpirun, one rank after another: read its own slices, get its
/// halos from its neighbours' slices, build its slab, then part 0 the top and the index.
Status buildInParts(const std::vector<float>& v, const Dims3& d, const BuildOptions& o, int ranks,
                    const std::string& out, const Level0Reader* nativeRead = nullptr,
                    size_t nativeBytes = 0, int* top = nullptr) {
    VS_ASSIGN_OR_RETURN(PartLayout layout, planParts(d, o, ranks));
    if (top) *top = int(layout.top);
    const uint64_t id = 0x1234abcd5678ef00ull;
    fs::create_directories(out + ".d");
    std::vector<std::unique_ptr<PartBuild>> parts;
    std::vector<std::vector<uint8_t>> shares;
    const int64_t slice = d.sliceCount();
    for (int r = 0; r < ranks; ++r) {
        const std::string path =
            (fs::path(out).parent_path() / io::hybonPartName(out, uint32_t(r), id)).string();
        VS_ASSIGN_OR_RETURN(auto p,
                            PartBuild::create(test::sharedContext(), d, o, layout, r, path));
        // The reader checks the halo rule: only the neighbours' own slices lie outside ours.
        const int64_t lo = r > 0 ? layout.shares[size_t(r) - 1].ownLo : 0;
        const int64_t hi = r + 1 < ranks ? layout.shares[size_t(r) + 1].ownHi : d.z;
        const Level0Reader read = [&, lo, hi](int64_t z0, int64_t nz, float* f,
                                              uint8_t* native) -> Status {
            if (z0 < lo || z0 + nz > hi) return internalError("read outside the neighbours");
            if (nativeRead) return (*nativeRead)(z0, nz, f, native);
            std::memcpy(f, v.data() + size_t(z0 * slice), size_t(nz * slice) * sizeof(float));
            return Status::Ok();
        };
        VS_RETURN_IF_ERROR(p->buildSlab(read, nativeBytes));
        shares.push_back(p->share());
        parts.push_back(std::move(p));
    }
    VS_ASSIGN_OR_RETURN(auto records, parts[0]->buildTop(shares));
    std::vector<io::HybonPart> files;
    for (int r = 0; r < ranks; ++r) {
        VS_RETURN_IF_ERROR(parts[size_t(r)]->finishPart(records[size_t(r)], id));
        files.push_back({parts[size_t(r)]->partBytes(), io::hybonPartName(out, uint32_t(r), id)});
    }
    return parts[0]->writeIndex(out, records, files, id);
}

bool sameFloats(const std::vector<float>& a, const std::vector<float>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * 4) == 0;
}

/// Every level's μ and σ bit for bit, and every record but its offset and part.
void expectSameStore(const std::string& single, const std::string& parted) {
    auto a = HybonStore::open(single);
    auto b = HybonStore::open(parted);
    ASSERT_TRUE(a.ok()) << a.status().toString();
    ASSERT_TRUE(b.ok()) << b.status().toString();
    const io::HybonHeader& ha = (*a)->header();
    const io::HybonHeader& hb = (*b)->header();
    EXPECT_EQ(hb.parts, (*b)->file().parts().size());
    EXPECT_GT(hb.parts, 0u);
    EXPECT_EQ(ha.valueMin, hb.valueMin);
    EXPECT_EQ(ha.valueMax, hb.valueMax);
    EXPECT_EQ(ha.nonFiniteSamples, hb.nonFiniteSamples);
    EXPECT_EQ(ha.backgroundSamples, hb.backgroundSamples);
    const auto& ra = (*a)->file().records();
    const auto& rb = (*b)->file().records();
    ASSERT_EQ(ra.size(), rb.size());
    for (size_t i = 0; i < ra.size(); ++i) {
        io::HybonRecord x = ra[i], y = rb[i];
        x.offset = y.offset = 0;
        x.reserved[0] = y.reserved[0] = 0;
        ASSERT_EQ(std::memcmp(&x, &y, sizeof x), 0)
            << "record " << i << ": " << io::hybonBrickName(ra[i], (*a)->file().rootLevel());
    }
    for (uint32_t n = 0; n < ha.levels; ++n) {
        auto la = extractLevel(*a, n);
        auto lb = extractLevel(*b, n);
        ASSERT_TRUE(la.ok() && lb.ok());
        EXPECT_TRUE(sameFloats(la->mu, lb->mu)) << "level " << n << " mu";
        EXPECT_TRUE(sameFloats(la->sigma, lb->sigma)) << "level " << n << " sigma";
    }
}

struct Case {
    const char* name;
    io::HybonFilter filter;
    double epsilon;
    bool background, normals, planes;
    io::Codec codec;
    uint32_t brick;
};

TEST(HybonParts, EveryLevelEqualsTheSingleProcessBuildBitForBit) {
    const Dims3 d{37, 29, 301};
    const std::vector<float> v = fieldOf(d, 7);
    const Case cases[] = {
        {"box", io::HybonFilter::kBox, 0.0, false, false, false, io::Codec::kNone, 16},
        {"tent", io::HybonFilter::kTent, 0.0, true, false, false, io::Codec::kZstd, 16},
        {"cubic", io::HybonFilter::kCubic, 0.0, false, false, false, io::Codec::kNone, 8},
        {"cubic-eps-bg", io::HybonFilter::kCubic, 0.05, true, false, false, io::Codec::kBloscZstd,
         16},
        {"tent-normals", io::HybonFilter::kTent, 0.0, false, true, false, io::Codec::kLz4, 16},
        {"box-planes", io::HybonFilter::kBox, 0.05, true, false, true, io::Codec::kNone, 16},
        {"tent-planes-zstd", io::HybonFilter::kTent, 0.0, false, false, true, io::Codec::kZstd, 8},
    };
    for (const Case& c : cases) {
        BuildOptions o;
        o.filter = c.filter;
        o.epsilon = c.epsilon;
        if (c.background) o.background = -9.0;
        o.normals = c.normals;
        o.planeByPlane = c.planes;
        o.codec = c.codec;
        o.brickSize = c.brick;
        test::TempDir dir;
        const std::string single = dir.file("single.hybon");
        test::buildStore(v, d, single, o);
        for (int ranks : {2, 3, 4}) {
            SCOPED_TRACE(std::string(c.name) + " at " + std::to_string(ranks) + " ranks");
            const std::string out = dir.file("parts" + std::to_string(ranks) + ".hybon");
            int top = -1;
            const Status s = buildInParts(v, d, o, ranks, out, nullptr, 0, &top);
            ASSERT_TRUE(s.ok()) << s.toString();
            EXPECT_GE(top, 0);
            expectSameStore(single, out);
        }
    }
}

TEST(HybonParts, ANativeLevel0TravelsWithItsHalos) {
    // int32 samples beyond 2^24: level 0 keeps them, halos included, bit for bit.
    const Dims3 d{21, 18, 140};
    std::vector<int32_t> raw(size_t(d.count()));
    std::mt19937 rng(3);
    for (size_t i = 0; i < raw.size(); ++i)
        raw[i] = int32_t(50000000 + 1000 * std::sin(0.01 * double(i))) + int32_t(rng() % 7);
    std::vector<float> f(raw.size());
    for (size_t i = 0; i < raw.size(); ++i) f[i] = float(raw[i]);
    BuildOptions o;
    o.brickSize = 16;
    o.filter = io::HybonFilter::kTent;
    o.codec = io::Codec::kZstd;
    o.level0Type = ScalarType::kInt32;
    test::TempDir dir;
    const std::string single = dir.file("single.hybon");
    NativeSlabs in;
    in.type = ScalarType::kInt32;
    in.read = [&](int64_t z0, int64_t nz, void* out) {
        std::memcpy(out, raw.data() + size_t(z0 * d.sliceCount()), size_t(nz * d.sliceCount()) * 4);
        return Status::Ok();
    };
    auto built = buildHybon(test::sharedContext(), d, in, single, o);
    ASSERT_TRUE(built.ok()) << built.status().toString();
    const Level0Reader read = [&](int64_t z0, int64_t nz, float* out, uint8_t* native) {
        const size_t n = size_t(nz * d.sliceCount()), at = size_t(z0 * d.sliceCount());
        std::memcpy(native, raw.data() + at, n * 4);
        io::convertSamples(ScalarType::kInt32, native, int64_t(n), 1.0, 0.0, out);
        return Status::Ok();
    };
    for (int ranks : {2, 3}) {
        const std::string out = dir.file("p" + std::to_string(ranks) + ".hybon");
        const Status s = buildInParts(f, d, o, ranks, out, &read, 4);
        ASSERT_TRUE(s.ok()) << s.toString();
        expectSameStore(single, out);
        auto store = HybonStore::open(out);
        ASSERT_TRUE(store.ok());
        auto n = extractLevel0Native(**store);
        ASSERT_TRUE(n.ok()) << n.status().toString();
        ASSERT_EQ(n->samples.size(), raw.size() * 4);
        EXPECT_EQ(std::memcmp(n->samples.data(), raw.data(), n->samples.size()), 0);
    }
}

TEST(HybonParts, TheSplitFollowsTheBrickLayersAndRefusesTooManyRanks) {
    BuildOptions o;
    o.brickSize = 32;
    auto p = planParts({512, 512, 512}, o, 4);
    ASSERT_TRUE(p.ok()) << p.status().toString();
    EXPECT_EQ(p->top, 2u);  // 4 layers of 32 at level 2: one each
    for (int r = 0; r < 4; ++r) {
        EXPECT_EQ(p->shares[size_t(r)].ownLo, 128 * r);
        EXPECT_EQ(p->shares[size_t(r)].ownHi, 128 * (r + 1));
    }
    EXPECT_EQ(p->shares[0].needLo, 0);
    EXPECT_GT(p->shares[0].needHi, 128);  // the overlap slice, at least
    EXPECT_EQ(p->shares[1].needLo, 128);  // box taps reach no lower than a rank's own slices
    o.filter = io::HybonFilter::kTent;
    auto tent = planParts({512, 512, 512}, o, 4);
    ASSERT_TRUE(tent.ok());
    EXPECT_LT(tent->shares[1].needLo, 128);  // tent taps reach one slice below at every level
    EXPECT_GT(tent->shares[1].needLo, 128 - 32);
    o.filter = io::HybonFilter::kBox;
    auto three = planParts({512, 512, 512}, o, 3);
    ASSERT_TRUE(three.ok());
    int64_t most = 0;
    for (const auto& s : three->shares) most = std::max(most, s.ownHi - s.ownLo);
    EXPECT_EQ(three->top, 1u);  // 3+3+2 layers of level 1 beat 2+1+1 of level 2
    EXPECT_EQ(most, 192);
    auto many = planParts({64, 64, 64}, o, 3);
    ASSERT_FALSE(many.ok());
    EXPECT_NE(many.status().message().find("at least 3 brick layers"), std::string::npos)
        << many.status().message();
}

class HybonPartsDamage : public ::testing::Test {
  protected:
    void SetUp() override {
        o.brickSize = 16;
        o.codec = io::Codec::kZstd;
        v = fieldOf(d, 11);
        const Status s = buildInParts(v, d, o, 3, out);
        ASSERT_TRUE(s.ok()) << s.toString();
        auto f = io::HybonFile::open(out);
        ASSERT_TRUE(f.ok()) << f.status().toString();
        parts = (*f)->parts();
        ASSERT_EQ(parts.size(), 3u);
    }
    std::string partPath(size_t k) const {
        return (fs::path(out).parent_path() / parts[k].name).string();
    }
    std::string openError() const {
        auto f = io::HybonFile::open(out);
        return f.ok() ? std::string() : f.status().message();
    }
    Dims3 d{20, 20, 100};
    BuildOptions o;
    std::vector<float> v;
    test::TempDir dir;
    std::string out = dir.file("s.hybon");
    std::vector<io::HybonPart> parts;
};

TEST_F(HybonPartsDamage, AMissingPartIsNamed) {
    fs::remove(partPath(1));
    const std::string e = openError();
    EXPECT_NE(e.find("part 1"), std::string::npos) << e;
    EXPECT_NE(e.find("missing"), std::string::npos) << e;
}

TEST_F(HybonPartsDamage, ATruncatedPartIsNamed) {
    fs::resize_file(partPath(2), fs::file_size(partPath(2)) - 10);
    const std::string e = openError();
    EXPECT_NE(e.find("part 2"), std::string::npos) << e;
    EXPECT_NE(e.find("truncated"), std::string::npos) << e;
}

TEST_F(HybonPartsDamage, APartOfAnotherBuildIsNamed) {
    // Another build of the same volume under the same names but another id: its part 0 in
    // place of ours is the right size only by chance, so give it our size and see the header.
    const std::string other = dir.file("other.hybon");
    BuildOptions o2 = o;
    ASSERT_TRUE(buildInParts(v, d, o2, 3, other).ok());
    auto f = io::HybonFile::open(other);
    ASSERT_TRUE(f.ok());
    std::string bytes = test::readFile((fs::path(other).parent_path() / (*f)->parts()[0].name));
    std::string mine = test::readFile(partPath(0));
    ASSERT_EQ(bytes.size(), mine.size());  // same volume, same options
    // The ids are equal in this test's builds: change it in the other part's header.
    bytes[24] ^= 1;
    test::writeFile(partPath(0), bytes);
    const std::string e = openError();
    EXPECT_NE(e.find("part 0"), std::string::npos) << e;
    EXPECT_NE(e.find("no valid part header"), std::string::npos) << e;
}

TEST_F(HybonPartsDamage, ADamagedPayloadInAPartIsNamedOnRead) {
    auto f = io::HybonFile::open(out);
    ASSERT_TRUE(f.ok());
    size_t victim = 0;
    for (size_t i = 0; i < (*f)->records().size(); ++i)
        if ((*f)->records()[i].hasPayload() && (*f)->records()[i].part() == 1) victim = i;
    const io::HybonRecord r = (*f)->records()[victim];
    ASSERT_EQ(r.part(), 1u);
    std::string bytes = test::readFile(partPath(1));
    bytes[r.offset + 3] ^= 0x5a;
    test::writeFile(partPath(1), bytes);
    auto g = io::HybonFile::open(out);
    ASSERT_TRUE(g.ok());
    std::vector<uint8_t> buf(1 << 20);
    const Status s = (*g)->readPayload(victim, buf.data(), buf.size());
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("checksum"), std::string::npos) << s.message();
    EXPECT_NE(s.message().find(io::hybonBrickName(r, (*g)->rootLevel())), std::string::npos)
        << s.message();
}

TEST_F(HybonPartsDamage, ATruncatedIndexIsNamed) {
    fs::resize_file(out, fs::file_size(out) - 8);
    const std::string e = openError();
    EXPECT_FALSE(e.empty());
    EXPECT_NE(e.find("truncated"), std::string::npos) << e;
}

TEST(HybonParts, ABuildThatStopsEarlyLeavesNoFile) {
    const Dims3 d{20, 20, 100};
    BuildOptions o;
    o.brickSize = 16;
    auto layout = planParts(d, o, 2);
    ASSERT_TRUE(layout.ok());
    test::TempDir dir;
    const std::string part = dir.file("s.hybon.part");
    {
        auto p = PartBuild::create(test::sharedContext(), d, o, *layout, 1, part);
        ASSERT_TRUE(p.ok());
        const Level0Reader failing = [](int64_t, int64_t, float*, uint8_t*) {
            return ioError("disk gone");
        };
        const Status s = (*p)->buildSlab(failing, 0);
        EXPECT_FALSE(s.ok());
        EXPECT_NE(s.message().find("disk gone"), std::string::npos);
    }
    EXPECT_TRUE(fs::is_empty(dir.path())) << "a failed part left a file";
}

}  // namespace
}  // namespace vs::hybon
