// Tests of the legacy VTK reader: STRUCTURED_POINTS binary (big-endian) and ASCII, SPACING and
// ASPECT_RATIO, several arrays chosen by name, the real iron_protein, and bad headers.
#include <gtest/gtest.h>

#include <cstdio>
#include <sstream>

#include "io/format_test_util.h"
#include "support/test_support.h"

namespace vs::io {
namespace {

using test::expectError;
using test::RefVolume;

std::string vtkType(ScalarType t) {
    switch (t) {
        case ScalarType::kUInt8:
            return "unsigned_char";
        case ScalarType::kInt8:
            return "char";
        case ScalarType::kUInt16:
            return "unsigned_short";
        case ScalarType::kInt16:
            return "short";
        case ScalarType::kUInt32:
            return "unsigned_int";
        case ScalarType::kInt32:
            return "int";
        case ScalarType::kUInt64:
            return "vtktypeuint64";
        case ScalarType::kInt64:
            return "vtktypeint64";
        case ScalarType::kFloat32:
            return "float";
        case ScalarType::kFloat64:
            return "double";
    }
    return "";
}

std::string head(const Dims3& d, bool binary,
                 const std::string& geometry = "SPACING 1 1 1\nORIGIN 0 0 0\n") {
    return "# vtk DataFile Version 3.0\ntest volume\n" + std::string(binary ? "BINARY" : "ASCII") +
           "\nDATASET STRUCTURED_POINTS\nDIMENSIONS " + std::to_string(d.x) + " " +
           std::to_string(d.y) + " " + std::to_string(d.z) + "\n" + geometry + "POINT_DATA " +
           std::to_string(d.count()) + "\n";
}

std::string scalars(const std::string& name, ScalarType t) {
    return "SCALARS " + name + " " + vtkType(t) + "\nLOOKUP_TABLE default\n";
}

// Samples as text: integers exactly, floats with enough digits to round-trip.
std::string asciiValues(const RefVolume& ref) {
    std::ostringstream out;
    out.precision(17);
    std::vector<double> v(static_cast<size_t>(ref.dims.count()));
    convertSamples(ref.type, ref.native.data(), ref.dims.count(), 1.0, 0.0, v.data());
    for (int64_t i = 0; i < ref.dims.count(); ++i) {
        const unsigned char* p = ref.native.data() + static_cast<size_t>(i) * ref.elementSize();
        switch (ref.type) {
            case ScalarType::kUInt64: {
                uint64_t u;
                std::memcpy(&u, p, 8);
                out << u;
                break;
            }
            case ScalarType::kInt64: {
                int64_t s;
                std::memcpy(&s, p, 8);
                out << s;
                break;
            }
            default:
                out << v[static_cast<size_t>(i)];
        }
        out << ((i % 9 == 8) ? "\n" : " ");
    }
    return out.str() + "\n";
}

TEST(LegacyVtkReader, EveryTypeBinaryAndAscii) {
    test::TempDir dir;
    uint32_t seed = 1800;
    for (ScalarType t : test::allScalarTypes()) {
        SCOPED_TRACE(scalarTypeName(t));
        const RefVolume ref = test::randomVolume({6, 5, 4}, t, ++seed);
        const std::string bin = dir.file("b.vtk");
        test::writeFile(bin,
                        head(ref.dims, true) + scalars("v", t) + ref.bytes(Endian::kBig) + "\n");
        auto src = openVolume(bin);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().format, "legacy-vtk");
        EXPECT_EQ((*src)->info().arrayName, "v");
        test::expectSourceMatches(**src, ref, seed);

        const std::string asc = dir.file("a.vtk");
        test::writeFile(asc, head(ref.dims, false) + scalars("v", t) + asciiValues(ref));
        src = openVolume(asc);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().encoding, "ascii");
        test::expectSourceMatches(**src, ref, seed + 100);
    }
}

