// Regression tests for inputs the fuzz targets (tests/fuzz) found, rebuilt from their essential
// bytes, plus the hostile headers the targets check for: each must be refused with an error,
// before any allocation it would size.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <limits>

#include "support/test_support.h"
#include "volstream/io/codec.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

template <typename T>
void putAt(std::string& b, size_t at, T v) {
    ASSERT_LE(at + sizeof v, b.size());
    std::memcpy(&b[at], &v, sizeof v);
}
template <typename T>
T getAt(const std::string& b, size_t at) {
    T v;
    std::memcpy(&v, &b[at], sizeof v);
    return v;
}

// A valid two-step store with a few active voxels in one set.
std::string smallDthtStore(const std::string& path) {
    DthtHeader h;
    h.dims = {16, 16, 8};
    h.brick = 8;
    h.bins = 2;
    h.steps = 2;
    h.lambda = 0.01;
    h.rangeMin = 0.0;
    h.rangeMax = 1.0;
    h.listThreshold = 0.6;
    auto w = DthtWriter::create(path, h);
    EXPECT_TRUE(w.ok()) << w.status().message();
    const std::vector<uint32_t> index = {3, 17, 200};
    const std::vector<float> value = {0.1f, 0.25f, 0.4f};
    EXPECT_TRUE((*w)->addLeaf(DthtSetKind::kActive, 0, 0, 0, index, value).ok());
    EXPECT_TRUE((*w)->commit().ok());
    return test::readFile(path);
}

// fuzz_dtht crash-8b353843: a set table entry whose offset + bytes wraps past 2^64 passed the
// "inside the payload region" check, and readSet then sized a vector by the huge byte count
// (std::length_error: abort). Fixed in DthtReader::open (io/src/dtht_format.cpp).
TEST(FuzzRegressionTest, DthtSetEntryWhoseEndWrapsIsRefusedAtOpen) {
    test::TempDir dir;
    const std::string path = dir.file("wrap.dtht");
    std::string b = smallDthtStore(path);
    ASSERT_TRUE(DthtReader::open(path).ok());
    const uint64_t tableAt = getAt<uint64_t>(b, 160);
    const uint64_t entries = getAt<uint64_t>(b, 168);
    ASSERT_EQ(getAt<uint64_t>(b, tableAt + 8) > 0, true);  // entry 0 is the non-empty set
    // bytes = 2^64 - 64: offset (256) + bytes wraps to 192, below the table offset.
    putAt<uint64_t>(b, tableAt + 8, std::numeric_limits<uint64_t>::max() - 63);
    putAt<uint64_t>(b, 176, checksum64(&b[tableAt], entries * kDthtSetEntryBytes));
    putAt<uint64_t>(b, 248, checksum64(b.data(), 248));
    test::writeFile(path, b);

    auto r = DthtReader::open(path);
    ASSERT_FALSE(r.ok()) << "a set running past the end of the file was accepted";
    EXPECT_EQ(r.status().code(), StatusCode::kCorrupt);
    EXPECT_NE(r.status().message().find("set table entry 0"), std::string::npos)
        << r.status().message();
}

TEST(FuzzRegressionTest, DthtSetOffsetPastTheTableIsRefused) {
    test::TempDir dir;
    const std::string path = dir.file("offset.dtht");
    std::string b = smallDthtStore(path);
    const uint64_t tableAt = getAt<uint64_t>(b, 160);
    const uint64_t entries = getAt<uint64_t>(b, 168);
    putAt<uint64_t>(b, tableAt, std::numeric_limits<uint64_t>::max() - 7);  // offset
    putAt<uint64_t>(b, 176, checksum64(&b[tableAt], entries * kDthtSetEntryBytes));
    putAt<uint64_t>(b, 248, checksum64(b.data(), 248));
    test::writeFile(path, b);
    auto r = DthtReader::open(path);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kCorrupt);
}

// fuzz_dtht oom-e273e5b4: a header claiming a huge grid (each axis within the 2^40 limit) on a
// tiny file passed open, and ActiveSet then sized its per-brick state by it (a 1.3 GB malloc).
// Fixed in validateHeader (io/src/dtht_format.cpp): the brick count is bounded at open.
TEST(FuzzRegressionTest, DthtHeaderWithHugeGridIsRefusedAtOpen) {
    test::TempDir dir;
    const std::string path = dir.file("grid.dtht");
    for (const Dims3 d : {Dims3{int64_t(1) << 40, int64_t(1) << 40, int64_t(1) << 40},
                          Dims3{int64_t(1) << 20, int64_t(1) << 20, 8}}) {
        std::string b = smallDthtStore(path);
        putAt<int64_t>(b, 16, d.x);
        putAt<int64_t>(b, 24, d.y);
        putAt<int64_t>(b, 32, d.z);
        putAt<uint64_t>(b, 248, checksum64(b.data(), 248));
        test::writeFile(path, b);
        auto r = DthtReader::open(path);
        ASSERT_FALSE(r.ok()) << toString(d);
        EXPECT_EQ(r.status().code(), StatusCode::kCorrupt);
    }
}

