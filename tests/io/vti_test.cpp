// VTI reader tests: synthetic files in every layout (appended raw / appended base64 / inline
// binary, zlib or not, UInt32/UInt64 headers, both byte orders), array choice, and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "support/test_support.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

using test::TempDir;

// ---- A small VTI writer, independent of the reader ------------------------------------------

std::string base64Encode(const std::string& in) {
    static const char* kAlphabet =
        "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    size_t i = 0;
    for (; i + 2 < in.size(); i += 3) {
        const uint32_t v = (uint32_t(uint8_t(in[i])) << 16) | (uint32_t(uint8_t(in[i + 1])) << 8) |
                           uint8_t(in[i + 2]);
        for (int k = 3; k >= 0; --k) out += kAlphabet[(v >> (6 * k)) & 63];
    }
    if (i + 1 == in.size()) {
        const uint32_t v = uint32_t(uint8_t(in[i])) << 16;
        out += kAlphabet[(v >> 18) & 63];
        out += kAlphabet[(v >> 12) & 63];
        out += "==";
    } else if (i + 2 == in.size()) {
        const uint32_t v = (uint32_t(uint8_t(in[i])) << 16) | (uint32_t(uint8_t(in[i + 1])) << 8);
        out += kAlphabet[(v >> 18) & 63];
        out += kAlphabet[(v >> 12) & 63];
        out += kAlphabet[(v >> 6) & 63];
        out += '=';
    }
    return out;
}

enum class Mode { kAppendedRaw, kAppendedBase64, kInlineBinary, kAscii };

const char* modeName(Mode m) {
    switch (m) {
        case Mode::kAppendedRaw:
            return "AppendedRaw";
        case Mode::kAppendedBase64:
            return "AppendedBase64";
        case Mode::kInlineBinary:
            return "InlineBinary";
        case Mode::kAscii:
            return "Ascii";
    }
    return "?";
}

const char* vtkTypeName(ScalarType t) {
    switch (t) {
        case ScalarType::kUInt8:
            return "UInt8";
        case ScalarType::kInt8:
            return "Int8";
        case ScalarType::kUInt16:
            return "UInt16";
        case ScalarType::kInt16:
            return "Int16";
        case ScalarType::kUInt32:
            return "UInt32";
        case ScalarType::kInt32:
            return "Int32";
        case ScalarType::kUInt64:
            return "UInt64";
        case ScalarType::kInt64:
            return "Int64";
        case ScalarType::kFloat32:
            return "Float32";
        case ScalarType::kFloat64:
            return "Float64";
    }
    return "?";
}

/// One point-data array: samples in host (little-endian) order.
struct TestArray {
    std::string name;
    ScalarType type = ScalarType::kFloat32;
    std::string bytes;
    int components = 1;
};

struct VtiSpec {
    Mode mode = Mode::kAppendedRaw;
    bool zlib = false;
    bool header64 = false;
    bool bigEndian = false;
    uint64_t blockSize = 32768;
    Dims3 dims{8, 6, 5};
    std::array<int64_t, 3> extentLo{0, 0, 0};
    std::string origin = "0 0 0";
    std::string spacing = "1 1 1";
    std::string direction;    // empty: no Direction attribute
    std::string scalars;      // PointData Scalars=; empty: none
    bool wrapBase64 = false;  // inline: break base64 into 76-character lines
    std::string compressorName = "vtkZLibDataCompressor";
};

std::string headerInts(const std::vector<uint64_t>& v, const VtiSpec& s) {
    std::string out;
    const int w = s.header64 ? 8 : 4;
    for (uint64_t x : v) {
        for (int i = 0; i < w; ++i) {
            const int shift = s.bigEndian ? 8 * (w - 1 - i) : 8 * i;
            out += static_cast<char>((x >> shift) & 0xff);
        }
    }
    return out;
}

std::string toFileOrder(const TestArray& a, bool bigEndian) {
    std::string b = a.bytes;
    const size_t es = scalarSize(a.type);
    if (bigEndian && es > 1)
        for (size_t i = 0; i + es <= b.size(); i += es)
            std::reverse(b.begin() + i, b.begin() + i + es);
    return b;
}

template <typename T>
std::string asciiOf(const std::string& bytes) {
    std::ostringstream os;
    os.precision(17);
    for (size_t i = 0; i + sizeof(T) <= bytes.size(); i += sizeof(T)) {
        T v;
        std::memcpy(&v, bytes.data() + i, sizeof(T));
        if constexpr (sizeof(T) == 1)
            os << static_cast<int>(v) << ' ';
        else
            os << v << ' ';
    }
    return os.str();
}

