// Scene JSON and transfer functions: every key and its defaults, every error path (types,
// ranges, unknown and duplicate keys, bad and truncated JSON, files), ParaView presets, and the
// transfer function's evaluate / sample / visibleRange / hash against exact expectations.
#include "volstream/render/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "support/test_support.h"
#include "volstream/render/transfer_function.h"

namespace vs::render {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
const char* kTf = R"("transfer_function": {"points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]]})";

/// A valid scene with `extra` top-level members added (each "key": value, comma separated).
std::string scene(const std::string& extra = "") {
    return std::string(R"({"data": "vol.hybon", )") + kTf + (extra.empty() ? "" : ", " + extra) +
           "}";
}

Result<Scene> parse(const std::string& json, const std::string& base = "/base") {
    return parseScene(json, base);
}

/// The parse fails with `code` and a message that contains `part`.
void expectError(const std::string& json, const std::string& part,
                 StatusCode code = StatusCode::kInvalidArgument) {
    auto s = parse(json);
    ASSERT_FALSE(s.ok()) << json;
    EXPECT_EQ(s.status().code(), code) << s.status().toString();
    EXPECT_NE(s.status().message().find(part), std::string::npos)
        << "message: " << s.status().message() << "\nwanted: " << part;
    EXPECT_EQ(s.status().message().rfind("scene: ", 0), 0u) << s.status().message();
}

TransferFunction tfOf(std::vector<TfPoint> pts) {
    auto tf = TransferFunction::fromPoints(std::move(pts));
    EXPECT_TRUE(tf.ok()) << tf.status().toString();
    return tf.ok() ? *tf : TransferFunction();
}

void expectRgba(const Rgba& got, const Rgba& want) {
    for (int k = 0; k < 4; ++k) EXPECT_EQ(got[k], want[k]) << "component " << k;
}

// --- Transfer functions ---------------------------------------------------------------------

TEST(TransferFunction, FromPointsSortsStably) {
    const TransferFunction tf = tfOf({{2.0, {0.2f, 0, 0, 1}},
                                      {1.0, {0.1f, 0, 0, 1}},
                                      {2.0, {0.3f, 0, 0, 1}},
                                      {-1.0, {0.0f, 0, 0, 0}}});
    ASSERT_EQ(tf.points().size(), 4u);
    EXPECT_EQ(tf.points()[0].value, -1.0);
    EXPECT_EQ(tf.points()[1].value, 1.0);
    EXPECT_EQ(tf.points()[2].rgba[0], 0.2f);  // equal values keep their given order
    EXPECT_EQ(tf.points()[3].rgba[0], 0.3f);
}

TEST(TransferFunction, FromPointsRejectsBadPoints) {
    const float nanf = std::numeric_limits<float>::quiet_NaN();
    EXPECT_FALSE(TransferFunction::fromPoints({}).ok());
    EXPECT_FALSE(TransferFunction::fromPoints({{std::nan(""), {0, 0, 0, 0}}}).ok());
    EXPECT_FALSE(TransferFunction::fromPoints({{kInf, {0, 0, 0, 0}}}).ok());
    EXPECT_FALSE(TransferFunction::fromPoints({{0, {1.5f, 0, 0, 0}}}).ok());
    EXPECT_FALSE(TransferFunction::fromPoints({{0, {0, -0.1f, 0, 0}}}).ok());
    EXPECT_FALSE(TransferFunction::fromPoints({{0, {0, 0, nanf, 0}}}).ok());
    auto bad = TransferFunction::fromPoints({{0, {0, 0, 0, 0}}, {1, {0, 0, 0, 2}}});
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(bad.status().message().find("point 1"), std::string::npos) << bad.status().message();
    EXPECT_TRUE(TransferFunction::fromPoints({{0, {0, 0, 0, 0}}, {1, {1, 1, 1, 1}}}).ok());
}

TEST(TransferFunction, EvaluateIsExactAtPointsLinearBetweenClampedOutside) {
    const TransferFunction tf = tfOf({{0.0, {0.0f, 0.5f, 1.0f, 0.0f}},
                                      {2.0, {1.0f, 0.25f, 0.0f, 0.5f}},
                                      {10.0, {0.5f, 0.5f, 0.5f, 1.0f}}});
    for (const TfPoint& p : tf.points()) expectRgba(tf.evaluate(p.value), p.rgba);
    expectRgba(tf.evaluate(1.0), {0.5f, 0.375f, 0.5f, 0.25f});  // midpoint = average
    expectRgba(tf.evaluate(6.0), {0.75f, 0.375f, 0.25f, 0.75f});
    expectRgba(tf.evaluate(0.5), {0.25f, 0.4375f, 0.75f, 0.125f});  // a quarter of the way
    expectRgba(tf.evaluate(-5.0), tf.points().front().rgba);
    expectRgba(tf.evaluate(-kInf), tf.points().front().rgba);
    expectRgba(tf.evaluate(11.0), tf.points().back().rgba);
    expectRgba(tf.evaluate(kInf), tf.points().back().rgba);
    expectRgba(tf.evaluate(std::nan("")), {0, 0, 0, 0});  // a missing sample shows nothing
    expectRgba(TransferFunction().evaluate(1.0), {0, 0, 0, 0});
}

TEST(TransferFunction, EvaluateRandomAgainstDoubleReference) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<TfPoint> pts;
    for (int i = 0; i < 20; ++i)
        pts.push_back(
            {u(rng) * 100.0 - 50.0, {float(u(rng)), float(u(rng)), float(u(rng)), float(u(rng))}});
    const TransferFunction tf = tfOf(pts);
    const auto& p = tf.points();
    for (int n = 0; n < 500; ++n) {
        const double x = u(rng) * 120.0 - 60.0;
        Rgba want = x <= p.front().value ? p.front().rgba : p.back().rgba;
        for (size_t i = 1; i < p.size(); ++i)
            if (x >= p[i - 1].value && x < p[i].value) {
                const double t = (x - p[i - 1].value) / (p[i].value - p[i - 1].value);
                for (int k = 0; k < 4; ++k)
                    want[k] = float(p[i - 1].rgba[k] + t * (p[i].rgba[k] - p[i - 1].rgba[k]));
            }
        const Rgba got = tf.evaluate(x);
        for (int k = 0; k < 4; ++k) EXPECT_NEAR(got[k], want[k], 1e-6) << "x=" << x;
    }
}

TEST(TransferFunction, StepIsRightContinuous) {
    // Two points at one value: below takes the first, at and above the second.
    const TransferFunction tf = tfOf(
        {{0.0, {0, 0, 0, 0}}, {1.0, {0, 0, 0, 0.5f}}, {1.0, {1, 1, 1, 1}}, {2.0, {1, 1, 1, 1}}});
    expectRgba(tf.evaluate(0.5), {0, 0, 0, 0.25f});
    expectRgba(tf.evaluate(1.0), {1, 1, 1, 1});
    expectRgba(tf.evaluate(1.5), {1, 1, 1, 1});
}

