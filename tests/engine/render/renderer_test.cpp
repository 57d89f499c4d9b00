// Renderer: analytic scenes with known answers (a constant slab's opacity at every level and at an
// oblique angle, nested translucent isosurfaces), the (mu, sigma) table and the compositor against
// double references, mean = Gaussian at level 0, tile reuse, histogram-code skipping, and that a
// scene builds and runs only the kernels it needs.
#include "volstream/render/renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <functional>
#include <glm/glm.hpp>
#include <memory>
#include <random>
#include <thread>

#include "references.h"
#include "support/hybon_support.h"
#include "support/shared_context.h"
#include "support/test_support.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/context.h"
#include "volstream/cl/launch.h"
#include "volstream/dtht/builder.h"
#include "volstream/hybon/builder.h"
#include "volstream/kernels/shared/render.h"
#include "volstream/render/table_bound.h"

namespace vs::render {
namespace {

ClContext& context() { return test::sharedContext(); }

using test::buildStore;

TransferFunction tf(std::vector<TfPoint> p) {
    auto r = TransferFunction::fromPoints(std::move(p));
    VS_CHECK(r.ok());
    return std::move(r).value();
}

Scene orthoScene(const std::string& store, const Dims3& d, int size, double height,
                 std::array<double, 3> dir = {0, 0, -1}) {
    Scene s;
    s.data.path = store;
    const std::array<double, 3> c{(d.x - 1) / 2.0, (d.y - 1) / 2.0, (d.z - 1) / 2.0};
    const double len = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    s.camera.center = c;
    for (int i = 0; i < 3; ++i) s.camera.eye[i] = c[i] - dir[i] / len * 4.0 * d[i == 0 ? 0 : i];
    s.camera.eye = {c[0] - dir[0] / len * 200, c[1] - dir[1] / len * 200,
                    c[2] - dir[2] / len * 200};
    s.camera.up = {0, 1, 0};
    s.camera.orthographic = true;
    s.camera.orthoHeight = height;
    s.image.width = s.image.height = size;
    s.image.background = {0, 0, 0, 0};
    s.level.level = 0;
    return s;
}

std::unique_ptr<Renderer> makeRenderer(const RendererOptions& options = {}) {
    auto r = Renderer::create(context(), options);
    VS_CHECK(r.ok());
    return std::move(r).value();
}

std::vector<float> renderFrame(Renderer& r, FrameStats* stats = nullptr) {
    const Scene& s = r.scene();
    std::vector<float> img(size_t(s.image.width) * s.image.height * 4);
    auto st = r.render(img.data());
    EXPECT_TRUE(st.ok()) << st.status().toString();
    if (stats && st.ok()) *stats = st.value();
    return img;
}

/// RMSE over every RGBA channel of two images of the same size.
double rmse(const std::vector<float>& a, const std::vector<float>& b) {
    EXPECT_EQ(a.size(), b.size());
    double sum = 0;
    for (size_t i = 0; i < a.size() && i < b.size(); ++i) sum += (a[i] - b[i]) * (a[i] - b[i]);
    return std::sqrt(sum / double(std::max<size_t>(a.size(), 1)));
}

/// A 64^3 volume, 1 inside z in [16, 32), 0 elsewhere.
std::vector<float> slabVolume(const Dims3& d) {
    std::vector<float> v(size_t(d.count()), 0.0f);
    for (int64_t z = 16; z < 32; ++z)
        std::fill(v.begin() + z * d.sliceCount(), v.begin() + (z + 1) * d.sliceCount(), 1.0f);
    return v;
}

class SlabTest : public ::testing::TestWithParam<std::tuple<int, Distribution, RenderMethod>> {};

// n = 16 voxels of per-voxel opacity alpha: 1 - (1 - alpha)^16, within 1% at level 0 and 2% at
// levels 1-3 (box filter, so the slab's coarse voxels stay pure; the sheets get thicker); both
// methods.
TEST_P(SlabTest, OpacityOfAConstantSlab) {
    const auto [level, dist, method] = GetParam();
    test::TempDir dir;
    const Dims3 d{64, 64, 64};
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(slabVolume(d), d, dir.file("slab.hybon"), o);
    const float alpha = 0.1f;
    Scene s = orthoScene(dir.file("slab.hybon"), d, 24, 24.0);
    s.transferFunction = tf({{0.0, {1, 1, 1, 0}}, {1.0, {1, 0.5f, 0.25f, alpha}}});
    s.level.level = level;
    s.distribution = dist;
    s.method = method;
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats st;
    const std::vector<float> img = renderFrame(*r, &st);
    EXPECT_EQ(st.level, uint32_t(level));
    EXPECT_EQ(st.method, methodName(method));
    const double expect = 1.0 - std::pow(1.0 - alpha, 16.0);
    const double tol = (level == 0 ? 0.01 : 0.02) * expect;
    for (int p = 0; p < 24 * 24; ++p) {
        ASSERT_NEAR(img[4 * p + 3], expect, tol) << "pixel " << p << " level " << level;
        // Premultiplied colour of a white-to-orange ramp: red = alpha at every sheet.
        ASSERT_NEAR(img[4 * p + 0], expect, tol) << "pixel " << p;
        ASSERT_NEAR(img[4 * p + 1], 0.5 * expect, tol) << "pixel " << p;
    }
}

INSTANTIATE_TEST_SUITE_P(
    Levels, SlabTest,
    ::testing::Combine(::testing::Values(0, 1, 2, 3),
                       ::testing::Values(Distribution::kMean, Distribution::kGaussian),
                       ::testing::Values(RenderMethod::kSplat, RenderMethod::kRaymarch)));

// Seen at an angle theta, the path is 16 / cos(theta) voxels: the sheets' opacity correction.
TEST(RendererTest, ObliqueSlabCorrectsOpacityForThePathLength) {
    test::TempDir dir;
    const Dims3 d{64, 64, 64};
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(slabVolume(d), d, dir.file("slab.hybon"), o);
    const std::array<double, 3> view{0.35, 0.2, -1.0};
    const double cosTheta = 1.0 / std::sqrt(0.35 * 0.35 + 0.2 * 0.2 + 1.0);
    Scene s = orthoScene(dir.file("slab.hybon"), d, 16, 16.0, view);
    s.transferFunction = tf({{0.0, {1, 1, 1, 0}}, {1.0, {1, 1, 1, 0.05f}}});
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    const std::vector<float> img = renderFrame(*r);
    const double expect = 1.0 - std::pow(0.95, 16.0 / cosTheta);
    for (int p = 0; p < 16 * 16; ++p) ASSERT_NEAR(img[4 * p + 3], expect, 0.01 * expect) << p;
}

/// A volume of dims d whose voxel (x, y, z) is f(x, y, z), x fastest.
template <typename F>
std::vector<float> volumeOf(const Dims3& d, F f) {
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x)
                v[size_t((z * d.y + y) * d.x + x)] = float(f(x, y, z));
    return v;
}

/// A smooth random-ish field for image comparisons.
std::vector<float> wavyVolume(const Dims3& d) {
    return volumeOf(d, [](int64_t x, int64_t y, int64_t z) {
        return std::sin(x * 0.21) * std::cos(y * 0.17) + std::sin(z * 0.13 + x * 0.05);
    });
}

const Dims3 kWavyDims{45, 38, 29};

/// wavyVolume(kWavyDims) in 16^3 bricks as DIR/w.hybon, its path. With `checkerboard`, plus a
/// +-0.5 checkerboard: coarse means follow the waves (the checkerboard averages out), coarse
/// sigmas are ~0.5, far beyond the means' spread across a cell.
std::string wavyStore(const test::TempDir& dir, bool checkerboard = false) {
    std::vector<float> v = wavyVolume(kWavyDims);
    if (checkerboard) {
        const std::vector<float> checker = volumeOf(kWavyDims, [](int64_t x, int64_t y, int64_t z) {
            return (x + y + z) % 2 ? 0.5f : -0.5f;
        });
        for (size_t i = 0; i < v.size(); ++i) v[i] += checker[i];
    }
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(v, kWavyDims, dir.file("w.hybon"), o);
    return dir.file("w.hybon");
}

Scene wavyScene(const std::string& store) {
    Scene s;
    s.data.path = store;
    s.camera.autoFit = true;
    s.image.width = 48, s.image.height = 40;
    s.transferFunction = tf({{-2.0, {0, 0, 1, 0}},
                             {0.0, {0, 1, 0, 0.05f}},
                             {0.8, {1, 0, 0, 0.2f}},
                             {2.0, {1, 1, 0, 0.02f}}});
    return s;
}

TEST(RendererTest, MeanAndGaussianAreIdenticalAtLevelZero) {
    test::TempDir dir;
    const Dims3 d{45, 38, 29};
    buildStore(wavyVolume(d), d, dir.file("w.hybon"));
    Scene s = wavyScene(dir.file("w.hybon"));
    auto r = makeRenderer();
    s.distribution = Distribution::kMean;
    ASSERT_TRUE(r->setScene(s).ok());
    const std::vector<float> mean = renderFrame(*r);
    s.distribution = Distribution::kGaussian;
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats st;
    const std::vector<float> gauss = renderFrame(*r, &st);
    EXPECT_EQ(mean, gauss);
    float maxAlpha = 0;
    for (size_t p = 3; p < mean.size(); p += 4) maxAlpha = std::max(maxAlpha, mean[p]);
    EXPECT_GT(maxAlpha, 0.3f);  // the image is not empty
    // Level 0 never needs the sigma table.
    EXPECT_EQ(std::count(st.passes.begin(), st.passes.end(), "gaussian_table"), 0);
}

// A store with quantized normals interleaves a uint16 plane per z (odd-sized planes leave the
// next one unaligned): it must draw exactly like the same store without them, at every level.
TEST(RendererTest, StoresWithNormalsDrawTheSameImages) {
    test::TempDir dir;
    const Dims3 d{45, 37, 29};  // odd planes
    const std::vector<float> v = wavyVolume(d);
    hybon::BuildOptions plain, withNormals;
    plain.brickSize = withNormals.brickSize = 16;
    withNormals.normals = true;
    buildStore(v, d, dir.file("a.hybon"), plain);
    buildStore(v, d, dir.file("n.hybon"), withNormals);
    for (int level : {0, 1, 2}) {
        Scene s = wavyScene(dir.file("a.hybon"));
        s.level.level = level;
        auto r = makeRenderer();
        ASSERT_TRUE(r->setScene(s).ok());
        const std::vector<float> a = renderFrame(*r);
        s.data.path = dir.file("n.hybon");
        auto rn = makeRenderer();
        ASSERT_TRUE(rn->setScene(s).ok());
        EXPECT_EQ(renderFrame(*rn), a) << "level " << level;
    }
}

// "auto": a generous budget draws level 0, a tiny one the coarsest level; a fixed level past the
// store's last is clamped to it.
TEST(RendererTest, AutomaticLevelFollowsTheBudget) {
    test::TempDir dir;
    const Dims3 d{40, 40, 40};
    buildStore(wavyVolume(d), d, dir.file("w.hybon"));
    Scene s = wavyScene(dir.file("w.hybon"));
    s.level.automatic = true;
    s.level.budgetMs = 1e9;
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats st;
    renderFrame(*r, &st);
    EXPECT_EQ(st.level, 0u);
    LevelChoice tiny;
    tiny.automatic = true;
    tiny.budgetMs = 1e-9;
    ASSERT_TRUE(r->setLevel(tiny).ok());
    renderFrame(*r, &st);
    EXPECT_EQ(st.level, r->levels() - 1);
    LevelChoice past;
    past.level = 60;
    ASSERT_TRUE(r->setLevel(past).ok());
    renderFrame(*r, &st);
    EXPECT_EQ(st.level, r->levels() - 1);
}

// An automatic level sharpens while the view stands still: one level finer per unchanged frame
// down to 0; a camera move, a new function or a new budget goes back to the budget's choice.
TEST(RendererTest, AutomaticLevelRefinesWhenTheCameraStops) {
    test::TempDir dir;
    const Dims3 d{40, 40, 40};
    buildStore(wavyVolume(d), d, dir.file("w.hybon"));
    Scene s = wavyScene(dir.file("w.hybon"));
    s.level.automatic = true;
    s.level.budgetMs = 1e-9;  // no level fits: the budget's choice is always the coarsest
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    const uint32_t coarsest = r->levels() - 1;
    FrameStats st;
    renderFrame(*r, &st);
    EXPECT_EQ(st.level, coarsest);
    EXPECT_EQ(st.levelChoice, "budget");
    for (uint32_t want = coarsest; want-- > 0;) {
        renderFrame(*r, &st);
        EXPECT_EQ(st.level, want);
        EXPECT_EQ(st.levelChoice, "refine");
    }
    renderFrame(*r, &st);  // at level 0 it stays there
    EXPECT_EQ(st.level, 0u);
    EXPECT_EQ(st.levelChoice, "refine");
    // The same image as a fixed level 0 draws: refinement ends at the full-resolution frame.
    const std::vector<float> refined = renderFrame(*r, &st);
    Camera moved = s.camera;
    moved.eye[0] += 1.0;
    ASSERT_TRUE(r->setCamera(moved).ok());
    renderFrame(*r, &st);
    EXPECT_EQ(st.level, coarsest);
    EXPECT_EQ(st.levelChoice, "budget");
    renderFrame(*r, &st);
    EXPECT_EQ(st.levelChoice, "refine");
    LevelChoice generous;
    generous.automatic = true;
    generous.budgetMs = 1e9;
    ASSERT_TRUE(r->setLevel(generous).ok());
    renderFrame(*r, &st);
    EXPECT_EQ(st.level, 0u);
    EXPECT_EQ(st.levelChoice, "budget");
    ASSERT_TRUE(r->setCamera(s.camera).ok());
    LevelChoice fixed;
    fixed.level = 0;
    ASSERT_TRUE(r->setLevel(fixed).ok());
    EXPECT_EQ(renderFrame(*r, &st), refined);
    EXPECT_EQ(st.levelChoice, "fixed");
}

// Shading draws (a lit variant of the kernel, built only now) and changes the image; it needs no
// stored normals (gradients come from mu).
TEST(RendererTest, ShadingBuildsTheLitVariantOnlyWhenAsked) {
    test::TempDir dir;
    const Dims3 d{40, 40, 40};
    buildStore(wavyVolume(d), d, dir.file("w.hybon"));
    Scene s = wavyScene(dir.file("w.hybon"));
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats st;
    const std::vector<float> unlit = renderFrame(*r, &st);
    for (const std::string& k : st.kernelsBuilt) EXPECT_EQ(k.find("shade"), std::string::npos) << k;
    s.shading.enabled = true;
    ASSERT_TRUE(r->setScene(s).ok());
    const std::vector<float> lit = renderFrame(*r, &st);
    EXPECT_TRUE(std::find(st.kernelsBuilt.begin(), st.kernelsBuilt.end(),
                          "vs_render_splat_x8_shade") != st.kernelsBuilt.end());
    EXPECT_NE(lit, unlit);
    for (float x : lit) ASSERT_TRUE(std::isfinite(x));
}

// Blinn-Phong against the analytic value: in a linear ramp along x every sample's gradient is
// +x, so with a constant colour every sample is shaded by the same factor k = ambient + diffuse
// |n.l| and specular term e = specular |n.h|^shininess, and compositing is linear in colour: the
// lit pixel must be k * unlit.rgb + e * unlit.a with the same alpha. l points to the light (the
// scene gives the direction light travels), h = normalize(l - view). Levels 0 and 1 (the ramp
// stays linear when averaged), both distributions.
TEST(RendererTest, ShadingOfARampMatchesBlinnPhong) {
    test::TempDir dir;
    const Dims3 d{32, 32, 32};
    const std::vector<float> v = volumeOf(
        d, [&](int64_t x, int64_t, int64_t) { return 0.25f + 0.5f * float(x) / float(d.x - 1); });
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(v, d, dir.file("ramp.hybon"), o);
    Scene s = orthoScene(dir.file("ramp.hybon"), d, 24, 24.0);  // looks along -z
    s.transferFunction = tf({{0.0, {0.8f, 0.6f, 0.4f, 0.05f}}, {1.0, {0.8f, 0.6f, 0.4f, 0.05f}}});
    s.shading.lightDirection = {-1.0, -0.5, -1.0};
    s.shading.ambient = 0.25f, s.shading.diffuse = 0.6f, s.shading.specular = 0.3f;
    s.shading.shininess = 2.0f;
    const glm::dvec3 n(1, 0, 0), l = glm::normalize(glm::dvec3(1.0, 0.5, 1.0));
    const glm::dvec3 view(0, 0, -1), h = glm::normalize(l - view);
    const double k = s.shading.ambient + s.shading.diffuse * std::fabs(glm::dot(n, l));
    const double e = s.shading.specular * std::pow(std::fabs(glm::dot(n, h)), 2.0);
    for (int level : {0, 1})
        for (Distribution dist : {Distribution::kMean, Distribution::kGaussian}) {
            s.level.level = level;
            s.distribution = dist;
            auto r = makeRenderer();
            s.shading.enabled = false;
            ASSERT_TRUE(r->setScene(s).ok());
            const std::vector<float> unlit = renderFrame(*r);
            s.shading.enabled = true;
            ASSERT_TRUE(r->setScene(s).ok());
            const std::vector<float> lit = renderFrame(*r);
            ASSERT_EQ(lit.size(), unlit.size());
            for (size_t p = 0; p < lit.size() / 4; ++p) {
                const float* u = &unlit[4 * p];
                ASSERT_GT(u[3], 0.5f) << "pixel " << p;  // the ray crossed the volume
                for (int c = 0; c < 3; ++c)
                    ASSERT_NEAR(lit[4 * p + c], k * u[c] + e * u[3], 2e-4)
                        << "pixel " << p << " channel " << c << " level " << level;
                ASSERT_NEAR(lit[4 * p + 3], u[3], 1e-6) << "pixel " << p;
            }
        }
}

TEST(RendererTest, TilesAreReusedUntilTheViewOrTransferFunctionChanges) {
    test::TempDir dir;
    wavyStore(dir);
    Scene s = wavyScene(dir.file("w.hybon"));
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats a, b, c, e;
    const std::vector<float> first = renderFrame(*r, &a);
    EXPECT_GT(a.tilesRendered, 4);
    EXPECT_EQ(a.tilesReused, 0);
    const std::vector<float> second = renderFrame(*r, &b);
    EXPECT_EQ(b.tilesRendered, 0);
    EXPECT_EQ(b.tilesReused, a.tilesRendered);
    EXPECT_EQ(first, second);
    // A new transfer function invalidates every tile.
    ASSERT_TRUE(r->setTransferFunction(tf({{-2.0, {1, 1, 1, 0}}, {2.0, {1, 1, 1, 0.1f}}})).ok());
    const std::vector<float> third = renderFrame(*r, &c);
    EXPECT_EQ(c.tilesReused, 0);
    EXPECT_NE(first, third);
    // So does a camera move.
    Camera cam = fitCamera(kWavyDims, {1, 1, 1}, {0, 0, 0}, 48.0 / 40.0);
    cam.eye[0] += 5.0;
    ASSERT_TRUE(r->setCamera(cam).ok());
    renderFrame(*r, &e);
    EXPECT_EQ(e.tilesReused, 0);
    EXPECT_GT(e.tilesRendered, 0);
}

// A 48x40x64 wavy volume of `brick`-sized bricks under a transfer function opaque enough for
// the tiles in front to hide some of those behind (the occlusion tests).
Scene occludingScene(const test::TempDir& dir, uint32_t brick) {
    const Dims3 d{48, 40, 64};
    hybon::BuildOptions o;
    o.brickSize = brick;
    buildStore(wavyVolume(d), d, dir.file("w.hybon"), o);
    Scene s = wavyScene(dir.file("w.hybon"));
    s.image.width = 64, s.image.height = 56;
    s.transferFunction = tf({{-2.0, {0, 0, 1, 0}},
                             {0.0, {0, 1, 0, 0.3f}},
                             {0.8, {1, 0, 0, 0.6f}},
                             {2.0, {1, 1, 0, 0.4f}}});
    return s;
}

// Early termination across bricks (RendererOptions::occlusion) leaves out only what lies behind
// pixels the tiles in front have made opaque: each pixel within the 1/4096 the rays inside a
// tile stop at already, with less work.
TEST(RendererTest, OcclusionAcrossBricksOnlyDropsWhatIsHidden) {
    test::TempDir dir;
    const Scene s = occludingScene(dir, 16);
    std::vector<float> img[2];
    FrameStats st[2];
    for (int on = 0; on < 2; ++on) {
        RendererOptions opt;
        opt.occlusion = on == 1;
        auto r = Renderer::create(context(), opt);
        ASSERT_TRUE(r.ok()) << r.status().toString();
        ASSERT_TRUE(r.value()->setScene(s).ok());
        img[on] = renderFrame(*r.value(), &st[on]);
    }
    float worst = 0.0f;
    for (size_t i = 0; i < img[0].size(); ++i)
        worst = std::max(worst, std::fabs(img[0][i] - img[1][i]));
    EXPECT_LT(worst, 5e-4f);
    EXPECT_LT(st[1].splats, st[0].splats * 9 / 10);  // the volume is opaque enough to hide some
}

// The eight-lane splat kernel draws what the one-pixel kernel draws: the same samples (splat
// counts equal) and the same pixels, for tile widths that are not multiples of eight, in mean and
// Gaussian mode at levels 0-2, for an orthographic view, a perspective view from outside and a
// perspective eye inside the volume (lanes behind the eye, and lanes whose rays run towards
// opposite ends of a brick's sheets, which walk as two groups), nested isosurfaces, and a narrow
// transfer function (most cells clear). Both kernels come from one source (lane count 1 and 8).
TEST(RendererTest, EightLaneSplattingMatchesOnePixelPerWorkItem) {
    test::TempDir dir;
    wavyStore(dir);
    struct View {
        const char* name;
        Scene s;
    };
    std::vector<View> views;
    views.push_back({"perspective", wavyScene(dir.file("w.hybon"))});
    views.push_back(
        {"orthographic", orthoScene(dir.file("w.hybon"), kWavyDims, 44, 60.0, {0.3, -0.5, -1})});
    views.back().s.transferFunction = views.front().s.transferFunction;
    Scene inside = wavyScene(dir.file("w.hybon"));
    inside.camera.autoFit = false;
    inside.camera.eye = {20.5, 18.0, 14.0};
    inside.camera.center = {44.0, 30.0, 10.0};
    inside.camera.up = {0, 0, 1};
    inside.camera.fovDegrees = 100.0;
    views.push_back({"eye inside", inside});
    // Isosurfaces: two nested values crossing in the same cells, from outside and from inside.
    views.push_back({"isosurfaces", wavyScene(dir.file("w.hybon"))});
    views.back().s.isosurfaces = {{0.2, {1, 1, 1, 0.3f}}, {0.25, {0, 0, 1, 0.4f}}};
    views.push_back({"isosurfaces, eye inside", inside});
    views.back().s.isosurfaces = {{-0.4, {0, 1, 0, 0.5f}}, {0.6, {1, 0, 1, 0.3f}}};
    // Shading, alone and on isosurfaces.
    views.push_back({"shading", wavyScene(dir.file("w.hybon"))});
    views.back().s.shading.enabled = true;
    views.push_back({"shaded isosurfaces, eye inside", views[views.size() - 2].s});
    views.back().s.shading.enabled = true;
    // A narrow band: most cells of the drawn bricks are clear (empty space skipped per lane).
    views.push_back({"narrow band", wavyScene(dir.file("w.hybon"))});
    views.back().s.transferFunction = tf({{-2.0, {0, 0, 0, 0}},
                                          {0.3, {0, 0, 0, 0}},
                                          {0.4, {1, 0.5, 0, 0.04f}},
                                          {0.5, {0, 0, 0, 0}},
                                          {2.0, {0, 0, 0, 0}}});
    for (View& v : views) {
        for (int level : {0, 1, 2}) {
            for (Distribution dist : {Distribution::kMean, Distribution::kGaussian}) {
                v.s.level.level = level;
                v.s.distribution = dist;
                std::vector<float> img[2];
                FrameStats st[2];
                for (int lanes = 0; lanes < 2; ++lanes) {
                    RendererOptions opt;
                    opt.splatLanes = lanes == 1;
                    auto r = Renderer::create(context(), opt);
                    ASSERT_TRUE(r.ok()) << r.status().toString();
                    ASSERT_TRUE(r.value()->setScene(v.s).ok());
                    img[lanes] = renderFrame(*r.value(), &st[lanes]);
                }
                const std::string what = std::string(v.name) + ", level " + std::to_string(level) +
                                         ", " + distributionName(dist);
                const std::string kernel = std::string("vs_render_splat_x8") +
                                           (v.s.isosurfaces.empty() ? "" : "_iso") +
                                           (v.s.shading.enabled ? "_shade" : "");
                EXPECT_EQ(st[1].kernelsBuilt.back(), kernel) << what;
                EXPECT_EQ(st[0].splats, st[1].splats) << what;
                EXPECT_GT(st[1].splats, 0) << what;
                float worst = 0.0f;
                for (size_t i = 0; i < img[0].size(); ++i)
                    worst = std::max(worst, std::fabs(img[0][i] - img[1][i]));
                // Same samples; the bound leaves room for rounding between lane widths (the
                // compiler may contract or vectorise them differently), far under one 8-bit step.
                EXPECT_LT(worst, 1e-4f) << what;
            }
        }
    }
}

// A renderer keeps each brick's empty-space classes while the transfer function, mode and
// isovalues stay, across camera moves: every frame of a sequence of changes equals a fresh
// renderer's frame of the same scene.
TEST(RendererTest, KeptCellClassesFollowTheTransferFunctionModeAndIsovalues) {
    test::TempDir dir;
    wavyStore(dir, /*checkerboard=*/true);
    Scene s = wavyScene(dir.file("w.hybon"));
    s.level.level = 1;
    s.distribution = Distribution::kMean;
    const TransferFunction broad = s.transferFunction;  // visible over (-2, 2]
    auto band = [](double hi) {
        return tf({{-2.0, {0, 0, 0, 0}},
                   {0.3, {0, 0, 0, 0}},
                   {0.4, {1, 0.5, 0, 0.04f}},
                   {hi, {1, 0.5, 0, 0.04f}},
                   {hi + 0.1, {0, 0, 0, 0}},
                   {2.0, {0, 0, 0, 0}}});
    };
    const TransferFunction high = tf({{-2.0, {0, 0, 0, 0}},
                                      {1.2, {0, 0, 0, 0}},
                                      {1.5, {0, 1, 1, 0.04f}},
                                      {2.0, {0, 1, 1, 0.04f}}});
    s.transferFunction = band(0.45);
    auto kept = makeRenderer();
    ASSERT_TRUE(kept->setScene(s).ok());
    renderFrame(*kept);
    // Each change widens what can show where the classes kept from before would be too few
    // (kept classes that are too many draw the same image): the visible interval's upper end
    // alone, its lower end alone, the mode, an isovalue.
    std::vector<std::pair<std::string, std::function<void(Scene&)>>> steps = {
        {"wider band", [&](Scene& x) { x.transferFunction = band(1.0); }},
        {"high", [&](Scene& x) { x.transferFunction = high; }},
        {"broad", [&](Scene& x) { x.transferFunction = broad; }},
        {"high again", [&](Scene& x) { x.transferFunction = high; }},
        {"camera",
         [&](Scene& x) {
             x.camera.autoFit = false, x.camera.eye = {90, -40, 60};
             x.camera.center = {22, 19, 14}, x.camera.up = {0, 0, 1};
         }},
        {"gaussian", [&](Scene& x) { x.distribution = Distribution::kGaussian; }},
        // A lower floor keeps cells a higher one skipped.
        {"opacity floor", [&](Scene& x) { x.opacityFloor = 0.03; }},
        {"lower opacity floor", [&](Scene& x) { x.opacityFloor = 0.002; }},
        {"no opacity floor", [&](Scene& x) { x.opacityFloor = 0.0; }},
        {"isosurface",
         [&](Scene& x) {
             x.isosurfaces = {{-0.5, {1, 1, 1, 0.5f}}};
         }},
    };
    for (auto& [what, change] : steps) {
        change(s);
        ASSERT_TRUE(kept->setScene(s).ok()) << what;
        const std::vector<float> got = renderFrame(*kept);
        auto fresh = makeRenderer();
        ASSERT_TRUE(fresh->setScene(s).ok()) << what;
        const std::vector<float> want = renderFrame(*fresh);
        float worst = 0.0f, alpha = 0.0f;
        for (size_t i = 0; i < want.size(); ++i)
            worst = std::max(worst, std::fabs(got[i] - want[i]));
        for (size_t i = 3; i < want.size(); i += 4) alpha = std::max(alpha, want[i]);
        EXPECT_EQ(worst, 0.0f) << what;
        EXPECT_GT(alpha, 0.05f) << what << ": the image is not empty";
    }
}

// The opacity floor: samples of table opacity <= floor are dropped; in Gaussian mode the cells
// whose (mu, sigma) box the table maps to opacities <= floor are skipped, which must draw exactly
// what sampling them and dropping every sample draws. What the floor leaves out is bounded: per
// dropped sample at most exponent * floor of opacity (exponent = the level's step in level-0
// voxels over the ray's cosine, <= 2^level * sqrt(3)), at most one per sheet.
TEST(RendererTest, OpacityFloorSkipsOnlyCellsWhoseSamplesItDrops) {
    test::TempDir dir;
    const Dims3 d = kWavyDims;
    wavyStore(dir, /*checkerboard=*/true);
    Scene s = wavyScene(dir.file("w.hybon"));
    s.image.width = 64, s.image.height = 56;
    // Opaque only in a band, so that sigma's tails reach into it from either side.
    s.transferFunction = tf({{-2.0, {0, 0, 0, 0}},
                             {0.5, {0, 0, 0, 0}},
                             {0.7, {1, 0.5, 0, 0.3f}},
                             {1.0, {0.2f, 0.5f, 1, 0.3f}},
                             {1.2, {0, 0, 0, 0}},
                             {2.0, {0, 0, 0, 0}}});
    RendererOptions sampled;
    sampled.floorCells = false;
    std::unique_ptr<Renderer> dropping = makeRenderer(sampled);
    auto skipping = makeRenderer();
    for (Distribution mode : {Distribution::kGaussian, Distribution::kMean})
        for (int level : {1, 2}) {
            s.distribution = mode;
            s.level.level = level;
            s.opacityFloor = 0.0;
            ASSERT_TRUE(skipping->setScene(s).ok());
            FrameStats exactStats;
            const std::vector<float> exact = renderFrame(*skipping, &exactStats);
            // Many floors, so that some cells' largest opacity lies just above one of them.
            std::vector<double> floors;
            for (double x = 0.001; x < 0.3; x *= mode == Distribution::kGaussian ? 1.25 : 4.0)
                floors.push_back(x);
            for (double floor : floors) {
                const std::string what = std::string(distributionName(mode)) + ", level " +
                                         std::to_string(level) + ", floor " + std::to_string(floor);
                s.opacityFloor = floor;
                ASSERT_TRUE(skipping->setScene(s).ok());
                ASSERT_TRUE(dropping->setScene(s).ok());
                FrameStats a, b;
                const std::vector<float> got = renderFrame(*skipping, &a);
                const std::vector<float> want = renderFrame(*dropping, &b);
                float worst = 0.0f, left = 0.0f;
                for (size_t i = 0; i < want.size(); ++i) {
                    worst = std::max(worst, std::fabs(got[i] - want[i]));
                    left = std::max(left, std::fabs(got[i] - exact[i]));
                }
                EXPECT_EQ(worst, 0.0f) << what;
                EXPECT_EQ(a.splats, b.splats) << what;
                EXPECT_LT(a.splats, exactStats.splats) << what << ": the floor drops samples";
                const int sheets = int(std::max({d.x, d.y, d.z}) >> level) + 1;
                EXPECT_LE(left, float(sheets * std::ldexp(1.0, level) * std::sqrt(3.0) * floor))
                    << what;
                EXPECT_GT(left, 0.0f) << what << ": the floor changes the image";
            }
        }
}

/// One scene drawn by a renderer that skips empty space and by one that samples everything:
/// the largest difference between the images, the sampled image's largest alpha, both stats.
struct SkipComparison {
    float worst = 0.0f, alpha = 0.0f;
    FrameStats skipped, sampled;
};

SkipComparison compareSkipping(Renderer& skipping, Renderer& sampling, const Scene& s,
                               const std::string& what) {
    SkipComparison c;
    EXPECT_TRUE(skipping.setScene(s).ok()) << what;
    EXPECT_TRUE(sampling.setScene(s).ok()) << what;
    const std::vector<float> got = renderFrame(skipping, &c.skipped);
    const std::vector<float> want = renderFrame(sampling, &c.sampled);
    for (size_t i = 0; i < want.size(); ++i)
        c.worst = std::max(c.worst, std::fabs(got[i] - want[i]));
    for (size_t i = 3; i < want.size(); i += 4) c.alpha = std::max(c.alpha, want[i]);
    return c;
}

// Empty-space skipping (sheets, cells, the kept box a tile shrinks to) may leave out only samples
// that show nothing: every frame equals the same frame with every voxel of each drawn brick
// sampled (in Gaussian mode above level 0, to within the 3 sigma the classes allow). Isolated
// specks in a zero background put visible voxels at every position in a cell, so a cell's reach
// that misses a bilinear corner (or, with isosurfaces, the next sheet's point) changes the image;
// both methods, both distributions, levels 0 and 1, isosurfaces and shading, perspective and an
// oblique orthographic view.
TEST(RendererTest, SkippedEmptySpaceDrawsWhatSamplingEverythingDraws) {
    test::TempDir dir;
    const Dims3 d = kWavyDims;
    std::vector<float> v = volumeOf(d, [](int64_t x, int64_t y, int64_t z) {
        if (x >= 26) return std::sin(x * 0.21) * std::cos(y * 0.17) + std::sin(z * 0.13);
        const int64_t h = (x * 7 + y * 13 + z * 5) % 29;
        return h == 0 ? 1.0 : (h == 11 ? 1.6 : (h == 19 ? 0.6 : 0.0));
    });
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(v, d, dir.file("s.hybon"), o);
    const std::vector<std::pair<std::string, TransferFunction>> functions = {
        {"band", tf({{-2.0, {0, 0, 0, 0}},
                     {0.7, {0, 0, 0, 0}},
                     {0.9, {1, 0.5, 0, 0.4f}},
                     {1.2, {0.2f, 0.5f, 1, 0.4f}},
                     {1.3, {0, 0, 0, 0}},
                     {2.0, {0, 0, 0, 0}}})},
        {"ramp from 0.3", tf({{-2.0, {0, 0, 0, 0}}, {0.3, {0, 0, 0, 0}}, {2.0, {1, 1, 1, 0.5f}}})},
    };
    std::vector<std::pair<std::string, Scene>> views = {
        {"perspective", wavyScene(dir.file("s.hybon"))},
        {"oblique orthographic", orthoScene(dir.file("s.hybon"), d, 48, 60.0, {0.4, -0.6, -1})}};
    RendererOptions everything;
    everything.skipEmptyCells = false;
    auto skipping = makeRenderer();
    auto sampling = makeRenderer(everything);
    for (auto& [view, s] : views)
        for (const auto& [name, fn] : functions)
            for (int extra = 0; extra < 3; ++extra)
                for (Distribution mode : {Distribution::kMean, Distribution::kGaussian})
                    for (RenderMethod method : {RenderMethod::kSplat, RenderMethod::kRaymarch})
                        for (int level : {0, 1}) {
                            const char* extras[] = {"", ", isosurface", ", shaded isosurface"};
                            const std::string what =
                                view + ", " + name + extras[extra] + ", " + distributionName(mode) +
                                ", " + methodName(method) + ", level " + std::to_string(level);
                            s.transferFunction = fn;
                            s.isosurfaces.clear();
                            if (extra > 0) s.isosurfaces = {{0.3, {1, 1, 1, 0.4f}}};
                            s.shading.enabled = extra == 2;
                            s.distribution = mode;
                            s.method = method;
                            s.level.level = level;
                            const SkipComparison c = compareSkipping(*skipping, *sampling, s, what);
                            if (mode == Distribution::kGaussian && level > 0) {
                                // sigma > 0: a cell shows when its span widened by 3 sigma
                                // meets the function, and a Gaussian's weight beyond that is
                                // under 0.14% of the table's opacity there.
                                EXPECT_LT(c.worst, 1e-4f) << what;
                            } else {
                                EXPECT_EQ(c.worst, 0.0f) << what;
                                EXPECT_EQ(c.skipped.splats, c.sampled.splats) << what;
                            }
                            EXPECT_GT(c.alpha, 0.05f) << what << ": the image is not empty";
                        }
}

// A CT's air sits at the value range's minimum, and a ramp from the minimum is transparent there:
// cells whose values all lie at an end where the function is transparent are empty space, which
// must draw exactly what sampling them draws (every sample there reads the table's end entry,
// exactly zero), with smaller tiles. The wavy field here is clamped to plateaus at both ends, its
// low x half at the minimum but for sparse specks a hair above it at x < 6 (cells holding one must
// be drawn); one function is transparent at the minimum, one at the maximum, one at both.
TEST(RendererTest, TransparentEndsOfTheRangeAreSkippedExactly) {
    test::TempDir dir;
    const Dims3 d = kWavyDims;
    std::vector<float> v = volumeOf(d, [](int64_t x, int64_t y, int64_t z) {
        if (x < 20)
            return x < 6 && y >= 18 && (x * 5 + y * 3 + z * 7) % 41 == 0
                       ? -1.0 + 1e-3 * double(1 + z % 3)
                       : -1.0;
        return std::clamp(std::sin(x * 0.21) * std::cos(y * 0.17) + std::sin(z * 0.13), -1.0, 1.2);
    });
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(v, d, dir.file("p.hybon"), o);
    // A lossy store: its bricks decode within the tolerance of the exact values their records
    // span, and the skipping must stay exact against what they decode to.
    o.codec = io::Codec::kZfp, o.tolerance = 0.01;
    buildStore(v, d, dir.file("z.hybon"), o);
    Scene s = wavyScene(dir.file("p.hybon"));
    const std::vector<std::pair<std::string, TransferFunction>> functions = {
        {"ramp from the minimum",
         tf({{-1.0, {0, 0, 0, 0}}, {0.0, {0, 1, 0, 0.05f}}, {1.2, {1, 1, 0, 0.3f}}})},
        {"ramp to the maximum",
         tf({{-1.0, {0, 0, 1, 0.2f}}, {0.5, {0, 1, 0, 0.05f}}, {1.2, {0, 0, 0, 0}}})},
        {"both ends clear",
         tf({{-1.0, {0, 0, 0, 0}}, {0.2, {1, 0, 0, 0.2f}}, {1.2, {0, 0, 0, 0}}})},
    };
    RendererOptions sampled;
    sampled.skipEmptyCells = false;
    auto skipping = makeRenderer();
    auto sampling = makeRenderer(sampled);
    for (const bool lossy : {false, true})
        for (const auto& [name, fn] : functions)
            for (Distribution mode : {Distribution::kMean, Distribution::kGaussian})
                for (RenderMethod method : {RenderMethod::kSplat, RenderMethod::kRaymarch})
                    for (int level : {0, 1, 2}) {
                        const std::string what = std::string(lossy ? "zfp, " : "") + name + ", " +
                                                 distributionName(mode) + ", " +
                                                 methodName(method) + ", level " +
                                                 std::to_string(level);
                        s.data.path = dir.file(lossy ? "z.hybon" : "p.hybon");
                        s.transferFunction = fn;
                        s.distribution = mode;
                        s.method = method;
                        s.level.level = level;
                        const SkipComparison c = compareSkipping(*skipping, *sampling, s, what);
                        EXPECT_EQ(c.worst, 0.0f) << what;
                        EXPECT_EQ(c.skipped.splats, c.sampled.splats) << what;
                        EXPECT_GT(c.alpha, 0.05f) << what << ": the image is not empty";
                        // The plateau at the minimum fills most of the first brick column at level
                        // 0 (x < 16).
                        if (!lossy && level == 0 && name != "ramp to the maximum" &&
                            method == RenderMethod::kSplat) {
                            EXPECT_LT(c.skipped.tileBytes, c.sampled.tileBytes)
                                << what << ": the plateau is skipped";
                            EXPECT_GT(c.skipped.bricksSkipped, c.sampled.bricksSkipped)
                                << what << ": bricks all at the minimum are skipped unread";
                        }
                    }
}

// The renderer keeps the keys of the tiles it inserted for dropTiles(), pruning those the pool
// has evicted once the list is long. A first view's tiles, then hundreds of other views (over
// 4096 keys): dropTiles() must still reach the first view's tiles when they are cached, and
// leave no tile to reuse under a budget that evicts.
TEST(RendererTest, DropTilesReachesEveryLiveTileAfterManyViews) {
    test::TempDir dir;
    wavyStore(dir);
    Scene s = wavyScene(dir.file("w.hybon"));
    s.image.width = 24, s.image.height = 20;
    s.camera.autoFit = false;
    s.camera.center = {22, 19, 14}, s.camera.up = {0, 0, 1};
    // 1 GiB: every tile fits. 1 MiB: the bricks (about 0.3 MB) and a few hundred tiles.
    for (uint64_t budget : {uint64_t(1) << 30, uint64_t(1) << 20}) {
        RendererOptions opt;
        opt.memoryBudget = budget;
        std::unique_ptr<Renderer> r = makeRenderer(opt);
        auto view = [&](int i) {
            const double a = 0.02 * i;
            s.camera.eye = {22 + 120 * std::cos(a), 19 + 120 * std::sin(a), 60};
            return r->setScene(s).ok();
        };
        FrameStats st;
        for (int i = 0; i <= 300; ++i) {  // up to 18 tiles a view
            ASSERT_TRUE(view(i));
            renderFrame(*r, &st);
            ASSERT_EQ(st.tilesReused, 0) << "view " << i;
        }
        ASSERT_TRUE(view(0));
        if (budget == uint64_t(1) << 30) {
            renderFrame(*r, &st);
            EXPECT_EQ(st.tilesReused, st.bricksVisited) << "the first view's tiles are cached";
        }
        r->dropTiles();
        renderFrame(*r, &st);
        EXPECT_EQ(st.tilesReused, 0) << "budget " << budget << ": dropTiles left a tile behind";
        EXPECT_GT(st.tilesRendered, 0);
    }
}

// Tile pixel storage is reused from tiles that were dropped (or evicted): a zoom sequence, each
// view rendered, its tiles dropped and rendered again into reused storage of other sizes, must
// draw what a fresh renderer draws, also under a budget that evicts tiles within a frame.
TEST(RendererTest, ReusedTileStorageDrawsWhatFreshTilesDraw) {
    test::TempDir dir;
    wavyStore(dir);
    Scene s = wavyScene(dir.file("w.hybon"));
    s.image.width = 96, s.image.height = 80;
    s.level.level = 0;
    s.camera.autoFit = false;
    s.camera.center = {22, 19, 14}, s.camera.up = {0, 0, 1};
    for (uint64_t budget : {uint64_t(1) << 30, uint64_t(1) << 17}) {
        RendererOptions opt;
        opt.memoryBudget = budget;
        std::unique_ptr<Renderer> kept = makeRenderer(opt);
        for (double dist : {160.0, 90.0, 60.0, 120.0, 75.0}) {
            s.camera.eye = {22 + dist * 0.8, 19 - dist * 0.45, 14 + dist * 0.4};
            ASSERT_TRUE(kept->setScene(s).ok());
            auto fresh = makeRenderer();
            ASSERT_TRUE(fresh->setScene(s).ok());
            const std::vector<float> want = renderFrame(*fresh);
            for (int pass = 0; pass < 2; ++pass) {
                const std::vector<float> got = renderFrame(*kept);
                kept->dropTiles();
                float worst = 0.0f;
                for (size_t i = 0; i < want.size(); ++i)
                    worst = std::max(worst, std::fabs(got[i] - want[i]));
                EXPECT_EQ(worst, 0.0f)
                    << "budget " << budget << ", distance " << dist << ", pass " << pass;
            }
            float alpha = 0.0f;
            for (size_t i = 3; i < want.size(); i += 4) alpha = std::max(alpha, want[i]);
            EXPECT_GT(alpha, 0.05f) << "distance " << dist << ": the image is not empty";
        }
    }
}

// With occlusion a tile depends on the tiles in front of it. Under a cache too small for all
// tiles, the next frame re-renders some tiles behind (and in front of) reused ones; the image
// must be the first one exactly, so a re-rendered tile sees the same opacity in front as before.
TEST(RendererTest, TilesRenderedBehindReusedTilesMatchTheFirstFrame) {
    test::TempDir dir;
    const Scene s = occludingScene(dir, 8);
    std::vector<float> want;
    FrameStats full;
    {
        auto r = makeRenderer();
        ASSERT_TRUE(r->setScene(s).ok());
        want = renderFrame(*r, &full);
    }
    // Budgets under what one frame holds: which tiles survive depends on the eviction order,
    // so try several; over them, frames mix reused and re-rendered tiles in every depth order.
    int64_t mixed = 0;
    for (int eighths = 2; eighths <= 7; ++eighths) {
        RendererOptions opt;
        opt.memoryBudget = (full.tileBytes + full.bytesRead) * uint64_t(eighths) / 8;
        auto r = Renderer::create(context(), opt);
        ASSERT_TRUE(r.ok());
        ASSERT_TRUE(r.value()->setScene(s).ok());
        for (int frame = 0; frame < 3; ++frame) {
            FrameStats st;
            EXPECT_TRUE(renderFrame(*r.value(), &st) == want) << eighths << "/8, frame " << frame;
            if (st.tilesReused > 0 && st.tilesRendered > 0) ++mixed;
        }
    }
    EXPECT_GT(mixed, 0);
}

TEST(RendererTest, BricksOutsideTheTransferFunctionAreSkippedUnread) {
    test::TempDir dir;
    const Dims3 d{64, 64, 64};
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(slabVolume(d), d, dir.file("slab.hybon"), o);
    Scene s = orthoScene(dir.file("slab.hybon"), d, 24, 24.0);
    // Visible only above 0.5: bricks holding nothing but 0 (z >= 32, overlap included) are
    // skipped by their histogram code.
    s.transferFunction = tf({{0.5, {1, 1, 1, 0}}, {1.0, {1, 1, 1, 0.1f}}});
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats st;
    const std::vector<float> img = renderFrame(*r, &st);
    EXPECT_EQ(st.bricksTotal, 64);
    EXPECT_EQ(st.bricksSkipped, 32);
    EXPECT_EQ(st.bricksVisited + st.bricksCulled, 32);
    // What is drawn is still the whole slab.
    EXPECT_NEAR(img[4 * (12 * 24 + 12) + 3], 1.0 - std::pow(0.9, 16.0), 0.01);
}

// Two nested translucent spheres seen through their centre: four crossings, composited in depth
// order with the (empty) volume; beside the inner sphere only the outer one's two crossings.
TEST(RendererTest, NestedTranslucentIsosurfacesCompositeInDepthOrder) {
    test::TempDir dir;
    const Dims3 d{64, 64, 64};
    const std::vector<float> v = volumeOf(d, [](int64_t x, int64_t y, int64_t z) {
        return std::sqrt((x - 31.5) * (x - 31.5) + (y - 31.5) * (y - 31.5) +
                         (z - 31.5) * (z - 31.5));
    });
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(v, d, dir.file("sphere.hybon"), o);
    // From both sides along z: the sheets run towards -z in one view and +z in the other, which
    // puts a cell's crossings behind its sheet in one case and in front of it in the other. Both
    // splat kernels: eight lanes per work-item (the default) and one pixel.
    // And the ray marcher.
    for (const int config : {0, 1, 2}) {
        const bool lanes = config != 1, march = config == 2;
        FrameStats st;
        for (const std::array<double, 3> view : {std::array<double, 3>{0, 0, -1}, {0, 0, 1}}) {
            SCOPED_TRACE(std::string(march   ? "ray marcher, view z "
                                     : lanes ? "eight lanes, view z "
                                             : "one pixel, view z ") +
                         std::to_string(view[2]));
            Scene s = orthoScene(dir.file("sphere.hybon"), d, 64, 64.0, view);
            s.transferFunction = tf({{0.0, {1, 1, 1, 0}}, {60.0, {1, 1, 1, 0}}});
            s.isosurfaces = {{10.0, {1, 0, 0, 0.5f}}, {20.0, {0, 1, 0, 0.5f}}};
            s.method = march ? RenderMethod::kRaymarch : RenderMethod::kSplat;
            RendererOptions opt;
            opt.splatLanes = lanes;
            std::unique_ptr<Renderer> r = makeRenderer(opt);
            ASSERT_TRUE(r->setScene(s).ok());
            const std::vector<float> img = renderFrame(*r, &st);
            // Through the centre, back to front: green, red, red, green, each alpha 0.5.
            double R = 0, G = 0, A = 0;
            for (int k = 0; k < 4; ++k) {
                const bool green = k == 0 || k == 3;
                R = (green ? 0.0 : 0.5) + 0.5 * R;
                G = (green ? 0.5 : 0.0) + 0.5 * G;
                A = 0.5 + 0.5 * A;
            }
            // Pixel (31, 31) and its neighbours straddle the centre.
            const float* c = &img[4 * (31 * 64 + 31)];
            EXPECT_NEAR(c[3], A, 0.01);
            EXPECT_NEAR(c[0], R, 0.01);
            EXPECT_NEAR(c[1], G, 0.01);
            // 15 voxels off centre: only the outer sphere, twice.
            const float* o15 = &img[4 * (31 * 64 + 31 + 15)];
            EXPECT_NEAR(o15[3], 0.75, 0.01);
            EXPECT_NEAR(o15[0], 0.0, 0.01);
            // Outside both: nothing.
            EXPECT_NEAR(img[4 * (2 * 64 + 2) + 3], 0.0, 1e-6);
        }
        const char* kernel = march   ? "vs_render_raymarch_iso"
                             : lanes ? "vs_render_splat_x8_iso"
                                     : "vs_render_splat_iso";
        EXPECT_TRUE(std::find(st.kernelsBuilt.begin(), st.kernelsBuilt.end(), kernel) !=
                    st.kernelsBuilt.end())
            << kernel;
    }
}

// Two planes of a ramp seen from either side: the nearer one is on top, whichever way the sheets
// run (a palindromic sequence like the spheres' cannot show that).
TEST(RendererTest, IsosurfaceOrderFollowsTheViewDirection) {
    test::TempDir dir;
    const Dims3 d{32, 32, 64};
    std::vector<float> v(size_t(d.count()));
    for (int64_t z = 0; z < d.z; ++z)
        std::fill(v.begin() + z * d.sliceCount(), v.begin() + (z + 1) * d.sliceCount(), float(z));
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(v, d, dir.file("ramp.hybon"), o);
    for (const double dz : {-1.0, 1.0})
        for (const RenderMethod method : {RenderMethod::kSplat, RenderMethod::kRaymarch}) {
            SCOPED_TRACE(std::to_string(dz) + " " + methodName(method));
            Scene s = orthoScene(dir.file("ramp.hybon"), d, 8, 8.0, {0, 0, dz});
            s.transferFunction = tf({{0.0, {1, 1, 1, 0}}, {63.0, {1, 1, 1, 0}}});
            s.isosurfaces = {{20.5, {1, 0, 0, 0.5f}}, {26.5, {0, 1, 0, 0.5f}}};  // one brick
            s.method = method;
            auto r = makeRenderer();
            ASSERT_TRUE(r->setScene(s).ok());
            const std::vector<float> img = renderFrame(*r);
            const float* c = &img[4 * (4 * 8 + 4)];
            const bool greenInFront = dz < 0;  // looking down from +z: z = 26.5 is nearer
            EXPECT_NEAR(c[3], 0.75, 1e-3);
            EXPECT_NEAR(c[1], greenInFront ? 0.5 : 0.25, 1e-3);
            EXPECT_NEAR(c[0], greenInFront ? 0.25 : 0.5, 1e-3);
        }
}

// A scene without isosurfaces, unlit, in mean mode builds and runs none of the other kernels.
TEST(RendererTest, OnlyTheKernelsASceneNeedsAreBuilt) {
    test::TempDir dir;
    const Dims3 d{40, 40, 40};
    buildStore(wavyVolume(d), d, dir.file("w.hybon"));
    Scene s = wavyScene(dir.file("w.hybon"));
    s.distribution = Distribution::kMean;
    s.level.level = 1;
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats st;
    renderFrame(*r, &st);
    EXPECT_EQ(st.kernelsBuilt,
              (std::vector<std::string>{"vs_render_composite", "vs_render_splat_x8"}));
    for (const std::string& p : st.passes) {
        EXPECT_EQ(p.find("isosurface"), std::string::npos) << p;
        EXPECT_EQ(p.find("shading"), std::string::npos) << p;
        EXPECT_NE(p, "gaussian_table");
    }
    auto timing = context().profiler().timing("vs_render_splat_x8_iso");
    ASSERT_TRUE(timing.ok());
    // (Other tests in this binary may run iso kernels; this renderer's list is what it built.)
    // Gaussian mode at level 1 adds exactly the table kernel, once.
    ASSERT_TRUE(r->setDistribution(Distribution::kGaussian).ok());
    renderFrame(*r, &st);
    EXPECT_EQ(std::count(st.passes.begin(), st.passes.end(), "gaussian_table"), 1);
    EXPECT_TRUE(std::find(st.kernelsBuilt.begin(), st.kernelsBuilt.end(),
                          "vs_render_gaussian_table") != st.kernelsBuilt.end());
    renderFrame(*r, &st);  // unchanged function: the table is not rebuilt
    EXPECT_EQ(std::count(st.passes.begin(), st.passes.end(), "gaussian_table"), 0);
}

// The shared render structs have the same layout on the device as on the host.
TEST(RendererTest, SharedStructsHaveTheHostLayoutOnTheDevice) {
    ClContext& ctx = context();
    auto out = ClBuffer::create(ctx, 12 * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    Status s = launch(ctx, KernelName{"render", "vs_render_layout"}, NDRange(1), NDRange(), *out);
    ASSERT_TRUE(s.ok()) << s.toString();
    std::vector<uint32_t> got(12);
    ASSERT_TRUE(out->download(got.data(), got.size() * sizeof(uint32_t)).ok());
    const std::vector<uint32_t> want{uint32_t(sizeof(VsRenderFrame)),
                                     uint32_t(offsetof(VsRenderFrame, width)),
                                     uint32_t(offsetof(VsRenderFrame, isoValue)),
                                     uint32_t(offsetof(VsRenderFrame, isoColor)),
                                     uint32_t(sizeof(VsRenderTile)),
                                     uint32_t(offsetof(VsRenderTile, boxLo)),
                                     uint32_t(offsetof(VsRenderTile, uniformMu)),
                                     uint32_t(offsetof(VsRenderTile, cellOffset)),
                                     uint32_t(offsetof(VsRenderTile, sheetMask)),
                                     uint32_t(offsetof(VsRenderTile, clipLo)),
                                     uint32_t(offsetof(VsRenderTile, clipHi)),
                                     uint32_t(offsetof(VsRenderFrame, opacityFloor))};
    EXPECT_EQ(got, want);
}

// The opacity bound of the floor's cell skipping: at least every lookup the splat kernel makes
// inside a (mu, sigma) box (the kernel's float arithmetic, replayed here), and not far above the
// entries those lookups blend.
TEST(RendererTest, TableOpacityBoundCoversEveryLookupInItsBox) {
    ClContext& ctx = context();
    // Steep ramps and a narrow peak: neighbouring entries differ a lot.
    const TransferFunction f = tf({{0.0, {0, 0, 0, 0}},
                                   {20.0, {0, 0, 0, 0}},
                                   {21.0, {1, 0, 0, 0.8f}},
                                   {40.0, {0, 1, 0, 0.05f}},
                                   {60.0, {0, 0, 0, 0}},
                                   {61.5, {0, 0, 1, 0.9f}},
                                   {63.0, {0, 0, 0, 0}},
                                   {100.0, {0, 0, 0, 0}}});
    const float lo = -3.0f, hi = 97.0f, sigmaMax = (hi - lo) / 2.0f;
    std::vector<float> pts;
    auto push = [&](double v, const Rgba& c) {
        pts.insert(pts.end(), {float(v), c[0], c[1], c[2], c[3]});
    };
    push(lo, f.evaluate(lo));
    for (const TfPoint& p : f.points())
        if (p.value > lo && p.value < hi) push(p.value, p.rgba);
    push(hi, f.evaluate(hi));
    const uint32_t nm = 256, ns = 64;
    auto points = ClBuffer::fromVector(ctx, pts);
    auto table = ClBuffer::create(ctx, size_t(nm) * ns * 16);
    ASSERT_TRUE(points.ok() && table.ok());
    Status s = launch(ctx, KernelName{"render", "vs_render_gaussian_table"}, NDRange(nm, ns),
                      NDRange(), *points, cl_uint(pts.size() / 5), lo, hi, sigmaMax, cl_uint(nm),
                      cl_uint(ns), *table);
    ASSERT_TRUE(s.ok()) << s.toString();
    std::vector<float> t(size_t(nm) * ns * 4);
    ASSERT_TRUE(table->download(t.data(), t.size() * 4).ok());
    TableOpacityBound bound;
    bound.build(t, nm, ns, lo, hi, sigmaMax);
    auto alphaAt = [&](uint32_t i, uint32_t j) { return t[(size_t(i) * ns + j) * 4 + 3]; };
    // vs_render_table's index arithmetic, in float.
    const float muScale = float(nm - 1) / (hi - lo), sigmaScale = 1.0f / sigmaMax;
    auto lookup = [&](float mu, float sigma, uint32_t* ii, uint32_t* jj) {
        const float x = std::clamp((mu - lo) * muScale, 0.0f, float(nm - 1));
        const float y =
            std::min(std::sqrt(std::max(sigma, 0.0f) * sigmaScale), 1.0f) * float(ns - 1);
        const uint32_t i = std::min(uint32_t(x), nm - 2), j = std::min(uint32_t(y), ns - 2);
        const float fx = x - float(i), fy = y - float(j);
        *ii = i, *jj = j;
        const float a0 = alphaAt(i, j) + fy * (alphaAt(i, j + 1) - alphaAt(i, j));
        const float a1 = alphaAt(i + 1, j) + fy * (alphaAt(i + 1, j + 1) - alphaAt(i + 1, j));
        return a0 + fx * (a1 - a0);
    };
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    int tight = 0;
    for (int box = 0; box < 3000; ++box) {
        // Boxes from a fraction of an entry to a fifth of the range, some at the range's ends.
        float a = lo - 5.0f + unit(rng) * (hi - lo + 10.0f);
        float b = a + (hi - lo) * 0.2f * unit(rng) * unit(rng) * unit(rng);
        const float sg = sigmaMax * 0.3f * unit(rng) * unit(rng) * (box % 7 == 0 ? 0.0f : 1.0f);
        const float got = bound.query(a, b, sg);
        float worst = 0.0f;
        uint32_t iLo = nm, iHi = 0, jHi = 0;
        for (int k = 0; k < 400; ++k) {
            const float mu = k < 4 ? ((k & 1) ? b : a) : a + (b - a) * unit(rng);
            const float sigma = k < 4 ? ((k & 2) ? sg : 0.0f) : sg * unit(rng);
            uint32_t i = 0, j = 0;
            worst = std::max(worst, lookup(mu, sigma, &i, &j));
            iLo = std::min(iLo, i), iHi = std::max(iHi, i + 1), jHi = std::max(jHi, j + 1);
        }
        ASSERT_GE(got * (1.0f + 1e-5f), worst)
            << "box mu [" << a << ", " << b << "], sigma <= " << sg;
        // Not far above: the entries blended, one more on each side.
        float near = 0.0f;
        for (uint32_t i = iLo > 0 ? iLo - 1 : 0; i <= std::min(iHi + 1, nm - 1); ++i)
            for (uint32_t j = 0; j <= std::min(jHi + 1, ns - 1); ++j)
                near = std::max(near, alphaAt(i, j));
        ASSERT_LE(got, near) << "box mu [" << a << ", " << b << "], sigma <= " << sg;
        tight += got <= worst * 1.5f + 1e-6f;
    }
    EXPECT_GT(tight, 1500) << "the bound is rarely close to what the box reaches";
}

TEST(RendererTest, GaussianTableMatchesTheDoubleReference) {
    ClContext& ctx = context();
    const TransferFunction f = tf({{10.0, {0.2f, 0.4f, 1.0f, 0.0f}},
                                   {30.0, {1.0f, 0.2f, 0.1f, 0.6f}},
                                   {35.0, {0.0f, 1.0f, 0.0f, 0.1f}},
                                   {70.0, {1, 1, 1, 0.9f}}});
    const double lo = 0.0, hi = 100.0;
    std::vector<float> pts;
    auto push = [&](double v, const Rgba& c) {
        pts.insert(pts.end(), {float(v), c[0], c[1], c[2], c[3]});
    };
    push(lo, f.evaluate(lo));
    for (const TfPoint& p : f.points()) push(p.value, p.rgba);
    push(hi, f.evaluate(hi));
    const uint32_t nm = 101, ns = 33;
    const float sigmaMax = 50.0f;
    auto points = ClBuffer::fromVector(ctx, pts);
    auto table = ClBuffer::create(ctx, size_t(nm) * ns * 16);
    ASSERT_TRUE(points.ok() && table.ok());
    Status s = launch(ctx, KernelName{"render", "vs_render_gaussian_table"}, NDRange(nm, ns),
                      NDRange(), *points, cl_uint(pts.size() / 5), float(lo), float(hi), sigmaMax,
                      cl_uint(nm), cl_uint(ns), *table);
    ASSERT_TRUE(s.ok()) << s.toString();
    std::vector<float> t(size_t(nm) * ns * 4);
    ASSERT_TRUE(table->download(t.data(), t.size() * 4).ok());
    double worst = 0;
    for (uint32_t i = 0; i < nm; i += 4)
        for (uint32_t j = 0; j < ns; j += 2) {
            const double mu = lo + (hi - lo) * i / (nm - 1);
            const double q = double(j) / (ns - 1);
            const double sigma = sigmaMax * q * q;
            const auto ref = gaussianTableReference(f, lo, hi, mu, sigma);
            for (int c = 0; c < 4; ++c) {
                const double got = t[(size_t(i) * ns + j) * 4 + c];
                worst = std::max(worst, std::fabs(got - ref[c]));
                if (j == 0)
                    ASSERT_NEAR(got, ref[c], 1e-6) << "V(" << mu << ") channel " << c;
                else
                    ASSERT_NEAR(got, ref[c], 2e-4)
                        << "mu " << mu << " sigma " << sigma << " ch " << c;
            }
        }
    RecordProperty("worst_abs_error", std::to_string(worst));
    // A tiny sigma converges to V(mu); a huge one to the range average (renormalised, not cut).
    const auto tiny = gaussianTableReference(f, lo, hi, 32.0, 1e-3);
    const auto exact = gaussianTableReference(f, lo, hi, 32.0, 0.0);
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(tiny[c], exact[c], 1e-4);
}

TEST(RendererTest, DeviceCompositorEqualsTheReferenceOnRandomTiles) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const int w = 97, h = 61;
    std::vector<TileImage> tiles;
    for (int i = 0; i < 40; ++i) {
        TileImage t;
        t.x = int(rng() % w), t.y = int(rng() % h);
        t.w = 1 + int(rng() % uint32_t(w - t.x)), t.h = 1 + int(rng() % uint32_t(h - t.y));
        t.rgba.resize(size_t(t.w) * t.h * 4);
        for (size_t p = 0; p < size_t(t.w) * t.h; ++p) {
            const float a = u(rng);
            for (int c = 0; c < 3; ++c) t.rgba[4 * p + c] = u(rng) * a;  // premultiplied
            t.rgba[4 * p + 3] = a;
        }
        tiles.push_back(std::move(t));
    }
    const std::array<float, 4> bg{0.1f, 0.2f, 0.3f, 0.7f};
    const auto ref = compositeReference(tiles, w, h, bg);
    auto dev = compositeOnDevice(context(), tiles, w, h, bg);
    ASSERT_TRUE(dev.ok()) << dev.status().toString();
    for (size_t i = 0; i < ref.size(); ++i) ASSERT_NEAR(dev.value()[i], ref[i], 2e-5) << i;
    // A tile outside the image is refused, not drawn out of bounds.
    tiles[0].w = w + 5;
    EXPECT_FALSE(compositeOnDevice(context(), tiles, w, h, bg).ok());
}

// A DTHT scene: a step that changes only the bricks around a moving blob re-renders only their
// tiles (and the neighbours whose overlap they feed); the image equals a fresh render of the step.
TEST(RendererTest, DthtStepsReuseTheTilesOfUntouchedBricks) {
    test::TempDir dir;
    const Dims3 d{48, 48, 32};
    auto src = dtht::functionSource(d, 4, [d](int64_t t, float* out) {
        for (int64_t z = 0; z < d.z; ++z)
            for (int64_t y = 0; y < d.y; ++y)
                for (int64_t x = 0; x < d.x; ++x) {
                    const double bx = 6.0 + 2.0 * double(t), r2 = (x - bx) * (x - bx) +
                                                                  (y - 6.0) * (y - 6.0) +
                                                                  (z - 6.0) * (z - 6.0);
                    out[(z * d.y + y) * d.x + x] =
                        float(0.3 * z / double(d.z) + std::exp(-r2 / 8.0));
                }
        return Status::Ok();
    });
    dtht::BuildOptions o;
    o.brick = 8;
    o.bins = 16;
    ASSERT_TRUE(dtht::buildDtht(*src, dir.file("s.dtht"), o).ok());
    Scene s;
    s.data.kind = SceneData::Kind::kDtht;
    s.data.path = dir.file("s.dtht");
    s.data.time = 0;
    s.camera.autoFit = true;
    s.image.width = 40, s.image.height = 40;
    s.transferFunction = tf({{0.0, {0, 0, 1, 0.02f}}, {1.3, {1, 0.5f, 0, 0.4f}}});
    s.method = RenderMethod::kAuto;  // a time-varying store: splatting, so that steps reuse tiles
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    FrameStats a, b, c;
    renderFrame(*r, &a);
    EXPECT_EQ(a.tilesReused, 0);
    EXPECT_EQ(a.method, "splat");
    EXPECT_EQ(a.methodChoice, "auto: time-varying store");
    ASSERT_TRUE(r->setTime(1).ok());
    const std::vector<float> stepped = renderFrame(*r, &b);
    EXPECT_GT(b.tilesReused, b.tilesRendered);  // most of the volume did not change
    EXPECT_GT(b.tilesRendered, 0);
    s.data.time = 1;
    auto fresh = makeRenderer();
    ASSERT_TRUE(fresh->setScene(s).ok());
    const std::vector<float> direct = renderFrame(*fresh, &c);
    EXPECT_EQ(c.tilesReused, 0);
    ASSERT_EQ(stepped.size(), direct.size());
    for (size_t i = 0; i < stepped.size(); ++i) ASSERT_NEAR(stepped[i], direct[i], 1e-6) << i;
    // The ray marcher draws a step of a time-varying store too.
    s.method = RenderMethod::kRaymarch;
    auto marcher = makeRenderer();
    ASSERT_TRUE(marcher->setScene(s).ok());
    EXPECT_LE(rmse(direct, renderFrame(*marcher)), 0.01);  // perspective: see below
    EXPECT_FALSE(r->setTime(9).ok());  // past the last step: an error, the set unchanged
    const std::vector<float> still = renderFrame(*r);
    EXPECT_EQ(still, stepped);
}

/// The scene drawn by each method, each by a fresh renderer.
std::pair<std::vector<float>, std::vector<float>> bothMethods(Scene s, FrameStats* marched,
                                                              const RendererOptions& opt = {}) {
    s.method = RenderMethod::kSplat;
    auto a = makeRenderer(opt);
    EXPECT_TRUE(a->setScene(s).ok());
    std::vector<float> splat = renderFrame(*a);
    s.method = RenderMethod::kRaymarch;
    auto b = makeRenderer(opt);
    EXPECT_TRUE(b->setScene(s).ok());
    std::vector<float> march = renderFrame(*b, marched);
    return {std::move(splat), std::move(march)};
}

// The stated agreement of the two methods (docs/SCENE.md) under perspective, where they sample
// different sheets wherever a ray's major axis differs from its brick's (this view looks along
// x and z almost equally, the worst case): RGBA RMSE at most 0.01 at level 0, 0.02 at level 1
// and 0.04 at level 2 (a wave period of 7.5 coarse voxels, where bilinear sheets along x and
// along z differ most), mean and Gaussian, lit and with isosurfaces. Orthographic, they take the
// same samples: the slab, sphere and isosurface-order tests above hold both to one tolerance.
TEST(RendererTest, RayMarcherAgreesWithSplattingOnPerspectiveScenes) {
    test::TempDir dir;
    const std::string store = wavyStore(dir);
    for (const int level : {0, 1, 2})
        for (const Distribution dist : {Distribution::kMean, Distribution::kGaussian})
            for (const int extra : {0, 1, 2}) {  // plain, shaded, shaded with isosurfaces
                SCOPED_TRACE("level " + std::to_string(level) + " " + distributionName(dist) +
                             " extra " + std::to_string(extra));
                Scene s = wavyScene(store);
                s.level.level = level;
                s.distribution = dist;
                s.shading.enabled = extra > 0;
                if (extra == 2) s.isosurfaces = {{0.3, {0.2f, 0.4f, 1, 0.4f}}};
                FrameStats st;
                const auto [splat, march] = bothMethods(s, &st);
                EXPECT_EQ(st.method, "raymarch");
                EXPECT_EQ(st.methodChoice, "scene");
                EXPECT_EQ(st.tilesRendered, 0);
                EXPECT_GT(st.splats, 0);
                double alpha = 0;
                for (size_t i = 3; i < march.size(); i += 4) alpha += march[i];
                EXPECT_GT(alpha / double(march.size() / 4), 0.05);  // not an empty image
                EXPECT_LE(rmse(splat, march), level == 0 ? 0.01 : (level == 1 ? 0.02 : 0.04));
            }
}

// Out of core the ray marcher goes in chunks of a quarter of the budget, each continuing the
// pixels the chunks in front left: the image does not depend on the chunking.
TEST(RendererTest, RayMarcherChunksDrawTheOneChunkImage) {
    test::TempDir dir;
    Scene s = wavyScene(wavyStore(dir, true));
    s.method = RenderMethod::kRaymarch;
    auto whole = makeRenderer();
    ASSERT_TRUE(whole->setScene(s).ok());
    FrameStats a, b;
    const std::vector<float> one = renderFrame(*whole, &a);
    RendererOptions small;
    small.memoryBudget = 40000;  // a chunk of ~10 kB: one 16^3 brick (~20 kB) each
    auto chunked = makeRenderer(small);
    ASSERT_TRUE(chunked->setScene(s).ok());
    const std::vector<float> many = renderFrame(*chunked, &b);
    EXPECT_EQ(a.splats, b.splats);
    EXPECT_LE(rmse(one, many), 1e-6);

    // Splatting under the same budget, for scale.
    s.method = RenderMethod::kSplat;
    ASSERT_TRUE(chunked->setScene(s).ok());
    EXPECT_LE(rmse(one, renderFrame(*chunked)), 0.01);
}

// Automatic: a static store measures both methods, then keeps the one with the lower cost per
// sample (re-measuring now and then); a time-varying store splats, so a step reuses its tiles.
TEST(RendererTest, AutomaticMethodMeasuresBothThenChooses) {
    test::TempDir dir;
    Scene s = wavyScene(wavyStore(dir));
    s.method = RenderMethod::kAuto;
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    std::vector<FrameStats> frames;
    for (int i = 0; i < 40; ++i) {
        r->dropTiles();
        FrameStats st;
        renderFrame(*r, &st);
        frames.push_back(st);
    }
    EXPECT_EQ(frames[0].method, "splat");
    EXPECT_EQ(frames[1].method, "raymarch");
    EXPECT_EQ(frames[0].methodChoice, "auto: measuring");
    EXPECT_EQ(frames[1].methodChoice, "auto: measuring");
    int exploring = 0;
    for (size_t i = 2; i < frames.size(); ++i) {
        SCOPED_TRACE("frame " + std::to_string(i));
        // Each frame follows the costs the one before it measured.
        const std::array<double, 2> cost = frames[i - 1].methodCostNs;
        ASSERT_GT(cost[0], 0.0);
        ASSERT_GT(cost[1], 0.0);
        const std::string cheaper = cost[1] < cost[0] ? "raymarch" : "splat";
        if (frames[i].methodChoice == "auto: measuring") {
            ++exploring;
            EXPECT_NE(frames[i].method, cheaper);
        } else {
            EXPECT_EQ(frames[i].methodChoice, "auto: lower cost per sample");
            EXPECT_EQ(frames[i].method, cheaper);
        }
    }
    EXPECT_EQ(exploring, 1);  // the 32nd automatic frame
    EXPECT_TRUE(r->setMethod(RenderMethod::kRaymarch).ok());
    FrameStats st;
    renderFrame(*r, &st);
    EXPECT_EQ(st.method, "raymarch");
    EXPECT_EQ(st.methodChoice, "scene");
}

TEST(RendererTest, BadInputGivesClearErrors) {
    auto r = makeRenderer();
    std::vector<float> img(16);
    auto none = r->render(img.data());
    ASSERT_FALSE(none.ok());
    EXPECT_NE(none.status().message().find("no scene"), std::string::npos);
    Scene s;
    s.data.path = "/nonexistent/volume.hybon";
    const Status st = r->setScene(s);
    ASSERT_FALSE(st.ok());
    EXPECT_NE(st.message().find("/nonexistent/volume.hybon"), std::string::npos);
    EXPECT_FALSE(r->setTime(3).ok());  // not a DTHT scene
}

// Straight alpha comes out of the compositing kernel: the premultiplied image divided by its
// alpha (colour 0 where alpha is 0), background included.
TEST(RendererTest, StraightAlphaIsThePremultipliedImageDividedByAlpha) {
    test::TempDir dir;
    wavyStore(dir);
    Scene s = wavyScene(dir.file("w.hybon"));
    s.image.background = {0.2f, 0.4f, 0.6f, 0.5f};
    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(s).ok());
    const size_t n = size_t(s.image.width) * s.image.height * 4;
    std::vector<float> pre(n), straight(n);
    ASSERT_TRUE(r->render(pre.data()).ok());
    ASSERT_TRUE(r->render(straight.data(), Renderer::Alpha::kStraight).ok());
    int translucent = 0;
    for (size_t i = 0; i < n; i += 4) {
        const float a = pre[i + 3];
        ASSERT_EQ(straight[i + 3], a) << "pixel " << i / 4;
        for (int c = 0; c < 3; ++c) {
            const float want = a > 0.0f ? pre[i + c] / a : 0.0f;
            ASSERT_NEAR(straight[i + c], want, 1e-6f * std::max(1.0f, want)) << "pixel " << i / 4;
        }
        if (a > 0.0f && a < 1.0f) ++translucent;
    }
    EXPECT_GT(translucent, 0);
}