std::string asciiText(const TestArray& a) {
    switch (a.type) {
        case ScalarType::kUInt8:
            return asciiOf<uint8_t>(a.bytes);
        case ScalarType::kInt8:
            return asciiOf<int8_t>(a.bytes);
        case ScalarType::kUInt16:
            return asciiOf<uint16_t>(a.bytes);
        case ScalarType::kInt16:
            return asciiOf<int16_t>(a.bytes);
        case ScalarType::kUInt32:
            return asciiOf<uint32_t>(a.bytes);
        case ScalarType::kInt32:
            return asciiOf<int32_t>(a.bytes);
        case ScalarType::kUInt64:
            return asciiOf<uint64_t>(a.bytes);
        case ScalarType::kInt64:
            return asciiOf<int64_t>(a.bytes);
        case ScalarType::kFloat32:
            return asciiOf<float>(a.bytes);
        case ScalarType::kFloat64:
            return asciiOf<double>(a.bytes);
    }
    return {};
}

/// The encoded payload of one array: header + data, as VTK's writer lays them out.
std::string encodeArray(const TestArray& a, const VtiSpec& s, bool base64) {
    const std::string data = toFileOrder(a, s.bigEndian);
    if (!s.zlib) {
        const std::string all = headerInts({data.size()}, s) + data;
        return base64 ? base64Encode(all) : all;
    }
    std::vector<uint64_t> header;
    std::string blocks;
    const uint64_t n = (data.size() + s.blockSize - 1) / s.blockSize;
    header.push_back(n);
    header.push_back(s.blockSize);
    header.push_back(data.size() % s.blockSize);
    for (uint64_t b = 0; b < n; ++b) {
        const std::string z = test::zlibBytes(data.substr(b * s.blockSize, s.blockSize));
        header.push_back(z.size());
        blocks += z;
    }
    const std::string h = headerInts(header, s);
    // Base64: the header and the blocks are two separately encoded chunks.
    return base64 ? base64Encode(h) + base64Encode(blocks) : h + blocks;
}

std::string extentText(const VtiSpec& s) {
    std::ostringstream os;
    os << s.extentLo[0] << ' ' << s.extentLo[0] + s.dims.x - 1 << ' ' << s.extentLo[1] << ' '
       << s.extentLo[1] + s.dims.y - 1 << ' ' << s.extentLo[2] << ' '
       << s.extentLo[2] + s.dims.z - 1;
    return os.str();
}

std::string buildVti(const VtiSpec& s, const std::vector<TestArray>& arrays) {
    std::ostringstream x;
    x << "<?xml version=\"1.0\"?>\n";
    x << "<!-- written by vti_test -->\n";
    x << "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\""
      << (s.bigEndian ? "BigEndian" : "LittleEndian") << "\" header_type=\""
      << (s.header64 ? "UInt64" : "UInt32") << "\"";
    if (s.zlib) x << " compressor=\"" << s.compressorName << "\"";
    x << ">\n";
    x << "  <ImageData WholeExtent=\"" << extentText(s) << "\" Origin=\"" << s.origin
      << "\" Spacing=\"" << s.spacing << "\"";
    if (!s.direction.empty()) x << " Direction=\"" << s.direction << "\"";
    x << ">\n";
    // Field data before the piece, as TTK writes it: must not be mistaken for point data.
    x << "    <FieldData>\n      <DataArray type=\"Float64\" Name=\"TimeValue\" "
         "NumberOfTuples=\"1\" format=\"ascii\">3.5</DataArray>\n    </FieldData>\n";
    x << "    <Piece Extent=\"" << extentText(s) << "\">\n";
    x << "      <PointData";
    if (!s.scalars.empty()) x << " Scalars=\"" << s.scalars << "\"";
    x << ">\n";
    std::string appended;
    const bool appendedBase64 = s.mode == Mode::kAppendedBase64;
    for (const TestArray& a : arrays) {
        x << "        <DataArray type=\"" << vtkTypeName(a.type) << "\" Name=\"" << a.name << "\"";
        if (a.components != 1) x << " NumberOfComponents=\"" << a.components << "\"";
        if (s.mode == Mode::kAppendedRaw || s.mode == Mode::kAppendedBase64) {
            x << " format=\"appended\" offset=\"" << appended.size() << "\"/>\n";
            appended += encodeArray(a, s, appendedBase64);
        } else if (s.mode == Mode::kAscii) {
            x << " format=\"ascii\">\n          " << asciiText(a) << "\n        </DataArray>\n";
        } else {
            std::string text = encodeArray(a, s, true);
            if (s.wrapBase64)
                for (size_t i = 76; i < text.size(); i += 77) text.insert(i, "\n");
            x << " format=\"binary\">\n          " << text << "\n        </DataArray>\n";
        }
    }
    x << "      </PointData>\n      <CellData>\n      </CellData>\n    </Piece>\n  </ImageData>\n";
    if (s.mode == Mode::kAppendedRaw || s.mode == Mode::kAppendedBase64) {
        x << "  <AppendedData encoding=\"" << (appendedBase64 ? "base64" : "raw") << "\">\n   _";
        x << appended << "\n  </AppendedData>\n";
    }
    x << "</VTKFile>\n";
    return x.str();
}

