// Tests of the headerless raw reader: every type in both byte orders, offsets, size checks.
#include <gtest/gtest.h>

#include "io/reader_test_util.h"
#include "support/test_support.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

using test::contains;
using test::RefVolume;

OpenOptions rawOptions(Dims3 dims, ScalarType type, Endian endian, uint64_t offset) {
    OpenOptions o;
    o.raw = true;
    o.rawDims = dims;
    o.rawType = type;
    o.rawEndian = endian;
    o.rawOffset = offset;
    return o;
}

TEST(RawReader, EveryTypeBothEndians) {
    test::TempDir dir;
    uint32_t seed = 1;
    for (ScalarType type : test::allScalarTypes()) {
        for (Endian endian : {Endian::kLittle, Endian::kBig}) {
            SCOPED_TRACE(std::string(scalarTypeName(type)) +
                         (endian == Endian::kBig ? " big" : " little"));
            const Dims3 dims{13, 7, 9};
            const RefVolume ref = test::randomVolume(dims, type, seed++);
            const std::string path = dir.file("v" + std::to_string(seed) + ".bin");
            const std::string prefix(37, '\x5a');  // a header of some other program
            test::writeFile(path, prefix + ref.bytes(endian));
            auto src = openVolume(path, rawOptions(dims, type, endian, prefix.size()));
            ASSERT_TRUE(src.ok()) << src.status().toString();
            EXPECT_EQ((*src)->info().format, "raw");
            EXPECT_EQ((*src)->info().encoding, "raw");
            EXPECT_EQ((*src)->info().storedBytes, ref.native.size());
            EXPECT_EQ((*src)->fileTimeSteps(), 1);
            test::expectSourceMatches(**src, ref, seed);
        }
    }
}

TEST(RawReader, SizeMismatchNamesBothNumbers) {
    test::TempDir dir;
    const std::string path = dir.file("v.raw");
    test::writeFile(path, std::string(1000, '\x01'));
    auto src = openVolume(path, rawOptions({10, 10, 10}, ScalarType::kUInt16, Endian::kLittle, 0));
    ASSERT_FALSE(src.ok());
    EXPECT_TRUE(contains(src.status().message(), "1000")) << src.status().message();
    EXPECT_TRUE(contains(src.status().message(), "2000")) << src.status().message();
    EXPECT_TRUE(contains(src.status().message(), path));
    // Bigger than the dims is as wrong as smaller: the dims or the offset are not what was said.
    test::writeFile(path, std::string(2001, '\x01'));
    src = openVolume(path, rawOptions({10, 10, 10}, ScalarType::kUInt16, Endian::kLittle, 0));
    EXPECT_FALSE(src.ok());
    src = openVolume(path, rawOptions({10, 10, 10}, ScalarType::kUInt16, Endian::kLittle, 1));
    EXPECT_TRUE(src.ok()) << src.status().toString();
}

TEST(RawReader, HostileDimsRefusedBeforeAllocating) {
    test::TempDir dir;
    const std::string path = dir.file("v.raw");
    test::writeFile(path, std::string(64, '\x01'));
    const int64_t huge = int64_t(1) << 40;
    for (Dims3 dims : {Dims3{huge, huge, huge}, Dims3{huge, 1, 1}, Dims3{1 << 20, 1 << 20, 1 << 20},
                       Dims3{-4, 4, 4}, Dims3{4, 0, 4}}) {
        auto src = openVolume(path, rawOptions(dims, ScalarType::kFloat64, Endian::kLittle, 0));
        ASSERT_FALSE(src.ok()) << toString(dims);
        EXPECT_TRUE(src.status().code() == StatusCode::kResourceExhausted ||
                    src.status().code() == StatusCode::kInvalidArgument)
            << src.status().toString();
    }
    OpenOptions o = rawOptions({4, 4, 4}, ScalarType::kUInt8, Endian::kLittle, 0);
    o.maxVoxels = 63;
    auto src = openVolume(path, o);
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kResourceExhausted);
}

TEST(RawReader, MissingFile) {
    test::TempDir dir;
    auto src = openVolume(dir.file("nope.raw"),
                          rawOptions({4, 4, 4}, ScalarType::kUInt8, Endian::kLittle, 0));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kNotFound);
}

TEST(RawReader, OutOfRangeReadsAreErrors) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({5, 4, 3}, ScalarType::kInt16, 7);
    const std::string path = dir.file("v.raw");
    test::writeFile(path, ref.bytes(Endian::kLittle));
    auto src = openVolume(path, rawOptions(ref.dims, ref.type, Endian::kLittle, 0));
    ASSERT_TRUE(src.ok());
    std::vector<unsigned char> buf(ref.native.size() * 2);
    EXPECT_EQ((*src)->readSlabNative(2, 2, buf.data()).code(), StatusCode::kOutOfRange);
    EXPECT_EQ((*src)->readSlabNative(-1, 1, buf.data()).code(), StatusCode::kOutOfRange);
    EXPECT_EQ((*src)->readBoxNative(Box3{{0, 0, 0}, {6, 1, 1}}, buf.data()).code(),
              StatusCode::kOutOfRange);
    OpenOptions o = rawOptions(ref.dims, ref.type, Endian::kLittle, 0);
    o.timeStep = 1;
    EXPECT_EQ(openVolume(path, o).status().code(), StatusCode::kOutOfRange);
}

}  // namespace
}  // namespace vs::io