TEST(LegacyVtkReader, GeometryAspectRatioAndComponentsOne) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({3, 4, 5}, ScalarType::kInt16, 1820);
    const std::string p = dir.file("g.vtk");
    test::writeFile(p, head(ref.dims, true, "ORIGIN -1 2 3.5\nASPECT_RATIO 0.5 0.25 2\n") +
                           "SCALARS v short 1\nLOOKUP_TABLE default\n" + ref.bytes(Endian::kBig));
    auto src = openVolume(p);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{0.5, 0.25, 2}));
    EXPECT_EQ((*src)->info().origin, (std::array<double, 3>{-1, 2, 3.5}));
    test::expectSourceMatches(**src, ref, 1821);
}

TEST(LegacyVtkReader, SeveralArraysAreChosenByName) {
    test::TempDir dir;
    const RefVolume a = test::randomVolume({4, 3, 2}, ScalarType::kFloat32, 1830);
    const RefVolume b = test::randomVolume({4, 3, 2}, ScalarType::kUInt8, 1831);
    const RefVolume c = test::randomVolume({4, 3, 2}, ScalarType::kInt32, 1832);
    std::string vectors(static_cast<size_t>(a.dims.count()) * 3 * 4, '\x11');
    // Two SCALARS, a VECTORS and a FIELD between them, a CELL_DATA section at the end.
    const std::string text =
        head(a.dims, true) + scalars("first", a.type) + a.bytes(Endian::kBig) +
        "\nVECTORS vel float\n" + vectors + "\nFIELD FieldData 1\nextra 1 24 int\n" +
        c.bytes(Endian::kBig) + "\n" + scalars("second", b.type) + b.bytes(Endian::kBig) +
        "\nCELL_DATA 6\nSCALARS cells float\nLOOKUP_TABLE default\n" + std::string(24, '\0') + "\n";
    const std::string p = dir.file("multi.vtk");
    test::writeFile(p, text);
    expectError(test::openNamed(p), StatusCode::kInvalidArgument, p, "first, second");
    auto src = test::openNamed(p, "second");
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, b, 1833);
    src = test::openNamed(p, "first");
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, a, 1834);
    src = test::openNamed(p, "extra");
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, c, 1835);
    expectError(test::openNamed(p, "vel"), StatusCode::kUnsupported, p, "3 components");
    expectError(test::openNamed(p, "nope"), StatusCode::kNotFound, p, "first, vel, extra, second");
    // Cell data is not a volume of points.
    expectError(test::openNamed(p, "cells"), StatusCode::kNotFound, p, "cells");

    // VTK 5.1 METADATA blocks after an array are skipped.
    const std::string meta = dir.file("meta.vtk");
    test::writeFile(meta, head(a.dims, true) + scalars("first", a.type) + a.bytes(Endian::kBig) +
                              "\nMETADATA\nINFORMATION 1\nNAME L2_NORM_RANGE LOCATION "
                              "vtkDataArray\nDATA 2 0 1\n\n" +
                              scalars("second", b.type) + b.bytes(Endian::kBig) + "\n");
    src = test::openNamed(meta, "second");
    ASSERT_TRUE(src.ok()) << src.status().toString();
    test::expectSourceMatches(**src, b, 1836);

    // One SCALARS plus FIELD arrays: the SCALARS attribute is the file's active scalars.
    const std::string one = dir.file("one.vtk");
    test::writeFile(one, head(a.dims, true) + scalars("only", a.type) + a.bytes(Endian::kBig) +
                             "\nFIELD FieldData 1\nextra 1 24 int\n" + c.bytes(Endian::kBig));
    src = openVolume(one);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    EXPECT_EQ((*src)->info().arrayName, "only");
}

