// HDF5 and NetCDF files written by h5py and netCDF4 (tests/io/write_array_fixtures.py) with random
// shapes, types, chunkings and filters, read back voxel by voxel against what those libraries
// read; 4D files and folders as series, --array and --time-axis, fill values and packing,
// geometry from coordinates, hostile files; and the real WRF file against its sidecar. Skips
// visibly where the Python writers are missing.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/format_test_util.h"
#include "support/test_support.h"
#include "volstream/io/series.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;

struct Fixtures : test::PythonFixtures {
    std::string file(const std::string& name) const { return dir->file(name); }
};

// The writer runs once per test binary; its imports dominate the cost.
const Fixtures& fixtures() {
    static const Fixtures f{test::writePythonFixtures("write_array_fixtures.py", "1717",
                                                      "python3-h5py, python3-netcdf4 or numpy")};
    return f;
}

#define VS_REQUIRE_ARRAY_FIXTURES(f) VS_REQUIRE_PYTHON_FIXTURES(f, fixtures())

struct Entry {
    std::string file, array, timeAxis, type, truth;
    Dims3 dims;
    int64_t steps = 1;
    std::array<double, 3> spacing{}, origin{};
    std::array<int, 3> flip{};
    bool nan = false;
};

std::vector<Entry> manifest(const Fixtures& f) {
    std::ifstream in(f.file("manifest.txt"));
    std::vector<Entry> out;
    std::string line;
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        std::istringstream s(line);
        Entry e;
        int nan = 0;
        s >> e.file >> e.array >> e.timeAxis >> e.dims.x >> e.dims.y >> e.dims.z >> e.steps >>
            e.type >> e.truth;
        for (double& v : e.spacing) s >> v;
        for (double& v : e.origin) s >> v;
        for (int& v : e.flip) s >> v;
        s >> nan;
        e.nan = nan != 0;
        if (e.array == "-") e.array.clear();
        if (e.timeAxis == "-") e.timeAxis.clear();
        out.push_back(e);
    }
    return out;
}

OpenOptions optionsFor(const Entry& e, int64_t step = 0) {
    OpenOptions o;
    o.arrayName = e.array;
    o.timeAxis = e.timeAxis;
    o.timeStep = step;
    return o;
}

// Byte comparison of every read path, for volumes holding NaN (where == on values fails).
void expectBytesMatch(VolumeSource& src, const test::RefVolume& ref, uint32_t seed) {
    const Dims3 d = ref.dims;
    const size_t es = ref.elementSize();
    std::vector<unsigned char> all(ref.native.size());
    ASSERT_TRUE(src.readSlabNative(0, d.z, all.data()).ok());
    ASSERT_TRUE(all == ref.native) << "whole volume differs";
    std::mt19937 rng(seed);
    for (int i = 0; i < 12; ++i) {
        Box3 b;
        for (int a = 0; a < 3; ++a) {
            const int64_t lo = std::uniform_int_distribution<int64_t>(0, d[a] - 1)(rng);
            const int64_t hi = std::uniform_int_distribution<int64_t>(lo + 1, d[a])(rng);
            (a == 0 ? b.lo.x : a == 1 ? b.lo.y : b.lo.z) = lo;
            (a == 0 ? b.hi.x : a == 1 ? b.hi.y : b.hi.z) = hi;
        }
        std::vector<unsigned char> got(static_cast<size_t>(b.count()) * es);
        ASSERT_TRUE(src.readBoxNative(b, got.data()).ok());
        ASSERT_TRUE(got == ref.box(b)) << "box " << toString(b.lo) << ".." << toString(b.hi);
    }
}

