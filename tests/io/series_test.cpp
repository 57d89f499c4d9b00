// Tests of Series: 4D files, directories, globs, list files, single files, natural order, and
// steps that do not match.
#include "volstream/io/series.h"

#include <gtest/gtest.h>

#include "io/reader_test_util.h"
#include "support/test_support.h"

namespace vs::io {
namespace {

using test::contains;
using test::RefVolume;

// A small attached NRRD of `ref` (uint8 or int16 or float, little-endian raw).
void writeNrrd(const std::string& path, const RefVolume& ref) {
    test::writeFile(path, std::string("NRRD0004\ntype: ") + scalarTypeName(ref.type) +
                              "\ndimension: 3\nsizes: " + std::to_string(ref.dims.x) + " " +
                              std::to_string(ref.dims.y) + " " + std::to_string(ref.dims.z) +
                              "\nendian: little\nencoding: raw\n\n" + ref.bytes(Endian::kLittle));
}

// Checks that step t of `series` reads back as refs[t].
void expectSteps(const Series& series, const std::vector<RefVolume>& refs) {
    ASSERT_EQ(series.steps(), static_cast<int64_t>(refs.size()));
    for (int64_t t = series.steps() - 1; t >= 0; --t) {
        auto src = series.openStep(t);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        std::vector<unsigned char> buf(refs[t].native.size());
        ASSERT_TRUE((*src)->readSlabNative(0, refs[t].dims.z, buf.data()).ok());
        EXPECT_TRUE(buf == refs[t].native) << "step " << t;
    }
}

TEST(NaturalLess, OrdersDigitRunsByValue) {
    EXPECT_TRUE(naturalLess("a2", "a10"));
    EXPECT_FALSE(naturalLess("a10", "a2"));
    EXPECT_TRUE(naturalLess("step_9.nrrd", "step_10.nrrd"));
    EXPECT_TRUE(naturalLess("t1_x5", "t1_x40"));
    EXPECT_TRUE(naturalLess("a", "a1"));
    EXPECT_TRUE(naturalLess("a1", "b"));
    EXPECT_TRUE(naturalLess("x007", "x8"));
    EXPECT_FALSE(naturalLess("same", "same"));
    // Equal by value but not by bytes: still a strict order, one way only.
    EXPECT_NE(naturalLess("a01", "a1"), naturalLess("a1", "a01"));
    EXPECT_TRUE(naturalLess("file99999999999999999999", "file100000000000000000000"));
    std::vector<std::string> names = {"v10", "v1", "V3", "v2", "v100", "v20"};
    std::sort(names.begin(), names.end(), naturalLess);
    EXPECT_EQ(names, (std::vector<std::string>{"v1", "v2", "V3", "v10", "v20", "v100"}));
}

class SeriesTest : public ::testing::Test {
  protected:
    void SetUp() override {
        // Written out of order on purpose; natural order is 1, 2, 10, 11.
        for (int i : {10, 2, 11, 1}) {
            refs[i] = test::randomVolume({5, 4, 3}, ScalarType::kInt16, 300 + i);
            writeNrrd(dir.file("vol_" + std::to_string(i) + ".nrrd"), refs[i]);
        }
        ordered = {refs[1], refs[2], refs[10], refs[11]};
        test::writeFile(dir.file("README.md"), "not a volume\n");
        test::writeFile(dir.file("slices.1"), std::string(40, 'x'));  // a detached data file
    }
    test::TempDir dir;
    std::map<int, RefVolume> refs;
    std::vector<RefVolume> ordered;
};

TEST_F(SeriesTest, DirectoryInNaturalOrder) {
    auto s = Series::open(dir.path().string());
    ASSERT_TRUE(s.ok()) << s.status().toString();
    EXPECT_EQ(s->steps(), 4);
    EXPECT_TRUE(contains(s->stepPath(2), "vol_10.nrrd"));
    EXPECT_EQ(s->info().dims, (Dims3{5, 4, 3}));
    expectSteps(*s, ordered);
}

TEST_F(SeriesTest, GlobWithStarAndQuestionMark) {
    auto s = Series::open(dir.file("vol_*.nrrd"));
    ASSERT_TRUE(s.ok()) << s.status().toString();
    expectSteps(*s, ordered);
    s = Series::open(dir.file("vol_1?.nrrd"));
    ASSERT_TRUE(s.ok()) << s.status().toString();
    expectSteps(*s, {refs[10], refs[11]});
    s = Series::open(dir.file("nothing_*.nrrd"));
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), StatusCode::kNotFound);
}

