// Tests of the NIfTI-1 reader: .nii, .nii.gz and .hdr/.img, every datatype in both byte orders,
// 4D, sform/qform/pixdim geometry, scl_slope, and bad files.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>

#include "io/reader_test_util.h"
#include "support/test_support.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

using test::contains;
using test::RefVolume;

int16_t datatypeOf(ScalarType t) {
    static const std::map<ScalarType, int16_t> kCodes = {
        {ScalarType::kUInt8, 2},    {ScalarType::kInt16, 4},    {ScalarType::kInt32, 8},
        {ScalarType::kFloat32, 16}, {ScalarType::kFloat64, 64}, {ScalarType::kInt8, 256},
        {ScalarType::kUInt16, 512}, {ScalarType::kUInt32, 768}, {ScalarType::kInt64, 1024},
        {ScalarType::kUInt64, 1280}};
    return kCodes.at(t);
}

// A NIfTI-1 header built field by field in either byte order.
struct NiftiHeader {
    Endian endian = Endian::kLittle;
    int16_t dim[8] = {3, 1, 1, 1, 1, 1, 1, 1};
    int16_t datatype = 2;
    float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1};
    float voxOffset = 352;
    float sclSlope = 0, sclInter = 0;
    int16_t qformCode = 0, sformCode = 0;
    float quatern[3] = {0, 0, 0}, qoffset[3] = {0, 0, 0};
    float srow[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
    const char* magic = "n+1";
    int32_t sizeofHdr = 348;

    void setDims(Dims3 d, int64_t steps = 1) {
        dim[0] = steps > 1 ? 4 : 3;
        dim[1] = static_cast<int16_t>(d.x);
        dim[2] = static_cast<int16_t>(d.y);
        dim[3] = static_cast<int16_t>(d.z);
        dim[4] = static_cast<int16_t>(steps);
    }

    template <typename T>
    void put(std::string& b, size_t at, T v) const {
        unsigned char tmp[sizeof(T)];
        std::memcpy(tmp, &v, sizeof(T));
        if (endian != kHostEndian) std::reverse(tmp, tmp + sizeof(T));
        std::memcpy(b.data() + at, tmp, sizeof(T));
    }

    /// The header padded to vox_offset (an empty extension block for .nii).
    std::string bytes(bool padToVoxOffset = true) const {
        std::string b(348, '\0');
        put(b, 0, sizeofHdr);
        for (int i = 0; i < 8; ++i) put(b, 40 + 2 * i, dim[i]);
        put(b, 70, datatype);
        put<int16_t>(b, 72, 8);
        for (int i = 0; i < 8; ++i) put(b, 76 + 4 * i, pixdim[i]);
        put(b, 108, voxOffset);
        put(b, 112, sclSlope);
        put(b, 116, sclInter);
        put(b, 252, qformCode);
        put(b, 254, sformCode);
        for (int i = 0; i < 3; ++i) put(b, 256 + 4 * i, quatern[i]);
        for (int i = 0; i < 3; ++i) put(b, 268 + 4 * i, qoffset[i]);
        for (int i = 0; i < 12; ++i) put(b, 280 + 4 * i, srow[i]);
        std::memcpy(b.data() + 344, magic, 4);
        if (padToVoxOffset && voxOffset > 348) b.resize(static_cast<size_t>(voxOffset), '\0');
        return b;
    }
};

NiftiHeader headerFor(const RefVolume& ref, Endian endian, int64_t steps = 1) {
    NiftiHeader h;
    h.endian = endian;
    h.setDims(ref.dims, steps);
    h.datatype = datatypeOf(ref.type);
    return h;
}

Result<std::unique_ptr<VolumeSource>> open(const std::string& path, int64_t timeStep = 0) {
    OpenOptions o;
    o.timeStep = timeStep;
    return openVolume(path, o);
}