/// Random samples of `type`, never all zeros, spanning the type's range.
std::string randomSamples(ScalarType type, int64_t count, uint32_t seed) {
    std::mt19937_64 rng(seed);
    const size_t es = scalarSize(type);
    std::string out(static_cast<size_t>(count) * es, '\0');
    for (int64_t i = 0; i < count; ++i) {
        char* p = out.data() + i * es;
        if (type == ScalarType::kFloat32) {
            const float v = static_cast<float>(std::normal_distribution<double>(0, 1000)(rng));
            std::memcpy(p, &v, 4);
        } else if (type == ScalarType::kFloat64) {
            const double v = std::normal_distribution<double>(5, 1e6)(rng);
            std::memcpy(p, &v, 8);
        } else {
            const uint64_t v = rng();
            std::memcpy(p, &v, es);  // little-endian host: the low bytes
        }
    }
    return out;
}

template <typename T>
double valueAs(const char* p) {
    T v;
    std::memcpy(&v, p, sizeof(T));
    return static_cast<double>(v);
}

double sampleValue(ScalarType t, const char* p) {
    switch (t) {
        case ScalarType::kUInt8:
            return valueAs<uint8_t>(p);
        case ScalarType::kInt8:
            return valueAs<int8_t>(p);
        case ScalarType::kUInt16:
            return valueAs<uint16_t>(p);
        case ScalarType::kInt16:
            return valueAs<int16_t>(p);
        case ScalarType::kUInt32:
            return valueAs<uint32_t>(p);
        case ScalarType::kInt32:
            return valueAs<int32_t>(p);
        case ScalarType::kUInt64:
            return valueAs<uint64_t>(p);
        case ScalarType::kInt64:
            return valueAs<int64_t>(p);
        case ScalarType::kFloat32:
            return valueAs<float>(p);
        case ScalarType::kFloat64:
            return valueAs<double>(p);
    }
    return 0;
}

std::unique_ptr<VolumeSource> openOk(const std::string& path, const OpenOptions& o = {}) {
    auto r = openVolume(path, o);
    EXPECT_TRUE(r.ok()) << r.status().toString();
    if (!r.ok()) return nullptr;
    return std::move(r).value();
}

/// Compares full reads, random-order slabs and random boxes with the expected samples.
void checkContents(VolumeSource& src, const TestArray& a, uint32_t seed) {
    const Dims3 d = src.info().dims;
    const size_t es = scalarSize(a.type);
    const size_t slice = static_cast<size_t>(d.sliceCount()) * es;
    ASSERT_EQ(a.bytes.size(), static_cast<size_t>(d.count()) * es);

    std::string all(a.bytes.size(), '\0');
    ASSERT_TRUE(src.readSlabNative(0, d.z, all.data()).ok());
    EXPECT_TRUE(all == a.bytes) << "full read differs";

    // One slice at a time, front to back (the partial-block cache path).
    for (int64_t z = 0; z < d.z; ++z) {
        std::string s(slice, '\0');
        ASSERT_TRUE(src.readSlabNative(z, 1, s.data()).ok());
        ASSERT_TRUE(s == a.bytes.substr(z * slice, slice)) << "slice " << z;
    }

    std::mt19937 rng(seed);
    for (int iter = 0; iter < 12; ++iter) {
        const int64_t z0 = std::uniform_int_distribution<int64_t>(0, d.z - 1)(rng);
        const int64_t nz = std::uniform_int_distribution<int64_t>(1, d.z - z0)(rng);
        std::string s(nz * slice, '\0');
        ASSERT_TRUE(src.readSlabNative(z0, nz, s.data()).ok());
        ASSERT_TRUE(s == a.bytes.substr(z0 * slice, nz * slice)) << "slab " << z0 << "+" << nz;
    }
    for (int iter = 0; iter < 12; ++iter) {
        Box3 b;
        for (int ax = 0; ax < 3; ++ax) {
            const int64_t n = d[ax];
            const int64_t lo = std::uniform_int_distribution<int64_t>(0, n - 1)(rng);
            const int64_t hi = std::uniform_int_distribution<int64_t>(lo + 1, n)(rng);
            (ax == 0 ? b.lo.x : ax == 1 ? b.lo.y : b.lo.z) = lo;
            (ax == 0 ? b.hi.x : ax == 1 ? b.hi.y : b.hi.z) = hi;
        }
        std::string got(static_cast<size_t>(b.count()) * es, '\0');
        ASSERT_TRUE(src.readBoxNative(b, got.data()).ok());
        std::vector<double> asDouble(static_cast<size_t>(b.count()));
        ASSERT_TRUE(src.readBox(b, asDouble.data()).ok());
        size_t k = 0;
        for (int64_t z = b.lo.z; z < b.hi.z; ++z)
            for (int64_t y = b.lo.y; y < b.hi.y; ++y)
                for (int64_t x = b.lo.x; x < b.hi.x; ++x, ++k) {
                    const size_t at = static_cast<size_t>((z * d.y + y) * d.x + x) * es;
                    ASSERT_EQ(std::memcmp(got.data() + k * es, a.bytes.data() + at, es), 0)
                        << "box voxel " << x << "," << y << "," << z;
                    const double want = sampleValue(a.type, a.bytes.data() + at);
                    if (!(std::isnan(want) && std::isnan(asDouble[k]))) {
                        ASSERT_EQ(asDouble[k], want);
                    }
                }
    }
    std::vector<double> slab(static_cast<size_t>(d.sliceCount()) * 2);
    const int64_t z0 = d.z >= 2 ? d.z - 2 : 0;
    const int64_t nz = d.z >= 2 ? 2 : 1;
    ASSERT_TRUE(src.readSlab(z0, nz, slab.data()).ok());
    for (int64_t i = 0; i < nz * d.sliceCount(); ++i)
        ASSERT_EQ(slab[i], sampleValue(a.type, a.bytes.data() + (z0 * d.sliceCount() + i) * es));
}

