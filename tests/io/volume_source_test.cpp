// Tests of VolumeSource's shared parts: sample conversion, byte swapping, checkDims, the
// slice-wise box fallback and openVolume's dispatch.
#include "volstream/io/volume_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "io/reader_test_util.h"
#include "support/test_support.h"

namespace vs::io {
Status checkDims(const std::string& path, const Dims3& dims, const OpenOptions& options);
namespace {

using test::contains;
using test::RefVolume;

// A source that only knows readSlabNative, so every box goes through the default fallback.
class MemorySource : public VolumeSource {
  public:
    MemorySource(RefVolume ref, double scale, double offset)
        : VolumeSource("memory", makeInfo(ref, scale, offset)), m_ref(std::move(ref)) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        ++slabReads;
        const size_t slice = static_cast<size_t>(m_info.dims.sliceCount()) * m_ref.elementSize();
        std::memcpy(out, m_ref.native.data() + z0 * slice, nz * slice);
        return Status::Ok();
    }
    int slabReads = 0;

  private:
    static VolumeInfo makeInfo(const RefVolume& ref, double scale, double offset) {
        VolumeInfo info;
        info.dims = ref.dims;
        info.type = ref.type;
        info.scale = scale;
        info.offset = offset;
        return info;
    }
    RefVolume m_ref;
};

TEST(ConvertSamples, EveryTypeWithAndWithoutScaling) {
    uint32_t seed = 400;
    for (ScalarType type : test::allScalarTypes()) {
        SCOPED_TRACE(scalarTypeName(type));
        const RefVolume ref = test::randomVolume({64, 1, 1}, type, seed++);
        for (auto [scale, offset] : {std::pair{1.0, 0.0}, std::pair{0.25, -7.0}}) {
            std::vector<double> d(64);
            std::vector<float> f(64);
            convertSamples(type, ref.native.data(), 64, scale, offset, d.data());
            convertSamples(type, ref.native.data(), 64, scale, offset, f.data());
            for (int i = 0; i < 64; ++i) {
                double raw = 0;
                const unsigned char* p = ref.native.data() + i * scalarSize(type);
                switch (type) {
                    case ScalarType::kUInt8:
                        raw = *p;
                        break;
                    case ScalarType::kInt8:
                        raw = static_cast<int8_t>(*p);
                        break;
#define VS_CASE(T, C)                 \
    case ScalarType::T: {             \
        C v;                          \
        std::memcpy(&v, p, sizeof v); \
        raw = static_cast<double>(v); \
        break;                        \
    }
                        VS_CASE(kUInt16, uint16_t)
                        VS_CASE(kInt16, int16_t)
                        VS_CASE(kUInt32, uint32_t)
                        VS_CASE(kInt32, int32_t)
                        VS_CASE(kUInt64, uint64_t)
                        VS_CASE(kInt64, int64_t)
                        VS_CASE(kFloat32, float)
                        VS_CASE(kFloat64, double)
#undef VS_CASE
                }
                const double expect = scale == 1.0 && offset == 0.0 ? raw : raw * scale + offset;
                EXPECT_EQ(d[i], expect) << i;
                EXPECT_EQ(f[i], static_cast<float>(expect)) << i;
            }
        }
    }
}

TEST(ByteSwap, ReversesEachSample) {
    uint16_t a[2] = {0x0102, 0xA0B0};
    byteSwap(a, 2, 2);
    EXPECT_EQ(a[0], 0x0201);
    EXPECT_EQ(a[1], 0xB0A0);
    uint32_t b = 0x01020304;
    byteSwap(&b, 4, 1);
    EXPECT_EQ(b, 0x04030201u);
    uint64_t c[2] = {0x0102030405060708ull, 0x1122334455667788ull};
    byteSwap(c, 8, 2);
    EXPECT_EQ(c[0], 0x0807060504030201ull);
    EXPECT_EQ(c[1], 0x8877665544332211ull);
    unsigned char d[3] = {1, 2, 3};
    byteSwap(d, 1, 3);
    EXPECT_EQ(d[0], 1);
    EXPECT_EQ(d[2], 3);
    // Swapping twice is the identity, for every width.
    const RefVolume ref = test::randomVolume({33, 1, 1}, ScalarType::kFloat64, 410);
    std::vector<unsigned char> copy = ref.native;
    byteSwap(copy.data(), 8, 33);
    EXPECT_NE(copy, ref.native);
    byteSwap(copy.data(), 8, 33);
    EXPECT_EQ(copy, ref.native);
}

TEST(CheckDims, RefusesNonPositiveOverflowingAndOverLimit) {
    OpenOptions o;
    EXPECT_TRUE(checkDims("f", {64, 64, 64}, o).ok());
    EXPECT_EQ(checkDims("f", {0, 64, 64}, o).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(checkDims("f", {64, -1, 64}, o).code(), StatusCode::kInvalidArgument);
    const int64_t big = int64_t(1) << 40;
    EXPECT_EQ(checkDims("f", {big, big, big}, o).code(), StatusCode::kResourceExhausted);
    EXPECT_EQ(checkDims("f", {big, 1 << 22, 1}, o).code(), StatusCode::kResourceExhausted);
    const int64_t maxI = std::numeric_limits<int64_t>::max();
    EXPECT_EQ(checkDims("f", {maxI, maxI, maxI}, o).code(), StatusCode::kResourceExhausted);
    o.maxVoxels = 1000;
    EXPECT_TRUE(checkDims("f", {10, 10, 10}, o).ok());
    const Status s = checkDims("f.nrrd", {10, 10, 11}, o);
    EXPECT_EQ(s.code(), StatusCode::kResourceExhausted);
    EXPECT_TRUE(contains(s.message(), "f.nrrd")) << s.message();
}

TEST(VolumeSource, BoxFallbackAndScaledReads) {
    const RefVolume ref = test::randomVolume({9, 7, 6}, ScalarType::kInt16, 420);
    MemorySource src(ref, 0.5, 100.0);
    test::expectSourceMatches(src, ref, 421, 0.5, 100.0);
    std::vector<float> f(1);
    EXPECT_EQ(src.readBox(Box3{{0, 0, 0}, {10, 1, 1}}, f.data()).code(), StatusCode::kOutOfRange);
    EXPECT_EQ(src.readSlab(5, 2, f.data()).code(), StatusCode::kOutOfRange);
    // A box reads only the slices it covers.
    src.slabReads = 0;
    std::vector<int16_t> box(2 * 3 * 2);
    ASSERT_TRUE(src.readBoxNative(Box3{{1, 2, 3}, {3, 5, 5}}, box.data()).ok());
    EXPECT_EQ(src.slabReads, 2);
}

TEST(VolumeSource, FloatReadsOfFloatDataAreExact) {
    const RefVolume ref = test::randomVolume({8, 8, 8}, ScalarType::kFloat32, 430);
    MemorySource src(ref, 1.0, 0.0);
    std::vector<float> f(512);
    ASSERT_TRUE(src.readSlab(0, 8, f.data()).ok());
    EXPECT_EQ(std::memcmp(f.data(), ref.native.data(), ref.native.size()), 0);
}

TEST(OpenVolume, DispatchAndSniffing) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({3, 3, 3}, ScalarType::kUInt8, 440);
    const std::string nrrd = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 3 3\nencoding: raw\n\n";
    test::writeFile(dir.file("noext"), nrrd + ref.bytes(Endian::kLittle));
    auto src = openVolume(dir.file("noext"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().format, "nrrd");
    test::expectSourceMatches(**src, ref, 441);

    test::writeFile(dir.file("mystery.dat"), std::string(100, 'q'));
    src = openVolume(dir.file("mystery.dat"));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kUnsupported);
    EXPECT_EQ(openVolume(dir.path().string()).status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(openVolume(dir.file("absent.nii")).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace vs::io
