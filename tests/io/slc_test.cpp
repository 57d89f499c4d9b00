// Tests of the SLC reader: raw and run-length-encoded slices written here, the real neghip, and
// headers and slices that are wrong.
#include <gtest/gtest.h>

#include "io/format_test_util.h"
#include "support/test_support.h"

namespace vs::io {
namespace {

using test::expectError;
using test::RefVolume;

// VolVis RLE: literal runs (high bit set) for varied bytes, repeat runs for repeated ones.
std::string encodeRle(const unsigned char* p, size_t n) {
    std::string out;
    size_t i = 0;
    while (i < n) {
        size_t run = 1;
        while (i + run < n && run < 127 && p[i + run] == p[i]) ++run;
        if (run >= 3) {
            out.push_back(static_cast<char>(run));
            out.push_back(static_cast<char>(p[i]));
            i += run;
            continue;
        }
        size_t lit = 0;
        while (i + lit < n && lit < 127 &&
               !(i + lit + 2 < n && p[i + lit] == p[i + lit + 1] && p[i + lit] == p[i + lit + 2]))
            ++lit;
        out.push_back(static_cast<char>(0x80 | lit));
        out.append(reinterpret_cast<const char*>(p + i), lit);
        i += lit;
    }
    out.push_back('\0');
    return out;
}

std::string slcHeader(const Dims3& d, int bits, int compression, int iconW = 4, int iconH = 3) {
    return "11111\n" + std::to_string(d.x) + " " + std::to_string(d.y) + " " + std::to_string(d.z) +
           " " + std::to_string(bits) + "\n0.5 1.000000 2\n1 6 0 " + std::to_string(compression) +
           "\n" + std::to_string(iconW) + " " + std::to_string(iconH) + " X" +
           std::string(static_cast<size_t>(3 * iconW * iconH), '\x7f');
}

// Runs of equal bytes among random ones, so both kinds of RLE run occur.
RefVolume blocky(const Dims3& d, uint32_t seed) {
    RefVolume v = test::randomVolume(d, ScalarType::kUInt8, seed);
    for (size_t i = 0; i < v.native.size(); ++i)
        if ((i / 5) % 3 == 0) v.native[i] = static_cast<unsigned char>(i / 50);
    return v;
}

std::string rleSlices(const RefVolume& ref) {
    std::string out;
    const size_t plane = static_cast<size_t>(ref.dims.sliceCount());
    for (int64_t z = 0; z < ref.dims.z; ++z) {
        const std::string s = encodeRle(ref.native.data() + z * plane, plane);
        out += "\n" + std::to_string(s.size()) + " X" + s;
    }
    return out;
}

TEST(SlcReader, RawAndRunLengthSlices) {
    test::TempDir dir;
    for (const Dims3& d : {Dims3{7, 5, 4}, Dims3{300, 2, 3}, Dims3{1, 1, 1}}) {
        SCOPED_TRACE(toString(d));
        const RefVolume ref = blocky(d, static_cast<uint32_t>(1900 + d.x));
        const std::string raw = dir.file("raw.slc");
        test::writeFile(raw, slcHeader(d, 8, 0) + ref.bytes(Endian::kLittle));
        auto src = openVolume(raw);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().format, "slc");
        EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{0.5, 1, 2}));
        test::expectSourceMatches(**src, ref, 1901);

        const std::string rle = dir.file("rle.slc");
        test::writeFile(rle, slcHeader(d, 8, 1) + rleSlices(ref));
        src = openVolume(rle);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().encoding, "rle");
        test::expectSourceMatches(**src, ref, 1902);
    }
}

TEST(SlcReader, BadFilesNameTheFileAndTheProblem) {
    test::TempDir dir;
    const Dims3 d{6, 4, 3};
    const RefVolume ref = blocky(d, 1910);
    auto check = [&](const std::string& name, const std::string& text, StatusCode code,
                     const std::string& what) {
        SCOPED_TRACE(name);
        const std::string p = dir.file(name);
        test::writeFile(p, text);
        expectError(openVolume(p), code, p, what);
    };
    check("magic.slc", "11112\n" + slcHeader(d, 8, 0).substr(6), StatusCode::kCorrupt, "magic");
    check("bits.slc", slcHeader(d, 16, 0), StatusCode::kUnsupported, "16 bits");
    check("comp.slc", slcHeader(d, 8, 2), StatusCode::kUnsupported, "compression 2");
    check("trunc_raw.slc", slcHeader(d, 8, 0) + ref.bytes(Endian::kLittle).substr(0, 30),
          StatusCode::kCorrupt, "truncated");
    const std::string slices = rleSlices(ref);
    check("trunc_rle.slc", slcHeader(d, 8, 1) + slices.substr(0, slices.size() - 4),
          StatusCode::kCorrupt, "truncated");
    check("huge.slc", slcHeader({100000000, 100000000, 100000000}, 8, 1),
          StatusCode::kResourceExhausted, "exceed");
    check("icon.slc", slcHeader(d, 8, 0, 4, 3).substr(0, 37) + "100000 100000 X",
          StatusCode::kCorrupt, "icon");
    check("slicesize.slc", slcHeader(d, 8, 1) + "\n99999999 X", StatusCode::kCorrupt,
          "claims 99999999 bytes");
    check("nox.slc", slcHeader(d, 8, 1) + "\n12 Y", StatusCode::kCorrupt, "'X'");
    check("header.slc", "11111\n6 4", StatusCode::kCorrupt, "ends");

    // A slice whose runs stop short is an error when read, naming the file and the slice.
    std::string shortSlices;
    for (int64_t z = 0; z < d.z; ++z) shortSlices += "\n3 X" + std::string("\x05\x01\x00", 3);
    const std::string p = dir.file("short.slc");
    test::writeFile(p, slcHeader(d, 8, 1) + shortSlices);
    auto src = openVolume(p);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    std::vector<unsigned char> slab(static_cast<size_t>(d.sliceCount()));
    const Status s = (*src)->readSlabNative(1, 1, slab.data());
    EXPECT_EQ(s.code(), StatusCode::kCorrupt);
    EXPECT_TRUE(test::contains(s.message(), p + ": slice 1")) << s.message();
}

TEST(SlcReader, RealNeghip) {
    VS_REQUIRE_SHARED_DATA(root);
    const std::string path = (root / "neghip" / "neghip.slc").string();
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not in the data folder";
    auto src = openVolume(path);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    // dataset.json: 66^3 unsigned char, spacing 1, min 0, max 255, mean 16.77998.
    EXPECT_EQ((*src)->info().dims, (Dims3{66, 66, 66}));
    EXPECT_EQ((*src)->info().type, ScalarType::kUInt8);
    EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{1, 1, 1}));
    const test::VolumeStats s = test::volumeStats(**src);
    EXPECT_EQ(s.min, 0);
    EXPECT_EQ(s.max, 255);
    EXPECT_NEAR(s.mean, 16.77998, 1e-5);
}

}  // namespace
}  // namespace vs::io