void checkEntries(const std::string& suffix, int expectAtLeast) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    int checked = 0;
    uint32_t seed = 900;
    for (const Entry& e : manifest(f)) {
        if (!e.file.ends_with(suffix)) continue;
        SCOPED_TRACE(e.file + " " + e.array + " " + e.type + " " + toString(e.dims) + " x" +
                     std::to_string(e.steps));
        const auto type = parseScalarType(e.type);
        ASSERT_TRUE(type.has_value()) << e.type;
        const std::string bytes = test::readFile(f.file(e.truth));
        const size_t stepBytes = static_cast<size_t>(e.dims.count()) * scalarSize(*type);
        ASSERT_EQ(bytes.size(), stepBytes * static_cast<size_t>(e.steps));
        for (int64_t t = 0; t < e.steps; ++t) {
            auto src = openVolume(f.file(e.file), optionsFor(e, t));
            ASSERT_TRUE(src.ok()) << src.status().toString();
            EXPECT_EQ((*src)->fileTimeSteps(), e.steps);
            const VolumeInfo& info = (*src)->info();
            for (int i = 0; i < 3; ++i) {
                EXPECT_NEAR(info.spacing[i], e.spacing[i], 1e-4 * std::abs(e.spacing[i]));
                EXPECT_NEAR(info.origin[i], e.origin[i], 1e-5 * (1 + std::abs(e.origin[i])));
                EXPECT_EQ(info.direction[static_cast<size_t>(i * 4)], e.flip[i] ? -1.0 : 1.0);
            }
            test::RefVolume ref{e.dims, *type, {}};
            ref.native.assign(bytes.begin() + static_cast<std::ptrdiff_t>(stepBytes * t),
                              bytes.begin() + static_cast<std::ptrdiff_t>(stepBytes * (t + 1)));
            if (e.nan)
                expectBytesMatch(**src, ref, ++seed);
            else
                test::expectSourceMatches(**src, ref, ++seed);
        }
        ++checked;
    }
    EXPECT_GE(checked, expectAtLeast);
}

TEST(ArrayFormats, Hdf5FromH5pyReadsBackVoxelByVoxel) { checkEntries(".h5", 22); }

TEST(ArrayFormats, NetcdfFromNetcdf4ReadsBackVoxelByVoxel) { checkEntries(".nc", 16); }

TEST(ArrayFormats, FourDimensionalFilesAndFoldersAreSeries) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    int fourD = 0;
    for (const Entry& e : manifest(f)) {
        if (e.steps < 2) continue;
        auto series = Series::open(f.file(e.file), optionsFor(e));
        ASSERT_TRUE(series.ok()) << series.status().toString();
        EXPECT_EQ(series->steps(), e.steps) << e.file;
        EXPECT_EQ(series->info().dims, e.dims) << e.file;
        auto last = series->openStep(e.steps - 1);
        ASSERT_TRUE(last.ok()) << last.status().toString();
        ++fourD;
    }
    EXPECT_GE(fourD, 6);

    // A folder of NetCDF files, one step each, in natural order (step_0, step_5, step_10).
    auto series = Series::open(f.file("nc_series"));
    ASSERT_TRUE(series.ok()) << series.status().toString();
    ASSERT_EQ(series->steps(), 3);
    const std::string truth = test::readFile(f.file("nc_series_truth.bin"));
    const Dims3 d{5, 4, 3};
    ASSERT_EQ(truth.size(), static_cast<size_t>(3 * d.count()) * 4);
    for (int64_t t = 0; t < 3; ++t) {
        auto src = series->openStep(t);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        ASSERT_EQ((*src)->info().dims, d);
        std::vector<float> got(static_cast<size_t>(d.count()));
        ASSERT_TRUE((*src)->readSlab(0, d.z, got.data()).ok());
        EXPECT_EQ(std::memcmp(got.data(), truth.data() + t * d.count() * 4, got.size() * 4), 0)
            << "step " << t;
    }
}

TEST(ArrayFormats, SeveralCandidatesNeedArray) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    const std::string h5 = f.file("h5_multi.h5");
    auto r = openVolume(h5);
    test::expectError(r, StatusCode::kInvalidArgument, h5, "--array");
    EXPECT_TRUE(test::contains(r.status().message(), "/alpha (3, 4, 5)")) << r.status().message();
    EXPECT_TRUE(test::contains(r.status().message(), "/group/beta (2, 6, 7)"));
    EXPECT_FALSE(test::contains(r.status().message(), "plane"));
    auto beta = test::openNamed(h5, "group/beta");  // the leading '/' is optional
    ASSERT_TRUE(beta.ok()) << beta.status().toString();
    EXPECT_EQ((*beta)->info().arrayName, "/group/beta");
    EXPECT_EQ((*beta)->info().format, "hdf5");

    const std::string nc = f.file("nc_multi.nc");
    auto n = openVolume(nc);
    test::expectError(n, StatusCode::kInvalidArgument, nc,
                      "choose one with --array: U (3, 4, 5), V");
    auto v = test::openNamed(nc, "V");
    ASSERT_TRUE(v.ok()) << v.status().toString();
    EXPECT_EQ(test::volumeStats(**v).mean, 2.0);
    test::expectError(test::openNamed(nc, "name"), StatusCode::kUnsupported, nc, "char");
}

