// Zarr v2 reader: stores written by zarr-python + numcodecs (tests/io/write_zarr_fixtures.py) with
// random shapes, dtypes, chunkings, compressors and separators read back voxel by voxel (skipped
// visibly without the writer), and hand-written hostile stores refused with one line each.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <zlib.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "io/format_test_util.h"
#include "support/test_support.h"
#include "volstream/io/series.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;

using Fixtures = test::PythonFixtures;

// Runs the writer once per test binary: importing zarr dominates the cost.
const Fixtures& fixtures() {
    static const Fixtures f = test::writePythonFixtures("write_zarr_fixtures.py", "17017",
                                                        "python3-zarr / python3-numcodecs");
    return f;
}

#define VS_REQUIRE_ZARR_FIXTURES(f) VS_REQUIRE_PYTHON_FIXTURES(f, fixtures())

struct Entry {
    std::string store, array, truth, type;
    Dims3 dims;
    int64_t steps = 1;
    std::array<double, 3> spacing{}, origin{};
    std::string timeAxis;  ///< --time-axis, or empty
};

std::vector<Entry> manifest(const Fixtures& f) {
    std::ifstream in(f.dir->file("manifest.txt"));
    std::vector<Entry> out;
    std::string line;
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        std::istringstream s(line);
        Entry e;
        s >> e.store >> e.array >> e.truth >> e.dims.x >> e.dims.y >> e.dims.z >> e.steps >> e.type;
        for (double& v : e.spacing) s >> v;
        for (double& v : e.origin) s >> v;
        s >> e.timeAxis;
        if (e.array == "-") e.array.clear();
        if (e.timeAxis == "-") e.timeAxis.clear();
        out.push_back(e);
    }
    return out;
}

// The time step a truth file holds ("t4_2.truth" is step 2).
int64_t stepOf(const Entry& e) {
    const size_t u = e.truth.rfind('_');
    return e.steps > 1 && u != std::string::npos ? std::stoll(e.truth.substr(u + 1)) : 0;
}

TEST(ZarrReader, ReadsZarrPythonStoresVoxelByVoxel) {
    VS_REQUIRE_ZARR_FIXTURES(f);
    const std::vector<Entry> entries = manifest(f);
    ASSERT_GE(entries.size(), 26u);
    std::mt19937 rng(7);
    for (const Entry& e : entries) {
        SCOPED_TRACE(e.store + " " + e.array + " " + e.truth);
        OpenOptions o;
        o.arrayName = e.array;
        o.timeAxis = e.timeAxis;
        o.timeStep = stepOf(e);
        auto src = openVolume(f.dir->file(e.store), o);
        ASSERT_TRUE(src.ok()) << src.status().message();
        const VolumeInfo& info = (*src)->info();
        EXPECT_EQ(info.dims, e.dims);
        EXPECT_STREQ(scalarTypeName(info.type), e.type.c_str());
        EXPECT_EQ(info.format, "zarr");
        EXPECT_EQ((*src)->fileTimeSteps(), e.steps);
        for (int i = 0; i < 3; ++i) {
            EXPECT_DOUBLE_EQ(info.spacing[i], e.spacing[i]) << "axis " << i;
            EXPECT_DOUBLE_EQ(info.origin[i], e.origin[i]) << "axis " << i;
        }
        const std::string truth = test::readFile(f.dir->file(e.truth));
        const size_t es = scalarSize(info.type);
        ASSERT_EQ(truth.size(), static_cast<size_t>(e.dims.count()) * es);
        std::string got(truth.size(), '\0');
        ASSERT_TRUE((*src)->readSlabNative(0, e.dims.z, got.data()).ok());
        EXPECT_TRUE(got == truth) << "whole volume differs";
        // A random box (crossing chunk edges) against the truth.
        Box3 box;
        for (int i = 0; i < 3; ++i) {
            const int64_t n = e.dims[i];
            const int64_t a = std::uniform_int_distribution<int64_t>(0, n - 1)(rng);
            const int64_t b = std::uniform_int_distribution<int64_t>(a + 1, n)(rng);
            (i == 0 ? box.lo.x : i == 1 ? box.lo.y : box.lo.z) = a;
            (i == 0 ? box.hi.x : i == 1 ? box.hi.y : box.hi.z) = b;
        }
        std::string boxed(static_cast<size_t>(box.count()) * es, '\0');
        ASSERT_TRUE((*src)->readBoxNative(box, boxed.data()).ok());
        size_t at = 0, wrong = 0;
        for (int64_t z = box.lo.z; z < box.hi.z; ++z)
            for (int64_t y = box.lo.y; y < box.hi.y; ++y)
                for (int64_t x = box.lo.x; x < box.hi.x; ++x, at += es) {
                    const size_t t = static_cast<size_t>((z * e.dims.y + y) * e.dims.x + x) * es;
                    wrong += std::memcmp(boxed.data() + at, truth.data() + t, es) != 0;
                }
        EXPECT_EQ(wrong, 0u) << "box voxels differ";
    }
}