TEST(TransferFunction, HugeSpanStaysFinite) {
    const TransferFunction tf = tfOf({{-1e308, {0, 0, 0, 0}}, {1e308, {1, 1, 1, 1}}});
    const Rgba mid = tf.evaluate(0.0);
    for (float c : mid) EXPECT_FLOAT_EQ(c, 0.5f);
    expectRgba(tf.evaluate(1e308), {1, 1, 1, 1});
    const auto table = tf.sample(3, -1e308, 1e308);
    expectRgba(table[0], {0, 0, 0, 0});
    expectRgba(table[2], {1, 1, 1, 1});
}

TEST(TransferFunction, SampleHitsBothEndsExactly) {
    const TransferFunction tf = tfOf({{0.1, {0, 0, 0, 0}}, {0.7, {1, 0.5f, 0.25f, 1}}});
    const auto table = tf.sample(7, 0.1, 0.7);
    ASSERT_EQ(table.size(), 7u);
    expectRgba(table.front(), tf.points().front().rgba);
    expectRgba(table.back(), tf.points().back().rgba);
    for (int i = 0; i < 7; ++i)
        for (int k = 0; k < 4; ++k)
            EXPECT_NEAR(table[size_t(i)][k], tf.points().back().rgba[k] * i / 6.0, 1e-6);
    EXPECT_EQ(tf.sample(2, -1, 5).size(), 2u);
    EXPECT_EQ(tf.sample(1, 0.7, 5).size(), 1u);
    expectRgba(tf.sample(1, 0.7, 5)[0], tf.points().back().rgba);
    EXPECT_TRUE(tf.sample(0, 0, 1).empty());
    EXPECT_TRUE(tf.sample(-3, 0, 1).empty());
    // Beyond the points the table clamps like evaluate.
    const auto wide = tf.sample(5, -10, 10);
    expectRgba(wide[0], tf.points().front().rgba);
    expectRgba(wide[4], tf.points().back().rgba);
}

TEST(TransferFunction, VisibleRange) {
    using P = std::pair<double, double>;
    // Nowhere visible.
    EXPECT_EQ(tfOf({{0, {1, 1, 1, 0}}, {1, {1, 1, 1, 0}}}).visibleRange(), P(kInf, -kInf));
    // A ramp from 0 at 2 to 1 at 5: visible from 2 on, and clamping carries it to +inf.
    EXPECT_EQ(tfOf({{2, {0, 0, 0, 0}}, {5, {1, 1, 1, 1}}}).visibleRange(), P(2, kInf));
    // The other way round.
    EXPECT_EQ(tfOf({{2, {0, 0, 0, 1}}, {5, {1, 1, 1, 0}}}).visibleRange(), P(-kInf, 5));
    // A hat inside zero tails.
    EXPECT_EQ(tfOf({{0, {0, 0, 0, 0}},
                    {1, {0, 0, 0, 0}},
                    {2, {0, 0, 0, 0.5f}},
                    {3, {0, 0, 0, 0}},
                    {3.5, {0, 0, 0, 0.1f}},
                    {4, {0, 0, 0, 0}},
                    {9, {0, 0, 0, 0}}})
                  .visibleRange(),
              P(1, 4));
    // A single visible point is visible everywhere.
    EXPECT_EQ(tfOf({{3, {0, 0, 0, 0.2f}}}).visibleRange(), P(-kInf, kInf));
    // A step up at 4 (0 below, 1 at and above): lo is the step.
    EXPECT_EQ(tfOf({{0, {0, 0, 0, 0}}, {4, {0, 0, 0, 0}}, {4, {0, 0, 0, 1}}, {6, {0, 0, 0, 0}}})
                  .visibleRange(),
              P(4, 6));
    EXPECT_EQ(TransferFunction().visibleRange(), P(kInf, -kInf));
}

TEST(TransferFunction, HashFollowsThePoints) {
    const std::vector<TfPoint> base = {{0.0, {0.1f, 0.2f, 0.3f, 0.4f}},
                                       {1.0, {0.5f, 0.6f, 0.7f, 0.8f}}};
    const uint64_t h = tfOf(base).hash();
    EXPECT_EQ(tfOf(base).hash(), h);  // equal functions hash equal
    EXPECT_NE(TransferFunction().hash(), h);
    // Every field of every point counts.
    for (size_t i = 0; i < base.size(); ++i) {
        auto moved = base;
        moved[i].value += 0.25;
        EXPECT_NE(tfOf(moved).hash(), h) << "value of point " << i;
        for (int k = 0; k < 4; ++k) {
            auto changed = base;
            changed[i].rgba[k] = std::nextafter(changed[i].rgba[k], 1.0f);
            EXPECT_NE(tfOf(changed).hash(), h) << "point " << i << " component " << k;
        }
    }
    auto more = base;
    more.push_back(base.back());
    EXPECT_NE(tfOf(more).hash(), h);
    // -0 and +0 are one value.
    EXPECT_EQ(tfOf({{-0.0, {0, 0, 0, 1}}}).hash(), tfOf({{0.0, {-0.0f, 0, 0, 1}}}).hash());
    // The same list built another way.
    auto merged = TransferFunction::fromChannels({{0.0, 0.1, 0.2, 0.3}, {1.0, 0.5, 0.6, 0.7}},
                                                 {{0.0, 0.4}, {1.0, 0.8}});
    ASSERT_TRUE(merged.ok());
    EXPECT_EQ(merged->hash(),
              tfOf({{0.0, {0.1f, 0.2f, 0.3f, float(0.4)}}, {1.0, {0.5f, 0.6f, 0.7f, float(0.8)}}})
                  .hash());
}

/// Piecewise-linear value of one channel (value, component) list, clamped, right-continuous.
double channelAt(const std::vector<std::pair<double, double>>& pts, double x) {
    if (x < pts.front().first) return pts.front().second;
    double v = pts.back().second;
    for (size_t i = 1; i < pts.size(); ++i)
        if (x >= pts[i - 1].first && x < pts[i].first) {
            const double t = (x - pts[i - 1].first) / (pts[i].first - pts[i - 1].first);
            return pts[i - 1].second + t * (pts[i].second - pts[i - 1].second);
        }
    return v;
}

TEST(TransferFunction, FromChannelsRepresentsBothChannelsExactly) {
    const std::vector<std::array<double, 4>> rgb = {
        {0.0, 0.0, 0.0, 1.0}, {3.0, 1.0, 0.5, 0.0}, {10.0, 0.2, 1.0, 0.6}};
    const std::vector<std::array<double, 2>> alpha = {
        {-2.0, 0.0}, {1.0, 0.75}, {3.0, 0.25}, {8.0, 1.0}};
    auto tf = TransferFunction::fromChannels(rgb, alpha);
    ASSERT_TRUE(tf.ok()) << tf.status().toString();
    // The union of the x values, each once.
    std::vector<double> xs;
    for (const TfPoint& p : tf->points()) xs.push_back(p.value);
    EXPECT_EQ(xs, (std::vector<double>{-2, 0, 1, 3, 8, 10}));
    // Colour of an alpha-only x is interpolated on the colour points, and vice versa.
    expectRgba(tf->points()[2].rgba, {float(1.0 / 3.0), float(0.5 / 3.0), float(2.0 / 3.0), 0.75f});
    expectRgba(tf->points()[1].rgba, {0, 0, 1, float(0.75 * 2.0 / 3.0)});
    expectRgba(tf->points()[0].rgba, {0, 0, 1, 0});  // colour clamped left of its first point
    expectRgba(tf->points()[5].rgba, {0.2f, 1.0f, 0.6f, 1.0f});  // alpha clamped right
    // Everywhere, the merged function is each channel's own piecewise-linear function.
    std::vector<std::pair<double, double>> ch[4];
    for (const auto& p : rgb)
        for (int k = 0; k < 3; ++k) ch[k].push_back({p[0], p[k + 1]});
    for (const auto& p : alpha) ch[3].push_back({p[0], p[1]});
    for (double x = -4.0; x <= 12.0; x += 0.0625) {
        const Rgba got = tf->evaluate(x);
        for (int k = 0; k < 4; ++k) EXPECT_NEAR(got[k], channelAt(ch[k], x), 1e-6) << x << " " << k;
    }
}

