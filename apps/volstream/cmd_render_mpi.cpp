// `mpirun -n N volstream render SCENE.json -o OUT.png [--steps T0:T1]` (issue 19): each rank opens
// the store (HYBON or DTHT) and draws only its slab of the level's bricks into a premultiplied
// RGBA image over a transparent background; IceT blends the images in view order; rank 0 lays
// the scene's background under them once (as the single-process compositor does) and writes the
// image and the stats. With --steps (DTHT), every rank steps its active set through the steps
// and rank 0 writes a frame per step first. Each rank holds only its region's DTHT field (its
// slab and the brick layer its tiles' overlap reads; the sets are still read whole).
#if VOLSTREAM_MPI
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include "volstream/core/byte_size.h"
#include "volstream/distributed/mpi.h"
#include "volstream/distributed/render.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/image_io.h"
#include "volstream/render/renderer.h"
#include "volstream/render/scene.h"

namespace vs::cli {
namespace {

/// The file's first `limit` bytes and its size: what two ranks must see alike.
Result<std::string> fileHead(const std::string& path, size_t limit) {
    std::ifstream f(path, std::ios::binary);
    if (!f) return notFound(path + ": cannot open");
    std::string head(limit, '\0');
    f.read(head.data(), std::streamsize(limit));
    head.resize(size_t(f.gcount()));
    f.clear();
    f.seekg(0, std::ios::end);
    return head + "|" + std::to_string(int64_t(f.tellg()));
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
}

struct Local {
    render::Scene scene;
    std::unique_ptr<render::Renderer> renderer;
    uint64_t sceneHash = 0, storeHash = 0;
};

/// This rank's scene, store and renderer, before anything is collective.
Result<Local> openLocal(const MpiRenderArgs& a) {
    Local l;
    VS_ASSIGN_OR_RETURN(std::string text, fileHead(a.scene, size_t(1) << 24));
    l.sceneHash = dist::hashBytes(text);
    VS_ASSIGN_OR_RETURN(l.scene, render::loadScene(a.scene));
    if (!a.steps.empty() && l.scene.data.kind != render::SceneData::Kind::kDtht)
        return invalidArgument("--steps needs a DTHT scene (data: {\"dtht\": ...})");
    if (l.scene.level.automatic)
        return unsupported(a.scene +
                           ": a distributed render needs a fixed level (every rank must draw "
                           "the same one)");
    if (!a.memoryBudget.empty()) {
        VS_ASSIGN_OR_RETURN(l.scene.memoryBudget, parseByteSize(a.memoryBudget, "--memory-budget"));
    }
    VS_ASSIGN_OR_RETURN(std::string head, fileHead(l.scene.data.path, size_t(1) << 16));
    l.storeHash = dist::hashBytes(head);
    VS_ASSIGN_OR_RETURN(l.renderer, render::Renderer::create());
    VS_RETURN_IF_ERROR(l.renderer->setScene(l.scene));
    return Result<Local>(std::move(l));
}

}  // namespace

Status runRenderMpi(const MpiRenderArgs& a) {
    const int rank = dist::rank(), nRanks = dist::size();
    if (a.repeat < 1) return invalidArgument("--repeat must be at least 1");
    Local l;
    {
        Result<Local> opened = openLocal(a);
        VS_RETURN_IF_ERROR(dist::agree(opened.status()));
        l = std::move(*opened);
    }
    VS_RETURN_IF_ERROR(dist::sameEverywhere(l.sceneHash, "scene file"));
    VS_RETURN_IF_ERROR(dist::sameEverywhere(l.storeHash, "store (its header or size)"));
    render::Renderer& r = *l.renderer;
    Result<std::unique_ptr<dist::DistributedRender>> attached =
        dist::DistributedRender::attach(dist::Comm::world(), r);
    VS_RETURN_IF_ERROR(attached.status());
    dist::DistributedRender& d = **attached;

    const int w = l.scene.image.width, h = l.scene.image.height;
    std::vector<float> blended(size_t(w) * h * 4);
    std::vector<double> frameMs;
    dist::DistributedFrameStats last;
    auto frame = [&]() -> Status {
        VS_ASSIGN_OR_RETURN(last,
                            d.render(blended.data(), render::Renderer::Alpha::kPremultiplied));
        frameMs.push_back(last.stats.frameMs);
        return Status::Ok();
    };
    if (!a.steps.empty()) {
        // DTHT playback, as in one process: each rank steps its active set to t (the tiles of
        // its bricks that t leaves alone are reused), then the frame is blended and written.
        VS_ASSIGN_OR_RETURN(const auto range, parseStepRange(a.steps));
        const auto [first, lastStep] = range;
        const int64_t dir = lastStep >= first ? 1 : -1;
        for (int64_t t = first;; t += dir) {
            VS_RETURN_IF_ERROR(dist::agree(r.setTime(t)));
            VS_RETURN_IF_ERROR(frame());
            Status written = Status::Ok();
            if (rank == 0) {
                const std::string path = stepImagePath(a.out, t);
                written = io::writeRgbaImage(path, w, h, blended.data());
                if (written.ok())
                    std::printf("step %lld: update %.1f ms (rank 0), frame %.1f ms -> %s\n",
                                (long long)t, last.stats.updateMs, frameMs.back(), path.c_str());
            }
            VS_RETURN_IF_ERROR(dist::agree(written));
            if (t == lastStep) break;
        }
        frameMs.clear();
    }
    std::vector<double> renderMs, compositeMs;
    for (int i = 0; i < a.repeat; ++i) {
        if (a.cold && i > 0) d.dropTiles();
        VS_RETURN_IF_ERROR(frame());
        renderMs.push_back(last.rankRenderMs[size_t(rank)]);
        compositeMs.push_back(last.compositeMs);
    }
    // Per-rank numbers: medians over the repeats.
    last.rankRenderMs = dist::allGather(median(renderMs));
    last.rankCompositeMs = dist::allGather(median(compositeMs));
    Status written = Status::Ok();
    if (rank == 0) {
        render::FrameStats& st = last.stats;
        if (frameMs.size() > 1) st.frameMsEach = frameMs;
        st.frameMs = median(frameMs);
        written = io::writeRgbaImage(a.out, w, h, blended.data());
        if (written.ok() && !a.exr.empty())
            written = io::writeRgbaImage(a.exr, w, h, blended.data());
        if (written.ok() && !a.stats.empty())
            written = io::writeTextFile(a.stats, last.toJson() + "\n");
        if (written.ok())
            std::printf(
                "%s: %dx%d, level %u (%s), %.1f ms%s on %d ranks (render %.1f ms max, "
                "composite %.1f ms max, %s), %lld of %lld bricks drawn, %lld splats\n",
                a.out.c_str(), w, h, st.level, st.distribution.c_str(), st.frameMs,
                a.repeat > 1 ? " median" : "", nRanks,
                *std::max_element(last.rankRenderMs.begin(), last.rankRenderMs.end()),
                *std::max_element(last.rankCompositeMs.begin(), last.rankCompositeMs.end()),
                last.composite.c_str(), (long long)st.bricksVisited, (long long)st.bricksTotal,
                (long long)st.splats);
    }
    return dist::agree(written);
}

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