TEST(ZarrReader, GroupWithSeveralArraysNeedsArrayAndListsThem) {
    VS_REQUIRE_ZARR_FIXTURES(f);
    const std::string store = f.dir->file("group.zarr");
    auto r = openVolume(store);
    test::expectError(r, StatusCode::kInvalidArgument, store, "several 3D/4D arrays");
    EXPECT_TRUE(test::contains(r.status().message(), "alpha")) << r.status().message();
    EXPECT_TRUE(test::contains(r.status().message(), "nested/beta")) << r.status().message();
    EXPECT_FALSE(test::contains(r.status().message(), "flat")) << r.status().message();
    auto missing = test::openNamed(store, "gamma");
    test::expectError(missing, StatusCode::kNotFound, store, "\"gamma\"");
    EXPECT_TRUE(test::contains(missing.status().message(), "alpha"));
    // A group of one candidate (the nested group) opens without --array.
    auto nested = test::openNamed(store, "nested");
    ASSERT_TRUE(nested.ok()) << nested.status().message();
    EXPECT_EQ((*nested)->info().arrayName, "nested/beta");
}

TEST(ZarrReader, FourDimensionalArrayIsASeries) {
    VS_REQUIRE_ZARR_FIXTURES(f);
    auto s = Series::open(f.dir->file("t4.zarr"));
    ASSERT_TRUE(s.ok()) << s.status().message();
    EXPECT_EQ(s->steps(), 3);
    auto step = s->openStep(2);
    ASSERT_TRUE(step.ok()) << step.status().message();
    std::vector<float> v(static_cast<size_t>((*step)->info().dims.count()));
    ASSERT_TRUE((*step)->readSlab(0, (*step)->info().dims.z, v.data()).ok());
    const std::string truth = test::readFile(f.dir->file("t4_2.truth"));
    ASSERT_EQ(truth.size(), v.size() * 4);
    EXPECT_EQ(std::memcmp(truth.data(), v.data(), truth.size()), 0);
    OpenOptions o;
    o.timeStep = 3;
    test::expectError(openVolume(f.dir->file("t4.zarr"), o), StatusCode::kOutOfRange,
                      f.dir->file("t4.zarr"), "time step 3");
}

// Hand-written stores: no Python needed.
std::string zarray(const std::string& shape, const std::string& chunks,
                   const std::string& extra = "", const std::string& dtype = "<f4",
                   const std::string& compressor = "null") {
    return "{\"zarr_format\": 2, \"shape\": " + shape + ", \"chunks\": " + chunks +
           ", \"dtype\": \"" + dtype + "\", \"compressor\": " + compressor +
           ", \"fill_value\": 5, \"order\": \"C\", \"filters\": null" + extra + "}";
}

std::string makeStore(const test::TempDir& dir, const std::string& name, const std::string& meta) {
    const fs::path p = dir.path() / name;
    fs::create_directories(p);
    test::writeFile((p / ".zarray").string(), meta);
    return p.string();
}