TEST(TransferFunction, FromChannelsKeepsSteps) {
    // Colour jumps at 1; alpha is a ramp over [0, 2]: both must survive the merge.
    auto tf = TransferFunction::fromChannels(
        {{0, 0, 0, 0}, {1, 0, 0, 0}, {1, 1, 1, 1}, {2, 1, 1, 1}}, {{0, 0}, {2, 1}});
    ASSERT_TRUE(tf.ok());
    ASSERT_EQ(tf->points().size(), 4u);
    expectRgba(tf->evaluate(0.5), {0, 0, 0, 0.25f});
    expectRgba(tf->evaluate(1.5), {1, 1, 1, 0.75f});
    expectRgba(tf->evaluate(1.0), {1, 1, 1, 0.5f});
    const Rgba justBelow = tf->evaluate(std::nextafter(1.0, 0.0));
    EXPECT_EQ(justBelow[0], 0.0f);
    EXPECT_NEAR(justBelow[3], 0.5f, 1e-6);
    // Both channels stepping at one x.
    auto both = TransferFunction::fromChannels({{0, 0, 0, 0}, {1, 0, 0, 0}, {1, 1, 1, 1}},
                                               {{0, 0}, {1, 0.2}, {1, 0.9}});
    ASSERT_TRUE(both.ok());
    expectRgba(both->evaluate(0.5), {0, 0, 0, 0.1f});
    expectRgba(both->evaluate(1.0), {1, 1, 1, 0.9f});
}

TEST(TransferFunction, FromChannelsRejectsBadInput) {
    EXPECT_FALSE(TransferFunction::fromChannels({}, {{0, 1}}).ok());
    EXPECT_FALSE(TransferFunction::fromChannels({{0, 1, 1, 1}}, {}).ok());
    EXPECT_FALSE(TransferFunction::fromChannels({{0, 1.5, 1, 1}}, {{0, 1}}).ok());
    EXPECT_FALSE(TransferFunction::fromChannels({{0, 1, 1, 1}}, {{0, -1}}).ok());
    EXPECT_FALSE(TransferFunction::fromChannels({{std::nan(""), 1, 1, 1}}, {{0, 1}}).ok());
    EXPECT_FALSE(TransferFunction::fromChannels({{0, 1, 1, 1}}, {{kInf, 1}}).ok());
    // Unsorted channels are sorted first.
    auto tf = TransferFunction::fromChannels({{1, 1, 1, 1}, {0, 0, 0, 0}}, {{1, 1}, {0, 0}});
    ASSERT_TRUE(tf.ok());
    expectRgba(tf->evaluate(0.5), {0.5f, 0.5f, 0.5f, 0.5f});
}

// --- Scene: defaults and every key ----------------------------------------------------------

TEST(Scene, MinimalSceneTakesTheDefaults) {
    auto s = parse(scene());
    ASSERT_TRUE(s.ok()) << s.status().toString();
    EXPECT_EQ(s->data.kind, SceneData::Kind::kHybon);
    EXPECT_EQ(s->data.path, "/base/vol.hybon");
    EXPECT_TRUE(s->camera.autoFit);
    EXPECT_FALSE(s->camera.orthographic);
    EXPECT_EQ(s->camera.fovDegrees, 30.0);
    EXPECT_EQ(s->image.width, 512);
    EXPECT_EQ(s->image.height, 512);
    EXPECT_EQ(s->image.background, (std::array<float, 4>{0, 0, 0, 0}));
    ASSERT_EQ(s->transferFunction.points().size(), 2u);
    EXPECT_EQ(s->distribution, Distribution::kGaussian);
    EXPECT_EQ(s->opacityFloor, 0.0);
    EXPECT_FALSE(s->level.automatic);
    EXPECT_EQ(s->level.level, 0);
    EXPECT_TRUE(s->isosurfaces.empty());
    EXPECT_FALSE(s->shading.enabled);
}

TEST(Scene, CompleteScene) {
    const std::string json = R"({
      "data": {"dtht": "runs/plume.dtht", "time": 12, "range": [0.25, 0.75]},
      "camera": {"eye": [10, 20, 30], "center": [1, 2, 3], "up": [0, 0, 1], "fov": 45},
      "image": {"width": 800, "height": 600, "background": [0.1, 0.2, 0.3, 1]},
      "transfer_function": {"points": [[1, 1, 0, 0, 0.5], [0, 0, 0, 1, 0]]},
      "distribution": "mean",
      "level": {"auto": true, "budget_ms": 50},
      "isosurfaces": [{"value": 0.5, "color": [1, 0.5, 0, 0.25]}, {"value": 0.7}],
      "shading": {"enabled": true, "light": [1, -1, 0.5], "ambient": 0.1, "diffuse": 0.8,
                  "specular": 0.4, "shininess": 32}
    })";
    auto s = parse(json, "/scenes");
    ASSERT_TRUE(s.ok()) << s.status().toString();
    EXPECT_EQ(s->data.kind, SceneData::Kind::kDtht);
    EXPECT_EQ(s->data.path, "/scenes/runs/plume.dtht");
    EXPECT_EQ(s->data.time, 12);
    ASSERT_TRUE(s->data.range.has_value());
    EXPECT_EQ(*s->data.range, (std::array<double, 2>{0.25, 0.75}));
    EXPECT_FALSE(s->camera.autoFit);
    EXPECT_EQ(s->camera.eye, (std::array<double, 3>{10, 20, 30}));
    EXPECT_EQ(s->camera.center, (std::array<double, 3>{1, 2, 3}));
    EXPECT_EQ(s->camera.up, (std::array<double, 3>{0, 0, 1}));
    EXPECT_EQ(s->camera.fovDegrees, 45.0);
    EXPECT_FALSE(s->camera.orthographic);
    EXPECT_EQ(s->image.width, 800);
    EXPECT_EQ(s->image.height, 600);
    EXPECT_EQ(s->image.background, (std::array<float, 4>{0.1f, 0.2f, 0.3f, 1.0f}));
    ASSERT_EQ(s->transferFunction.points().size(), 2u);
    EXPECT_EQ(s->transferFunction.points()[0].value, 0.0);  // sorted
    EXPECT_EQ(s->transferFunction.points()[1].rgba, (Rgba{1, 0, 0, 0.5f}));
    EXPECT_EQ(s->distribution, Distribution::kMean);
    EXPECT_TRUE(s->level.automatic);
    EXPECT_EQ(s->level.budgetMs, 50.0);
    ASSERT_EQ(s->isosurfaces.size(), 2u);
    EXPECT_EQ(s->isosurfaces[0].value, 0.5);
    EXPECT_EQ(s->isosurfaces[0].color, (Rgba{1, 0.5f, 0, 0.25f}));
    EXPECT_EQ(s->isosurfaces[1].color, (Rgba{1, 1, 1, 0.5f}));  // default colour
    EXPECT_TRUE(s->shading.enabled);
    EXPECT_EQ(s->shading.lightDirection, (std::array<double, 3>{1, -1, 0.5}));
    EXPECT_EQ(s->shading.ambient, 0.1f);
    EXPECT_EQ(s->shading.diffuse, 0.8f);
    EXPECT_EQ(s->shading.specular, 0.4f);
    EXPECT_EQ(s->shading.shininess, 32.0f);
    EXPECT_STREQ(distributionName(s->distribution), "mean");
    EXPECT_STREQ(distributionName(Distribution::kGaussian), "gaussian");
}

