// `mpirun -n N volstream render SCENE.json -o OUT.png [--steps T0:T1]` (issue 19): each rank opens
// the store (HYBON or DTHT) and draws only its slab of the level's bricks into a premultiplied
// RGBA image over a transparent background; IceT blends the images in view order; rank 0 lays
// the scene's background under them once (as the single-process compositor does) and writes the
// image and the stats. With --steps (DTHT), every rank steps its active set through the steps
// and rank 0 writes a frame per step first. Each rank still holds the whole DTHT field: only
// the drawing is split.
#if VOLSTREAM_MPI
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include "volstream/core/byte_size.h"
#include "volstream/distributed/mpi.h"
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
    // The ranks' images blend over nothing; the background goes under the result once.
    render::Scene drawn = l.scene;
    drawn.image.background = {0, 0, 0, 0};
    VS_RETURN_IF_ERROR(l.renderer->setScene(drawn));
    return Result<Local>(std::move(l));
}

/// Every rank's hashes against rank 0's: the first rank that differs, named.
Status sameEverywhere(uint64_t value, const char* what) {
    const std::vector<uint64_t> all = dist::allGather(value);
    for (size_t r = 1; r < all.size(); ++r)
        if (all[r] != all[0])
            return invalidArgument("rank " + std::to_string(r) + " has another " + what +
                                   " than rank 0: refusing to render");
    return Status::Ok();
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
    VS_RETURN_IF_ERROR(sameEverywhere(l.sceneHash, "scene file"));
    VS_RETURN_IF_ERROR(sameEverywhere(l.storeHash, "store (its header or size)"));
    render::Renderer& r = *l.renderer;

    // Slabs of whole brick layers along the axis with the most layers: convex regions, ordered
    // along that axis for any view.
    const uint32_t level = std::min<uint32_t>(uint32_t(l.scene.level.level), r.levels() - 1);
    Result<Dims3> grid = r.brickGrid(level);
    VS_RETURN_IF_ERROR(dist::agree(grid.status()));
    const std::array<int64_t, 3> g{grid->x, grid->y, grid->z};
    const int axis = g[0] >= g[1] && g[0] >= g[2] ? 0 : (g[1] >= g[2] ? 1 : 2);
    std::vector<render::BrickRegion> slabs(static_cast<size_t>(nRanks));
    for (int k = 0; k < nRanks; ++k) {
        render::BrickRegion& s = slabs[size_t(k)];
        s.hi = g;
        s.lo[size_t(axis)] = g[size_t(axis)] * k / nRanks;
        s.hi[size_t(axis)] = g[size_t(axis)] * (k + 1) / nRanks;
    }
    r.setBrickRegion(slabs[size_t(rank)]);

    const int w = l.scene.image.width, h = l.scene.image.height;
    std::vector<float> mine(size_t(w) * h * 4), blended;
    std::vector<double> frameMs, renderMs, compositeMs;
    render::FrameStats st;
    dist::CompositeStats cs;
    // One frame on every rank, blended on rank 0 into `blended`.
    auto frame = [&]() -> Status {
        (void)dist::agree(Status::Ok());  // a barrier: every rank starts the frame together
        const auto t0 = std::chrono::steady_clock::now();
        Result<render::FrameStats> drawn = r.render(mine.data());
        VS_RETURN_IF_ERROR(dist::agree(drawn.status()));
        st = std::move(*drawn);
        renderMs.push_back(st.frameMs);
        Result<std::vector<size_t>> order = r.slabsFrontToBack(slabs, axis);
        VS_RETURN_IF_ERROR(dist::agree(order.status()));
        std::vector<int> ranks(order->begin(), order->end());
        VS_RETURN_IF_ERROR(
            dist::agree(dist::compositeBlend(mine.data(), w, h, ranks, blended, cs)));
        compositeMs.push_back(cs.ms);
        frameMs.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count());
        return Status::Ok();
    };
    const auto bg = l.scene.image.background;
    auto underBackground = [&] {
        // Under the blended image, once: out = C + (1 - A) * background (premultiplied).
        const float bgp[4] = {bg[0] * bg[3], bg[1] * bg[3], bg[2] * bg[3], bg[3]};
        for (size_t p = 0; p < size_t(w) * h; ++p) {
            float* px = blended.data() + 4 * p;
            const float t = 1.0f - px[3];
            for (int c = 0; c < 4; ++c) px[c] += t * bgp[c];
        }
    };
    if (!a.steps.empty()) {
        // DTHT playback, as in one process: each rank steps its active set to t (the tiles of
        // its bricks that t leaves alone are reused), then the frame is blended and written.
        VS_ASSIGN_OR_RETURN(const auto range, parseStepRange(a.steps));
        const auto [first, last] = range;
        const int64_t dir = last >= first ? 1 : -1;
        for (int64_t t = first;; t += dir) {
            VS_RETURN_IF_ERROR(dist::agree(r.setTime(t)));
            VS_RETURN_IF_ERROR(frame());
            Status written = Status::Ok();
            if (rank == 0) {
                underBackground();
                const std::string path = stepImagePath(a.out, t);
                written = io::writeRgbaImage(path, w, h, blended.data());
                if (written.ok())
                    std::printf("step %lld: update %.1f ms (rank 0), frame %.1f ms -> %s\n",
                                (long long)t, st.updateMs, frameMs.back(), path.c_str());
            }
            VS_RETURN_IF_ERROR(dist::agree(written));
            if (t == last) break;
        }
        frameMs.clear();
        renderMs.clear();
        compositeMs.clear();
    }
    for (int i = 0; i < a.repeat; ++i) {
        if (a.cold && i > 0) r.dropTiles();
        VS_RETURN_IF_ERROR(frame());
    }

    // Per-rank numbers (medians over the repeats) and the totals of what the ranks drew (the
    // stats' other fields, pass times included, are rank 0's).
    const std::vector<double> rankRender = dist::allGather(median(renderMs));
    const std::vector<double> rankComposite = dist::allGather(median(compositeMs));
    const std::vector<uint64_t> rankBricks = dist::allGather(uint64_t(st.bricksVisited));
    const std::vector<uint64_t> rankSplats = dist::allGather(uint64_t(st.splats));
    const std::vector<uint64_t> rankBytes = dist::allGather(st.bytesRead);
    const std::vector<uint64_t> rankTiles = dist::allGather(uint64_t(st.tilesRendered));
    const std::vector<uint64_t> rankReused = dist::allGather(uint64_t(st.tilesReused));
    Status written = Status::Ok();
    if (rank == 0) {
        underBackground();
        if (frameMs.size() > 1) st.frameMsEach = frameMs;
        st.frameMs = median(frameMs);
        st.bricksVisited = st.splats = st.tilesRendered = st.tilesReused = 0;
        st.bytesRead = 0;
        for (int k = 0; k < nRanks; ++k) {
            st.bricksVisited += int64_t(rankBricks[size_t(k)]);
            st.splats += int64_t(rankSplats[size_t(k)]);
            st.bytesRead += rankBytes[size_t(k)];
            st.tilesRendered += int64_t(rankTiles[size_t(k)]);
            st.tilesReused += int64_t(rankReused[size_t(k)]);
        }
        written = io::writeRgbaImage(a.out, w, h, blended.data());
        if (written.ok() && !a.exr.empty())
            written = io::writeRgbaImage(a.exr, w, h, blended.data());
        if (written.ok() && !a.stats.empty()) {
            nlohmann::ordered_json j = nlohmann::ordered_json::parse(st.toJson());
            nlohmann::ordered_json m;
            m["ranks"] = nRanks;
            m["split_axis"] = std::string(1, "xyz"[axis]);
            m["composite"] = cs.strategy;
            m["rank_render_ms"] = rankRender;
            m["rank_composite_ms"] = rankComposite;
            m["rank_bricks_visited"] = rankBricks;
            m["rank_bytes_read"] = rankBytes;
            std::vector<std::array<int64_t, 2>> layers;
            for (const auto& s : slabs) layers.push_back({s.lo[size_t(axis)], s.hi[size_t(axis)]});
            m["rank_brick_layers"] = layers;
            j["mpi"] = m;
            written = io::writeTextFile(a.stats, j.dump(2) + "\n");
        }
        if (written.ok())
            std::printf(
                "%s: %dx%d, level %u (%s), %.1f ms%s on %d ranks (render %.1f ms max, "
                "composite %.1f ms max, %s), %lld of %lld bricks drawn, %lld splats\n",
                a.out.c_str(), w, h, st.level, st.distribution.c_str(), st.frameMs,
                a.repeat > 1 ? " median" : "", nRanks,
                *std::max_element(rankRender.begin(), rankRender.end()),
                *std::max_element(rankComposite.begin(), rankComposite.end()), cs.strategy.c_str(),
                (long long)st.bricksVisited, (long long)st.bricksTotal, (long long)st.splats);
    }
    return dist::agree(written);
}

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