TEST(ZarrReader, MissingChunksReadAsFillValue) {
    test::TempDir dir;
    const std::string store = makeStore(dir, "fill.zarr", zarray("[3, 4, 5]", "[2, 4, 5]"));
    std::vector<float> chunk(40);
    for (size_t i = 0; i < chunk.size(); ++i) chunk[i] = float(i);
    test::writeFile(store + "/0.0.0", chunk.data(), chunk.size() * 4);
    auto src = openVolume(store);
    ASSERT_TRUE(src.ok()) << src.status().message();
    std::vector<float> v(60);
    ASSERT_TRUE((*src)->readSlab(0, 3, v.data()).ok());
    for (size_t i = 0; i < 40; ++i) EXPECT_EQ(v[i], float(i));
    for (size_t i = 40; i < 60; ++i) EXPECT_EQ(v[i], 5.0f);
}

TEST(ZarrReader, HostileMetadataIsRefusedByName) {
    test::TempDir dir;
    struct Case {
        std::string meta;
        StatusCode code;
        std::string what;
    };
    const Case cases[] = {
        {"{\"zarr_format\": 2, \"chunks\": [1,1,1], \"dtype\": \"<f4\", \"compressor\": null, "
         "\"order\": \"C\"}",
         StatusCode::kCorrupt, "missing field \"shape\""},
        {zarray("[4, 4, 4]", "[1099511627776, 1099511627776, 1099511627776]"),
         StatusCode::kResourceExhausted, "chunk shape overflows"},
        {zarray("[1073741824, 1073741824, 1073741824]", "[8, 8, 8]"),
         StatusCode::kResourceExhausted, "exceed the limit"},
        {zarray("[4, 4, 4]", "[2, 2, 2]", "", "<f4", "{\"id\": \"bz2\", \"level\": 1}"),
         StatusCode::kUnsupported, "compressor \"bz2\""},
        {zarray("[4, 4, 4]", "[2, 2, 2]", "", "<c8"), StatusCode::kUnsupported, "dtype \"<c8\""},
        {zarray("[4, 4, 4]", "[2, 2, 2]", "", "|f2"), StatusCode::kUnsupported, "dtype \"|f2\""},
        {zarray("[4, 4, 4]", "[2, 2]"), StatusCode::kCorrupt, "shape has 3 axes but chunks 2"},
        {zarray("[4, 4, 4]", "[2, 0, 2]"), StatusCode::kCorrupt, "not positive"},
        {zarray("[4, 4]", "[2, 2]"), StatusCode::kUnsupported, "not a volume"},
        {"{\"zarr_format\": 3}", StatusCode::kUnsupported, "zarr_format 3"},
        {"{\"zarr_format\": 2, \"shape\": [", StatusCode::kCorrupt, "not valid JSON"},
    };
    int i = 0;
    for (const Case& c : cases) {
        const std::string store = makeStore(dir, "bad" + std::to_string(i++) + ".zarr", c.meta);
        SCOPED_TRACE(c.meta);
        test::expectError(openVolume(store), c.code, store + "/.zarray", c.what);
    }
    // Filters and Fortran order: the whole .zarray is valid except for them.
    std::string meta = zarray("[4, 4, 4]", "[2, 2, 2]");
    meta.replace(meta.find("\"filters\": null"), 15, "\"filters\": [{\"id\": \"delta\"}]");
    std::string store = makeStore(dir, "filters.zarr", meta);
    test::expectError(openVolume(store), StatusCode::kUnsupported, store, "filters delta");
    meta = zarray("[4, 4, 4]", "[2, 2, 2]");
    meta.replace(meta.find("\"order\": \"C\""), 12, "\"order\": \"F\"");
    store = makeStore(dir, "fortran.zarr", meta);
    test::expectError(openVolume(store), StatusCode::kUnsupported, store, "order \"F\"");
}