TEST_F(SeriesTest, ListFileWithCommentsBlankLinesAndRelativePaths) {
    std::filesystem::create_directories(dir.path() / "lists");
    test::writeFile(dir.file("lists/steps.txt"),
                    "# my series\n\n../vol_11.nrrd\n  ../vol_2.nrrd  # trailing comment\n" +
                        dir.file("vol_10.nrrd") + "\n\n");
    auto s = Series::open(dir.file("lists/steps.txt"));
    ASSERT_TRUE(s.ok()) << s.status().toString();
    expectSteps(*s, {refs[11], refs[2], refs[10]});
    // No known extension: recognised because its first entry is an existing path.
    test::writeFile(dir.file("lists/steps"), "# x\n../vol_1.nrrd\n../vol_2.nrrd\n");
    s = Series::open(dir.file("lists/steps"));
    ASSERT_TRUE(s.ok()) << s.status().toString();
    expectSteps(*s, {refs[1], refs[2]});
}

TEST_F(SeriesTest, MissingStepInList) {
    test::writeFile(dir.file("steps.list"), "vol_1.nrrd\nvol_2.nrrd\nvol_3.nrrd\n");
    auto s = Series::open(dir.file("steps.list"));
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), StatusCode::kNotFound);
    EXPECT_TRUE(contains(s.status().message(), "step 2")) << s.status().message();
    EXPECT_TRUE(contains(s.status().message(), "vol_3.nrrd")) << s.status().message();
}

TEST_F(SeriesTest, StepWithOtherDimsOrTypeNamesTheStep) {
    const RefVolume odd = test::randomVolume({5, 4, 2}, ScalarType::kInt16, 350);
    writeNrrd(dir.file("vol_20.nrrd"), odd);
    auto s = Series::open(dir.path().string());
    ASSERT_FALSE(s.ok());
    const std::string expect =
        "step 4 (" + dir.file("vol_20.nrrd") + "): dims 5x4x2 differ from step 0 (5x4x3)";
    EXPECT_EQ(s.status().message(), expect);

    const RefVolume other = test::randomVolume({5, 4, 3}, ScalarType::kFloat32, 351);
    writeNrrd(dir.file("vol_20.nrrd"), other);
    s = Series::open(dir.path().string());
    ASSERT_FALSE(s.ok());
    EXPECT_TRUE(contains(s.status().message(), "step 4")) << s.status().message();
    EXPECT_TRUE(contains(s.status().message(), "type float32 differs from step 0 (int16)"))
        << s.status().message();
}

TEST_F(SeriesTest, SingleFileIsOneStep) {
    auto s = Series::open(dir.file("vol_2.nrrd"));
    ASSERT_TRUE(s.ok()) << s.status().toString();
    expectSteps(*s, {refs[2]});
    EXPECT_EQ(s->openStep(1).status().code(), StatusCode::kOutOfRange);
    EXPECT_EQ(s->openStep(-1).status().code(), StatusCode::kOutOfRange);
}

TEST(Series, FourDimensionalFileStepsAreItsTimeAxis) {
    test::TempDir dir;
    const RefVolume all = test::randomVolume({6, 5, 4 * 3}, ScalarType::kUInt16, 360);
    test::writeFile(dir.file("t.nrrd"),
                    "NRRD0005\ntype: uint16\ndimension: 4\nsizes: 6 5 4 3\n"
                    "endian: big\nencoding: gzip\n\n" +
                        test::gzipBytes(all.bytes(Endian::kBig)));
    auto s = Series::open(dir.file("t.nrrd"));
    ASSERT_TRUE(s.ok()) << s.status().toString();
    std::vector<RefVolume> steps;
    for (int t = 0; t < 3; ++t) {
        RefVolume v{{6, 5, 4}, all.type, {}};
        const size_t bytes = all.native.size() / 3;
        v.native.assign(all.native.begin() + t * bytes, all.native.begin() + (t + 1) * bytes);
        steps.push_back(v);
    }
    expectSteps(*s, steps);
    EXPECT_EQ(s->stepPath(2), dir.file("t.nrrd"));
}

TEST(Series, BadSpecs) {
    test::TempDir dir;
    EXPECT_EQ(Series::open(dir.file("nope.nrrd")).status().code(), StatusCode::kNotFound);
    EXPECT_EQ(Series::open(dir.path().string()).status().code(), StatusCode::kNotFound);  // empty
    EXPECT_FALSE(Series::open(dir.file("x*/a.nrrd")).ok());
    test::writeFile(dir.file("empty.txt"), "# nothing\n\n");
    EXPECT_FALSE(Series::open(dir.file("empty.txt")).ok());
}

}  // namespace
}  // namespace vs::io