TEST(ArrayFormats, TimeAxisOverride) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    const std::string h5 = f.file("h5_labels.h5");
    OpenOptions o;
    o.timeAxis = "1";  // by index: the same axis as the label "time"
    auto byIndex = openVolume(h5, o);
    ASSERT_TRUE(byIndex.ok()) << byIndex.status().toString();
    EXPECT_EQ((*byIndex)->fileTimeSteps(), 3);
    EXPECT_EQ((*byIndex)->info().dims, (Dims3{6, 5, 4}));
    o.timeAxis = "none";
    test::expectError(openVolume(h5, o), StatusCode::kUnsupported, h5, "4 spatial axes");
    o.timeAxis = "depth";
    test::expectError(openVolume(h5, o), StatusCode::kNotFound, h5, "axes: z, time, y, x");
    o.timeAxis = "7";
    test::expectError(openVolume(h5, o), StatusCode::kOutOfRange, h5, "--time-axis 7");
    o.timeAxis.clear();
    o.timeStep = 9;
    test::expectError(openVolume(h5, o), StatusCode::kOutOfRange, h5, "time step 9");

    // NetCDF: the unlimited "time" made a volume with --time-axis none is refused as 4 spatial
    // axes; "lev" as time gives a series of 5 (time, lat, lon) volumes.
    const std::string nc = f.file("nc_packed4.nc");
    OpenOptions p;
    p.arrayName = "packed";
    p.timeAxis = "lev";
    auto lev = openVolume(nc, p);
    ASSERT_TRUE(lev.ok()) << lev.status().toString();
    EXPECT_EQ((*lev)->fileTimeSteps(), 5);
    EXPECT_EQ((*lev)->info().dims, (Dims3{7, 6, 2}));
}

TEST(ArrayFormats, PackedValuesAreFloatWithNaNBackground) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    for (const char* name : {"nc_packed4.nc", "nc_packed3.nc"}) {
        auto src = test::openNamed(f.file(name), "packed");
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().type, ScalarType::kFloat32);
        EXPECT_FALSE((*src)->info().hasScaling());  // applied by the reader, not the caller
        std::vector<float> v(static_cast<size_t>((*src)->info().dims.count()));
        ASSERT_TRUE((*src)->readSlab(0, (*src)->info().dims.z, v.data()).ok());
        int nan = 0;
        for (float x : v) nan += std::isnan(x) ? 1 : 0;
        EXPECT_GT(nan, 0) << name;
    }
}

TEST(ArrayFormats, HostileFilesGiveOneLineNamingTheFile) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    const std::string lzf = f.file("h5_lzf.h5");
    test::expectError(openVolume(lzf), StatusCode::kUnsupported, lzf, "lzf");
    const std::string compound = f.file("h5_compound.h5");
    test::expectError(openVolume(compound), StatusCode::kNotFound, compound,
                      "no 3D or 4D numeric dataset");
    test::expectError(test::openNamed(compound, "data"), StatusCode::kUnsupported, compound,
                      "compound");
    const std::string huge = f.file("h5_huge.h5");
    test::expectError(openVolume(huge), StatusCode::kResourceExhausted, huge, "exceed the limit");
    const std::string missing = f.file("h5_multi.h5");
    test::expectError(test::openNamed(missing, "/nope/data"), StatusCode::kNotFound, missing,
                      "no dataset named \"/nope/data\"");
    for (const char* name : {"h5_truncated.h5", "nc_truncated4.nc"}) {
        const std::string p = f.file(name);
        test::expectError(openVolume(p), StatusCode::kCorrupt, p, "truncated");
    }
    const std::string classic = f.file("nc_truncated3.nc");
    test::expectError(openVolume(classic), StatusCode::kCorrupt, classic, "file is truncated");
    const std::string nc = f.file("nc_multi.nc");
    test::expectError(test::openNamed(nc, "W"), StatusCode::kNotFound, nc,
                      "no variable named \"W\"");

    // Not HDF5 or NetCDF inside, named as both.
    for (const char* ext : {".h5", ".nc"}) {
        const std::string junk = f.file(std::string("junk") + ext);
        std::ofstream(junk) << "this is not an array file\n";
        const auto r = openVolume(junk);
        test::expectError(r, StatusCode::kCorrupt, junk, "cannot open as");
    }
}

