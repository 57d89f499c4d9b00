// Tests of the MetaImage reader: .mha and .mhd + data file, every element type, both byte orders,
// zlib, HeaderSize, geometry, the real vtk_head_mr, and the ways a header can be wrong.
#include <gtest/gtest.h>

#include <cmath>

#include "io/format_test_util.h"
#include "support/test_support.h"

namespace vs::io {
namespace {

using test::expectError;
using test::RefVolume;

std::string metType(ScalarType t) {
    switch (t) {
        case ScalarType::kUInt8:
            return "MET_UCHAR";
        case ScalarType::kInt8:
            return "MET_CHAR";
        case ScalarType::kUInt16:
            return "MET_USHORT";
        case ScalarType::kInt16:
            return "MET_SHORT";
        case ScalarType::kUInt32:
            return "MET_UINT";
        case ScalarType::kInt32:
            return "MET_INT";
        case ScalarType::kUInt64:
            return "MET_ULONG_LONG";
        case ScalarType::kInt64:
            return "MET_LONG_LONG";
        case ScalarType::kFloat32:
            return "MET_FLOAT";
        case ScalarType::kFloat64:
            return "MET_DOUBLE";
    }
    return "";
}

std::string header(const Dims3& d, ScalarType t, bool msb, const std::string& extra,
                   const std::string& dataFile) {
    return "ObjectType = Image\nNDims = 3\nDimSize = " + std::to_string(d.x) + " " +
           std::to_string(d.y) + " " + std::to_string(d.z) + "\nElementType = " + metType(t) +
           "\nElementByteOrderMSB = " + (msb ? "True" : "False") + "\n" + extra +
           "ElementDataFile = " + dataFile + "\n";
}

TEST(MetaImageReader, EveryTypeBothByteOrdersLocalAndSeparate) {
    test::TempDir dir;
    uint32_t seed = 1700;
    for (ScalarType t : test::allScalarTypes()) {
        for (bool msb : {false, true}) {
            SCOPED_TRACE(std::string(scalarTypeName(t)) + (msb ? " msb" : " lsb"));
            const RefVolume ref = test::randomVolume({7, 5, 4}, t, ++seed);
            const Endian e = msb ? Endian::kBig : Endian::kLittle;
            const std::string mha = dir.file("v.mha");
            test::writeFile(mha, header(ref.dims, t, msb, "", "LOCAL") + ref.bytes(e));
            auto src = openVolume(mha);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            EXPECT_EQ((*src)->info().format, "metaimage");
            test::expectSourceMatches(**src, ref, seed);

            const std::string mhd = dir.file("v.mhd");
            test::writeFile(dir.file("v.raw"), ref.bytes(e));
            test::writeFile(mhd, header(ref.dims, t, msb, "", "v.raw"));
            src = openVolume(mhd);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            test::expectSourceMatches(**src, ref, seed + 1000);
        }
    }
}

TEST(MetaImageReader, CompressedDataLocalAndSeparate) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({9, 8, 6}, ScalarType::kInt16, 1710);
    const std::string z = test::zlibBytes(ref.bytes(Endian::kLittle));
    const std::string extra =
        "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) + "\n";
    test::writeFile(dir.file("c.mha"), header(ref.dims, ref.type, false, extra, "LOCAL") + z);
    auto src = openVolume(dir.file("c.mha"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().encoding, "zlib");
    test::expectSourceMatches(**src, ref, 1711);

    test::writeFile(dir.file("c.zraw"), z);
    test::writeFile(dir.file("c.mhd"), header(ref.dims, ref.type, false, extra, "c.zraw"));
    src = openVolume(dir.file("c.mhd"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 1712);

    // Truncated compressed data: an error naming the file when the samples are read.
    test::writeFile(dir.file("t.mha"),
                    header(ref.dims, ref.type, false, extra, "LOCAL") + z.substr(0, z.size() / 2));
    src = openVolume(dir.file("t.mha"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    std::vector<float> all(static_cast<size_t>(ref.dims.count()));
    const Status s = (*src)->readSlab(0, ref.dims.z, all.data());
    EXPECT_FALSE(s.ok());
    EXPECT_TRUE(test::contains(s.message(), "t.mha")) << s.message();
}

TEST(MetaImageReader, GeometryHeaderSizeAnd2D) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({6, 4, 3}, ScalarType::kFloat32, 1720);
    // ElementSize is the fallback when ElementSpacing is absent; Offset is the origin.
    test::writeFile(dir.file("g.mha"), header(ref.dims, ref.type, false,
                                              "ElementSize = 0.5 2 3\nOffset = -1 2.5 7\n"
                                              "TransformMatrix = 0 1 0 -1 0 0 0 0 1\n",
                                              "LOCAL") +
                                           ref.bytes(Endian::kLittle));
    auto src = openVolume(dir.file("g.mha"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const VolumeInfo& info = (*src)->info();
    EXPECT_EQ(info.spacing, (std::array<double, 3>{0.5, 2, 3}));
    EXPECT_EQ(info.origin, (std::array<double, 3>{-1, 2.5, 7}));
    // Row i of TransformMatrix is axis i: x points along +y, y along -x.
    EXPECT_EQ(info.direction, (std::array<double, 9>{0, -1, 0, 1, 0, 0, 0, 0, 1}));
    test::expectSourceMatches(**src, ref, 1721);
    // ElementSpacing wins over ElementSize.
    test::writeFile(dir.file("s.mha"),
                    header(ref.dims, ref.type, false,
                           "ElementSize = 9 9 9\nElementSpacing = 1 2 4\n", "LOCAL") +
                        ref.bytes(Endian::kLittle));
    src = openVolume(dir.file("s.mha"));
    ASSERT_TRUE(src.ok());
    EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{1, 2, 4}));

    // HeaderSize skips bytes at the start of the data file; -1 takes the last bytes.
    test::writeFile(dir.file("h.raw"), std::string(37, 'h') + ref.bytes(Endian::kLittle));
    test::writeFile(dir.file("h.mhd"),
                    header(ref.dims, ref.type, false, "HeaderSize = 37\n", "h.raw"));
    src = openVolume(dir.file("h.mhd"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 1722);
    test::writeFile(dir.file("e.mhd"),
                    header(ref.dims, ref.type, false, "HeaderSize = -1\n", "h.raw"));
    src = openVolume(dir.file("e.mhd"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 1723);

    // NDims 2: one slice.
    const RefVolume flat = test::randomVolume({5, 3, 1}, ScalarType::kUInt8, 1724);
    test::writeFile(dir.file("f.mha"),
                    "NDims = 2\nDimSize = 5 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
                        flat.bytes(Endian::kLittle));
    src = openVolume(dir.file("f.mha"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, flat, 1725);
}

TEST(MetaImageReader, BadHeadersNameTheFileAndTheProblem) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 4, 4}, ScalarType::kUInt16, 1730);
    const std::string body = ref.bytes(Endian::kLittle);
    auto check = [&](const std::string& name, const std::string& text, StatusCode code,
                     const std::string& what) {
        SCOPED_TRACE(name);
        const std::string p = dir.file(name);
        test::writeFile(p, text);
        expectError(openVolume(p), code, p, what);
    };
    check("trunc.mha", header(ref.dims, ref.type, false, "", "LOCAL") + body.substr(0, 50),
          StatusCode::kCorrupt, "truncated");
    check("huge.mha",
          "NDims = 3\nDimSize = 4000000 4000000 4000000\nElementType = MET_UCHAR\n"
          "ElementDataFile = LOCAL\n",
          StatusCode::kResourceExhausted, "exceed");
    check("overflow.mha",
          "NDims = 3\nDimSize = 9223372036854775807 3 3\nElementType = MET_UCHAR\n"
          "ElementDataFile = LOCAL\n",
          StatusCode::kResourceExhausted, "exceed");
    check("negative.mha",
          "NDims = 3\nDimSize = 4 -4 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
          StatusCode::kInvalidArgument, "not positive");
    check("type.mha",
          "NDims = 3\nDimSize = 4 4 4\nElementType = MET_FLOAT_MATRIX\nElementDataFile = LOCAL\n",
          StatusCode::kUnsupported, "MET_FLOAT_MATRIX");
    check("channels.mha",
          "NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementNumberOfChannels = 3\n"
          "ElementDataFile = LOCAL\n",
          StatusCode::kUnsupported, "ElementNumberOfChannels 3");
    check("ndims.mha", "NDims = 4\nDimSize = 4 4 4 4\n", StatusCode::kUnsupported, "NDims 4");
    check("missing.mhd", header(ref.dims, ref.type, false, "", "absent.raw"), StatusCode::kNotFound,
          "absent.raw");
    check("list.mhd", header(ref.dims, ref.type, false, "", "LIST"), StatusCode::kUnsupported,
          "LIST");
    check("pattern.mhd", header(ref.dims, ref.type, false, "", "slice%03d.raw 1 4 1"),
          StatusCode::kUnsupported, "slice%03d.raw");
    check("nodata.mha", "NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\n",
          StatusCode::kCorrupt, "ElementDataFile");
    check("dimcount.mha",
          "NDims = 3\nDimSize = 4 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
          StatusCode::kCorrupt, "DimSize");
    check("ascii.mha",
          "NDims = 3\nBinaryData = False\nDimSize = 4 4 4\nElementType = MET_UCHAR\n"
          "ElementDataFile = LOCAL\n1 2 3\n",
          StatusCode::kUnsupported, "BinaryData = False");
    check("object.mha", "ObjectType = Mesh\nNDims = 3\n", StatusCode::kUnsupported, "Mesh");
    check("garbage.mha", std::string("\x01\x02\x03\x04garbage\n", 12), StatusCode::kCorrupt,
          "not text");
    check("noequals.mha", "NDims 3\n", StatusCode::kCorrupt, "Key = Value");
    check("msb.mha",
          "NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementByteOrderMSB = maybe\n"
          "ElementDataFile = LOCAL\n",
          StatusCode::kCorrupt, "maybe");
}

TEST(MetaImageReader, RealVtkHeadMr) {
    VS_REQUIRE_SHARED_DATA(root);
    const std::string path = (root / "vtk_head_mr" / "HeadMRVolume.mhd").string();
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not in the data folder";
    auto src = openVolume(path);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    // dataset.json: 48x62x42 uint8, 4 mm, min 0, max 255, mean 24.468222.
    const VolumeInfo& info = (*src)->info();
    EXPECT_EQ(info.dims, (Dims3{48, 62, 42}));
    EXPECT_EQ(info.type, ScalarType::kUInt8);
    EXPECT_EQ(info.spacing, (std::array<double, 3>{4, 4, 4}));
    const test::VolumeStats s = test::volumeStats(**src);
    EXPECT_EQ(s.min, 0);
    EXPECT_EQ(s.max, 255);
    EXPECT_NEAR(s.mean, 24.468222, 1e-5);
}

}  // namespace
}  // namespace vs::io
