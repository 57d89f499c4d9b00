// Tests of the NRRD reader: attached and detached headers, data file patterns and lists, raw and
// gzip, both byte orders, 2D/4D, skips, geometry, and the ways a header can be wrong.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "io/reader_test_util.h"
#include "support/test_support.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

using test::contains;
using test::RefVolume;

// A different NRRD spelling of each type, so the aliases are exercised too.
std::string nrrdTypeName(ScalarType t) {
    static const std::map<ScalarType, std::string> kNames = {
        {ScalarType::kUInt8, "uchar"},
        {ScalarType::kInt8, "signed char"},
        {ScalarType::kUInt16, "unsigned short"},
        {ScalarType::kInt16, "short"},
        {ScalarType::kUInt32, "uint"},
        {ScalarType::kInt32, "int"},
        {ScalarType::kUInt64, "unsigned long long int"},
        {ScalarType::kInt64, "long long"},
        {ScalarType::kFloat32, "float"},
        {ScalarType::kFloat64, "double"}};
    return kNames.at(t);
}

std::string sizesOf(const Dims3& d) {
    return std::to_string(d.x) + " " + std::to_string(d.y) + " " + std::to_string(d.z);
}

std::string header(ScalarType type, const std::string& sizes, int dimension, Endian endian,
                   const std::string& encoding, const std::string& extra = "") {
    return "NRRD0004\n# made by a test\ntype: " + nrrdTypeName(type) +
           "\ndimension: " + std::to_string(dimension) + "\nsizes: " + sizes +
           "\nendian: " + (endian == Endian::kBig ? "big" : "little") + "\nencoding: " + encoding +
           "\n" + extra;
}

Result<std::unique_ptr<VolumeSource>> open(const std::string& path, int64_t timeStep = 0) {
    OpenOptions o;
    o.timeStep = timeStep;
    return openVolume(path, o);
}

// Step t of a 4D reference stored as one volume stacked along z.
RefVolume stepOf(const RefVolume& all, int64_t z, int64_t t) {
    RefVolume v{{all.dims.x, all.dims.y, z}, all.type, {}};
    const size_t bytes = static_cast<size_t>(v.dims.count()) * v.elementSize();
    v.native.assign(all.native.begin() + t * bytes, all.native.begin() + (t + 1) * bytes);
    return v;
}

TEST(NrrdReader, AttachedEveryTypeBothEndiansRawAndGzip) {
    test::TempDir dir;
    uint32_t seed = 100;
    for (const char* encoding : {"raw", "gzip"}) {
        for (ScalarType type : test::allScalarTypes()) {
            for (Endian endian : {Endian::kLittle, Endian::kBig}) {
                SCOPED_TRACE(std::string(encoding) + " " + scalarTypeName(type) +
                             (endian == Endian::kBig ? " big" : " little"));
                const RefVolume ref = test::randomVolume({11, 6, 8}, type, seed++);
                const bool gz = std::string(encoding) == "gzip";
                const std::string payload =
                    gz ? test::gzipBytes(ref.bytes(endian)) : ref.bytes(endian);
                const std::string path = dir.file("v" + std::to_string(seed) + ".nrrd");
                test::writeFile(
                    path, header(type, sizesOf(ref.dims), 3, endian, encoding) + "\n" + payload);
                auto src = open(path);
                ASSERT_TRUE(src.ok()) << src.status().toString();
                EXPECT_EQ((*src)->info().format, "nrrd");
                EXPECT_EQ((*src)->info().encoding, gz ? "gzip" : "raw");
                EXPECT_EQ((*src)->info().storedBytes, gz ? payload.size() : ref.native.size());
                test::expectSourceMatches(**src, ref, seed);
            }
        }
    }
}

TEST(NrrdReader, GzipSlabsInAnyOrderOnALargerVolume) {
    // Big enough that the compressed stream spans several input buffers and skips are long.
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({96, 80, 70}, ScalarType::kUInt16, 5);
    const std::string path = dir.file("big.nrrd");
    test::writeFile(path, header(ref.type, sizesOf(ref.dims), 3, Endian::kBig, "gz") + "\n" +
                              test::gzipBytes(ref.bytes(Endian::kBig)));
    auto src = open(path);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 6);
}