// ---- The layout matrix ----------------------------------------------------------------------

using MatrixParam = std::tuple<Mode, bool /*zlib*/, bool /*header64*/, bool /*big*/, ScalarType>;

class VtiMatrixTest : public ::testing::TestWithParam<MatrixParam> {};

TEST_P(VtiMatrixTest, ReadsEveryLayout) {
    const auto [mode, zlib, header64, big, type] = GetParam();
    VtiSpec s;
    s.mode = mode;
    s.zlib = zlib;
    s.header64 = header64;
    s.bigEndian = big;
    s.dims = {13, 11, 7};  // 1001 voxels: no block size divides it, so the last block is short
    s.blockSize = 8 * 37;  // many small blocks, not aligned to slices
    s.extentLo = {2, -3, 5};
    s.origin = "1.5 -2 10";
    s.spacing = "0.5 2 3";
    s.scalars = "density";
    const uint32_t seed = 1234u + static_cast<uint32_t>(type) * 7 + (big ? 100 : 0);
    TestArray a{"density", type, randomSamples(type, s.dims.count(), seed)};
    TestArray other{"other", ScalarType::kInt16,
                    randomSamples(ScalarType::kInt16, s.dims.count(), 9)};
    TempDir dir;
    const std::string path = dir.file("m.vti");
    test::writeFile(path, buildVti(s, {other, a}));

    auto src = openOk(path);
    ASSERT_TRUE(src);
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.dims, s.dims);
    EXPECT_EQ(info.type, type);
    EXPECT_EQ(info.format, "vti");
    EXPECT_EQ(info.arrayName, "density");
    const bool b64 = mode != Mode::kAppendedRaw;
    EXPECT_EQ(info.encoding, zlib ? (b64 ? "base64+zlib" : "zlib") : (b64 ? "base64" : "raw"));
    EXPECT_GT(info.storedBytes, 0u);
    EXPECT_DOUBLE_EQ(info.spacing[1], 2.0);
    // Voxel 0 sits at the extent's first index: Origin + lo * Spacing.
    EXPECT_DOUBLE_EQ(info.origin[0], 1.5 + 2 * 0.5);
    EXPECT_DOUBLE_EQ(info.origin[1], -2 + -3 * 2.0);
    EXPECT_DOUBLE_EQ(info.origin[2], 10 + 5 * 3.0);
    checkContents(*src, a, seed);

    // The other array by name.
    OpenOptions o;
    o.arrayName = "other";
    auto src2 = openOk(path, o);
    ASSERT_TRUE(src2);
    EXPECT_EQ(src2->info().arrayName, "other");
    EXPECT_EQ(src2->info().type, ScalarType::kInt16);
    checkContents(*src2, other, seed + 1);
}

std::string matrixName(const ::testing::TestParamInfo<MatrixParam>& p) {
    const auto [mode, zlib, header64, big, type] = p.param;
    return std::string(modeName(mode)) + (zlib ? "_Zlib" : "_None") + (header64 ? "_U64" : "_U32") +
           (big ? "_BE_" : "_LE_") + vtkTypeName(type);
}

INSTANTIATE_TEST_SUITE_P(
    Layouts, VtiMatrixTest,
    ::testing::Combine(
        ::testing::Values(Mode::kAppendedRaw, Mode::kAppendedBase64, Mode::kInlineBinary),
        ::testing::Bool(), ::testing::Bool(), ::testing::Bool(),
        ::testing::Values(ScalarType::kUInt8, ScalarType::kInt16, ScalarType::kUInt32,
                          ScalarType::kInt64, ScalarType::kFloat32, ScalarType::kFloat64)),
    matrixName);

// ---- Specific layouts -----------------------------------------------------------------------

TEST(VtiReader, FullLastBlockAndSingleBlock) {
    for (uint64_t blockSize : {uint64_t(256), uint64_t(1) << 20}) {
        VtiSpec s;
        s.zlib = true;
        s.dims = {16, 16, 4};  // 1024 bytes: four full 256-byte blocks, lastBlockSize = 0
        s.blockSize = blockSize;
        TestArray a{"v", ScalarType::kUInt8, randomSamples(ScalarType::kUInt8, 1024, 5)};
        TempDir dir;
        const std::string path = dir.file("full.vti");
        test::writeFile(path, buildVti(s, {a}));
        auto src = openOk(path);
        ASSERT_TRUE(src);
        checkContents(*src, a, 77);
    }
}

