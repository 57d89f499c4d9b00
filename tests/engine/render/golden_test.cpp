// Golden images of real datasets (../shared/data; skipped visibly without it): each is built into
// a store and rendered with a fixed scene, then compared with the committed PNG within tolerances
// (idiff style: RMSE and the share of pixels off by more than a threshold). Regenerate after an
// intended change with VOLSTREAM_UPDATE_GOLDEN=1 and look at the pictures before committing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "support/test_support.h"
#include "volstream/cl/context.h"
#include "volstream/hybon/builder.h"
#include "volstream/io/image_io.h"
#include "volstream/io/volume_source.h"
#include "volstream/render/renderer.h"

namespace vs::render {
namespace {

struct GoldenCase {
    const char* name;
    const char* file;  ///< under ../shared/data
    int level;
    Distribution distribution;
    bool iso;
};

class GoldenTest : public ::testing::TestWithParam<GoldenCase> {};

TEST_P(GoldenTest, MatchesTheCommittedImage) {
    const GoldenCase& g = GetParam();
    VS_REQUIRE_SHARED_DATA(data);
    const std::filesystem::path input = data / g.file;
    if (!std::filesystem::exists(input)) GTEST_SKIP() << input << " not present";
    auto ctx = ClContext::create();
    ASSERT_TRUE(ctx.ok()) << ctx.status().toString();
    test::TempDir dir;
    auto src = io::openVolume(input.string());
    ASSERT_TRUE(src.ok()) << src.status().toString();
    hybon::BuildOptions o;
    o.filter = io::HybonFilter::kTent;
    auto built = hybon::buildHybon(**ctx, **src, dir.file("g.hybon"), o);
    ASSERT_TRUE(built.ok()) << built.status().toString();

    const double lo = built->valueMin, hi = built->valueMax, r = hi - lo;
    Scene s;
    s.data.path = dir.file("g.hybon");
    s.camera.autoFit = true;
    s.image.width = 160, s.image.height = 128;
    s.image.background = {0, 0, 0, 1};
    auto tf = TransferFunction::fromPoints({{lo + 0.10 * r, {0.1f, 0.2f, 0.9f, 0.0f}},
                                            {lo + 0.25 * r, {0.2f, 0.8f, 0.3f, 0.03f}},
                                            {lo + 0.50 * r, {1.0f, 0.7f, 0.2f, 0.15f}},
                                            {hi, {1.0f, 1.0f, 1.0f, 0.4f}}});
    ASSERT_TRUE(tf.ok());
    s.transferFunction = *tf;
    s.distribution = g.distribution;
    s.level.level = g.level;
    if (g.iso) s.isosurfaces = {{lo + 0.4 * r, {1.0f, 1.0f, 1.0f, 0.3f}}};
    auto renderer = Renderer::create(**ctx);
    ASSERT_TRUE(renderer.ok());
    ASSERT_TRUE((*renderer)->setScene(s).ok());
    std::vector<float> img(size_t(s.image.width) * s.image.height * 4);
    auto st = (*renderer)->render(img.data());
    ASSERT_TRUE(st.ok()) << st.status().toString();

    const std::filesystem::path golden =
        test::sourceDir() / "tests/engine/render/golden" / (std::string(g.name) + ".png");
    const char* update = std::getenv("VOLSTREAM_UPDATE_GOLDEN");
    if (update && std::string(update) == "1") {
        ASSERT_TRUE(
            io::writeRgbaImage(golden.string(), s.image.width, s.image.height, img.data()).ok());
        GTEST_SKIP() << "wrote " << golden;
    }
    // Through the PNG round trip, as the golden itself went.
    ASSERT_TRUE(
        io::writeRgbaImage(dir.file("now.png"), s.image.width, s.image.height, img.data()).ok());
    auto now = io::readRgbaImage(dir.file("now.png"));
    auto ref = io::readRgbaImage(golden.string());
    ASSERT_TRUE(ref.ok()) << ref.status().toString() << " (VOLSTREAM_UPDATE_GOLDEN=1 makes it)";
    ASSERT_TRUE(now.ok());
    ASSERT_EQ(ref->width, now->width);
    ASSERT_EQ(ref->height, now->height);
    double sum = 0;
    size_t off = 0;
    for (size_t i = 0; i < ref->rgba.size(); ++i) {
        const double d = double(now->rgba[i]) - double(ref->rgba[i]);
        sum += d * d;
        off += std::fabs(d) > 0.05;
    }
    const double rmse = std::sqrt(sum / double(ref->rgba.size()));
    RecordProperty("rmse", std::to_string(rmse));
    EXPECT_LT(rmse, 0.01) << g.name;
    EXPECT_LT(double(off) / double(ref->rgba.size()), 0.005) << g.name;
    // Not a black frame that happens to match a black golden.
    double colour = 0;
    for (size_t p = 0; p < img.size() / 4; ++p)
        colour += img[4 * p] + img[4 * p + 1] + img[4 * p + 2];
    EXPECT_GT(colour / double(img.size() / 4), 0.01);
}

INSTANTIATE_TEST_SUITE_P(
    RealData, GoldenTest,
    ::testing::Values(GoldenCase{"bonsai_level1_gaussian", "bonsai_ct/bonsai.nii.gz", 1,
                                 Distribution::kGaussian, false},
                      GoldenCase{"tooth_level0_iso", "tooth_ct/tooth.nrrd", 0, Distribution::kMean,
                                 true},
                      GoldenCase{"heptane_level2_gaussian", "heptane_combustion/heptane.nii.gz", 2,
                                 Distribution::kGaussian, false}),
    [](const ::testing::TestParamInfo<GoldenCase>& i) { return std::string(i.param.name); });

}  // namespace
}  // namespace vs::render
