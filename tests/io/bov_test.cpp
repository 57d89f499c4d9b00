// Tests of the BOV reader: header and data file, every DATA_FORMAT, both byte orders, BYTE_OFFSET,
// brick placement for zonal and nodal centering, sniffing, and bad headers.
#include <gtest/gtest.h>

#include "io/format_test_util.h"
#include "support/test_support.h"

namespace vs::io {
namespace {

using test::expectError;
using test::RefVolume;

std::string bovHeader(const Dims3& d, const std::string& format, const std::string& dataFile,
                      const std::string& extra = "") {
    return "# written by a test\nTIME: 1.5\nDATA_FILE: " + dataFile +
           "\nDATA_SIZE: " + std::to_string(d.x) + " " + std::to_string(d.y) + " " +
           std::to_string(d.z) + "\nDATA_FORMAT: " + format + "\nVARIABLE: chi\n" + extra;
}

TEST(BovReader, EveryFormatBothEndiansAndOffset) {
    test::TempDir dir;
    const std::pair<const char*, ScalarType> kFormats[] = {{"BYTE", ScalarType::kUInt8},
                                                           {"SHORT", ScalarType::kInt16},
                                                           {"INT", ScalarType::kInt32},
                                                           {"FLOAT", ScalarType::kFloat32},
                                                           {"DOUBLE", ScalarType::kFloat64}};
    uint32_t seed = 2000;
    for (const auto& [name, type] : kFormats) {
        for (Endian e : {Endian::kLittle, Endian::kBig}) {
            SCOPED_TRACE(std::string(name) + (e == Endian::kBig ? " big" : " little"));
            const RefVolume ref = test::randomVolume({5, 4, 6}, type, ++seed);
            test::writeFile(dir.file("data.bin"), std::string(13, 'p') + ref.bytes(e));
            const std::string p = dir.file("v.bov");
            test::writeFile(
                p, bovHeader(ref.dims, name, "data.bin",
                             std::string("DATA_ENDIAN: ") + (e == Endian::kBig ? "BIG" : "LITTLE") +
                                 "\nBYTE_OFFSET: 13\nDATA_COMPONENTS: 1\n"));
            auto src = openVolume(p);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            EXPECT_EQ((*src)->info().format, "bov");
            EXPECT_EQ((*src)->info().arrayName, "chi");
            test::expectSourceMatches(**src, ref, seed);
        }
    }
}

TEST(BovReader, BrickPlacementAndSniffing) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 5, 11}, ScalarType::kFloat32, 2020);
    test::writeFile(dir.file("d.raw"), ref.bytes(Endian::kLittle));
    // Zonal (the default): 4 cells span 2.0, samples at cell centres.
    test::writeFile(dir.file("z.bov"), bovHeader(ref.dims, "FLOAT", "d.raw",
                                                 "BRICK_ORIGIN: 1 -2 0\nBRICK_SIZE: 2 10 5.5\n"));
    auto src = openVolume(dir.file("z.bov"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{0.5, 2, 0.5}));
    EXPECT_EQ((*src)->info().origin, (std::array<double, 3>{1.25, -1, 0.25}));
    // Nodal: the samples are corners, so 4 samples span 3 steps.
    test::writeFile(dir.file("n.bov"),
                    bovHeader(ref.dims, "FLOAT", "d.raw",
                              "BRICK_ORIGIN: 1 -2 0\nBRICK_SIZE: 3 8 5\nCENTERING: nodal\n"));
    src = openVolume(dir.file("n.bov"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{1, 2, 0.5}));
    EXPECT_EQ((*src)->info().origin, (std::array<double, 3>{1, -2, 0}));
    test::expectSourceMatches(**src, ref, 2021);
    // A BOV header under another name is found by its keywords.
    test::writeFile(dir.file("header.txt"), bovHeader(ref.dims, "FLOAT", "d.raw"));
    src = openVolume(dir.file("header.txt"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().format, "bov");
}

TEST(BovReader, BadHeadersNameTheFileAndTheProblem) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 4, 4}, ScalarType::kInt16, 2030);
    test::writeFile(dir.file("d.raw"), ref.bytes(Endian::kLittle));
    auto check = [&](const std::string& name, const std::string& text, StatusCode code,
                     const std::string& what) {
        SCOPED_TRACE(name);
        const std::string p = dir.file(name);
        test::writeFile(p, text);
        expectError(openVolume(p), code, p, what);
    };
    check("missing.bov", bovHeader(ref.dims, "SHORT", "absent.raw"), StatusCode::kNotFound,
          "absent.raw");
    check("trunc.bov", bovHeader({4, 4, 5}, "SHORT", "d.raw"), StatusCode::kCorrupt, "truncated");
    check("format.bov", bovHeader(ref.dims, "QUAD", "d.raw"), StatusCode::kUnsupported, "QUAD");
    check("comps.bov", bovHeader(ref.dims, "SHORT", "d.raw", "DATA_COMPONENTS: 3\n"),
          StatusCode::kUnsupported, "DATA_COMPONENTS 3");
    check("complex.bov", bovHeader(ref.dims, "FLOAT", "d.raw", "DATA_COMPONENTS: COMPLEX\n"),
          StatusCode::kUnsupported, "DATA_COMPONENTS 2");
    check("huge.bov", bovHeader({1 << 30, 1 << 30, 1 << 30}, "SHORT", "d.raw"),
          StatusCode::kResourceExhausted, "exceed");
    check("bricklets.bov", bovHeader(ref.dims, "SHORT", "d.raw", "DATA_BRICKLETS: 2 2 2\n"),
          StatusCode::kUnsupported, "DATA_BRICKLETS");
    check("pattern.bov", bovHeader(ref.dims, "SHORT", "step%04d.raw"), StatusCode::kUnsupported,
          "step%04d.raw");
    check("endian.bov", bovHeader(ref.dims, "SHORT", "d.raw", "DATA_ENDIAN: MIDDLE\n"),
          StatusCode::kCorrupt, "MIDDLE");
    check("nosize.bov", "DATA_FILE: d.raw\nDATA_FORMAT: SHORT\n", StatusCode::kCorrupt,
          "DATA_SIZE");
    check("badsize.bov", "DATA_FILE: d.raw\nDATA_SIZE: 4 4\nDATA_FORMAT: SHORT\n",
          StatusCode::kCorrupt, "3 values");
    check("nocolon.bov", "DATA_FILE d.raw\n", StatusCode::kCorrupt, "KEY: value");
    // Headerless data under a .bov name (as chi_field_chunk is): the message points to raw.
    check("data.bov", ref.bytes(Endian::kLittle), StatusCode::kCorrupt, "--dims");
}

TEST(BovReader, RealChiChunkIsRawDataNotAHeader) {
    VS_REQUIRE_SHARED_DATA(root);
    const std::string path = (root / "chi_field_chunk" / "chi_chunk_0_700_0_50x50x50.bov").string();
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not in the data folder";
    expectError(openVolume(path), StatusCode::kCorrupt, path, "--dims and --type");
    // Its sidecar says: 50^3 float32 little-endian, min 44.66986846923828, max 103532040.
    OpenOptions o;
    o.raw = true;
    o.rawDims = {50, 50, 50};
    o.rawType = ScalarType::kFloat32;
    auto src = openVolume(path, o);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const test::VolumeStats s = test::volumeStats(**src);
    EXPECT_FLOAT_EQ(static_cast<float>(s.min), 44.66986846923828f);
    EXPECT_FLOAT_EQ(static_cast<float>(s.max), 103532040.0f);
}

}  // namespace
}  // namespace vs::io