TEST(VtiReader, LineWrappedInlineBase64) {
    for (bool zlib : {false, true}) {
        VtiSpec s;
        s.mode = Mode::kInlineBinary;
        s.zlib = zlib;
        s.blockSize = 100;
        s.wrapBase64 = true;
        s.dims = {9, 8, 7};
        TestArray a{"w", ScalarType::kFloat32, randomSamples(ScalarType::kFloat32, 504, 11)};
        TempDir dir;
        const std::string path = dir.file("wrapped.vti");
        test::writeFile(path, buildVti(s, {a}));
        auto src = openOk(path);
        ASSERT_TRUE(src);
        checkContents(*src, a, 3);
    }
}

TEST(VtiReader, AsciiArray) {
    for (ScalarType t : {ScalarType::kUInt8, ScalarType::kInt32, ScalarType::kFloat64}) {
        VtiSpec s;
        s.mode = Mode::kAscii;
        s.dims = {5, 4, 3};
        TestArray a{"asc", t, randomSamples(t, 60, 21)};
        TempDir dir;
        const std::string path = dir.file("ascii.vti");
        test::writeFile(path, buildVti(s, {a}));
        auto src = openOk(path);
        ASSERT_TRUE(src);
        EXPECT_EQ(src->info().encoding, "ascii");
        checkContents(*src, a, 4);
    }
}

TEST(VtiReader, ChoosesArrayByOptionThenScalarsThenFirst) {
    VtiSpec s;
    s.dims = {4, 3, 2};
    std::vector<TestArray> arrays = {
        {"first", ScalarType::kUInt8, randomSamples(ScalarType::kUInt8, 24, 1)},
        {"second", ScalarType::kFloat32, randomSamples(ScalarType::kFloat32, 24, 2)},
        {"third", ScalarType::kInt16, randomSamples(ScalarType::kInt16, 24, 3)}};
    TempDir dir;
    const std::string noScalars = dir.file("a.vti");
    test::writeFile(noScalars, buildVti(s, arrays));
    s.scalars = "second";
    const std::string withScalars = dir.file("b.vti");
    test::writeFile(withScalars, buildVti(s, arrays));

    auto a = openOk(noScalars);
    ASSERT_TRUE(a);
    EXPECT_EQ(a->info().arrayName, "first");
    checkContents(*a, arrays[0], 1);
    auto b = openOk(withScalars);
    ASSERT_TRUE(b);
    EXPECT_EQ(b->info().arrayName, "second");
    checkContents(*b, arrays[1], 2);
    OpenOptions o;
    o.arrayName = "third";
    auto c = openOk(withScalars, o);
    ASSERT_TRUE(c);
    EXPECT_EQ(c->info().arrayName, "third");
    checkContents(*c, arrays[2], 3);

    o.arrayName = "TimeValue";  // a field-data array, not point data
    auto missing = openVolume(withScalars, o);
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
    EXPECT_NE(missing.status().message().find("TimeValue"), std::string::npos);
    EXPECT_NE(missing.status().message().find("first, second, third"), std::string::npos);
    EXPECT_NE(missing.status().message().find(withScalars), std::string::npos);
}

TEST(VtiReader, DirectionAndSniffingWithoutExtension) {
    VtiSpec s;
    s.dims = {3, 4, 5};
    s.direction = "0 -1 0 1 0 0 0 0 1";
    s.spacing = "2 3 4";
    s.extentLo = {1, 1, 0};
    TestArray a{"v", ScalarType::kUInt16, randomSamples(ScalarType::kUInt16, 60, 8)};
    TempDir dir;
    const std::string path = dir.file("noext.dat");
    test::writeFile(path, buildVti(s, {a}));
    auto src = openOk(path);
    ASSERT_TRUE(src);
    EXPECT_EQ(src->info().format, "vti");
    EXPECT_EQ(src->info().direction[1], -1.0);
    EXPECT_EQ(src->info().direction[3], 1.0);
    // origin = Direction * (lo * spacing) = column0 * 2 + column1 * 3 = (0,1,0)*2 + (-1,0,0)*3.
    EXPECT_DOUBLE_EQ(src->info().origin[0], -3.0);
    EXPECT_DOUBLE_EQ(src->info().origin[1], 2.0);
    checkContents(*src, a, 9);
}

// ---- Bad input ------------------------------------------------------------------------------

/// Expects opening or fully reading PATH to fail with `code` and a message naming the file.
void expectFailure(const std::string& path, StatusCode code, const std::string& needle = "",
                   const OpenOptions& o = {}) {
    SCOPED_TRACE(path);
    auto r = openVolume(path, o);
    Status st = r.status();
    if (r.ok()) {
        VolumeSource& src = **r;
        std::vector<unsigned char> buf(src.info().rawBytes());
        st = src.readSlabNative(0, src.info().dims.z, buf.data());
    }
    ASSERT_FALSE(st.ok()) << "expected an error";
    EXPECT_EQ(st.code(), code) << st.toString();
    EXPECT_NE(st.message().find(path), std::string::npos) << st.toString();
    if (!needle.empty()) {
        EXPECT_NE(st.message().find(needle), std::string::npos) << st.toString();
    }
}

