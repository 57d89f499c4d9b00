// TIFF stacks: multi-page TIFFs and folders of 2D TIFF / PNG slices written by tifffile and Pillow
// (tests/io/write_tiff_fixtures.py) read back voxel by voxel (skipped visibly without the writer),
// and bad input (truncated file, a slice of another size, an RGB file) refused with one line.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "io/format_test_util.h"
#include "support/test_support.h"
#include "volstream/io/series.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;

constexpr const char* kPython = "/usr/bin/python3";

struct Fixtures {
    std::unique_ptr<test::TempDir> dir;
    std::string skipReason, error;
};

// Runs the writer once per test binary: importing numpy and tifffile dominates the cost.
const Fixtures& fixtures() {
    static const Fixtures f = [] {
        Fixtures out;
        if (!fs::exists(kPython)) {
            out.skipReason = std::string(kPython) + " not found";
            return out;
        }
        out.dir = std::make_unique<test::TempDir>();
        const fs::path script = test::sourceDir() / "tests" / "io" / "write_tiff_fixtures.py";
        const std::string cmd = std::string(kPython) + " '" + script.string() + "' '" +
                                out.dir->path().string() + "' 1717 > '" + out.dir->file("log.txt") +
                                "' 2>&1";
        const int rc = std::system(cmd.c_str());
        const int status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
        if (status == 3)
            out.skipReason = "python3-tifffile / numpy not importable by " + std::string(kPython);
        else if (status != 0)
            out.error = cmd + " failed (" + std::to_string(status) +
                        "): " + test::readFile(out.dir->file("log.txt"));
        return out;
    }();
    return f;
}

#define VS_REQUIRE_TIFF_FIXTURES(f)                          \
    const Fixtures& f = fixtures();                          \
    if (!f.skipReason.empty()) GTEST_SKIP() << f.skipReason; \
    ASSERT_TRUE(f.error.empty()) << f.error

struct Entry {
    std::string name, truth, type;
    Dims3 dims;
};

std::vector<Entry> manifest(const Fixtures& f) {
    std::ifstream in(f.dir->file("manifest.txt"));
    std::vector<Entry> out;
    std::string line;
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        std::istringstream s(line);
        Entry e;
        s >> e.name >> e.truth >> e.type >> e.dims.x >> e.dims.y >> e.dims.z;
        out.push_back(e);
    }
    return out;
}

TEST(TiffStack, ReadsTifffileAndPillowOutputVoxelByVoxel) {
    VS_REQUIRE_TIFF_FIXTURES(f);
    const std::vector<Entry> entries = manifest(f);
    ASSERT_GE(entries.size(), 6u);
    bool sawPng = false;
    for (const Entry& e : entries) {
        SCOPED_TRACE(e.name);
        sawPng |= e.name == "slices_png";
        auto src = openVolume(f.dir->file(e.name));
        ASSERT_TRUE(src.ok()) << src.status().message();
        const VolumeInfo& info = (*src)->info();
        EXPECT_EQ(info.dims, e.dims);
        EXPECT_STREQ(scalarTypeName(info.type), e.type.c_str());
        const std::string truth = test::readFile(f.dir->file(e.truth));
        const size_t es = scalarSize(info.type);
        const size_t slice = static_cast<size_t>(e.dims.sliceCount()) * es;
        ASSERT_EQ(truth.size(), slice * static_cast<size_t>(e.dims.z));
        std::string got(truth.size(), '\0');
        ASSERT_TRUE((*src)->readSlabNative(0, e.dims.z, got.data()).ok());
        EXPECT_TRUE(got == truth) << "whole volume differs";
        // A slab from the middle reads only its own pages (or files) and lands in place.
        const int64_t z0 = e.dims.z / 2, nz = std::min<int64_t>(2, e.dims.z - z0);
        std::string part(slice * static_cast<size_t>(nz), '\0');
        ASSERT_TRUE((*src)->readSlabNative(z0, nz, part.data()).ok());
        EXPECT_TRUE(part == truth.substr(slice * static_cast<size_t>(z0), part.size()));
        std::vector<double> asDouble(static_cast<size_t>(e.dims.sliceCount()));
        ASSERT_TRUE((*src)->readSlab(z0, 1, asDouble.data()).ok());
    }
    if (!sawPng) std::cout << "[ NOTE ] PNG slices not tested: Pillow not importable\n";
}

TEST(TiffStack, SliceFolderIsOneVolumeInNaturalOrderAndFolderOfStacksIsASeries) {
    VS_REQUIRE_TIFF_FIXTURES(f);
    // slice10.tif sorts before slice2.tif lexically; the truth is in natural order.
    auto src = openVolume(f.dir->file("slices_tif"));
    ASSERT_TRUE(src.ok()) << src.status().message();
    EXPECT_EQ((*src)->info().dims, (Dims3{6, 5, 12}));
    EXPECT_EQ((*src)->info().format, "slices");

    auto series = Series::open(f.dir->file("series_tif"));
    ASSERT_TRUE(series.ok()) << series.status().message();
    EXPECT_EQ(series->steps(), 2);
    auto one = Series::open(f.dir->file("slices_tif"));
    ASSERT_TRUE(one.ok()) << one.status().message();
    EXPECT_EQ(one->steps(), 1);
}

TEST(TiffStack, SliceOfAnotherSizeIsNamed) {
    VS_REQUIRE_TIFF_FIXTURES(f);
    const std::string dir = f.dir->file("odd_size");
    auto src = openVolume(dir);
    test::expectError(src, StatusCode::kInvalidArgument, dir, "s2.tif is 7x5");
}

TEST(TiffStack, RgbIsRefusedByName) {
    VS_REQUIRE_TIFF_FIXTURES(f);
    const std::string path = f.dir->file("rgb.tif");
    test::expectError(openVolume(path), StatusCode::kUnsupported, path, "has 3 channels");
}

TEST(TiffStack, TruncatedTiffIsRefusedAtOpen) {
    VS_REQUIRE_TIFF_FIXTURES(f);
    // libtiff alone would read these as fewer pages or as zeros.
    const std::string whole = test::readFile(f.dir->file("u16.tiff"));
    test::TempDir tmp;
    // Cut before a later page's directory, inside the first page's samples (tifffile writes
    // them after the first directory), inside the first directory.
    for (size_t keep : {whole.size() * 2 / 3, size_t(300), size_t(12)}) {
        SCOPED_TRACE(keep);
        const std::string path = tmp.file("cut" + std::to_string(keep) + ".tif");
        test::writeFile(path, whole.substr(0, keep));
        test::expectError(openVolume(path), StatusCode::kCorrupt, path, "truncated TIFF");
    }
}

TEST(TiffStack, SniffsTiffMagicWithoutExtension) {
    VS_REQUIRE_TIFF_FIXTURES(f);
    test::TempDir tmp;
    const std::string path = tmp.file("volume.dat");
    fs::copy_file(f.dir->file("be_u16.tif"), path);
    auto src = openVolume(path);
    ASSERT_TRUE(src.ok()) << src.status().message();
    EXPECT_EQ((*src)->info().dims, (Dims3{7, 6, 4}));
}

}  // namespace
}  // namespace vs::io
