// `volstream bench`'s rendered-level knob: frame time against the image's distance from level 0.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>

#include "bench_common.h"
#include "volstream/render/renderer.h"

namespace vs::cli::bench {

namespace {

namespace fs = std::filesystem;

/// A smooth ramp over the range (what the demo's renders use).
render::TransferFunction smoothTransferFunction(double lo, double hi) {
    const double r = hi - lo;
    return *render::TransferFunction::fromPoints({{lo, {0.1f, 0.2f, 1.0f, 0.0f}},
                                                  {lo + 0.3 * r, {0.2f, 0.8f, 0.5f, 0.02f}},
                                                  {lo + 0.6 * r, {1.0f, 0.8f, 0.2f, 0.08f}},
                                                  {hi, {1.0f, 0.3f, 0.1f, 0.3f}}});
}

}  // namespace

/// Frames of the base store per level and mode: frame time against the image's RMSE from the
/// level-0 image (straight-alpha RGBA in [0, 1], as `render --compare` measures it).
Status renderKnob(Bench& bench, ClContext& ctx, const VolumeData& vol, const std::string& storePath,
                  uint32_t levels) {
    const int size = bench.args().quick ? 128 : 256;
    render::Scene scene;
    scene.data.kind = render::SceneData::Kind::kHybon;
    scene.data.path = fs::absolute(storePath).string();
    scene.camera.autoFit = true;
    scene.image.width = scene.image.height = size;
    scene.image.background = {0.02f, 0.02f, 0.05f, 1.0f};
    scene.transferFunction = smoothTransferFunction(vol.lo, vol.hi);
    VS_ASSIGN_OR_RETURN(std::unique_ptr<render::Renderer> r, render::Renderer::create(ctx));
    const uint32_t maxLevel = std::min<uint32_t>(3, levels - 1);
    std::vector<uint8_t> ref(size_t(size) * size * 4), img(ref.size());
    Knob k{"render_level",
           "Rendered level x mode: image RMSE against level 0 (" + std::to_string(size) + "^2, " +
               vol.name + ")",
           {},
           {level(), costMs("frame")}};
    for (uint32_t l = 0; l <= maxLevel; ++l)
        for (render::Distribution d :
             {render::Distribution::kMean, render::Distribution::kGaussian}) {
            scene.level.level = int(l);
            scene.distribution = d;
            VS_RETURN_IF_ERROR(r->setScene(scene));
            // Median of three cold frames (tiles dropped): every brick splatted each time.
            std::vector<double> ms;
            render::FrameStats st;
            for (int i = 0; i < 3; ++i) {
                r->dropTiles();
                VS_ASSIGN_OR_RETURN(st, r->renderRgba8(img.data()));
                ms.push_back(st.frameMs);
            }
            std::sort(ms.begin(), ms.end());
            if (l == 0 && d == render::Distribution::kMean) ref = img;
            double sum = 0;
            for (size_t i = 0; i < img.size(); ++i) {
                const double e = (double(img[i]) - double(ref[i])) / 255.0;
                sum += e * e;
            }
            Row row;
            row.knob = k.name;
            row.value = std::to_string(l);
            row.level = int(l);
            row.mode = render::distributionName(d);
            row.errorMetric = "image_rmse_vs_level0";
            row.error = std::sqrt(sum / double(img.size()));
            row.costMetric = "frame";
            row.costMs = ms[1];
            row.costBytes = double(st.tileBytes);
            k.rows.push_back(row);
        }
    return bench.finishKnob(std::move(k));
}

}  // namespace vs::cli::bench
