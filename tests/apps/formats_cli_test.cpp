// `volstream info` on the formats read through the format table (MetaImage, legacy VTK, SLC,
// BOV, TIFF stacks): the normal openVolume path, --array for legacy VTK, and one-line errors.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "cli_runner.h"
#include "support/test_support.h"

namespace vs::test {
namespace {

// 3x2x2 samples 0..11 in one byte each.
std::string ramp() {
    std::string s;
    for (int i = 0; i < 12; ++i) s.push_back(static_cast<char>(i * 10));
    return s;
}

TEST(FormatsCli, InfoJsonOnEveryNewFormat) {
    TempDir dir;
    writeFile(dir.file("v.mha"),
              "ObjectType = Image\nNDims = 3\nDimSize = 3 2 2\nElementSpacing = 0.5 1 2\n"
              "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
                  ramp());
    writeFile(dir.file("v.vtk"),
              "# vtk DataFile Version 3.0\nt\nBINARY\nDATASET STRUCTURED_POINTS\n"
              "DIMENSIONS 3 2 2\nSPACING 0.5 1 2\nPOINT_DATA 12\nSCALARS s unsigned_char\n"
              "LOOKUP_TABLE default\n" +
                  ramp());
    writeFile(dir.file("v.slc"), "11111\n3 2 2 8\n0.5 1 2\n0 0 0 0\n0 0 X" + ramp());
    writeFile(dir.file("v.dat"), ramp());
    writeFile(dir.file("v.bov"),
              "DATA_FILE: v.dat\nDATA_SIZE: 3 2 2\nDATA_FORMAT: BYTE\nBRICK_SIZE: 1.5 2 4\n");
    for (const char* name : {"v.mha", "v.vtk", "v.slc", "v.bov"}) {
        SCOPED_TRACE(name);
        RunResult r = runCli("info --json " + dir.file(name), dir);
        ASSERT_EQ(r.exitCode, 0) << r.err;
        auto j = nlohmann::json::parse(r.out);
        EXPECT_EQ(j["dims"], nlohmann::json({3, 2, 2}));
        EXPECT_EQ(j["type"], "uint8");
        EXPECT_EQ(j["value_range"][0], 0.0);
        EXPECT_EQ(j["value_range"][1], 110.0);
        EXPECT_EQ(j["spacing"], nlohmann::json({0.5, 1, 2}));
    }
}

TEST(FormatsCli, LegacyVtkArraysAndErrors) {
    TempDir dir;
    std::string second;
    for (int i = 0; i < 12; ++i) second.push_back(static_cast<char>(200 - i));
    writeFile(dir.file("two.vtk"),
              "# vtk DataFile Version 3.0\nt\nBINARY\nDATASET STRUCTURED_POINTS\n"
              "DIMENSIONS 3 2 2\nPOINT_DATA 12\nSCALARS a unsigned_char\nLOOKUP_TABLE default\n" +
                  ramp() + "\nSCALARS b unsigned_char\nLOOKUP_TABLE default\n" + second + "\n");
    RunResult r = runCli("info " + dir.file("two.vtk"), dir);
    expectOneLineError(r, "several point-data arrays (a, b)");
    r = runCli("info --json --array b " + dir.file("two.vtk"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["value_range"][0], 189.0);
    EXPECT_EQ(j["value_range"][1], 200.0);

    writeFile(dir.file("poly.vtk"), "# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\n");
    expectOneLineError(runCli("info " + dir.file("poly.vtk"), dir), "POLYDATA");
    writeFile(dir.file("gone.mhd"),
              "NDims = 3\nDimSize = 3 2 2\nElementType = MET_UCHAR\nElementDataFile = gone.raw\n");
    expectOneLineError(runCli("info " + dir.file("gone.mhd"), dir), "gone.raw");
}

// A little-endian baseline TIFF of 3x2 uint8 pages, each sample page * 100 + index, written by
// hand so the CLI test needs no Python.
std::string multiPageTiff(int pages) {
    std::string out = "II*";
    out.push_back(0);
    auto u16 = [&](uint32_t v) { out += {char(v & 255), char(v >> 8)}; };
    auto u32 = [&](uint32_t v) { u16(v & 0xffff), u16(v >> 16); };
    u32(8);
    constexpr int kEntries = 9;
    const uint32_t ifdBytes = 2 + kEntries * 12 + 4;
    for (int p = 0; p < pages; ++p) {
        const uint32_t at = static_cast<uint32_t>(out.size());
        const uint32_t data = at + ifdBytes;
        u16(kEntries);
        const uint32_t tags[kEntries][3] = {{256, 3, 3}, {257, 3, 2}, {258, 3, 8},
                                            {259, 3, 1}, {262, 3, 1}, {273, 4, data},
                                            {277, 3, 1}, {278, 3, 2}, {279, 4, 6}};
        for (const auto& t : tags) {
            u16(t[0]), u16(t[1]), u32(1);
            t[1] == 3 ? (u16(t[2]), u16(0)) : u32(t[2]);
        }
        u32(p + 1 < pages ? data + 6 : 0);
        for (int i = 0; i < 6; ++i) out.push_back(static_cast<char>(p * 100 + i));
    }
    return out;
}

TEST(FormatsCli, InfoOnMultiPageTiff) {
    TempDir dir;
    writeFile(dir.file("stack.tif"), multiPageTiff(2));
    RunResult r = runCli("info --json " + dir.file("stack.tif"), dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dims"], nlohmann::json({3, 2, 2}));
    EXPECT_EQ(j["type"], "uint8");
    EXPECT_EQ(j["value_range"][0], 0.0);
    EXPECT_EQ(j["value_range"][1], 105.0);
    const std::string cut = multiPageTiff(2).substr(0, 20);
    writeFile(dir.file("cut.tif"), cut);
    expectOneLineError(runCli("info " + dir.file("cut.tif"), dir), "cut.tif");
}

}  // namespace
}  // namespace vs::test