// The hostile headers fuzz_nrrd / fuzz_raw start from: 2^40 voxels per axis, products that
// overflow 64 bits, offsets past the end. A few bytes of file, so anything that allocated by the
// header would fail with bad_alloc instead of a Status.
TEST(FuzzRegressionTest, NrrdWithHugeSizesIsRefused) {
    test::TempDir dir;
    for (const char* sizes : {"1099511627776 1099511627776 1", "4294967296 4294967296 4294967296",
                              "-5 3 3", "9223372036854775807 2 1"}) {
        const std::string path = dir.file("huge.nrrd");
        test::writeFile(path, std::string("NRRD0004\ntype: float\ndimension: 3\nsizes: ") + sizes +
                                  "\nendian: little\nencoding: raw\n\n0123456789abcdef");
        auto src = openVolume(path);
        EXPECT_FALSE(src.ok()) << sizes;
    }
}

TEST(FuzzRegressionTest, RawWithOverflowingOptionsIsRefused) {
    test::TempDir dir;
    const std::string path = dir.file("small.raw");
    test::writeFile(path, std::string(64, '\x5a'));
    struct Case {
        Dims3 dims;
        uint64_t offset;
    };
    for (const Case& c : {Case{{int64_t(1) << 40, int64_t(1) << 40, 1}, 0},
                          Case{{int64_t(1) << 21, int64_t(1) << 21, int64_t(1) << 21}, 0},
                          Case{{4, 4, 1}, std::numeric_limits<uint64_t>::max() - 8},
                          Case{{4, 4, 1}, 1000}, Case{{0, 4, 4}, 0}}) {
        OpenOptions o;
        o.raw = true;
        o.rawDims = c.dims;
        o.rawType = ScalarType::kFloat64;
        o.rawOffset = c.offset;
        EXPECT_FALSE(openVolume(path, o).ok()) << toString(c.dims) << " offset " << c.offset;
    }
}

// fuzz_vti crash-69bc3452: a Piece Extent of "0 53333333333333333333333 0 4 0 3" was converted
// to int64 before its range was checked (undefined; UBSan: "outside the range of representable
// values of type 'long'"). Fixed in parseExtent (io/src/vti_reader.cpp): range first, NaN out.
TEST(FuzzRegressionTest, VtiExtentOutsideInt64IsRefused) {
    test::TempDir dir;
    std::string values;
    for (int i = 0; i < 6 * 5 * 4; ++i) values += std::to_string(i % 7) + " ";
    auto doc = [&](const std::string& whole, const std::string& piece) {
        return "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\" "
               "byte_order=\"LittleEndian\" header_type=\"UInt32\">\n<ImageData WholeExtent=\"" +
               whole + "\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n<Piece Extent=\"" + piece +
               "\">\n<PointData Scalars=\"v\">\n<DataArray type=\"Float32\" Name=\"v\" "
               "format=\"ascii\">\n" +
               values + "\n</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n";
    };
    const std::string good = "0 5 0 4 0 3";
    const std::string path = dir.file("extent.vti");
    test::writeFile(path, doc(good, good));
    ASSERT_TRUE(openVolume(path).ok());  // the document itself is fine
    for (const char* bad : {"0 53333333333333333333333 0 4 0 3", "0 5 0 4 0 -9.3e18",
                            "0 5 0 nan 0 3", "0 inf 0 4 0 3", "0 5.5 0 4 0 3"}) {
        for (bool inPiece : {false, true}) {
            test::writeFile(path, inPiece ? doc(good, bad) : doc(bad, good));
            auto src = openVolume(path);
            ASSERT_FALSE(src.ok()) << bad;
            EXPECT_EQ(src.status().code(), StatusCode::kCorrupt) << src.status().toString();
            EXPECT_NE(src.status().message().find("not six integers"), std::string::npos)
                << src.status().message();
        }
    }
}