TEST(Scene, ErrorMessageNamesWhatAndKey) {
    auto s = parseScene(scene(R"("camera": {"eye": [0, 0, 5], "center": [0, 0, 0], "fov": 180})"),
                        "/base", "my.json");
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(s.status().message(), "my.json: key 'camera.fov': must be a number in (0, 180)");
    auto d = parse(scene(R"("camera": {"eye": [0, 0, 5], "center": [0, 0, 0], "fov": 0})"));
    ASSERT_FALSE(d.ok());
    EXPECT_EQ(d.status().message(), "scene: key 'camera.fov': must be a number in (0, 180)");
}

TEST(Scene, DataPaths) {
    auto abs = parse(R"({"data": "/abs/v.hybon", )" + std::string(kTf) + "}");
    ASSERT_TRUE(abs.ok());
    EXPECT_EQ(abs->data.path, "/abs/v.hybon");
    auto rel = parseScene(scene(), "");  // no base: relative to the working directory
    ASSERT_TRUE(rel.ok());
    EXPECT_EQ(rel->data.path, "vol.hybon");
    auto sub = parse(R"({"data": "../d/v.hybon", )" + std::string(kTf) + "}", "/a/b");
    ASSERT_TRUE(sub.ok());
    EXPECT_EQ(sub->data.path, "/a/b/../d/v.hybon");
    auto dt = parse(R"({"data": {"dtht": "s.dtht"}, )" + std::string(kTf) + "}");
    ASSERT_TRUE(dt.ok());
    EXPECT_EQ(dt->data.kind, SceneData::Kind::kDtht);
    EXPECT_EQ(dt->data.time, 0);
    EXPECT_FALSE(dt->data.range.has_value());
    auto point = parse(R"({"data": {"dtht": "s.dtht", "range": [2, 2], "time": 3.0}, )" +
                       std::string(kTf) + "}");
    ASSERT_TRUE(point.ok()) << point.status().toString();
    EXPECT_EQ(point->data.time, 3);
}

TEST(Scene, DataErrors) {
    const std::string tf = std::string(", ") + kTf + "}";
    expectError(std::string("{") + kTf + "}", "key 'data': is required");
    expectError(R"({"data": 5)" + tf, "key 'data': must be a path");
    expectError(R"({"data": null)" + tf, "key 'data': must be a path");
    expectError(R"({"data": "")" + tf, "key 'data': must be a non-empty path");
    expectError(R"({"data": "a\u0000b.hybon")" + tf, "key 'data': must not contain a NUL");
    expectError(R"({"data": "x.dtht")" + tf, "key 'data': a .dtht store is named as");
    expectError(R"({"data": {"time": 1})" + tf, "key 'data.dtht': is required");
    expectError(R"({"data": {"dtht": 3})" + tf, "key 'data.dtht': must be a string");
    expectError(R"({"data": {"dtht": "s", "time": -1})" + tf,
                "key 'data.time': must be an integer >= 0");
    expectError(R"({"data": {"dtht": "s", "time": 1.5})" + tf,
                "key 'data.time': must be an integer");
    expectError(R"({"data": {"dtht": "s", "time": "1"})" + tf,
                "key 'data.time': must be an integer");
    expectError(R"({"data": {"dtht": "s", "time": 1e300})" + tf, "key 'data.time'");
    expectError(R"({"data": {"dtht": "s", "time": 18446744073709551615})" + tf, "key 'data.time'");
    expectError(R"({"data": {"dtht": "s", "range": [2, 1]})" + tf,
                "key 'data.range': must be [lo, hi] with lo <= hi");
    expectError(R"({"data": {"dtht": "s", "range": [1]})" + tf,
                "key 'data.range': must be [lo, hi]");
    expectError(R"({"data": {"dtht": "s", "range": [1, "2"]})" + tf,
                "key 'data.range[1]': must be a finite number");
    expectError(R"({"data": {"dtht": "s", "step": 1})" + tf, "key 'data.step': unknown key");
}

TEST(Scene, Cameras) {
    auto ortho =
        parse(scene(R"("camera": {"eye": [0, 0, 5], "center": [0, 0, 0], "ortho_height": 2.5})"));
    ASSERT_TRUE(ortho.ok()) << ortho.status().toString();
    EXPECT_TRUE(ortho->camera.orthographic);
    EXPECT_EQ(ortho->camera.orthoHeight, 2.5);
    EXPECT_EQ(ortho->camera.up, (std::array<double, 3>{0, 1, 0}));  // default up
    EXPECT_FALSE(ortho->camera.autoFit);
    // Nearly parallel is still fine; fov just inside its bounds too.
    EXPECT_TRUE(parse(scene(R"("camera": {"eye": [0, 0, 5], "center": [0, 0, 0], "up": [0, 0.01, 1],
                                         "fov": 179.9})"))
                    .ok());
    EXPECT_TRUE(
        parse(scene(R"("camera": {"eye": [1e300, 0, 0], "center": [0, 0, 0], "fov": 1e-3})")).ok());
}

