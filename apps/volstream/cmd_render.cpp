// `volstream render SCENE.json -o OUT.png`: one frame of a scene (DESIGN §5) through OpenImageIO,
// with --stats (what ran, what it cost), --repeat (median frame time) and --progressive (coarse
// to fine levels, one image each).
#include <malloc.h>        // mallopt (glibc)
#include <sys/resource.h>  // getrusage

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include "volstream/core/byte_size.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/image_io.h"
#include "volstream/render/renderer.h"
#include "volstream/render/scene.h"
#if VOLSTREAM_MPI
#include "volstream/distributed/mpi.h"
#endif

namespace vs::cli {
namespace {

struct RenderArgs {
    std::string scene, out, exr, stats;
    std::string alpha = "premultiplied";
    int repeat = 1;
    bool progressive = false;
    bool cold = false;
    std::string steps;  // DTHT "T0:T1"
    std::string compare;
    std::string memoryBudget;  // overrides the scene's memory_budget
    std::string method;        // overrides the scene's method
};

/// "out.png" + level 2 -> "out_level2.png".
std::string levelPath(const std::string& out, uint32_t level) {
    const std::filesystem::path p(out);
    return (p.parent_path() /
            (p.stem().string() + "_level" + std::to_string(level) + p.extension().string()))
        .string();
}

}  // namespace

Result<std::pair<int64_t, int64_t>> parseStepRange(const std::string& text) {
    const size_t colon = text.find(':');
    try {
        size_t a = 0, b = 0;
        const int64_t t0 = std::stoll(text.substr(0, colon), &a);
        const int64_t t1 = colon == std::string::npos ? t0 : std::stoll(text.substr(colon + 1), &b);
        const bool whole = colon == std::string::npos
                               ? a == text.size()
                               : a == colon && b > 0 && b == text.size() - colon - 1;
        if (whole) return std::make_pair(t0, t1);
    } catch (...) {
    }
    return invalidArgument("--steps: expected T0:T1, got '" + text + "'");
}

std::string stepImagePath(const std::string& out, int64_t t) {
    const std::filesystem::path p(out);
    char name[32];
    std::snprintf(name, sizeof name, "_t%04lld", (long long)t);
    return (p.parent_path() / (p.stem().string() + name + p.extension().string())).string();
}

namespace {

Status runRender(const RenderArgs& a) {
    if (a.repeat < 1) return invalidArgument("--repeat must be at least 1");
    // One malloc arena for every thread, before the renderer starts its loader's: brick payloads
    // are allocated on the workers and freed on the drawing thread, and with an arena per thread
    // the freed ones were kept apart from where the next were allocated. Measured on the 8 GiB
    // store under a 256 MiB budget (docs/BENCHMARKS.md): peak RSS 737-801 MB -> 646-652 MB at
    // level 1, frame time within the run-to-run spread.
    mallopt(M_ARENA_MAX, 1);
#if VOLSTREAM_MPI
    if (dist::active()) {
        if (a.progressive || !a.compare.empty() || a.alpha != "premultiplied" || !a.method.empty())
            return unsupported(
                "under mpirun, render takes --exr, --stats, --repeat, --cold, --steps and "
                "--memory-budget only (not yet --progressive, --compare, --alpha or --method: the "
                "scene's \"method\" applies)");
        return runRenderMpi(
            {a.scene, a.out, a.exr, a.stats, a.memoryBudget, a.steps, a.repeat, a.cold});
    }
#endif
    if (a.alpha != "premultiplied" && a.alpha != "straight")
        return invalidArgument("--alpha: expected premultiplied or straight, got '" + a.alpha +
                               "'");
    VS_ASSIGN_OR_RETURN(render::Scene scene, render::loadScene(a.scene));
    if (!a.method.empty()) {
        if (a.method == "splat")
            scene.method = render::RenderMethod::kSplat;
        else if (a.method == "raymarch")
            scene.method = render::RenderMethod::kRaymarch;
        else if (a.method == "auto")
            scene.method = render::RenderMethod::kAuto;
        else
            return invalidArgument("--method: expected splat, raymarch or auto, got '" + a.method +
                                   "'");
    }
    if (!a.memoryBudget.empty()) {
        VS_ASSIGN_OR_RETURN(scene.memoryBudget, parseByteSize(a.memoryBudget, "--memory-budget"));
    }
    VS_ASSIGN_OR_RETURN(std::unique_ptr<render::Renderer> r, render::Renderer::create());
    VS_RETURN_IF_ERROR(r->setScene(scene));
    const int w = scene.image.width, h = scene.image.height;
    std::vector<float> img(size_t(w) * h * 4);

    if (a.progressive) {
        // Coarse to fine: each level's image, tiles of the coarser ones kept in the cache.
        const uint32_t finest = scene.level.automatic ? 0u : uint32_t(scene.level.level);
        const uint32_t coarsest = std::min(r->levels() - 1, finest + 3);
        for (uint32_t l = coarsest + 1; l-- > finest;) {
            render::LevelChoice lc;
            lc.level = int(l);
            VS_RETURN_IF_ERROR(r->setLevel(lc));
            VS_ASSIGN_OR_RETURN(render::FrameStats st, r->render(img.data()));
            const std::string path = levelPath(a.out, l);
            VS_RETURN_IF_ERROR(io::writeRgbaImage(path, w, h, img.data()));
            std::printf("level %u: %.1f ms, %lld bricks, %lld splats -> %s\n", l, st.frameMs,
                        (long long)st.bricksVisited, (long long)st.splats, path.c_str());
        }
        VS_RETURN_IF_ERROR(r->setLevel(scene.level));
    }

    if (!a.steps.empty()) {
        // DTHT playback: each step by a differential update of the active set; tiles of bricks
        // the step leaves alone are reused.
        if (scene.data.kind != render::SceneData::Kind::kDtht)
            return invalidArgument("--steps needs a DTHT scene (data: {\"dtht\": ...})");
        VS_ASSIGN_OR_RETURN(const auto range, parseStepRange(a.steps));
        const auto [t0, t1] = range;
        const int64_t dir = t1 >= t0 ? 1 : -1;
        for (int64_t t = t0;; t += dir) {
            VS_RETURN_IF_ERROR(r->setTime(t));
            VS_ASSIGN_OR_RETURN(render::FrameStats st, r->render(img.data()));
            const std::string path = stepImagePath(a.out, t);
            VS_RETURN_IF_ERROR(io::writeRgbaImage(path, w, h, img.data()));
            std::printf(
                "step %lld: update %.1f ms, frame %.1f ms, %lld tiles rendered, %lld "
                "reused -> %s\n",
                (long long)t, st.updateMs, st.frameMs, (long long)st.tilesRendered,
                (long long)st.tilesReused, path.c_str());
            if (t == t1) break;
        }
    }

    std::vector<double> times;
    render::FrameStats st;
    const bool straight = a.alpha == "straight";
    const auto mode =
        straight ? render::Renderer::Alpha::kStraight : render::Renderer::Alpha::kPremultiplied;
    for (int i = 0; i < a.repeat; ++i) {
        if (a.cold && i > 0) r->dropTiles();
        VS_ASSIGN_OR_RETURN(st, r->render(img.data(), mode));
        times.push_back(st.frameMs);
    }
    // The files take premultiplied pixels: one more (untimed, cached) frame in that form.
    if (straight) VS_RETURN_IF_ERROR(r->render(img.data()).status());
    if (times.size() > 1) st.frameMsEach = times;  // in order, before the median is taken
    std::sort(times.begin(), times.end());
    st.frameMs = times[times.size() / 2];
    VS_RETURN_IF_ERROR(io::writeRgbaImage(a.out, w, h, img.data()));
    std::string compared;
    if (!a.compare.empty()) {
        // RMSE of the straight-alpha 8-bit RGBA against a reference image (e.g. the level-0
        // render): what a coarser level or the mean mode costs in accuracy, in image terms.
        VS_ASSIGN_OR_RETURN(io::RgbaImage ref, io::readRgbaImage(a.compare));
        if (ref.width != w || ref.height != h)
            return invalidArgument(a.compare + ": " + std::to_string(ref.width) + "x" +
                                   std::to_string(ref.height) + ", not the scene's " +
                                   std::to_string(w) + "x" + std::to_string(h));
        VS_ASSIGN_OR_RETURN(io::RgbaImage mine, io::readRgbaImage(a.out));
        double sum = 0;
        for (size_t i = 0; i < ref.rgba.size(); ++i) {
            const double d = double(mine.rgba[i]) - double(ref.rgba[i]);
            sum += d * d;
        }
        const double rmse = std::sqrt(sum / double(ref.rgba.size()));
        char buf[96];
        std::snprintf(buf, sizeof buf, ", RMSE %.4f vs %s", rmse,
                      std::filesystem::path(a.compare).filename().c_str());
        compared = buf;
        st.rmseVsReference = rmse;
    }
    if (!a.exr.empty()) VS_RETURN_IF_ERROR(io::writeRgbaImage(a.exr, w, h, img.data()));
    // What out-of-core use is judged by: the budget plus the process' fixed overhead (Linux
    // reports ru_maxrss in KiB).
    if (rusage u{}; ::getrusage(RUSAGE_SELF, &u) == 0)
        st.processPeakRss = uint64_t(u.ru_maxrss) * 1024;
    if (!a.stats.empty()) VS_RETURN_IF_ERROR(io::writeTextFile(a.stats, st.toJson()));
    std::printf(
        "%s: %dx%d, level %u (%s), %.1f ms%s, %lld of %lld bricks drawn (%lld skipped by "
        "histogram code), %lld splats, %lld tiles reused%s\n",
        a.out.c_str(), w, h, st.level, st.distribution.c_str(), st.frameMs,
        a.repeat > 1 ? " median" : "", (long long)st.bricksVisited, (long long)st.bricksTotal,
        (long long)st.bricksSkipped, (long long)st.splats, (long long)st.tilesReused,
        compared.c_str());
    return Status::Ok();
}

}  // namespace

void addRenderCommand(CLI::App& app, Action& action) {
    auto a = std::make_shared<RenderArgs>();
    CLI::App* c = app.add_subcommand("render", "Render a scene (docs/SCENE.md) to an image");
    c->add_option("scene", a->scene, "Scene JSON file")->required();
    c->add_option("-o,--output", a->out, "Output image (.png, or any format OIIO writes)")
        ->required();
    c->add_option("--exr", a->exr, "Also write the premultiplied float image as OpenEXR");
    c->add_option("--stats", a->stats, "Write the frame's statistics as JSON");
    c->add_option("--compare", a->compare,
                  "Reference image: print (and put in the stats) the RGBA RMSE against it");
    c->add_option("--repeat", a->repeat, "Render N times; frame_ms is the median");
    c->add_option("--alpha", a->alpha,
                  "Alpha of the timed frames: premultiplied (default) or straight, as "
                  "Python's render() returns; the images written are the same");
    c->add_option("--memory-budget", a->memoryBudget,
                  "Everything the renderer keeps (bricks, tiles, caches, staging, a DTHT field) "
                  "stays within SIZE (e.g. 256M; default: the scene's memory_budget, else 1G)");
    c->add_option("--method", a->method,
                  "splat, raymarch or auto (default: the scene's method, else splat)");
    c->add_option("--steps", a->steps,
                  "DTHT scenes: play steps T0:T1 first (differential updates), one image each "
                  "(OUT_tNNNN.png)");
    c->add_flag("--cold", a->cold,
                "With --repeat: drop the image tiles before each frame, so every frame splats "
                "all bricks again (bricks stay cached)");
    c->add_flag("--progressive", a->progressive,
                "First write coarser levels (OUT_levelN.png), coarse to fine");
    c->callback([a, &action] { action = [a] { return runRender(*a); }; });
}

}  // namespace vs::cli