TEST(VtiReaderErrors, TruncatedFiles) {
    for (Mode mode : {Mode::kAppendedRaw, Mode::kAppendedBase64, Mode::kInlineBinary}) {
        for (bool zlib : {false, true}) {
            VtiSpec s;
            s.mode = mode;
            s.zlib = zlib;
            s.blockSize = 64;
            s.dims = {10, 10, 10};
            TestArray a{"v", ScalarType::kFloat32, randomSamples(ScalarType::kFloat32, 1000, 4)};
            const std::string full = buildVti(s, {a});
            TempDir dir;
            // Cut inside the XML, inside the binary header, in the middle and near the end.
            const size_t dataAt =
                full.find(mode == Mode::kInlineBinary ? "format=\"binary\">" : "   _");
            ASSERT_NE(dataAt, std::string::npos);
            const size_t tail = full.size() - (mode == Mode::kInlineBinary ? 0 : 40);
            for (size_t cut :
                 {size_t(60), full.size() / 4, dataAt + 26, (dataAt + tail) / 2, tail - 5}) {
                const std::string path = dir.file("cut" + std::to_string(cut) + ".vti");
                test::writeFile(path, full.substr(0, cut));
                SCOPED_TRACE(std::string(modeName(mode)) + (zlib ? " zlib" : "") + " cut at " +
                             std::to_string(cut) + " of " + std::to_string(full.size()));
                expectFailure(path, StatusCode::kCorrupt);
            }
        }
    }
}

/// A zlib appended-raw file whose header we can patch: returns the file and the offset of the
/// header (just past '_').
std::pair<std::string, size_t> zlibFile(const TestArray& a, uint64_t blockSize,
                                        bool base64 = false) {
    VtiSpec s;
    s.mode = base64 ? Mode::kAppendedBase64 : Mode::kAppendedRaw;
    s.zlib = true;
    s.blockSize = blockSize;
    s.dims = {10, 10, 10};
    const std::string f = buildVti(s, {a});
    return {f, f.find("   _") + 4};
}

uint32_t getU32(const std::string& f, size_t at) {
    uint32_t v;
    std::memcpy(&v, f.data() + at, 4);
    return v;
}
void putU32(std::string& f, size_t at, uint32_t v) { std::memcpy(f.data() + at, &v, 4); }

TEST(VtiReaderErrors, CorruptZlibBlockIsNamedAndOtherBlocksStillRead) {
    TestArray a{"v", ScalarType::kFloat32, randomSamples(ScalarType::kFloat32, 1000, 6)};
    auto [f, h] = zlibFile(a, 400);  // 10 blocks of 400 bytes = one slice each
    const uint32_t n = getU32(f, h);
    ASSERT_EQ(n, 10u);
    size_t blockAt = h + 4 * (3 + n);
    for (int b = 0; b < 3; ++b) blockAt += getU32(f, h + 4 * (3 + b));
    // Scramble the deflate stream of block 3, past its 2-byte zlib header.
    for (size_t i = 2; i < 12; ++i) f[blockAt + i] = static_cast<char>(f[blockAt + i] ^ 0x5a);
    TempDir dir;
    const std::string path = dir.file("corrupt.vti");
    test::writeFile(path, f);
    auto src = openOk(path);
    ASSERT_TRUE(src);
    std::vector<unsigned char> slice(400);
    // Slices 0..2 and 4..9 live in intact blocks: only the overlapping blocks are decoded.
    for (int z : {0, 2, 4, 9}) {
        ASSERT_TRUE(src->readSlabNative(z, 1, slice.data()).ok()) << z;
        EXPECT_EQ(std::memcmp(slice.data(), a.bytes.data() + z * 400, 400), 0);
    }
    Status st = src->readSlabNative(2, 3, std::vector<unsigned char>(1200).data());
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.code(), StatusCode::kCorrupt);
    EXPECT_NE(st.message().find("block 3"), std::string::npos) << st.toString();
    EXPECT_NE(st.message().find(path), std::string::npos) << st.toString();
}