TEST(Scene, CameraErrors) {
    const std::string ec = R"("eye": [0, 0, 5], "center": [0, 0, 0])";
    auto cam = [&](const std::string& body) { return scene(R"("camera": {)" + body + "}"); };
    expectError(scene(R"("camera": [0, 0, 5])"), "key 'camera': must be an object");
    expectError(cam(ec + R"(, "fov": -5)"), "key 'camera.fov': must be a number in (0, 180)");
    expectError(cam(ec + R"(, "fov": 180.5)"), "key 'camera.fov': must be a number in (0, 180)");
    expectError(cam(ec + R"(, "fov": "30")"), "key 'camera.fov': must be a number in (0, 180)");
    expectError(cam(ec + R"(, "ortho_height": 0)"),
                "key 'camera.ortho_height': must be a number > 0");
    expectError(cam(ec + R"(, "ortho_height": -1)"), "key 'camera.ortho_height'");
    expectError(cam(ec + R"(, "fov": 30, "ortho_height": 1)"),
                "key 'camera.ortho_height': give either");
    // Only a scene without "camera" is framed automatically (the fit has its own projection).
    expectError(cam(R"("eye": [0, 0, 5])"), "key 'camera.center': is required (leave out 'camera'");
    expectError(cam(R"("center": [0, 0, 5])"), "key 'camera.eye': is required");
    expectError(cam(R"("up": [0, 1, 0])"), "key 'camera.eye': is required");
    expectError(cam(R"("fov": 60)"), "key 'camera.eye': is required");
    expectError(cam(""), "key 'camera.eye': is required");
    expectError(cam(R"("eye": [1, 2, 3], "center": [1, 2, 3])"),
                "key 'camera.center': must differ from 'camera.eye'");
    expectError(cam(ec + R"(, "up": [0, 0, -2])"),
                "key 'camera.up': must not be parallel to the view direction");
    expectError(cam(ec + R"(, "up": [0, 0, 0])"), "key 'camera.up': must not be zero");
    expectError(cam(R"("eye": [0, 0], "center": [0, 0, 0])"),
                "key 'camera.eye': must be [x, y, z]");
    expectError(cam(R"("eye": [0, 0, 0, 0], "center": [0, 0, 0])"), "key 'camera.eye': must be");
    expectError(cam(R"("eye": [0, true, 0], "center": [0, 0, 0])"),
                "key 'camera.eye[1]': must be a finite number");
    expectError(cam(R"("eye": [0, 0, 1], "center": {"x": 0})"), "key 'camera.center': must be");
    expectError(cam(R"("eye": [-1e308, 0, 0], "center": [1e308, 0, 0])"),
                "key 'camera.center': is too far from 'camera.eye'");
    expectError(cam(ec + R"(, "fovy": 30)"), "key 'camera.fovy': unknown key; 'camera' takes eye");
}

TEST(Scene, Images) {
    auto s = parse(scene(R"("image": {"width": 1, "height": 16384})"));
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s->image.width, 1);
    EXPECT_EQ(s->image.height, 16384);
    auto f = parse(scene(R"("image": {"width": 640.0, "background": [1, 1, 1, 0]})"));
    ASSERT_TRUE(f.ok());
    EXPECT_EQ(f->image.width, 640);  // an integral float is an integer
    EXPECT_EQ(f->image.height, 512);
    EXPECT_EQ(f->image.background, (std::array<float, 4>{1, 1, 1, 0}));
    expectError(scene(R"("image": {"width": 0})"),
                "key 'image.width': must be an integer in [1, 16384]");
    expectError(scene(R"("image": {"width": 16385})"),
                "key 'image.width': must be an integer in [1, 16384]");
    expectError(scene(R"("image": {"height": -512})"), "key 'image.height': must be an integer in");
    expectError(scene(R"("image": {"height": 512.5})"), "key 'image.height': must be an integer");
    expectError(scene(R"("image": {"height": "512"})"), "key 'image.height': must be an integer");
    expectError(scene(R"("image": {"width": 4294967808})"), "key 'image.width'");  // 2^32 + 512
    expectError(scene(R"("image": {"background": [0, 0, 1.5, 1]})"),
                "key 'image.background[2]': must be a number in [0, 1]");
    expectError(scene(R"("image": {"background": [0, 0, -0.1, 1]})"), "key 'image.background[2]'");
    expectError(scene(R"("image": {"background": [0, 0, 0]})"),
                "key 'image.background': must be [r, g, b, a]");
    expectError(scene(R"("image": {"background": "black"})"), "key 'image.background'");
    expectError(scene(R"("image": [512, 512])"), "key 'image': must be an object");
    expectError(scene(R"("image": {"size": 5})"), "key 'image.size': unknown key");
}

TEST(Scene, TransferFunctionPointErrors) {
    auto tf = [](const std::string& body) {
        return std::string(R"({"data": "v.hybon", "transfer_function": )") + body + "}";
    };
    expectError(R"({"data": "v.hybon"})", "key 'transfer_function': is required");
    expectError(tf("[]"), "key 'transfer_function': must be an object");
    expectError(tf("{}"), "key 'transfer_function': needs 'points'");
    expectError(tf(R"({"points": []})"),
                "key 'transfer_function.points': must be a non-empty list");
    expectError(tf(R"({"points": {}})"),
                "key 'transfer_function.points': must be a non-empty list");
    expectError(tf(R"({"points": [[0, 1, 1, 1]]})"),
                "key 'transfer_function.points[0]': must be [value, r, g, b, a]");
    expectError(tf(R"({"points": [[0, 1, 1, 1, 1], 5]})"), "key 'transfer_function.points[1]'");
    expectError(tf(R"({"points": [[0, 1, 1, 1, 1], [1, 0, 2, 0, 0]]})"),
                "key 'transfer_function.points[1][2]': must be a number in [0, 1]");
    expectError(tf(R"({"points": [[null, 1, 1, 1, 1]]})"),
                "key 'transfer_function.points[0][0]': must be a finite number");
    expectError(tf(R"({"points": [[0, 1, 1, 1, 1]], "paraview": "p.json"})"),
                "key 'transfer_function.paraview': give either");
    expectError(tf(R"({"points": [[0, 1, 1, 1, 1]], "range": [0, 1]})"),
                "key 'transfer_function.range': applies to a ParaView preset");
    expectError(tf(R"({"points": [[0, 1, 1, 1, 1]], "name": "x"})"),
                "key 'transfer_function.name': applies to a ParaView preset");
    expectError(tf(R"({"points": [[0, 1, 1, 1, 1]], "colour": 1})"),
                "key 'transfer_function.colour': unknown key");
}

TEST(Scene, Distribution) {
    EXPECT_EQ(parse(scene(R"("distribution": "mean")"))->distribution, Distribution::kMean);
    EXPECT_EQ(parse(scene(R"("distribution": "gaussian")"))->distribution, Distribution::kGaussian);
    expectError(scene(R"("distribution": "histogram")"),
                "key 'distribution': must be \"mean\" or \"gaussian\"");
    expectError(scene(R"("distribution": "Mean")"), "key 'distribution'");
    expectError(scene(R"("distribution": 1)"), "key 'distribution'");
}

TEST(Scene, Method) {
    EXPECT_EQ(parse(scene(""))->method, RenderMethod::kSplat);  // the thesis' method by default
    EXPECT_EQ(parse(scene(R"("method": "splat")"))->method, RenderMethod::kSplat);
    EXPECT_EQ(parse(scene(R"("method": "raymarch")"))->method, RenderMethod::kRaymarch);
    EXPECT_EQ(parse(scene(R"("method": "auto")"))->method, RenderMethod::kAuto);
    EXPECT_STREQ(methodName(RenderMethod::kRaymarch), "raymarch");
    for (const char* bad : {"\"ray\"", "\"Splat\"", "1", "null"})
        expectError(scene(std::string(R"("method": )") + bad),
                    "key 'method': must be \"splat\", \"raymarch\" or \"auto\"");
}

TEST(Scene, OpacityFloor) {
    EXPECT_EQ(parse(scene(R"("opacity_floor": 0.004)"))->opacityFloor, 0.004);
    EXPECT_EQ(parse(scene(R"("opacity_floor": 0)"))->opacityFloor, 0.0);
    for (const char* bad : {"-0.001", "1", "1.5", "\"0.01\"", "null", "[0.01]"})
        expectError(scene(std::string(R"("opacity_floor": )") + bad),
                    "key 'opacity_floor': must be a number in [0, 1)");
}