// prefetchView: the next view's bricks are read into the pool between frames, so that view's
// frame reads none (the pool inserts only its tiles), draws the same image as without, and the
// call leaves the scene's own frame alone (camera, and the automatic level's stillness).
TEST(RendererTest, PrefetchViewReadsTheNextViewsBricksBeforeItsFrame) {
    test::TempDir dir;
    const Dims3 d{64, 64, 64};
    hybon::BuildOptions o;
    o.brickSize = 16;
    buildStore(wavyVolume(d), d, dir.file("w.hybon"), o);
    // Orthographic views of a quarter of the volume's width: A sees the low-x bricks, B the
    // high-x ones.
    Scene a = orthoScene(dir.file("w.hybon"), d, 32, 20.0);
    a.transferFunction =
        tf({{-2.0, {0, 0, 1, 0}}, {0.0, {0, 1, 0, 0.05f}}, {2.0, {1, 0, 0, 0.2f}}});
    a.camera.center[0] = a.camera.eye[0] = 12.0;
    Camera b = a.camera;
    b.center[0] = b.eye[0] = 52.0;

    auto frameB = [&](Renderer& r, FrameStats& st) {
        const uint64_t before = r.cache().stats().insertions;
        EXPECT_TRUE(r.setCamera(b).ok());
        std::vector<float> img = renderFrame(r, &st);
        return std::make_pair(img, r.cache().stats().insertions - before);
    };
    // Without: B's frame reads its bricks.
    auto plain = makeRenderer();
    ASSERT_TRUE(plain->setScene(a).ok());
    renderFrame(*plain);
    FrameStats sp;
    const auto [imgPlain, insertedPlain] = frameB(*plain, sp);

    auto r = makeRenderer();
    ASSERT_TRUE(r->setScene(a).ok());
    renderFrame(*r);
    auto first = r->prefetchView(b);
    ASSERT_TRUE(first.ok()) << first.status().toString();
    EXPECT_EQ(first->level, 0u);
    EXPECT_GT(first->bricks, 0);
    EXPECT_GT(first->requested, 0);
    EXPECT_EQ(first->refused, 0);
    EXPECT_EQ(first->resident + first->requested, first->bricks);
    // The reads land in the pool on the loader's workers: wait until every brick is resident.
    Result<PrefetchStats> now = first;
    for (int i = 0; i < 2000 && now.ok() && now->resident < now->bricks; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
        now = r->prefetchView(b);
    }
    ASSERT_TRUE(now.ok());
    EXPECT_EQ(now->resident, now->bricks);
    EXPECT_EQ(now->requested, 0);
    // The scene's own camera is untouched: the next frame is A's, all tiles reused.
    FrameStats sa;
    renderFrame(*r, &sa);
    EXPECT_EQ(sa.camera.center, a.camera.center);
    EXPECT_EQ(sa.tilesRendered, 0);
    FrameStats sb;
    const auto [imgAhead, insertedAhead] = frameB(*r, sb);
    EXPECT_EQ(rmse(imgAhead, imgPlain), 0.0);
    EXPECT_EQ(sb.tilesRendered, sp.tilesRendered);
    // Only B's tiles went into the pool: its bricks were there.
    EXPECT_EQ(insertedPlain - insertedAhead, uint64_t(first->requested));

    // An automatic level still refines when its own camera stands still, prefetch between.
    Scene autoScene = a;
    autoScene.level.automatic = true;
    autoScene.level.budgetMs = 1e9;
    auto ra = makeRenderer();
    ASSERT_TRUE(ra->setScene(autoScene).ok());
    FrameStats s1, s2;
    renderFrame(*ra, &s1);
    EXPECT_EQ(s1.levelChoice, "budget");
    ASSERT_TRUE(ra->prefetchView(b).ok());
    renderFrame(*ra, &s2);
    EXPECT_EQ(s2.levelChoice, "refine");

    // A camera without an image plane is refused, as set_camera refuses it.
    Camera bad = b;
    bad.eye = bad.center;
    EXPECT_FALSE(r->prefetchView(bad).ok());
}

}  // namespace
}  // namespace vs::render
