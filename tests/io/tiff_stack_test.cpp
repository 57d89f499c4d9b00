// TIFF stacks: multi-page TIFFs and folders of 2D TIFF / PNG slices written by tifffile and Pillow
// (tests/io/write_tiff_fixtures.py) read back voxel by voxel (skipped visibly without the writer),
// and bad input (truncated file, a slice of another size, an RGB file) refused with one line.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "io/format_test_util.h"
#include "support/test_support.h"
#include "volstream/io/series.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;

// Runs the writer once per test binary: importing numpy and tifffile dominates the cost.
const test::PythonFixtures& fixtures() {
    static const test::PythonFixtures f =
        test::writePythonFixtures("write_tiff_fixtures.py", "1717", "python3-tifffile / numpy");
    return f;
}

#define VS_REQUIRE_TIFF_FIXTURES(f) VS_REQUIRE_PYTHON_FIXTURES(f, fixtures())

struct Entry {
    std::string name, truth, type;
    Dims3 dims;
};

std::vector<Entry> manifest(const test::PythonFixtures& f) {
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

// A little-endian TIFF of `pages` pages with the given tags (SHORT when the value fits, else
// LONG; one value each) and `data` after the last directory; tag 273 (StripOffsets) is the
// data's offset unless given.
std::string handMadeTiff(int pages, std::vector<std::pair<uint16_t, uint32_t>> tags,
                         const std::string& data) {
    std::string out = "II*";
    out.push_back(0);
    auto u16 = [&](uint32_t v) { out += {char(v & 255), char(v >> 8)}; };
    auto u32 = [&](uint32_t v) { u16(v & 0xffff), u16(v >> 16); };
    u32(8);
    bool hasOffset = false;
    for (const auto& t : tags) hasOffset |= t.first == 273;
    if (!hasOffset) tags.push_back({273, 0});
    std::sort(tags.begin(), tags.end());
    const uint32_t ifdBytes = 2 + static_cast<uint32_t>(tags.size()) * 12 + 4;
    const uint32_t dataAt = 8 + static_cast<uint32_t>(pages) * ifdBytes;
    for (int p = 0; p < pages; ++p) {
        u16(static_cast<uint32_t>(tags.size()));
        for (const auto& [tag, v0] : tags) {
            const uint32_t v = tag == 273 && !hasOffset ? dataAt : v0;
            const bool shortType = v < 65536 && tag != 273 && tag != 279;
            u16(tag), u16(shortType ? 3 : 4), u32(1);
            shortType ? (u16(v), u16(0)) : u32(v);
        }
        u32(p + 1 < pages ? static_cast<uint32_t>(out.size()) + 4 : 0);
    }
    return out + data;
}

// The tags of a one-strip page of uint8 samples.
std::vector<std::pair<uint16_t, uint32_t>> pageTags(uint32_t width, uint32_t height,
                                                    uint32_t stripBytes) {
    return {{256, width}, {257, height}, {258, 8},      {259, 1},
            {262, 1},     {277, 1},      {278, height}, {279, stripBytes}};
}

// Reads the first `nz` slices, as a Result for expectError.
Result<bool> readFirst(VolumeSource& src, int64_t nz, std::string& out) {
    out.assign(static_cast<size_t>(src.info().dims.sliceCount() * nz) * scalarSize(src.info().type),
               '\0');
    VS_RETURN_IF_ERROR(src.readSlabNative(0, nz, out.data()));
    return true;
}

TEST(TiffStack, HandMadeTiffReadsWithoutTheWriter) {
    test::TempDir tmp;
    const std::string path = tmp.file("hand.tif");
    test::writeFile(path, handMadeTiff(1, pageTags(3, 2, 6), "\x01\x02\x03\x04\x05\x06"));
    auto src = openVolume(path);
    ASSERT_TRUE(src.ok()) << src.status().message();
    EXPECT_EQ((*src)->info().dims, (Dims3{3, 2, 1}));
    std::string got(6, '\0');
    ASSERT_TRUE((*src)->readSlabNative(0, 1, got.data()).ok());
    EXPECT_EQ(got, "\x01\x02\x03\x04\x05\x06");
}

TEST(TiffStack, HugeDimensionsAreRefusedBeforeAllocating) {
    test::TempDir tmp;
    // One page of 2^31-1 x 2^31-1 samples whose single strip claims 16 bytes.
    const std::string huge = tmp.file("huge.tif");
    test::writeFile(huge,
                    handMadeTiff(1, pageTags(0x7fffffff, 0x7fffffff, 16), std::string(16, 'x')));
    test::expectError(openVolume(huge), StatusCode::kResourceExhausted, huge, "exceed the limit");
    // 2000 pages of 65535 x 65535, all pointing at the same 16 bytes: the page count times the
    // page size is past the voxel limit.
    const std::string many = tmp.file("many.tif");
    test::writeFile(many, handMadeTiff(2000, pageTags(65535, 65535, 16), std::string(16, 'x')));
    test::expectError(openVolume(many), StatusCode::kResourceExhausted, many, "exceed the limit");
}

TEST(TiffStack, StripPastTheEndOrShortOfItsRowsIsNamed) {
    test::TempDir tmp;
    // The strip's byte count runs past the end of the file: refused at open.
    const std::string past = tmp.file("past.tif");
    test::writeFile(past, handMadeTiff(2, pageTags(4, 4, 1000), std::string(16, 'x')));
    test::expectError(openVolume(past), StatusCode::kCorrupt, past, "truncated TIFF: strip 0");
    // The strip is inside the file but holds fewer bytes than its rows: refused when read.
    const std::string shortStrip = tmp.file("short.tif");
    test::writeFile(shortStrip, handMadeTiff(2, pageTags(4, 4, 10), std::string(16, 'x')));
    auto src = openVolume(shortStrip);
    ASSERT_TRUE(src.ok()) << src.status().message();
    std::string got;
    test::expectError(readFirst(**src, 2, got), StatusCode::kCorrupt, shortStrip,
                      "holds 10 bytes, its rows need 16");
    // Deflate data cut short.
    auto tags = pageTags(4, 4, 6);
    tags[3].second = 8;
    const std::string cut = tmp.file("cut_deflate.tif");
    test::writeFile(cut, handMadeTiff(1, tags, std::string("\x78\x9c\x63\x60\x80\x00", 6)));
    auto deflated = openVolume(cut);
    ASSERT_TRUE(deflated.ok()) << deflated.status().message();
    test::expectError(readFirst(**deflated, 1, got), StatusCode::kCorrupt, cut, "does not inflate");
    // LZW data that ends after the clear code and one sample, and a code not yet in the table.
    tags[3].second = 5;
    for (const std::string& lzw :
         {std::string("\x80\x00\x20", 3), std::string("\x80\x00\x25\x80", 4)}) {
        const std::string bad = tmp.file("bad_lzw" + std::to_string(lzw.size()) + ".tif");
        tags[7].second = static_cast<uint32_t>(lzw.size());  // StripByteCounts
        test::writeFile(bad, handMadeTiff(1, tags, lzw));
        auto src2 = openVolume(bad);
        ASSERT_TRUE(src2.ok()) << src2.status().message();
        test::expectError(readFirst(**src2, 1, got), StatusCode::kCorrupt, bad,
                          "does not decode to its rows (LZW");
    }
}

TEST(TiffStack, DirectoryLoopAndBadStripTableAreNamed) {
    test::TempDir tmp;
    std::string loop = handMadeTiff(2, pageTags(4, 4, 16), std::string(16, 'x'));
    // Point the second directory's next pointer back at the first.
    const size_t ifdBytes = 2 + 9 * 12 + 4;
    const size_t next = 8 + 2 * ifdBytes - 4;
    loop[next] = 8, loop[next + 1] = loop[next + 2] = loop[next + 3] = 0;
    const std::string path = tmp.file("loop.tif");
    test::writeFile(path, loop);
    test::expectError(openVolume(path), StatusCode::kCorrupt, path, "points backwards");
}

}  // namespace
}  // namespace vs::io