TEST(NrrdReader, GzipBricksWithOverlapAndHaloSlabs) {
    // The access patterns of the brick builders: bricks with one voxel of overlap in x, y, z
    // order, and z-slabs that overlap by a halo. Both go through the decoded-slice cache.
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({40, 36, 50}, ScalarType::kInt32, 7);
    const std::string path = dir.file("bricks.nrrd");
    test::writeFile(path, header(ref.type, sizesOf(ref.dims), 3, Endian::kBig, "gzip") + "\n" +
                              test::gzipBytes(ref.bytes(Endian::kBig)));
    auto src = open(path);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const int64_t b = 16;
    for (int64_t z = 0; z < ref.dims.z; z += b)
        for (int64_t y = 0; y < ref.dims.y; y += b)
            for (int64_t x = 0; x < ref.dims.x; x += b) {
                const Box3 box{{x, y, z},
                               {std::min(x + b + 1, ref.dims.x), std::min(y + b + 1, ref.dims.y),
                                std::min(z + b + 1, ref.dims.z)}};
                std::vector<unsigned char> got(static_cast<size_t>(box.count()) * 4);
                ASSERT_TRUE((*src)->readBoxNative(box, got.data()).ok());
                ASSERT_TRUE(got == ref.box(box)) << toString(box.lo);
            }
    const size_t slice = static_cast<size_t>(ref.dims.sliceCount()) * 4;
    for (int64_t halo : {1, 3, 12}) {
        for (int64_t z = 0; z < ref.dims.z; z += 10) {
            const int64_t z0 = std::max<int64_t>(0, z - halo);
            const int64_t z1 = std::min(ref.dims.z, z + 10 + halo);
            std::vector<unsigned char> got((z1 - z0) * slice);
            ASSERT_TRUE((*src)->readSlabNative(z0, z1 - z0, got.data()).ok());
            ASSERT_TRUE(std::equal(got.begin(), got.end(), ref.native.begin() + z0 * slice))
                << "halo " << halo << " z " << z0;
        }
    }
}

TEST(NrrdReader, DetachedSingleFileRelativeAndAbsolute) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({9, 8, 7}, ScalarType::kFloat32, 11);
    std::filesystem::create_directories(dir.path() / "data");
    test::writeFile(dir.file("data/v.raw"), ref.bytes(Endian::kBig));
    test::writeFile(dir.file("rel.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kBig,
                                                 "raw", "data file: data/v.raw\n"));
    test::writeFile(dir.file("abs.nhdr"),
                    header(ref.type, sizesOf(ref.dims), 3, Endian::kBig, "raw",
                           "data file: " + dir.file("data/v.raw") + "\n"));
    for (const char* name : {"rel.nhdr", "abs.nhdr"}) {
        auto src = open(dir.file(name));
        ASSERT_TRUE(src.ok()) << src.status().toString();
        test::expectSourceMatches(**src, ref, 12);
    }
    // A .nrrd may name a data file too (detached), with no blank line at its end.
    test::writeFile(dir.file("named.nrrd"), header(ref.type, sizesOf(ref.dims), 3, Endian::kBig,
                                                   "raw", "datafile: data/v.raw"));
    auto src = open(dir.file("named.nrrd"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 13);
}