TEST(NiftiReader, EveryDatatypeBothEndiansNiiAndGz) {
    test::TempDir dir;
    uint32_t seed = 200;
    for (bool gz : {false, true}) {
        for (ScalarType type : test::allScalarTypes()) {
            for (Endian endian : {Endian::kLittle, Endian::kBig}) {
                SCOPED_TRACE(std::string(gz ? "gz " : "nii ") + scalarTypeName(type) +
                             (endian == Endian::kBig ? " big" : " little"));
                const RefVolume ref = test::randomVolume({12, 5, 7}, type, seed++);
                const std::string file = headerFor(ref, endian).bytes() + ref.bytes(endian);
                const std::string path =
                    dir.file("v" + std::to_string(seed) + (gz ? ".nii.gz" : ".nii"));
                test::writeFile(path, gz ? test::gzipBytes(file) : file);
                auto src = open(path);
                ASSERT_TRUE(src.ok()) << src.status().toString();
                EXPECT_EQ((*src)->info().format, "nifti");
                EXPECT_EQ((*src)->info().encoding, gz ? "gzip" : "raw");
                EXPECT_FALSE((*src)->info().hasScaling());
                test::expectSourceMatches(**src, ref, seed);
            }
        }
    }
}

TEST(NiftiReader, FourDimensionalNiiAndGz) {
    test::TempDir dir;
    const int64_t steps = 5, z = 4;
    const RefVolume all = test::randomVolume({9, 8, z * steps}, ScalarType::kInt16, 211);
    const NiftiHeader h = headerFor(RefVolume{{9, 8, z}, all.type, {}}, Endian::kBig, steps);
    const std::string file = h.bytes() + all.bytes(Endian::kBig);
    test::writeFile(dir.file("f.nii"), file);
    test::writeFile(dir.file("f.nii.gz"), test::gzipBytes(file));
    for (const char* name : {"f.nii", "f.nii.gz"}) {
        SCOPED_TRACE(name);
        for (int64_t t : {int64_t(3), int64_t(0), int64_t(4), int64_t(1)}) {
            auto src = open(dir.file(name), t);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            EXPECT_EQ((*src)->fileTimeSteps(), steps);
            RefVolume step{{9, 8, z}, all.type, {}};
            const size_t bytes = all.native.size() / steps;
            step.native.assign(all.native.begin() + t * bytes,
                               all.native.begin() + (t + 1) * bytes);
            test::expectSourceMatches(**src, step, 212);
        }
        EXPECT_EQ(open(dir.file(name), steps).status().code(), StatusCode::kOutOfRange);
    }
}

TEST(NiftiReader, MultiMemberGzipIsOneStream) {
    // pigz and bgzip write several gzip members; the boundary falls inside the samples here.
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({20, 10, 6}, ScalarType::kFloat32, 215);
    const std::string file = headerFor(ref, Endian::kLittle).bytes() + ref.bytes(Endian::kLittle);
    const size_t cut = 352 + 1234;
    test::writeFile(dir.file("m.nii.gz"),
                    test::gzipBytes(file.substr(0, cut)) + test::gzipBytes(file.substr(cut)));
    auto src = open(dir.file("m.nii.gz"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 216);
}

TEST(NiftiReader, HdrImgPair) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({6, 6, 3}, ScalarType::kFloat32, 221);
    NiftiHeader h = headerFor(ref, Endian::kBig);
    h.magic = "ni1";
    h.voxOffset = 0;
    test::writeFile(dir.file("pair.hdr"), h.bytes());
    test::writeFile(dir.file("pair.img"), ref.bytes(Endian::kBig));
    auto src = open(dir.file("pair.hdr"));  // routed by its magic
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 222);
    std::filesystem::remove(dir.file("pair.img"));
    src = open(dir.file("pair.hdr"));
    ASSERT_FALSE(src.ok());
    EXPECT_TRUE(contains(src.status().message(), "pair.img")) << src.status().message();
}