// fuzz_metaimage oom: "DimSize = 16 13333333332 5" with a few bytes of zlib data passed the voxel
// limit (1.07e12) and sized a 213 GB slice buffer on the first read. Deflate cannot expand more
// than 1032:1, so such a header is refused at open, for every reader of compressed payloads.
TEST(FuzzRegressionTest, CompressedPayloadTooSmallForItsHeaderIsRefusedAtOpen) {
    test::TempDir dir;
    const std::string z = test::zlibBytes(std::string(64, '\0'));
    const std::string mha = dir.file("oom.mha");
    test::writeFile(mha,
                    "NDims = 3\nDimSize = 16 13333333332 5\nElementType = MET_UCHAR\n"
                    "CompressedData = True\nElementDataFile = LOCAL\n" +
                        z);
    auto src = openVolume(mha);
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kCorrupt) << src.status().toString();
    EXPECT_NE(src.status().message().find("oom.mha"), std::string::npos);
    EXPECT_NE(src.status().message().find("1032:1"), std::string::npos) << src.status().message();

    // The same for a gzip NRRD; a payload that does fit its header still opens.
    const std::string nrrd = dir.file("oom.nrrd");
    const std::string head = "NRRD0004\ntype: uint8\ndimension: 3\nencoding: gzip\nsizes: ";
    test::writeFile(nrrd, head + "4096 4096 4096\n\n" + test::gzipBytes(std::string(64, '\0')));
    src = openVolume(nrrd);
    ASSERT_FALSE(src.ok());
    EXPECT_NE(src.status().message().find("1032:1"), std::string::npos) << src.status().message();
    test::writeFile(nrrd, head + "4 4 4\n\n" + test::gzipBytes(std::string(64, '\0')));
    EXPECT_TRUE(openVolume(nrrd).ok());
}

// fuzz_netcdf oom-888782dd: a classic NetCDF header whose variable claims 83 886 080 dimensions
// made libnetcdf allocate 335 MB inside nc_open. Counts in a classic header are now checked
// against the file's bytes before the library sees it.
TEST(FuzzRegressionTest, NetcdfClassicCountsBeyondTheFileAreRefused) {
    auto be32 = [](uint32_t v) {
        std::string b(4, '\0');
        for (int i = 0; i < 4; ++i) b[size_t(i)] = char((v >> (24 - 8 * i)) & 0xff);
        return b;
    };
    auto name = [&](const std::string& n) {
        return be32(uint32_t(n.size())) + n + std::string((4 - n.size() % 4) % 4, '\0');
    };
    const std::string dims = be32(0x0a) + be32(1) + name("x") + be32(4);
    const std::string absent = be32(0) + be32(0);
    const std::string goodVar =
        name("v") + be32(1) + be32(0) + absent + be32(5) + be32(16) + be32(0);
    test::TempDir dir;
    const std::string path = dir.file("counts.nc");
    auto refused = [&](const std::string& header, const std::string& what, size_t pad = 64) {
        SCOPED_TRACE(what);
        test::writeFile(path, header + std::string(pad, '\0'));
        auto src = openVolume(path);
        ASSERT_FALSE(src.ok());
        EXPECT_EQ(src.status().code(), StatusCode::kCorrupt) << src.status().toString();
        EXPECT_NE(src.status().message().find(what), std::string::npos) << src.status().message();
        EXPECT_NE(src.status().message().find("counts.nc"), std::string::npos);
    };
    const std::string cdf1 = std::string("CDF\x01", 4) + be32(0);
    refused(cdf1 + be32(0x0a) + be32(0x7fffffff), "2147483647 dimensions");
    refused(cdf1 + dims + be32(0x0c) + be32(0x10000000), "268435456 global attributes");
    refused(cdf1 + dims + absent + be32(0x0b) + be32(1) + name("v") + be32(0x05000000),
            "83886080 dimensions");
    refused(cdf1 + dims + be32(0x0c) + be32(1) + name("a") + be32(4) + be32(0x20000000),
            "an attribute of 536870912 values");
    refused(cdf1 + dims + absent + be32(0x0b) + be32(40000000) + goodVar, "40000000 variables");
    // fuzz_netcdf oom-514deaaa: a header that ends inside its dimension list (libnetcdf went on
    // and read a 721 MB name from past the end).
    refused(cdf1 + be32(0x0a) + be32(1) + name("abcdefgh"), "header is truncated", 0);
    // fuzz_netcdf oom-e0aa7c4a: a name of 1.1 GB.
    refused(cdf1 + be32(0x0a) + be32(1) + be32(0x44494d45), "a name of 1145654597 bytes");
}

// The inputs the fuzz targets found that crashed a library or sized a huge allocation inside
// one, kept as files (tests/fuzz/regressions, named by target, kind and hash): each must be
// refused at open with one line naming it. The HDF5 one crashed libhdf5 1.10.8 inside
// H5Lvisit and H5Ovisit with H5O_INFO_BASIC; visiting with H5O_INFO_ALL makes the library
// check the objects first and fail cleanly.
TEST(FuzzRegressionTest, FoundInputsAreRefusedAtOpen) {
    const std::filesystem::path dir = test::sourceDir() / "tests" / "fuzz" / "regressions";
    int seen = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
        SCOPED_TRACE(e.path().string());
        ++seen;
        auto src = openVolume(e.path().string());
        ASSERT_FALSE(src.ok());
        EXPECT_NE(src.status().message().find(e.path().filename().string()), std::string::npos)
            << src.status().message();
        EXPECT_EQ(src.status().message().find('\n'), std::string::npos) << src.status().message();
    }
    EXPECT_GE(seen, 4);
}

}  // namespace
}  // namespace vs::io
