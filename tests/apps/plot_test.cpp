// Figures: tick placement, and a PNG of the requested size written through a temporary name.
#include "volstream/plot/plot.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "support/test_support.h"

namespace vs::plot {
namespace {

uint32_t bigEndian32(const std::string& b, size_t at) {
    return (uint32_t(uint8_t(b[at])) << 24) | (uint32_t(uint8_t(b[at + 1])) << 16) |
           (uint32_t(uint8_t(b[at + 2])) << 8) | uint32_t(uint8_t(b[at + 3]));
}

TEST(Plot, NiceTicksUseOneTwoFiveSteps) {
    auto t = niceTicks(0.0, 1.0, 5);
    ASSERT_EQ(t.size(), 6u);
    EXPECT_DOUBLE_EQ(t[1], 0.2);
    EXPECT_DOUBLE_EQ(t.back(), 1.0);
    t = niceTicks(-3.0, 47.0, 6);
    EXPECT_DOUBLE_EQ(t[1] - t[0], 10.0);
    EXPECT_GE(t.front(), -3.0);
    EXPECT_TRUE(niceTicks(1.0, 1.0).empty());
    EXPECT_TRUE(niceTicks(0.0, std::numeric_limits<double>::infinity()).empty());
}

TEST(Plot, WritesAPngOfTheRequestedSize) {
    test::TempDir dir;
    Figure f;
    f.width = 640;
    f.height = 480;
    f.title = "test";
    LinePanel lp;
    lp.series.push_back({"a", {0, 1, 2, 3}, {1, 4, 2, 8}});
    lp.logY = true;
    f.panels.push_back(lp);
    HeatmapPanel hp;
    hp.cols = 3;
    hp.rows = 2;
    hp.values = {0, 1, 2, 3, 4, 5};
    f.panels.push_back(hp);
    const std::string path = dir.file("f.png");
    ASSERT_TRUE(writeFigure(f, path).ok());
    const std::string png = test::readFile(path);
    ASSERT_GT(png.size(), 24u);
    EXPECT_EQ(png.substr(1, 3), "PNG");
    EXPECT_EQ(bigEndian32(png, 16), 640u);  // IHDR width
    EXPECT_EQ(bigEndian32(png, 20), 480u);  // IHDR height
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                            std::filesystem::directory_iterator()),
              1);  // no temporary left
    f.width = 10;
    EXPECT_EQ(writeFigure(f, dir.file("tiny.png")).code(), StatusCode::kInvalidArgument);
    EXPECT_FALSE(writeFigure(Figure{}, dir.file("no/dir/x.png")).ok());
}

TEST(Plot, LogXClipsNonPositiveCostsAndWrites) {
    test::TempDir dir;
    Figure f;
    LinePanel lp;
    lp.logX = true;  // costs spanning decades, one of them zero (clipped to the left edge)
    lp.series.push_back({"a", {0.0, 0.5, 50.0, 5000.0}, {0.06, 0.05, 0.01, 0.0}});
    f.panels.push_back(lp);
    ASSERT_TRUE(writeFigure(f, dir.file("logx.png")).ok());
    EXPECT_EQ(test::readFile(dir.file("logx.png")).substr(1, 3), "PNG");
}

}  // namespace
}  // namespace vs::plot