TEST(LegacyVtkReader, BadFilesNameTheFileAndTheProblem) {
    test::TempDir dir;
    const RefVolume ref = test::randomVolume({4, 4, 4}, ScalarType::kFloat32, 1840);
    auto check = [&](const std::string& name, const std::string& text, StatusCode code,
                     const std::string& what) {
        SCOPED_TRACE(name);
        const std::string p = dir.file(name);
        test::writeFile(p, text);
        expectError(openVolume(p), code, p, what);
    };
    const std::string good = head(ref.dims, true) + scalars("v", ref.type);
    check("trunc.vtk", good + ref.bytes(Endian::kBig).substr(0, 100), StatusCode::kCorrupt,
          "truncated");
    check("trunc_ascii.vtk", head(ref.dims, false) + scalars("v", ref.type) + "1 2 3\n",
          StatusCode::kCorrupt, "truncated");
    check("poly.vtk", "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n",
          StatusCode::kUnsupported, "POLYDATA");
    check("ugrid.vtk",
          "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS 0 float\n",
          StatusCode::kUnsupported, "UNSTRUCTURED_GRID");
    check("huge.vtk",
          "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET STRUCTURED_POINTS\n"
          "DIMENSIONS 100000000 100000000 100000000\nPOINT_DATA 1\nSCALARS v float\n"
          "LOOKUP_TABLE default\n",
          StatusCode::kCorrupt, "truncated");
    check("hugeonly.vtk",
          "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET STRUCTURED_POINTS\n"
          "DIMENSIONS 100000000 100000000 100000000\n",
          StatusCode::kResourceExhausted, "exceed");
    check("type.vtk", head(ref.dims, true) + "SCALARS v quaternion\nLOOKUP_TABLE default\n",
          StatusCode::kUnsupported, "quaternion");
    check("bit.vtk",
          head(ref.dims, true) + "SCALARS v bit\nLOOKUP_TABLE default\n" + std::string(8, '\xff'),
          StatusCode::kUnsupported, "bit");
    check("count.vtk",
          head(ref.dims, true)
                  .replace(head(ref.dims, true).find("POINT_DATA 64"), 13, "POINT_DATA 16") +
              scalars("v", ref.type) + ref.bytes(Endian::kBig),
          StatusCode::kCorrupt, "need 64");
    check("nolut.vtk", head(ref.dims, true) + "SCALARS v float\n1 2 3\n", StatusCode::kCorrupt,
          "LOOKUP_TABLE");
    check("nodims.vtk",
          "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET STRUCTURED_POINTS\nPOINT_DATA 0\n",
          StatusCode::kCorrupt, "DIMENSIONS");
    check("noarray.vtk", head(ref.dims, true), StatusCode::kInvalidArgument, "none");
    check("encoding.vtk", "# vtk DataFile Version 3.0\nx\nXML\n", StatusCode::kCorrupt, "BINARY");
    std::string values = "1 2 x";
    for (int i = 3; i < 64; ++i) values += " 7";
    check("badvalue.vtk", head(ref.dims, false) + scalars("v", ScalarType::kUInt8) + values,
          StatusCode::kCorrupt, "bad value 'x' at index 2");
    check("range.vtk",
          head(ref.dims, false) + scalars("v", ScalarType::kUInt8) + "300 1 2" + values.substr(5),
          StatusCode::kCorrupt, "bad value '300'");
}

TEST(LegacyVtkReader, RealIronProtein) {
    VS_REQUIRE_SHARED_DATA(root);
    const std::string path = (root / "iron_protein" / "ironProt.vtk").string();
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not in the data folder";
    auto src = openVolume(path);
    ASSERT_TRUE(src.ok()) << src.status().toString();
    // dataset.json: 68^3 unsigned char, spacing 1, min 0, max 255, mean 13.138259.
    EXPECT_EQ((*src)->info().dims, (Dims3{68, 68, 68}));
    EXPECT_EQ((*src)->info().type, ScalarType::kUInt8);
    EXPECT_EQ((*src)->info().spacing, (std::array<double, 3>{1, 1, 1}));
    const test::VolumeStats s = test::volumeStats(**src);
    EXPECT_EQ(s.min, 0);
    EXPECT_EQ(s.max, 255);
    EXPECT_NEAR(s.mean, 13.138259, 1e-5);
}

}  // namespace
}  // namespace vs::io