TEST(NrrdReader, PrintfPatternPerSliceRawAndGzip) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({10, 9, 12}, ScalarType::kInt16, 21);
    const size_t slice = static_cast<size_t>(ref.dims.sliceCount()) * 2;
    const std::string bytes = ref.bytes(Endian::kLittle);
    for (int64_t z = 0; z < ref.dims.z; ++z) {
        // Numbered 1.. for raw (step 1), 30, 28, .. for gzip (step -2, zero-padded).
        test::writeFile(dir.file("slice." + std::to_string(z + 1)), bytes.substr(z * slice, slice));
        char name[64];
        std::snprintf(name, sizeof(name), "gz%03d.gz", static_cast<int>(30 - 2 * z));
        test::writeFile(dir.file(name), test::gzipBytes(bytes.substr(z * slice, slice)));
    }
    test::writeFile(dir.file("raw.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                                 "raw", "data file: slice.%d 1 12 1\n"));
    test::writeFile(dir.file("gz.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                                "gzip", "data file: gz%03d.gz 30 8 -2 2\n"));
    for (const char* name : {"raw.nhdr", "gz.nhdr"}) {
        SCOPED_TRACE(name);
        auto src = open(dir.file(name));
        ASSERT_TRUE(src.ok()) << src.status().toString();
        test::expectSourceMatches(**src, ref, 22);
    }
    // A pattern that gives too few files for the sizes.
    test::writeFile(dir.file("short.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                                   "raw", "data file: slice.%d 1 11 1\n"));
    auto src = open(dir.file("short.nhdr"));
    ASSERT_FALSE(src.ok());
    EXPECT_TRUE(contains(src.status().message(), "11 files")) << src.status().message();
    // Patterns other than one integer conversion are refused rather than passed to printf.
    test::writeFile(dir.file("evil.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                                  "raw", "data file: slice.%s%n 1 12 1\n"));
    EXPECT_FALSE(open(dir.file("evil.nhdr")).ok());
}

TEST(NrrdReader, ListPerSlicePerVolumeAndMissingListedFile) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({7, 6, 5}, ScalarType::kUInt32, 31);
    const size_t slice = static_cast<size_t>(ref.dims.sliceCount()) * 4;
    const std::string bytes = ref.bytes(Endian::kBig);
    std::string list;
    for (int64_t z = 0; z < ref.dims.z; ++z) {
        const std::string name = "part_" + std::to_string(z) + ".bin";
        test::writeFile(dir.file(name), bytes.substr(z * slice, slice));
        list += name + "\n";
    }
    test::writeFile(dir.file("list.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kBig,
                                                  "raw", "data file: LIST\n" + list));
    auto src = open(dir.file("list.nhdr"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 32);

    // LIST 3 of a 3D volume: one file holds it all.
    test::writeFile(dir.file("whole.bin"), bytes);
    test::writeFile(dir.file("list3.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kBig,
                                                   "raw", "data file: LIST 3\nwhole.bin\n"));
    src = open(dir.file("list3.nhdr"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, ref, 33);

    // A listed file that is not there: the error names it.
    std::filesystem::remove(dir.file("part_3.bin"));
    src = open(dir.file("list.nhdr"));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kNotFound);
    EXPECT_TRUE(contains(src.status().message(), "part_3.bin")) << src.status().message();

    // A list with the wrong number of files.
    test::writeFile(dir.file("few.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kBig,
                                                 "raw", "data file: LIST\npart_0.bin\n"));
    EXPECT_EQ(open(dir.file("few.nhdr")).status().code(), StatusCode::kCorrupt);
}

TEST(NrrdReader, FourDimensionalTimeSteps) {
    test::TempDir dir;
    const int64_t steps = 4, z = 5;
    const RefVolume all = test::randomVolume({6, 7, z * steps}, ScalarType::kFloat64, 41);
    const std::string sizes = "6 7 5 4";
    const std::string kinds = "kinds: domain domain domain time\n";
    test::writeFile(dir.file("raw4.nrrd"), header(all.type, sizes, 4, Endian::kBig, "raw", kinds) +
                                               "\n" + all.bytes(Endian::kBig));
    test::writeFile(dir.file("gz4.nrrd"),
                    header(all.type, sizes, 4, Endian::kLittle, "gzip", kinds) + "\n" +
                        test::gzipBytes(all.bytes(Endian::kLittle)));
    // Detached, one file per time step (LIST with subdim 3).
    const size_t stepBytes = all.native.size() / steps;
    std::string list;
    for (int64_t t = 0; t < steps; ++t) {
        test::writeFile(dir.file("t" + std::to_string(t)),
                        all.bytes(Endian::kLittle).substr(t * stepBytes, stepBytes));
        list += "t" + std::to_string(t) + "\n";
    }
    test::writeFile(dir.file("list4.nhdr"), header(all.type, sizes, 4, Endian::kLittle, "raw",
                                                   "data file: LIST 3\n" + list));
    for (const char* name : {"raw4.nrrd", "gz4.nrrd", "list4.nhdr"}) {
        SCOPED_TRACE(name);
        for (int64_t t : {int64_t(2), int64_t(0), int64_t(3), int64_t(1)}) {
            auto src = open(dir.file(name), t);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            EXPECT_EQ((*src)->fileTimeSteps(), steps);
            test::expectSourceMatches(**src, stepOf(all, z, t), 42 + static_cast<uint32_t>(t));
        }
        EXPECT_EQ(open(dir.file(name), steps).status().code(), StatusCode::kOutOfRange);
    }
}

TEST(NrrdReader, TwoDimensionalIsOneSlice) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({17, 5, 1}, ScalarType::kInt8, 51);
    test::writeFile(dir.file("img.nrrd"),
                    header(ref.type, "17 5", 2, Endian::kLittle, "raw", "spacings: 0.5 2\n") +
                        "\n" + ref.bytes(Endian::kLittle));
    auto src = open(dir.file("img.nrrd"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().dims, (Dims3{17, 5, 1}));
    EXPECT_DOUBLE_EQ((*src)->info().spacing[0], 0.5);
    EXPECT_DOUBLE_EQ((*src)->info().spacing[1], 2.0);
    test::expectSourceMatches(**src, ref, 52);
}

TEST(NrrdReader, ByteSkipAndLineSkip) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({8, 3, 4}, ScalarType::kUInt16, 61);
    const std::string le = ref.bytes(Endian::kLittle);
    const std::string junk = "0123456789abcdefXYZ";
    // Attached raw: two lines of text, then 19 bytes, then samples.
    test::writeFile(dir.file("a.nrrd"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                               "raw", "line skip: 2\nbyte skip: 19\n") +
                                            "\nfirst line\nsecond line\n" + junk + le);
    // Detached raw with byte skip -1: the samples are the end of the file.
    test::writeFile(dir.file("tail.raw"), std::string(123, '\x7f') + le);
    test::writeFile(dir.file("tail.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                                  "raw", "byte skip: -1\ndata file: tail.raw\n"));
    // Gzip: line skip counts lines of the file, byte skip counts decompressed bytes.
    test::writeFile(dir.file("g.raw.gz"), "skip me\n" + test::gzipBytes(junk + le));
    test::writeFile(dir.file("g.nhdr"),
                    header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle, "gzip",
                           "line skip: 1\nbyte skip: 19\ndata file: g.raw.gz\n"));
    for (const char* name : {"a.nrrd", "tail.nhdr", "g.nhdr"}) {
        SCOPED_TRACE(name);
        auto src = open(dir.file(name));
        ASSERT_TRUE(src.ok()) << src.status().toString();
        test::expectSourceMatches(**src, ref, 62);
    }
    // byte skip -1 needs raw: a compressed stream has no end to count back from.
    test::writeFile(dir.file("bad.nhdr"), header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle,
                                                 "gzip", "byte skip: -1\ndata file: g.raw.gz\n"));
    EXPECT_FALSE(open(dir.file("bad.nhdr")).ok());
}

TEST(NrrdReader, GeometryFromSpaceDirectionsAndOrigin) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 5, 6}, ScalarType::kUInt8, 71);
    test::writeFile(dir.file("g.nrrd"),
                    header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle, "raw",
                           "space: left-posterior-superior\n"
                           "space directions: (0,2,0) (-3, 0, 0) (0,0,0.5)\n"
                           "space origin: (10,-20.5,30)\n") +
                        "\n" + ref.bytes(Endian::kLittle));
    auto src = open(dir.file("g.nrrd"));
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const VolumeInfo& info = (*src)->info();
    EXPECT_DOUBLE_EQ(info.spacing[0], 2.0);
    EXPECT_DOUBLE_EQ(info.spacing[1], 3.0);
    EXPECT_DOUBLE_EQ(info.spacing[2], 0.5);
    // Column i is the unit direction of axis i.
    const std::array<double, 9> expect{0, -1, 0, 1, 0, 0, 0, 0, 1};
    for (int i = 0; i < 9; ++i) EXPECT_DOUBLE_EQ(info.direction[i], expect[i]) << i;
    EXPECT_DOUBLE_EQ(info.origin[0], 10.0);
    EXPECT_DOUBLE_EQ(info.origin[1], -20.5);
    EXPECT_DOUBLE_EQ(info.origin[2], 30.0);
    test::expectSourceMatches(**src, ref, 72);

    // 4D: the time axis has no direction.
    test::writeFile(dir.file("g4.nrrd"),
                    header(ref.type, "4 5 3 2", 4, Endian::kLittle, "raw",
                           "space directions: (1.5,0,0) (0,1.5,0) (0,0,4) none\n") +
                        "\n" + ref.bytes(Endian::kLittle));
    src = open(dir.file("g4.nrrd"), 1);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_DOUBLE_EQ((*src)->info().spacing[2], 4.0);
    EXPECT_EQ((*src)->fileTimeSteps(), 2);
}

TEST(NrrdReader, MissingFile) {
    test::TempDir dir;
    auto src = open(dir.file("none.nrrd"));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kNotFound);
    test::writeFile(dir.file("d.nhdr"), header(ScalarType::kUInt8, "2 2 2", 3, Endian::kLittle,
                                               "raw", "data file: gone.raw\n"));
    src = open(dir.file("d.nhdr"));
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kNotFound);
    EXPECT_TRUE(contains(src.status().message(), "gone.raw")) << src.status().message();
}