TEST(Scene, Levels) {
    auto fixed = parse(scene(R"("level": 3)"));
    ASSERT_TRUE(fixed.ok());
    EXPECT_FALSE(fixed->level.automatic);
    EXPECT_EQ(fixed->level.level, 3);
    auto a = parse(scene(R"("level": "auto")"));
    ASSERT_TRUE(a.ok());
    EXPECT_TRUE(a->level.automatic);
    EXPECT_EQ(a->level.budgetMs, 100.0);
    auto o = parse(scene(R"("level": {"auto": true})"));
    ASSERT_TRUE(o.ok());
    EXPECT_TRUE(o->level.automatic);
    EXPECT_EQ(o->level.budgetMs, 100.0);
    auto b = parse(scene(R"("level": {"budget_ms": 12.5, "auto": true})"));
    ASSERT_TRUE(b.ok());
    EXPECT_EQ(b->level.budgetMs, 12.5);
    EXPECT_EQ(parse(scene(R"("level": 63)"))->level.level, 63);
    expectError(scene(R"("level": -1)"), "key 'level': must be an integer in [0, 63]");
    expectError(scene(R"("level": 64)"), "key 'level': must be an integer in [0, 63]");
    expectError(scene(R"("level": 1.5)"), "key 'level': must be an integer");
    expectError(scene(R"("level": "fast")"), "key 'level': must be a level");
    expectError(scene(R"("level": true)"), "key 'level': must be a level");
    expectError(scene(R"("level": {"auto": false})"), "key 'level.auto': must be true");
    expectError(scene(R"("level": {"auto": 1})"), "key 'level.auto': must be true or false");
    expectError(scene(R"("level": {"budget_ms": 5})"), "key 'level.auto': is required");
    expectError(scene(R"("level": {"auto": true, "budget_ms": 0})"),
                "key 'level.budget_ms': must be a number > 0");
    expectError(scene(R"("level": {"auto": true, "budget": 5})"),
                "key 'level.budget': unknown key");
}

TEST(Scene, Isosurfaces) {
    auto none = parse(scene(R"("isosurfaces": [])"));
    ASSERT_TRUE(none.ok());
    EXPECT_TRUE(none->isosurfaces.empty());
    auto s = parse(scene(R"("isosurfaces": [{"value": 2}, {"value": -1, "color": [0, 0, 1, 1]}])"));
    ASSERT_TRUE(s.ok());
    ASSERT_EQ(s->isosurfaces.size(), 2u);
    EXPECT_EQ(s->isosurfaces[0].value, 2.0);  // kept in the given order
    EXPECT_EQ(s->isosurfaces[1].color, (Rgba{0, 0, 1, 1}));
    expectError(scene(R"("isosurfaces": {"value": 1})"), "key 'isosurfaces': must be a list");
    expectError(scene(R"("isosurfaces": [1])"), "key 'isosurfaces[0]': must be an object");
    expectError(scene(R"("isosurfaces": [{"value": 1}, {"color": [1, 1, 1, 1]}])"),
                "key 'isosurfaces[1].value': is required");
    expectError(scene(R"("isosurfaces": [{"value": "1"}])"),
                "key 'isosurfaces[0].value': must be a finite number");
    expectError(scene(R"("isosurfaces": [{"value": 1, "color": [1, 1, 1, 2]}])"),
                "key 'isosurfaces[0].color[3]': must be a number in [0, 1]");
    expectError(scene(R"("isosurfaces": [{"value": 1}, {"value": 2}, {"value": 1.0}])"),
                "key 'isosurfaces[2].value': duplicates isosurfaces[0].value");
    expectError(scene(R"("isosurfaces": [{"value": 1, "opacity": 1}])"),
                "key 'isosurfaces[0].opacity': unknown key");
}

TEST(Scene, Shading) {
    EXPECT_TRUE(parse(scene(R"("shading": true)"))->shading.enabled);
    EXPECT_FALSE(parse(scene(R"("shading": false)"))->shading.enabled);
    auto o = parse(scene(R"("shading": {"ambient": 0.5})"));
    ASSERT_TRUE(o.ok());
    EXPECT_TRUE(o->shading.enabled);  // writing parameters turns lighting on
    EXPECT_EQ(o->shading.ambient, 0.5f);
    EXPECT_EQ(o->shading.diffuse, 0.7f);  // the rest keep their defaults
    EXPECT_EQ(o->shading.lightDirection, (std::array<double, 3>{-1, -1, -1}));
    auto off = parse(scene(R"("shading": {"enabled": false, "shininess": 1e4})"));
    ASSERT_TRUE(off.ok());
    EXPECT_FALSE(off->shading.enabled);
    EXPECT_EQ(off->shading.shininess, 1e4f);
    expectError(scene(R"("shading": "phong")"), "key 'shading': must be true, false, or");
    expectError(scene(R"("shading": {"enabled": "yes"})"),
                "key 'shading.enabled': must be true or false");
    expectError(scene(R"("shading": {"light": [0, 0, 0]})"),
                "key 'shading.light': must not be zero");
    expectError(scene(R"("shading": {"light": [0, 1]})"), "key 'shading.light': must be [x, y, z]");
    expectError(scene(R"("shading": {"ambient": 1.5})"),
                "key 'shading.ambient': must be a number in [0, 1]");
    expectError(scene(R"("shading": {"diffuse": -0.5})"), "key 'shading.diffuse'");
    expectError(scene(R"("shading": {"specular": null})"), "key 'shading.specular'");
    expectError(scene(R"("shading": {"shininess": 0})"),
                "key 'shading.shininess': must be a number in (0, 10000]");
    expectError(scene(R"("shading": {"shininess": 1e5})"), "key 'shading.shininess'");
    expectError(scene(R"("shading": {"lights": [1, 1, 1]})"), "key 'shading.lights': unknown key");
}

// --- Scene: keys and JSON -------------------------------------------------------------------

TEST(Scene, UnknownAndDuplicateKeys) {
    expectError(scene(R"("trasnfer": 1)"),
                "key 'trasnfer': unknown key; a scene takes data, camera");
    expectError(scene(R"("time": 1)"), "key 'time': unknown key");
    expectError(scene(R"("data": "other.hybon")"), "key 'data': duplicate key");
    expectError(scene(R"("camera": {"fov": 30, "fov": 40})"), "key 'camera.fov': duplicate key");
    expectError(scene(R"("isosurfaces": [{"value": 1}, {"value": 2, "value": 3}])"),
                "key 'isosurfaces[1].value': duplicate key");
    // The same key in two different objects is fine.
    EXPECT_TRUE(parse(scene(R"("isosurfaces": [{"value": 1}, {"value": 2}])")).ok());
    // Keys with control characters are shown escaped, on one line.
    auto s = parse(scene(R"("a\nb": 1)"));
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().message().find('\n'), std::string::npos);
    EXPECT_NE(s.status().message().find("a\\x0ab"), std::string::npos) << s.status().message();
}