TEST(VtiReaderErrors, HeadersThatLie) {
    TestArray a{"v", ScalarType::kFloat32, randomSamples(ScalarType::kFloat32, 1000, 7)};
    TempDir dir;
    auto write = [&](const std::string& name, const std::string& bytes) {
        const std::string path = dir.file(name);
        test::writeFile(path, bytes);
        return path;
    };
    {  // a block size that runs past the end of the file
        auto [f, h] = zlibFile(a, 512);
        const uint32_t n = getU32(f, h);
        putU32(f, h + 4 * (3 + n - 1), 1u << 30);
        expectFailure(write("past_eof.vti", f), StatusCode::kCorrupt, "past the end");
    }
    {  // nblocks * blockSize does not make the array
        auto [f, h] = zlibFile(a, 512);
        putU32(f, h + 4, 1024);
        expectFailure(write("bad_blocksize.vti", f), StatusCode::kCorrupt, "do not make");
    }
    {  // more blocks than the file could hold
        auto [f, h] = zlibFile(a, 512);
        putU32(f, h, 0x7fffffff);
        expectFailure(write("many_blocks.vti", f), StatusCode::kCorrupt, "blocks");
    }
    {  // last block larger than a block
        auto [f, h] = zlibFile(a, 512);
        putU32(f, h + 8, 513);
        expectFailure(write("bad_last.vti", f), StatusCode::kCorrupt, "compression header");
    }
    {  // a block whose size claims it shrank too well for deflate
        auto [f, h] = zlibFile(a, 4000);
        putU32(f, h + 12, 1);
        expectFailure(write("tiny_block.vti", f), StatusCode::kCorrupt, "block 0");
    }
    {  // block sizes swapped: each block inflates to garbage or the wrong length
        auto [f, h] = zlibFile(a, 512);
        const uint32_t n = getU32(f, h);  // swap block 0 with the short last block
        const uint32_t s0 = getU32(f, h + 12), sl = getU32(f, h + 4 * (3 + n - 1));
        ASSERT_NE(s0, sl);
        putU32(f, h + 12, sl);
        putU32(f, h + 4 * (3 + n - 1), s0);
        expectFailure(write("swapped.vti", f), StatusCode::kCorrupt, "zlib block");
    }
    {  // uncompressed byte count that disagrees with the extent
        VtiSpec s;
        s.dims = {10, 10, 10};
        std::string f = buildVti(s, {a});
        const size_t h = f.find("   _") + 4;
        putU32(f, h, 3996);
        expectFailure(write("bad_count.vti", f), StatusCode::kCorrupt, "header says");
    }
    {  // NumberOfTuples that disagrees with the extent
        VtiSpec s;
        s.dims = {10, 10, 10};
        std::string f = buildVti(s, {a});
        f.replace(f.find("Name=\"v\""), 8, "Name=\"v\" NumberOfTuples=\"999\"");
        expectFailure(write("tuples.vti", f), StatusCode::kCorrupt, "NumberOfTuples");
    }
    {  // a base64 character outside the alphabet inside the blocks
        auto [f, h] = zlibFile(a, 512, true);
        f[f.find("\n  </AppendedData>") - 30] = '*';
        expectFailure(write("bad_b64.vti", f), StatusCode::kCorrupt, "base64");
    }
}

TEST(VtiReaderErrors, UnsupportedContent) {
    TempDir dir;
    VtiSpec s;
    s.dims = {4, 4, 4};
    TestArray vec{"vec", ScalarType::kFloat32, randomSamples(ScalarType::kFloat32, 192, 1), 3};
    const std::string multi = dir.file("multi.vti");
    test::writeFile(multi, buildVti(s, {vec}));
    expectFailure(multi, StatusCode::kUnsupported, "3 components");

    TestArray v{"v", ScalarType::kUInt8, randomSamples(ScalarType::kUInt8, 64, 2)};
    std::string f = buildVti(s, {v});
    const std::string pieces = dir.file("pieces.vti");
    {
        std::string g = f;
        const size_t p = g.find("    <Piece");
        const size_t e = g.find("</Piece>") + 9;
        g.insert(e, g.substr(p, e - p));
        test::writeFile(pieces, g);
        expectFailure(pieces, StatusCode::kUnsupported, "2 pieces");
    }
    {
        std::string g = f;
        g.replace(g.find("type=\"ImageData\""), 16, "type=\"PolyData\"");
        const std::string poly = dir.file("poly.vti");
        test::writeFile(poly, g);
        expectFailure(poly, StatusCode::kUnsupported, "PolyData");
    }
    {
        VtiSpec z = s;
        z.zlib = true;
        z.compressorName = "vtkLZMADataCompressor";
        const std::string lzma = dir.file("lzma.vti");
        test::writeFile(lzma, buildVti(z, {v}));
        expectFailure(lzma, StatusCode::kUnsupported, "vtkLZMADataCompressor");
    }
    {
        std::string g = f;
        g.replace(g.find("type=\"UInt8\""), 12, "type=\"String\"");
        const std::string str = dir.file("string.vti");
        test::writeFile(str, g);
        expectFailure(str, StatusCode::kUnsupported, "String");
    }
}