TEST(NrrdReader, TruncatedRawDataNamesFileAndSizes) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({10, 10, 10}, ScalarType::kInt16, 81);
    const std::string hdr = header(ref.type, sizesOf(ref.dims), 3, Endian::kLittle, "raw") + "\n";
    const std::string path = dir.file("t.nrrd");
    test::writeFile(path, hdr + ref.bytes(Endian::kLittle).substr(0, 1500));
    auto src = open(path);
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kCorrupt);
    const std::string m = src.status().message();
    EXPECT_TRUE(contains(m, path)) << m;
    EXPECT_TRUE(contains(m, std::to_string(hdr.size() + 2000))) << m;  // bytes needed
    EXPECT_TRUE(contains(m, std::to_string(hdr.size() + 1500))) << m;  // bytes present
}

TEST(NrrdReader, HeaderLyingAboutSizeOfGzipData) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({10, 10, 10}, ScalarType::kUInt8, 91);
    // The header claims 20 slices; the compressed stream holds 10.
    const std::string path = dir.file("lie.nrrd");
    test::writeFile(path, header(ref.type, "10 10 20", 3, Endian::kLittle, "gzip") + "\n" +
                              test::gzipBytes(ref.bytes(Endian::kLittle)));
    auto src = open(path);
    ASSERT_TRUE(src.ok()) << src.status().toString();  // only decoding can tell
    std::vector<unsigned char> buf(2000);
    EXPECT_TRUE((*src)->readSlabNative(0, 5, buf.data()).ok());
    const Status s = (*src)->readSlabNative(15, 5, buf.data());
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kCorrupt);
    EXPECT_TRUE(contains(s.message(), "1000")) << s.message();  // what is there
    EXPECT_TRUE(contains(s.message(), "2000")) << s.message();  // what the header needs
    // Truncated compressed bytes (cut mid-stream) fail the same way, never as garbage.
    const std::string gz = test::gzipBytes(ref.bytes(Endian::kLittle));
    test::writeFile(path, header(ref.type, "10 10 10", 3, Endian::kLittle, "gzip") + "\n" +
                              gz.substr(0, gz.size() / 2));
    src = open(path);
    ASSERT_TRUE(src.ok());
    EXPECT_EQ((*src)->readSlabNative(0, 10, buf.data()).code(), StatusCode::kCorrupt);
}