TEST(Scene, BadJson) {
    expectError("", "invalid JSON at byte");
    expectError(scene().substr(0, 40), "invalid JSON at byte 41");   // truncated
    expectError(R"({"data": "v.hybon",})", "invalid JSON at byte");  // trailing comma
    expectError(scene() + " x", "invalid JSON at byte");             // trailing garbage
    expectError(R"({"data": NaN})", "invalid JSON at byte 10");
    expectError(R"({'data': 1})", "invalid JSON at byte 2");
    expectError("{\"data\": \"\xff\xfe\"}", "invalid JSON at byte");
    expectError("[1, 2]", "a scene must be a JSON object");
    expectError("null", "a scene must be a JSON object");
    expectError(std::string(200, '[') + std::string(200, ']'), "nested deeper than 32 levels");
    // Numbers past the double range are refused by the parser, with their position.
    expectError(scene(R"("camera": {"fov": 1e999})"), "number overflow");
    expectError(scene(R"("image": {"width": -1e999})"), "invalid JSON at byte");
    auto inf = parse(scene(R"("camera": {"eye": [1e999, 0, 0], "center": [0, 0, 0]})"));
    ASSERT_FALSE(inf.ok());
    EXPECT_NE(inf.status().message().find("1e999"), std::string::npos) << inf.status().message();
    // Every prefix of a valid scene fails cleanly (and none is accepted).
    const std::string full = scene(R"("level": {"auto": true})");
    for (size_t n = 0; n + 1 < full.size(); ++n) EXPECT_FALSE(parse(full.substr(0, n)).ok()) << n;
}

// --- Files ----------------------------------------------------------------------------------

TEST(SceneFile, LoadsAndResolvesAgainstItsFolder) {
    test::TempDir dir;
    const std::string path = dir.file("view.json");
    test::writeFile(path, scene(R"("image": {"width": 64, "height": 32})"));
    auto s = loadScene(path);
    ASSERT_TRUE(s.ok()) << s.status().toString();
    EXPECT_EQ(s->data.path, (dir.path() / "vol.hybon").string());
    EXPECT_EQ(s->image.width, 64);
    // Errors name the file.
    test::writeFile(path, scene(R"("image": {"width": 0})"));
    auto bad = loadScene(path);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.status().message().rfind(path + ": key 'image.width'", 0), 0u)
        << bad.status().message();
}

TEST(SceneFile, MissingDirectoryAndTooLarge) {
    test::TempDir dir;
    auto missing = loadScene(dir.file("nope.json"));
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
    EXPECT_NE(missing.status().message().find("nope.json"), std::string::npos);
    auto folder = loadScene(dir.path().string());
    ASSERT_FALSE(folder.ok());
    EXPECT_EQ(folder.status().code(), StatusCode::kInvalidArgument);
    // 16 MiB is the limit: a valid scene padded with whitespace just past it is refused unread.
    std::string big = scene();
    big.resize((size_t(16) << 20) + 1, ' ');
    test::writeFile(dir.file("big.json"), big);
    auto large = loadScene(dir.file("big.json"));
    ASSERT_FALSE(large.ok());
    EXPECT_EQ(large.status().code(), StatusCode::kResourceExhausted);
    EXPECT_NE(large.status().message().find("16 MiB"), std::string::npos);
    big.resize(size_t(16) << 20);
    test::writeFile(dir.file("big.json"), big);
    EXPECT_TRUE(loadScene(dir.file("big.json")).ok());
    test::writeFile(dir.file("empty.json"), "");
    auto empty = loadScene(dir.file("empty.json"));
    ASSERT_FALSE(empty.ok());
    EXPECT_NE(empty.status().message().find("invalid JSON at byte 1, line 1, column 1"),
              std::string::npos)
        << empty.status().message();
}

TEST(SceneFile, DocumentedExamplesParse) {
    // docs/SCENE.md's JSON blocks are scenes that must parse as documented.
    const auto doc = test::sourceDir() / "docs" / "SCENE.md";
    if (!std::filesystem::exists(doc)) GTEST_SKIP() << doc << " not found (run through ctest)";
    const std::string text = test::readFile(doc.string());
    std::vector<std::string> blocks;
    for (size_t at = text.find("```json\n"); at != std::string::npos;
         at = text.find("```json\n", at + 1)) {
        const size_t begin = at + 8, end = text.find("```", begin);
        ASSERT_NE(end, std::string::npos);
        blocks.push_back(text.substr(begin, end - begin));
    }
    ASSERT_EQ(blocks.size(), 2u);
    auto full = parseScene(blocks[0], "/scenes", "SCENE.md");
    ASSERT_TRUE(full.ok()) << full.status().toString();
    EXPECT_EQ(full->data.kind, SceneData::Kind::kDtht);
    EXPECT_EQ(full->isosurfaces.size(), 1u);
    EXPECT_TRUE(full->shading.enabled);
    EXPECT_TRUE(full->level.automatic);
    // The minimal one names a preset file that is not there: only that may fail.
    auto minimal = parseScene(blocks[1], "/nonexistent", "SCENE.md");
    ASSERT_FALSE(minimal.ok());
    EXPECT_EQ(minimal.status().code(), StatusCode::kNotFound) << minimal.status().toString();
}

// --- ParaView presets -----------------------------------------------------------------------

const char* kPresets = R"([
  {"Name": "Ramp", "ColorSpace": "RGB", "NanColor": [1, 0, 0], "Creator": "test",
   "RGBPoints": [0, 0, 0, 0,  10, 1, 0.5, 0.25]},
  {"Name": "Hat", "ColorSpace": "Diverging",
   "RGBPoints": [0, 0, 0, 1,  2, 1, 1, 1,  4, 1, 0, 0],
   "Points": [0, 0, 0.5, 0,  1, 0.5, 0.5, 0,  4, 0, 0.5, 0]},
  {"Name": "Soft", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.3, 0, 1, 1, 0.5, 0]},
  {"Name": "Wheel", "ColorSpace": "HSV", "RGBPoints": [0, 1, 0, 0, 1, 0, 0, 1]},
  {"Name": "Categories", "IndexedColors": [1, 0, 0, 0, 1, 0]},
  {"Name": "Odd", "RGBPoints": [0, 0, 0, 0, 1, 1, 1]},
  {"Name": "Bright", "RGBPoints": [0, 0, 0, 0, 1, 2, 1, 1]}
])";

TEST(ParaViewPreset, LoadsByNameOrFirst) {
    test::TempDir dir;
    const std::string path = dir.file("presets.json");
    test::writeFile(path, kPresets);
    auto first = loadParaViewPreset(path);
    ASSERT_TRUE(first.ok()) << first.status().toString();
    // No opacity points: alpha ramps from 0 at the first colour point to 1 at the last.
    ASSERT_EQ(first->points().size(), 2u);
    expectRgba(first->points()[0].rgba, {0, 0, 0, 0});
    expectRgba(first->points()[1].rgba, {1, 0.5f, 0.25f, 1});
    expectRgba(first->evaluate(5.0), {0.5f, 0.25f, 0.125f, 0.5f});
    auto hat = loadParaViewPreset(path, "Hat");
    ASSERT_TRUE(hat.ok()) << hat.status().toString();
    std::vector<double> xs;
    for (const TfPoint& p : hat->points()) xs.push_back(p.value);
    EXPECT_EQ(xs, (std::vector<double>{0, 1, 2, 4}));
    expectRgba(hat->evaluate(1.0), {0.5f, 0.5f, 1.0f, 0.5f});
    expectRgba(hat->evaluate(2.0), {1, 1, 1, float(0.5 * 2.0 / 3.0)});
    EXPECT_EQ(hat->visibleRange(), (std::pair<double, double>(0, 4)));
    // A single object is a file with one preset.
    test::writeFile(dir.file("one.json"), R"({"RGBPoints": [-1, 0, 1, 0, 1, 0, 1, 0]})");
    auto one = loadParaViewPreset(dir.file("one.json"));
    ASSERT_TRUE(one.ok()) << one.status().toString();
    EXPECT_EQ(one->points().front().value, -1.0);
}

