// DistributedRender (volstream/distributed/render.h): slabs of whole brick layers along the axis
// with the most layers (convex regions, ordered along that axis for any view), one per rank;
// IceT's ordered blend; the background laid under the result once, on rank 0.
#include "volstream/distributed/render.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

namespace vs::dist {
namespace {

/// What the renderer draws: its scene (less the background, which this class owns) and its
/// open data's extent, levels and range (the store, whatever path each rank reached it by).
uint64_t drawnDigest(const render::Renderer& r) {
    std::ostringstream s;
    s.precision(17);
    const Dims3 d = r.dims();
    const auto [lo, hi] = r.valueRange();
    s << d.x << ',' << d.y << ',' << d.z << ';' << r.levels() << ';' << lo << ',' << hi << ';'
      << sceneDigest(r.scene());
    return hashBytes(s.str());
}

}  // namespace

uint64_t sceneDigest(const render::Scene& sc) {
    std::ostringstream s;
    s.precision(17);
    auto triple = [&](const std::array<double, 3>& v) { s << v[0] << ',' << v[1] << ',' << v[2]; };
    s << int(sc.data.kind) << ';' << sc.data.time << ';';
    if (sc.data.range) s << (*sc.data.range)[0] << ',' << (*sc.data.range)[1];
    const render::Camera& c = sc.camera;
    s << ";cam ";
    triple(c.eye), triple(c.center), triple(c.up);
    s << ';' << c.orthographic << c.autoFit << ';' << c.fovDegrees << ';' << c.orthoHeight;
    s << ";img " << sc.image.width << 'x' << sc.image.height;
    s << ";tf " << sc.transferFunction.hash() << ';' << int(sc.distribution) << ';'
      << int(sc.method) << ';' << sc.opacityFloor;
    s << ";level " << sc.level.automatic << ',' << sc.level.level << ',' << sc.level.budgetMs;
    for (const render::Isosurface& i : sc.isosurfaces)
        s << ";iso " << i.value << ',' << i.color[0] << ',' << i.color[1] << ',' << i.color[2]
          << ',' << i.color[3];
    const render::Shading& sh = sc.shading;
    s << ";shade " << sh.enabled << ',';
    triple(sh.lightDirection);
    s << ',' << sh.ambient << ',' << sh.diffuse << ',' << sh.specular << ',' << sh.shininess;
    return hashBytes(s.str());
}

Result<std::unique_ptr<DistributedRender>> DistributedRender::attach(const Comm& comm,
                                                                     render::Renderer& renderer) {
    std::unique_ptr<DistributedRender> d(new DistributedRender(comm, renderer));
    // The ranks' images blend over nothing; the background goes under the result once.
    render::Scene drawn = renderer.scene();
    d->m_background = drawn.image.background;
    drawn.image.background = {0, 0, 0, 0};
    VS_RETURN_IF_ERROR(agree(renderer.setScene(drawn), comm));
    return d;
}

DistributedRender::~DistributedRender() {
    // The renderer goes back to drawing its own background.
    render::Scene s = m_renderer.scene();
    s.image.background = m_background;
    (void)m_renderer.setScene(s);
}

void DistributedRender::dropTiles() { m_renderer.dropTiles(); }

Result<DistributedFrameStats> DistributedRender::render(float* rgba,
                                                        render::Renderer::Alpha alpha) {
    const Comm& c = m_comm;
    render::Renderer& r = m_renderer;
    if (r.scene().image.background != std::array<float, 4>{0, 0, 0, 0}) {
        // A scene set since attach() brought its own background: it goes under the blended
        // image, and the ranks draw over nothing again.
        render::Scene s = r.scene();
        m_background = s.image.background;
        s.image.background = {0, 0, 0, 0};
        VS_RETURN_IF_ERROR(agree(r.setScene(s), c));
    }
    const render::Scene& scene = r.scene();
    VS_RETURN_IF_ERROR(agree(scene.level.automatic
                                 ? unsupported("a distributed render needs a fixed level (every "
                                               "rank must draw the same one)")
                                 : Status::Ok(),
                             c));
    VS_RETURN_IF_ERROR(sameEverywhere(drawnDigest(r), "scene or store", c));
    DistributedFrameStats out;
    out.ranks = c.size();
    const uint32_t level = std::min<uint32_t>(uint32_t(scene.level.level), r.levels() - 1);
    Result<Dims3> grid = r.brickGrid(level);
    VS_RETURN_IF_ERROR(agree(grid.status(), c));
    const std::array<int64_t, 3> g{grid->x, grid->y, grid->z};
    const int axis = g[0] >= g[1] && g[0] >= g[2] ? 0 : (g[1] >= g[2] ? 1 : 2);
    out.splitAxis = axis;
    std::vector<render::BrickRegion> slabs(static_cast<size_t>(c.size()));
    for (int k = 0; k < c.size(); ++k) {
        render::BrickRegion& s = slabs[size_t(k)];
        s.hi = g;
        s.lo[size_t(axis)] = g[size_t(axis)] * k / c.size();
        s.hi[size_t(axis)] = g[size_t(axis)] * (k + 1) / c.size();
        out.rankBrickLayers.push_back({s.lo[size_t(axis)], s.hi[size_t(axis)]});
    }
    r.setBrickRegion(slabs[size_t(c.rank())]);

    const int w = scene.image.width, h = scene.image.height;
    m_mine.resize(size_t(w) * h * 4);
    (void)agree(Status::Ok(), c);  // a barrier: every rank starts the frame together
    const auto t0 = std::chrono::steady_clock::now();
    Result<render::FrameStats> drawn = r.render(m_mine.data());
    VS_RETURN_IF_ERROR(agree(drawn.status(), c));
    render::FrameStats st = std::move(*drawn);
    Result<std::vector<size_t>> order = r.slabsFrontToBack(slabs, axis);
    VS_RETURN_IF_ERROR(agree(order.status(), c));
    const std::vector<int> ranks(order->begin(), order->end());
    CompositeStats cs;
    VS_RETURN_IF_ERROR(agree(compositeBlend(m_mine.data(), w, h, ranks, m_blended, cs, c), c));
    out.composite = cs.strategy;
    out.compositeMs = cs.ms;
    const double frameMs =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

    out.rankRenderMs = allGather(st.frameMs, c);
    out.rankCompositeMs = allGather(cs.ms, c);
    out.rankBricksVisited = allGather(uint64_t(st.bricksVisited), c);
    out.rankSplats = allGather(uint64_t(st.splats), c);
    out.rankBytesRead = allGather(st.bytesRead, c);
    out.rankSourceBytes = allGather(st.memory.source, c);
    const std::vector<uint64_t> tiles = allGather(uint64_t(st.tilesRendered), c);
    const std::vector<uint64_t> reused = allGather(uint64_t(st.tilesReused), c);
    const std::vector<uint64_t> storage = allGather(st.storageBytesRead, c);
    // The stats' other fields, pass times included, are rank 0's; the counts are the ranks'.
    st.frameMs = frameMs;
    st.bricksVisited = st.splats = st.tilesRendered = st.tilesReused = 0;
    st.bytesRead = st.storageBytesRead = 0;
    for (int k = 0; k < c.size(); ++k) {
        st.bricksVisited += int64_t(out.rankBricksVisited[size_t(k)]);
        st.splats += int64_t(out.rankSplats[size_t(k)]);
        st.bytesRead += out.rankBytesRead[size_t(k)];
        st.storageBytesRead += storage[size_t(k)];
        st.tilesRendered += int64_t(tiles[size_t(k)]);
        st.tilesReused += int64_t(reused[size_t(k)]);
    }
    out.stats = std::move(st);
    if (c.rank() == 0) {
        // Under the blended image, once: out = C + (1 - A) * background (premultiplied); then
        // straight alpha where asked (colour 0 where alpha is 0, as the renderer gives it).
        const auto& bg = m_background;
        const float bgp[4] = {bg[0] * bg[3], bg[1] * bg[3], bg[2] * bg[3], bg[3]};
        const bool straight = alpha == render::Renderer::Alpha::kStraight;
        for (size_t p = 0; p < size_t(w) * h; ++p) {
            const float* px = m_blended.data() + 4 * p;
            float* o = rgba + 4 * p;
            const float t = 1.0f - px[3];
            for (int k = 0; k < 4; ++k) o[k] = px[k] + t * bgp[k];
            if (straight) {
                const float a = o[3];
                for (int k = 0; k < 3; ++k) o[k] = a > 0.0f ? o[k] / a : 0.0f;
            }
        }
    }
    return out;
}

std::string DistributedFrameStats::toJson() const {
    nlohmann::ordered_json j = nlohmann::ordered_json::parse(stats.toJson());
    nlohmann::ordered_json m;
    m["ranks"] = ranks;
    m["split_axis"] = std::string(1, "xyz"[splitAxis]);
    m["composite"] = composite;
    m["rank_render_ms"] = rankRenderMs;
    m["rank_composite_ms"] = rankCompositeMs;
    m["rank_bricks_visited"] = rankBricksVisited;
    m["rank_bytes_read"] = rankBytesRead;
    m["rank_source_bytes"] = rankSourceBytes;
    m["rank_brick_layers"] = rankBrickLayers;
    j["mpi"] = m;
    return j.dump(2);
}

}  // namespace vs::dist