TEST(ZarrReader, CorruptOrTruncatedChunksNameTheChunk) {
    test::TempDir dir;
    std::vector<float> chunk(8, 1.5f);
    // zlib, truncated mid-stream.
    std::vector<unsigned char> z(compressBound(32));
    uLongf zn = z.size();
    ASSERT_EQ(compress(z.data(), &zn, reinterpret_cast<const Bytef*>(chunk.data()), 32), Z_OK);
    std::string store =
        makeStore(dir, "zlib.zarr",
                  zarray("[2, 2, 2]", "[2, 2, 2]", "", "<f4", "{\"id\": \"zlib\", \"level\": 1}"));
    test::writeFile(store + "/0.0.0", z.data(), zn / 2);
    std::vector<float> v(8);
    auto src = openVolume(store);
    ASSERT_TRUE(src.ok()) << src.status().message();
    Status s = (*src)->readSlab(0, 2, v.data());
    test::expectError(Result<int>(s), StatusCode::kCorrupt, store + "/0.0.0", "deflate");
    // blosc: garbage instead of a frame.
    store = makeStore(dir, "blosc.zarr",
                      zarray("[2, 2, 2]", "[2, 2, 2]", "", "<f4", "{\"id\": \"blosc\"}"));
    test::writeFile(store + "/0.0.0", std::string(40, 'x'));
    src = openVolume(store);
    ASSERT_TRUE(src.ok());
    s = (*src)->readSlab(0, 2, v.data());
    test::expectError(Result<int>(s), StatusCode::kCorrupt, store + "/0.0.0", "blosc");
    // Uncompressed chunk of the wrong size, with the / separator.
    store = makeStore(dir, "raw.zarr",
                      zarray("[2, 2, 2]", "[2, 2, 2]", ", \"dimension_separator\": \"/\""));
    fs::create_directories(store + "/0/0");
    test::writeFile(store + "/0/0/0", chunk.data(), 31);
    src = openVolume(store);
    ASSERT_TRUE(src.ok());
    s = (*src)->readSlab(0, 2, v.data());
    test::expectError(Result<int>(s), StatusCode::kCorrupt, store + "/0/0/0", "31");
    // lz4 whose size header disagrees with the chunk.
    store = makeStore(dir, "lz4.zarr",
                      zarray("[2, 2, 2]", "[2, 2, 2]", "", "<f4", "{\"id\": \"lz4\"}"));
    test::writeFile(store + "/0.0.0", std::string("\x10\x00\x00\x00zzzz", 8));
    src = openVolume(store);
    ASSERT_TRUE(src.ok());
    s = (*src)->readSlab(0, 2, v.data());
    test::expectError(Result<int>(s), StatusCode::kCorrupt, store + "/0.0.0", "lz4");
}

TEST(ZarrReader, AFolderOfStoresIsASeries) {
    test::TempDir dir;
    for (int t = 0; t < 2; ++t) {
        const std::string store =
            makeStore(dir, "step" + std::to_string(t) + ".zarr", zarray("[2, 3, 4]", "[2, 3, 4]"));
        std::vector<float> v(24, float(t));
        test::writeFile(store + "/0.0.0", v.data(), v.size() * 4);
    }
    auto s = Series::open(dir.path().string());
    ASSERT_TRUE(s.ok()) << s.status().message();
    ASSERT_EQ(s->steps(), 2);
    auto step = s->openStep(1);
    ASSERT_TRUE(step.ok()) << step.status().message();
    EXPECT_EQ((*step)->info().dims, (Dims3{4, 3, 2}));
    std::vector<float> v(24);
    ASSERT_TRUE((*step)->readSlab(0, 2, v.data()).ok());
    EXPECT_EQ(v[23], 1.0f);
}

TEST(ZarrReader, PlainDirectoryIsStillNotAVolume) {
    test::TempDir dir;
    auto r = openVolume(dir.path().string());
    test::expectError(r, StatusCode::kInvalidArgument, dir.path().string(), "is a directory");
}

}  // namespace
}  // namespace vs::io