TEST(ArrayFormats, CorruptChunkIsOneLineNamingTheFile) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    const std::string p = f.file("h5_corrupt_chunk.h5");
    auto src = openVolume(p);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const Dims3 d = (*src)->info().dims;
    std::vector<float> v(static_cast<size_t>(d.count()));
    const Status s = (*src)->readSlab(0, d.z, v.data());
    ASSERT_FALSE(s.ok()) << "the damaged chunk read without error";
    EXPECT_EQ(s.code(), StatusCode::kCorrupt) << s.message();
    EXPECT_TRUE(test::contains(s.message(), p)) << s.message();
    EXPECT_TRUE(test::contains(s.message(), "/data")) << s.message();
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
}

TEST(ArrayFormats, Netcdf4AndHdf5AreFoundByMagicUnderAnyName) {
    VS_REQUIRE_ARRAY_FIXTURES(f);
    for (const auto& [from, to, format] : {std::tuple{"nc_packed4.nc", "copy_of_nc4", "netcdf"},
                                           std::tuple{"nc_01.nc", "copy_of_classic", "netcdf"},
                                           std::tuple{"h5_00.h5", "copy_of_h5", "hdf5"}}) {
        fs::copy_file(f.file(from), f.file(to), fs::copy_options::overwrite_existing);
        OpenOptions o;
        if (std::string(from) == "nc_packed4.nc") o.arrayName = "packed";
        auto src = openVolume(f.file(to), o);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().format, format) << to;
    }
}

// The real WRF output: every 3D-in-time variable its sidecar describes, by --array, with the
// sidecar's shape and value range over all four steps.
TEST(ArrayFormats, WrfFileMatchesItsSidecar) {
    VS_REQUIRE_SHARED_DATA(root);
    const fs::path dir = root / "wrf_ci_test";
    if (!fs::exists(dir / "dataset.json")) GTEST_SKIP() << dir << " not found";
    std::ifstream in(dir / "dataset.json");
    const nlohmann::json meta = nlohmann::json::parse(in);
    const std::string path = (dir / "ci_test_file.nc").string();
    int checked = 0;
    for (const auto& [name, tc] : meta.at("temporal_coherence").items()) {
        SCOPED_TRACE(name);
        const auto shape = tc.at("shape_t_z_y_x").get<std::vector<int64_t>>();
        OpenOptions o;
        o.arrayName = name;
        auto series = Series::open(path, o);
        ASSERT_TRUE(series.ok()) << series.status().toString();
        ASSERT_EQ(series->steps(), shape[0]);
        EXPECT_EQ(series->info().dims, (Dims3{shape[3], shape[2], shape[1]}));
        double lo = INFINITY, hi = -INFINITY;
        for (int64_t t = 0; t < series->steps(); ++t) {
            auto src = series->openStep(t);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            const test::VolumeStats s = test::volumeStats(**src);
            lo = std::min(lo, s.min);
            hi = std::max(hi, s.max);
        }
        const double wantLo = tc.at("global_min").get<double>();
        const double wantHi = tc.at("global_max").get<double>();
        const double tol = 1e-6 * std::max(std::abs(wantLo), std::abs(wantHi));
        EXPECT_NEAR(lo, wantLo, tol);
        EXPECT_NEAR(hi, wantHi, tol);
        ++checked;
    }
    EXPECT_GE(checked, 5);
    // Without --array the file's eleven 3D fields are listed.
    test::expectError(openVolume(path), StatusCode::kInvalidArgument, path, "QVAPOR");
}

}  // namespace
}  // namespace vs::io
