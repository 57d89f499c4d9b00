// Tests of openVolume()'s format table: every format found by extension and by its first bytes
// under a neutral name, and the unknown-format message listing the formats.
#include <gtest/gtest.h>

#include "io/format_test_util.h"
#include "support/test_support.h"
#include "volstream/io/series.h"

namespace vs::io {
namespace {

TEST(FormatTable, NewFormatsAreSniffedUnderAnyName) {
    test::TempDir dir;
    const test::RefVolume ref = test::randomVolume({3, 2, 2}, ScalarType::kUInt8, 2200);
    const std::string samples = ref.bytes(Endian::kLittle);
    test::writeFile(dir.file("bov.data"), samples);
    const std::pair<std::string, std::string> kFiles[] = {
        {"metaimage",
         "ObjectType = Image\nNDims = 3\nDimSize = 3 2 2\nElementType = MET_UCHAR\n"
         "ElementDataFile = LOCAL\n" +
             samples},
        {"legacy-vtk",
         "# vtk DataFile Version 2.0\nt\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 2\n"
         "POINT_DATA 12\nSCALARS s unsigned_char\nLOOKUP_TABLE default\n" +
             samples},
        {"slc", "11111\n3 2 2 8\n1 1 1\n0 0 0 0\n0 0 X" + samples},
        {"bov", "DATA_FILE: bov.data\nDATA_SIZE: 3 2 2\nDATA_FORMAT: BYTE\n"}};
    for (const auto& [format, text] : kFiles) {
        SCOPED_TRACE(format);
        const std::string p = dir.file(format + ".dat");
        test::writeFile(p, text);
        auto src = openVolume(p);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().format, format);
        test::expectSourceMatches(**src, ref, 2201);
    }
}

TEST(FormatTable, UnknownFormatListsTheFormats) {
    test::TempDir dir;
    const std::string p = dir.file("mystery.dat");
    test::writeFile(p, std::string(100, 'q'));
    auto src = openVolume(p);
    test::expectError(src, StatusCode::kUnsupported, p, "unknown volume format");
    for (const char* name : {"NRRD", "NIfTI-1", ".nii.gz", ".vti", "MetaImage (.mha, .mhd)",
                             "legacy VTK (.vtk)", "SLC (.slc)", "BOV (.bov)", "--dims"})
        EXPECT_TRUE(test::contains(src.status().message(), name)) << src.status().message();
}

TEST(FormatTable, AFolderOfNewFormatFilesIsASeries) {
    test::TempDir dir;
    std::vector<test::RefVolume> steps;
    for (int t = 0; t < 3; ++t) {
        steps.push_back(test::randomVolume({4, 3, 2}, ScalarType::kInt16, 2210 + t));
        test::writeFile(dir.file("step_" + std::to_string(t) + ".mha"),
                        "NDims = 3\nDimSize = 4 3 2\nElementType = MET_SHORT\n"
                        "ElementDataFile = LOCAL\n" +
                            steps.back().bytes(Endian::kLittle));
    }
    auto series = Series::open(dir.path().string());
    ASSERT_TRUE(series.ok()) << series.status().toString();
    ASSERT_EQ(series->steps(), 3);
    for (int t = 0; t < 3; ++t) {
        auto src = series->openStep(t);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        test::expectSourceMatches(**src, steps[static_cast<size_t>(t)], 2220 + t);
    }
}

}  // namespace
}  // namespace vs::io