TEST(NrrdReader, UnknownAndUnsupportedTypes) {
    test::TempDir dir;
    for (const char* type : {"quaternion", "block", "float16"}) {
        const std::string path = dir.file(std::string(type) + ".nrrd");
        test::writeFile(path, std::string("NRRD0004\ntype: ") + type +
                                  "\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n12345678");
        auto src = open(path);
        ASSERT_FALSE(src.ok()) << type;
        EXPECT_EQ(src.status().code(), StatusCode::kUnsupported);
        EXPECT_TRUE(contains(src.status().message(), type)) << src.status().message();
    }
}

TEST(NrrdReader, GarbageHeaders) {
    test::TempDir dir;
    std::mt19937 rng(99);
    std::string noise(4096, '\0');
    for (char& c : noise) c = static_cast<char>(rng());
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"nomagic", "PNG\nsizes: 1 2 3\n\n"},
        {"binary", "NRRD0004\n" + noise},
        {"noseparator", "NRRD0004\ntype uchar\ndimension 3\n\n"},
        {"badsizes", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 x 4\nencoding: raw\n\n"},
        {"sizecount", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n"},
        {"nodimension", "NRRD0004\ntype: uchar\nsizes: 4 4 4\nencoding: raw\n\n"},
        {"dim5", "NRRD0004\ntype: uchar\ndimension: 5\nsizes: 1 1 1 1 1\nencoding: raw\n\n"},
        {"noendian", "NRRD0004\ntype: short\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n\nab"},
        {"noblank", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n"},
        {"bzip2", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nencoding: bzip2\n\nx"},
        {"vector",
         "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 3 2 2 2\nkinds: RGB-color "
         "domain domain domain\nencoding: raw\n\n" +
             std::string(24, 'x')},
        {"empty", ""},
    };
    for (const auto& [name, bytes] : cases) {
        const std::string path = dir.file(name + ".nrrd");
        test::writeFile(path, bytes);
        auto src = open(path);
        EXPECT_FALSE(src.ok()) << name;
        if (!src.ok()) {
            EXPECT_TRUE(contains(src.status().message(), path)) << src.status().message();
        }
    }
}

TEST(NrrdReader, HostileSizesRefusedBeforeAllocating) {
    test::TempDir dir;
    const std::string path = dir.file("huge.nrrd");
    test::writeFile(path,
                    "NRRD0004\ntype: float\ndimension: 3\nsizes: 1099511627776 "
                    "1099511627776 1099511627776\nendian: little\nencoding: raw\n\nxxxx");
    auto src = open(path);
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kResourceExhausted);
    // Steps that overflow 64-bit offsets with a modest volume.
    test::writeFile(path,
                    "NRRD0004\ntype: double\ndimension: 4\nsizes: 1024 1024 1024 "
                    "1099511627776\nendian: little\nencoding: gzip\n\nxxxx");
    src = open(path);
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kResourceExhausted);
    // A pattern asking for billions of data files is refused before their names are made.
    test::writeFile(path,
                    "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 1 1 1 1000000000\n"
                    "encoding: raw\ndata file: f%d 1 1000000000 1 3\n");
    src = open(path);
    ASSERT_FALSE(src.ok());
    EXPECT_EQ(src.status().code(), StatusCode::kResourceExhausted);
    // Sizes that fit the limit but not the file: the raw check catches them before reading.
    test::writeFile(path,
                    "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4096 4096 4096\n"
                    "encoding: raw\n\nxxxx");
    EXPECT_EQ(open(path).status().code(), StatusCode::kCorrupt);
}

}  // namespace
}  // namespace vs::io