TEST(ParaViewPreset, Errors) {
    test::TempDir dir;
    const std::string path = dir.file("presets.json");
    test::writeFile(path, kPresets);
    auto expectPresetError = [&](const std::string& name, const std::string& part,
                                 StatusCode code) {
        auto tf = loadParaViewPreset(path, name);
        ASSERT_FALSE(tf.ok()) << name;
        EXPECT_EQ(tf.status().code(), code) << tf.status().toString();
        EXPECT_NE(tf.status().message().find(part), std::string::npos) << tf.status().message();
        EXPECT_EQ(tf.status().message().rfind(path, 0), 0u) << tf.status().message();
    };
    expectPresetError("Soft", "opacity point 0: midpoint 0.3", StatusCode::kUnsupported);
    expectPresetError("Wheel", "\"ColorSpace\" \"HSV\" is not supported", StatusCode::kUnsupported);
    expectPresetError("Categories", "no \"RGBPoints\"", StatusCode::kInvalidArgument);
    expectPresetError("Odd", "groups of 4", StatusCode::kInvalidArgument);
    expectPresetError("Bright", "colour point 1: component 0 must be in [0, 1]",
                      StatusCode::kInvalidArgument);
    expectPresetError("Nope", "no preset named 'Nope' (the file has 'Ramp', 'Hat'",
                      StatusCode::kNotFound);
    auto missing = loadParaViewPreset(dir.file("none.json"));
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
    const auto bad = [&](const std::string& text, const std::string& part) {
        test::writeFile(dir.file("bad.json"), text);
        auto tf = loadParaViewPreset(dir.file("bad.json"));
        ASSERT_FALSE(tf.ok()) << text;
        EXPECT_NE(tf.status().message().find(part), std::string::npos) << tf.status().message();
    };
    bad("[]", "no presets");
    bad("5", "an object or a list");
    bad("[5]", "preset 0 is not an object");
    bad(R"([{"Name": 3, "RGBPoints": [0, 0, 0, 0]}])", "\"Name\" must be a string");
    bad(R"({"RGBPoints": [0, 0, "0", 0]})", "\"RGBPoints\"[2] must be a number");
    bad(R"({"RGBPoints": []})", "non-empty");
    bad(R"({"RGBPoints": [0, 0, 0, 0], "Points": [0, 1, 0.5]})", "\"Points\" must be");
    bad(R"({"RGBPoints": [0, 0, 0, 0], "Points": [0, 2, 0.5, 0]})", "opacity point 0");
    bad(R"({"RGBPoints": [0, 0, 0, 0], "ColorSpace": 3})", "\"ColorSpace\" 3 is not supported");
    bad(R"({"RGBPoints": [0, 0, 0, 0], "RGBPoints": [1, 0, 0, 0]})", "duplicate key");
    bad(R"({"RGBPoints": [0, 0, 0, 1e999]})", "number overflow");
    bad(R"({"RGBPoints": [0, 0, 0, 0)", "invalid JSON at byte");
}

TEST(ParaViewPreset, FromScene) {
    test::TempDir dir;
    test::writeFile(dir.file("presets.json"), kPresets);
    const auto withTf = [](const std::string& tf) {
        return std::string(R"({"data": "v.hybon", "transfer_function": )") + tf + "}";
    };
    auto s =
        parseScene(withTf(R"({"paraview": "presets.json", "name": "Hat"})"), dir.path().string());
    ASSERT_TRUE(s.ok()) << s.status().toString();
    EXPECT_EQ(s->transferFunction.points().size(), 4u);
    // "range" moves the first x to lo and the last to hi, linearly.
    auto r =
        parseScene(withTf(R"({"paraview": "presets.json", "name": "Hat", "range": [100, 300]})"),
                   dir.path().string());
    ASSERT_TRUE(r.ok()) << r.status().toString();
    std::vector<double> xs;
    for (const TfPoint& p : r->transferFunction.points()) xs.push_back(p.value);
    EXPECT_EQ(xs, (std::vector<double>{100, 150, 200, 300}));
    for (size_t i = 0; i < 4; ++i)
        expectRgba(r->transferFunction.points()[i].rgba, s->transferFunction.points()[i].rgba);
    auto abs =
        parseScene(withTf(R"({"paraview": ")" + dir.file("presets.json") + R"("})"), "/else");
    ASSERT_TRUE(abs.ok()) << abs.status().toString();
    // Errors carry the key and the preset's own message (and its code).
    auto missing = parseScene(withTf(R"({"paraview": "gone.json"})"), dir.path().string());
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
    EXPECT_EQ(missing.status().message().rfind("scene: key 'transfer_function.paraview': ", 0), 0u)
        << missing.status().message();
    auto wheel =
        parseScene(withTf(R"({"paraview": "presets.json", "name": "Wheel"})"), dir.path().string());
    ASSERT_FALSE(wheel.ok());
    EXPECT_EQ(wheel.status().code(), StatusCode::kUnsupported);
    const std::string base = dir.path().string();
    auto err = [&](const std::string& tf, const std::string& part) {
        auto e = parseScene(withTf(tf), base);
        ASSERT_FALSE(e.ok()) << tf;
        EXPECT_NE(e.status().message().find(part), std::string::npos) << e.status().message();
    };
    err(R"({"paraview": "presets.json", "range": [3, 3]})",
        "key 'transfer_function.range': must be [lo, hi] with lo < hi");
    err(R"({"paraview": "presets.json", "range": [0]})", "key 'transfer_function.range'");
    err(R"({"paraview": "presets.json", "name": 5})",
        "key 'transfer_function.name': must be a string");
    err(R"({"paraview": 5})", "key 'transfer_function.paraview': must be a string");
    err(R"({"paraview": ""})", "key 'transfer_function.paraview': must be a non-empty path");
    err(R"({"paraview": "."})", "key 'transfer_function.paraview'");
}

TEST(ParaViewPreset, RangeRescalesASinglePointPreset) {
    test::TempDir dir;
    test::writeFile(dir.file("p.json"), R"({"RGBPoints": [5, 1, 0, 0], "Points": [5, 1, 0.5, 0]})");
    auto s = parseScene(R"({"data": "v.hybon", "transfer_function": {"paraview": "p.json",
                           "range": [-1, 1]}})",
                        dir.path().string());
    ASSERT_TRUE(s.ok()) << s.status().toString();
    ASSERT_EQ(s->transferFunction.points().size(), 1u);
    EXPECT_EQ(s->transferFunction.points()[0].value, -1.0);
}

}  // namespace
}  // namespace vs::render
