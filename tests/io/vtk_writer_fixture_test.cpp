// MetaImage and legacy VTK files written by VTK itself (python3-vtk9,
// tests/io/write_vtk_fixtures.py) with random shapes and types, read back voxel by voxel against
// the numpy arrays written; and the real neghip.slc against VTK's vtkSLCReader. Skips visibly where
// VTK's Python module is missing.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "io/format_test_util.h"
#include "support/test_support.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;

struct Fixtures : test::PythonFixtures {
    bool slcTruth = false;  // neghip.slc read by VTK's reader (when ../shared/data is here)
};

// Runs the writer once per test binary: importing VTK dominates the cost.
const Fixtures& fixtures() {
    static const Fixtures f = [] {
        const auto data = test::sharedDataDir();
        const fs::path slc = data ? *data / "neghip" / "neghip.slc" : fs::path();
        Fixtures out{test::writePythonFixtures(
            "write_vtk_fixtures.py",
            "20260" + (data && fs::exists(slc) ? " '" + slc.string() + "'" : std::string()),
            "python3-vtk9 (vtk, numpy)")};
        out.slcTruth = out.dir && fs::exists(out.dir->file("slc_truth.bin"));
        return out;
    }();
    return f;
}

#define VS_REQUIRE_VTK_FIXTURES(f) VS_REQUIRE_PYTHON_FIXTURES(f, fixtures())

struct Entry {
    std::string file, truth, type, array;
    Dims3 dims;
    std::array<double, 3> spacing{}, origin{};
};

std::vector<Entry> manifest(const Fixtures& f) {
    std::ifstream in(f.dir->file("manifest.txt"));
    std::vector<Entry> out;
    std::string line;
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        std::istringstream s(line);
        Entry e;
        s >> e.file >> e.truth >> e.dims.x >> e.dims.y >> e.dims.z >> e.type;
        for (double& v : e.spacing) s >> v;
        for (double& v : e.origin) s >> v;
        s >> e.array;
        if (e.array == "-") e.array.clear();
        out.push_back(e);
    }
    return out;
}

void checkAll(const std::string& suffix, int expectAtLeast) {
    VS_REQUIRE_VTK_FIXTURES(f);
    int checked = 0;
    uint32_t seed = 2100;
    for (const Entry& e : manifest(f)) {
        if (e.file.size() < suffix.size() ||
            e.file.compare(e.file.size() - suffix.size(), suffix.size(), suffix) != 0)
            continue;
        SCOPED_TRACE(e.file + " " + e.type + " " + toString(e.dims) + " " + e.array);
        const auto type = parseScalarType(e.type);
        ASSERT_TRUE(type.has_value()) << e.type;
        test::RefVolume ref{e.dims, *type, {}};
        const std::string bytes = test::readFile(f.dir->file(e.truth));
        ref.native.assign(bytes.begin(), bytes.end());
        ASSERT_EQ(ref.native.size(), static_cast<size_t>(e.dims.count()) * scalarSize(*type));
        auto src = test::openNamed(f.dir->file(e.file), e.array);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        for (int i = 0; i < 3; ++i) {
            EXPECT_NEAR((*src)->info().spacing[i], e.spacing[i], 1e-5 * std::abs(e.spacing[i]));
            EXPECT_NEAR((*src)->info().origin[i], e.origin[i], 1e-5 * (1 + std::abs(e.origin[i])));
        }
        test::expectSourceMatches(**src, ref, ++seed);
        ++checked;
    }
    EXPECT_GE(checked, expectAtLeast);
}

// One test for every writer's files: ctest runs each test in its own process, and each process
// pays for importing VTK once.
TEST(VtkWriterFixtures, MetaImageAndLegacyVtkReadBackVoxelByVoxel) {
    checkAll(".mha", 10);  // LOCAL, raw and zlib
    checkAll(".mhd", 10);  // separate data file, raw and zlib
    checkAll("_bin.vtk", 14);
    checkAll("_asc.vtk", 14);
}

TEST(VtkWriterFixtures, NeghipMatchesVtkSlcReader) {
    VS_REQUIRE_VTK_FIXTURES(f);
    if (!f.slcTruth) GTEST_SKIP() << "../shared/data/neghip/neghip.slc not found";
    const auto data = test::sharedDataDir();
    auto src = openVolume((*data / "neghip" / "neghip.slc").string());
    ASSERT_TRUE(src.ok()) << src.status().toString();
    const Dims3 d = (*src)->info().dims;
    std::vector<unsigned char> got(static_cast<size_t>(d.count()));
    ASSERT_TRUE((*src)->readSlabNative(0, d.z, got.data()).ok());
    const std::string want = test::readFile(f.dir->file("slc_truth.bin"));
    ASSERT_EQ(want.size(), got.size());
    EXPECT_EQ(std::memcmp(want.data(), got.data(), got.size()), 0);
}

}  // namespace
}  // namespace vs::io