TEST(NiftiReader, ScaleSlopeAndIntercept) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({7, 6, 5}, ScalarType::kUInt8, 231);
    struct Case {
        float slope, inter;
        double scale, offset;
    };
    for (const Case& c : {Case{2.5f, -3.0f, 2.5, -3.0}, Case{0.0f, 7.0f, 1.0, 0.0},
                          Case{NAN, 1.0f, 1.0, 0.0}, Case{-0.5f, 0.0f, -0.5, 0.0}}) {
        SCOPED_TRACE(std::to_string(c.slope));
        NiftiHeader h = headerFor(ref, Endian::kLittle);
        h.sclSlope = c.slope;
        h.sclInter = c.inter;
        test::writeFile(dir.file("s.nii"), h.bytes() + ref.bytes(Endian::kLittle));
        auto src = open(dir.file("s.nii"));
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_DOUBLE_EQ((*src)->info().scale, c.scale);
        EXPECT_DOUBLE_EQ((*src)->info().offset, c.offset);
        test::expectSourceMatches(**src, ref, 232, c.scale, c.offset);
        std::vector<float> f(static_cast<size_t>(ref.dims.count()));
        ASSERT_TRUE((*src)->readSlab(0, ref.dims.z, f.data()).ok());
        EXPECT_FLOAT_EQ(f[3], static_cast<float>(ref.native[3] * c.scale + c.offset));
    }
}

void expectMatrix(const VolumeInfo& info, const std::array<double, 9>& dir,
                  const std::array<double, 3>& spacing, const std::array<double, 3>& origin) {
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(info.direction[i], dir[i], 1e-6) << "direction " << i;
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(info.spacing[i], spacing[i], 1e-6) << "spacing " << i;
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(info.origin[i], origin[i], 1e-6) << "origin " << i;
}

TEST(NiftiReader, GeometryFromSformQformAndPixdim) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 4, 4}, ScalarType::kInt16, 241);
    const std::string path = dir.file("g.nii");
    auto openWith = [&](const NiftiHeader& h) {
        test::writeFile(path, h.bytes() + ref.bytes(h.endian));
        return open(path);
    };
    NiftiHeader h = headerFor(ref, Endian::kBig);
    h.pixdim[1] = 0.5f, h.pixdim[2] = 2.0f, h.pixdim[3] = 3.0f;

    // No transform: pixdim spacing, identity axes.
    auto src = openWith(h);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    expectMatrix((*src)->info(), {1, 0, 0, 0, 1, 0, 0, 0, 1}, {0.5, 2, 3}, {0, 0, 0});

    // qform: 90 degrees about z (b = c = 0, d = sin 45), qfac -1 flips the third axis.
    h.qformCode = 1;
    h.quatern[2] = static_cast<float>(std::sqrt(0.5));
    h.pixdim[0] = -1.0f;
    h.qoffset[0] = 5, h.qoffset[1] = -6, h.qoffset[2] = 7;
    src = openWith(h);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    expectMatrix((*src)->info(), {0, -1, 0, 1, 0, 0, 0, 0, -1}, {0.5, 2, 3}, {5, -6, 7});

    // sform wins when set: columns are axis direction times spacing.
    h.sformCode = 2;
    const float srow[12] = {0, 0, 4, 10, -2, 0, 0, 20, 0, 1.5f, 0, 30};
    std::memcpy(h.srow, srow, sizeof(srow));
    src = openWith(h);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    expectMatrix((*src)->info(), {0, 0, 1, -1, 0, 0, 0, 1, 0}, {2, 1.5, 4}, {10, 20, 30});
}

TEST(NiftiReader, UnsupportedDatatypesAndDims) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 4, 4}, ScalarType::kUInt8, 251);
    for (int16_t code : {int16_t(128), int16_t(32), int16_t(1536), int16_t(3)}) {
        NiftiHeader h = headerFor(ref, Endian::kLittle);
        h.datatype = code;
        test::writeFile(dir.file("t.nii"), h.bytes() + std::string(4096, 'x'));
        auto src = open(dir.file("t.nii"));
        ASSERT_FALSE(src.ok());
        EXPECT_EQ(src.status().code(), StatusCode::kUnsupported);
        EXPECT_TRUE(contains(src.status().message(), std::to_string(code)));
    }
    NiftiHeader h = headerFor(ref, Endian::kLittle);
    h.dim[0] = 5;
    h.dim[5] = 3;
    test::writeFile(dir.file("t.nii"), h.bytes() + std::string(4096, 'x'));
    EXPECT_EQ(open(dir.file("t.nii")).status().code(), StatusCode::kUnsupported);
    h = headerFor(ref, Endian::kLittle);
    h.sizeofHdr = 540;
    test::writeFile(dir.file("t.nii"), h.bytes() + std::string(4096, 'x'));
    EXPECT_EQ(open(dir.file("t.nii")).status().code(), StatusCode::kUnsupported);
}