TEST(VtiReaderErrors, GarbageAndMalformedXml) {
    TempDir dir;
    std::mt19937 rng(99);
    std::string junk(5000, '\0');
    for (char& c : junk) c = static_cast<char>(rng());
    const std::string garbage = dir.file("garbage.vti");
    test::writeFile(garbage, junk);
    expectFailure(garbage, StatusCode::kCorrupt);

    const std::string empty = dir.file("empty.vti");
    test::writeFile(empty, "");
    expectFailure(empty, StatusCode::kCorrupt, "VTKFile");

    const std::string html = dir.file("html.vti");
    test::writeFile(html, "<html><body>not a volume</body></html>");
    expectFailure(html, StatusCode::kCorrupt, "<html>");

    const std::string unterminated = dir.file("unterminated.vti");
    test::writeFile(unterminated, "<VTKFile type=\"ImageData\" byte_order=\"LittleEndian");
    expectFailure(unterminated, StatusCode::kCorrupt, "truncated");

    const std::string unquoted = dir.file("unquoted.vti");
    test::writeFile(unquoted, "<VTKFile type=ImageData>");
    expectFailure(unquoted, StatusCode::kCorrupt, "not quoted");

    const std::string badExtent = dir.file("extent.vti");
    test::writeFile(badExtent,
                    "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 3 0 x 0 1\">"
                    "<Piece/></ImageData></VTKFile>");
    expectFailure(badExtent, StatusCode::kCorrupt, "WholeExtent");

    const std::string noPiece = dir.file("nopiece.vti");
    test::writeFile(noPiece,
                    "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 3 0 3 0 1\">"
                    "</ImageData></VTKFile>");
    expectFailure(noPiece, StatusCode::kCorrupt, "Piece");

    const std::string selfClosing = dir.file("selfclosing.vti");
    test::writeFile(selfClosing,
                    "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\">"
                    "<Piece><PointData><DataArray type=\"UInt8\" Name=\"a\" format=\"binary\"/>"
                    "</PointData></Piece></ImageData></VTKFile>");
    expectFailure(selfClosing, StatusCode::kCorrupt, "empty");

    // An appended array in a file that stops before <AppendedData>.
    VtiSpec s;
    s.dims = {4, 4, 4};
    TestArray v{"v", ScalarType::kUInt8, randomSamples(ScalarType::kUInt8, 64, 2)};
    std::string f = buildVti(s, {v});
    const std::string noAppended = dir.file("noappended.vti");
    test::writeFile(noAppended, f.substr(0, f.find("  <AppendedData")));
    expectFailure(noAppended, StatusCode::kCorrupt, "AppendedData");

    // Extents that claim more voxels than allowed are refused before any allocation.
    const std::string huge = dir.file("huge.vti");
    test::writeFile(huge,
                    "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 999999 0 999999 0 "
                    "999999\"><Piece><PointData><DataArray type=\"Float32\" Name=\"a\" "
                    "format=\"appended\" offset=\"0\"/></PointData></Piece></ImageData>"
                    "<AppendedData encoding=\"raw\">_\x08\x00\x00\x00</AppendedData></VTKFile>");
    expectFailure(huge, StatusCode::kResourceExhausted);
}

}  // namespace
}  // namespace vs::io

namespace vs::io {
namespace {

// Random byte flips in the XML and the binary headers: every outcome is a Status, never a crash
// or a runaway allocation (run under AddressSanitizer in the sanitizer build).
TEST(VtiReaderErrors, MutatedFilesFailCleanly) {
    TempDir dir;
    std::mt19937 rng(2024);
    TestArray a{"v", ScalarType::kInt16, randomSamples(ScalarType::kInt16, 9 * 7 * 5, 12)};
    int opened = 0, failed = 0;
    for (Mode mode : {Mode::kAppendedRaw, Mode::kAppendedBase64, Mode::kInlineBinary}) {
        for (bool zlib : {false, true}) {
            VtiSpec s;
            s.mode = mode;
            s.zlib = zlib;
            s.blockSize = 96;
            s.dims = {9, 7, 5};
            const std::string good = buildVti(s, {a});
            for (int iter = 0; iter < 60; ++iter) {
                std::string f = good;
                const int flips = 1 + static_cast<int>(rng() % 4);
                for (int k = 0; k < flips; ++k) {
                    // Mostly the XML and the binary header, sometimes anywhere.
                    const size_t span =
                        (rng() % 4 == 0) ? f.size() : std::min<size_t>(f.size(), 1200);
                    f[rng() % span] = static_cast<char>(rng());
                }
                if (rng() % 5 == 0) f.resize(rng() % f.size());
                const std::string path = dir.file("mut.vti");
                test::writeFile(path, f);
                OpenOptions o;
                o.maxVoxels = 1 << 16;  // a mutated extent must not make the test allocate much
                auto r = openVolume(path, o);
                if (!r.ok()) {
                    ++failed;
                    EXPECT_NE(r.status().message().find(path), std::string::npos)
                        << r.status().toString();
                    continue;
                }
                ++opened;
                VolumeSource& src = **r;
                std::vector<unsigned char> buf(src.info().rawBytes());
                const Status st = src.readSlabNative(0, src.info().dims.z, buf.data());
                if (!st.ok()) {
                    EXPECT_NE(st.message().find(path), std::string::npos) << st.toString();
                }
                const Dims3 d = src.info().dims;
                std::vector<double> box(static_cast<size_t>(d.count()));
                (void)src.readBox(Box3{{0, 0, 0}, d}, box.data());
            }
        }
    }
    // Both outcomes must occur, or the mutations are not exercising anything.
    EXPECT_GT(opened, 0);
    EXPECT_GT(failed, 0);
}

}  // namespace
}  // namespace vs::io