TEST(NiftiReader, TruncatedData) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({10, 10, 10}, ScalarType::kInt16, 261);
    const NiftiHeader h = headerFor(ref, Endian::kLittle, 2);  // claims two steps, holds one
    const std::string file = h.bytes() + ref.bytes(Endian::kLittle);
    test::writeFile(dir.file("t.nii"), file);
    auto src = open(dir.file("t.nii"));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kCorrupt);
    EXPECT_TRUE(contains(src.status().message(), std::to_string(352 + 4000)))
        << src.status().message();
    EXPECT_TRUE(contains(src.status().message(), std::to_string(file.size())));
    // .nii.gz: found while decoding; the step that exists still reads.
    test::writeFile(dir.file("t.nii.gz"), test::gzipBytes(file));
    src = open(dir.file("t.nii.gz"), 1);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    std::vector<unsigned char> buf(2000);
    const Status s = (*src)->readSlabNative(0, 1, buf.data());
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kCorrupt);
    src = open(dir.file("t.nii.gz"), 0);
    ASSERT_TRUE(src.ok());
    EXPECT_TRUE((*src)->readSlabNative(9, 1, buf.data()).ok());
    // A header cut short.
    test::writeFile(dir.file("short.nii"), file.substr(0, 200));
    EXPECT_EQ(open(dir.file("short.nii")).status().code(), StatusCode::kCorrupt);
}

TEST(NiftiReader, GarbageAndHostileHeaders) {
    test::TempDir dir;
    std::mt19937 rng(271);
    std::string noise(1000, '\0');
    for (char& c : noise) c = static_cast<char>(rng());
    test::writeFile(dir.file("noise.nii"), noise);
    auto src = open(dir.file("noise.nii"));
    ASSERT_FALSE(src.ok());
    EXPECT_TRUE(contains(src.status().message(), "noise.nii"));
    test::writeFile(dir.file("noise.nii.gz"), test::gzipBytes(noise));
    EXPECT_FALSE(open(dir.file("noise.nii.gz")).ok());

    const RefVolume ref = test::randomVolume({4, 4, 4}, ScalarType::kUInt8, 272);
    NiftiHeader h = headerFor(ref, Endian::kLittle);
    h.dim[1] = h.dim[2] = h.dim[3] = 32767;  // 3.5e13 voxels: over the default limit
    h.datatype = 64;
    test::writeFile(dir.file("huge.nii"), h.bytes() + "tiny");
    src = open(dir.file("huge.nii"));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kResourceExhausted);
    h = headerFor(ref, Endian::kLittle);
    h.dim[2] = -4;
    test::writeFile(dir.file("neg.nii"), h.bytes() + std::string(64, 'x'));
    EXPECT_FALSE(open(dir.file("neg.nii")).ok());
    h = headerFor(ref, Endian::kLittle);
    h.voxOffset = NAN;
    test::writeFile(dir.file("nan.nii"), h.bytes(false) + std::string(64, 'x'));
    EXPECT_EQ(open(dir.file("nan.nii")).status().code(), StatusCode::kCorrupt);
    h = headerFor(ref, Endian::kLittle);
    h.magic = "abc";
    test::writeFile(dir.file("analyze.nii"), h.bytes() + std::string(64, 'x'));
    EXPECT_EQ(open(dir.file("analyze.nii")).status().code(), StatusCode::kUnsupported);
    EXPECT_EQ(open(dir.file("missing.nii")).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace vs::io
