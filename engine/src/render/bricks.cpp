// The brick phases of a frame: the level's bricks classified by the source against the
// visualization code, culled by screen rectangle, looked up in the tile cache, and sorted into
// visibility order.
#include <algorithm>

#include "renderer_impl.h"
#include "volstream/io/hybon_format.h"

namespace vs::render {

Status Renderer::Impl::collectBricks(Frame& fr, FrameStats& st) {
    const auto t0 = Clock::now();
    const auto [vmin, vmax] = fr.range;
    fr.visCode = 0;
    if (fr.vis0 <= fr.vis1)
        fr.visCode |=
            io::hybonHistogramCode(std::max(fr.vis0, vmin), std::min(fr.vis1, vmax), vmin, vmax);
    for (const Isosurface& s : scene.isosurfaces)
        fr.visCode |= io::hybonHistogramCode(s.value, s.value, vmin, vmax);

    const Classifier cls = classifier(fr);
    const bool spanDecides = !fr.gaussian || fr.level == 0;
    const uint32_t B = source->brickSize();
    const Dims3 ld = fr.levelDims;
    const Dims3 grid{(ld.x + B - 1) / B, (ld.y + B - 1) / B, (ld.z + B - 1) / B};
    st.bricksTotal = grid.count();
    // A region (distributed rendering) bounds the loops, so the others' bricks are not even
    // classified.
    std::array<int64_t, 3> lo{0, 0, 0}, hi{grid.x, grid.y, grid.z};
    if (region)
        for (int a = 0; a < 3; ++a) {
            lo[size_t(a)] = std::clamp<int64_t>(region->lo[size_t(a)], 0, hi[size_t(a)]);
            hi[size_t(a)] =
                std::clamp<int64_t>(region->hi[size_t(a)], lo[size_t(a)], hi[size_t(a)]);
        }
    for (int64_t bz = lo[2]; bz < hi[2]; ++bz)
        for (int64_t by = lo[1]; by < hi[1]; ++by)
            for (int64_t bx = lo[0]; bx < hi[0]; ++bx) {
                VS_ASSIGN_OR_RETURN(SourceBrick sb,
                                    source->classify(fr.level, bx, by, bz, fr.visCode));
                if (sb.kind == BrickClass::kEmpty) {
                    ++st.bricksEmpty;
                    continue;
                }
                // Unread where its span shows nothing (the histogram code's bins cannot tell a
                // CT's air at the minimum from values just above it). Above level 0 in Gaussian
                // mode a span of means says nothing of the sigmas, so the cells decide there.
                if (sb.kind == BrickClass::kSkipped ||
                    (sb.kind == BrickClass::kPayload && spanDecides && sb.lo <= sb.hi &&
                     !cls.visible(sb.lo, sb.hi, 0.0f))) {
                    ++st.bricksSkipped;
                    continue;
                }
                BrickRef r;
                r.b[0] = bx, r.b[1] = by, r.b[2] = bz;
                r.linear = (bz * grid.y + by) * grid.x + bx;
                r.own.lo = {bx * B, by * B, bz * B};
                r.own.hi = {std::min<int64_t>(ld.x, (bx + 1) * B),
                            std::min<int64_t>(ld.y, (by + 1) * B),
                            std::min<int64_t>(ld.z, (bz + 1) * B)};
                r.box.lo = r.own.lo;
                r.box.hi = {std::min(ld.x, r.own.hi.x + 1), std::min(ld.y, r.own.hi.y + 1),
                            std::min(ld.z, r.own.hi.z + 1)};
                r.source = sb;
                // The screen rectangle of where the brick's samples can lie: a sample at
                // in-plane u belongs to voxel cell floor(u), so [lo, hi) on the in-plane axes
                // (from -0.5 at the volume's faces); the sheets run lo .. hi - 1 along the
                // major axis, which is chosen later, so take the union of both here.
                if (!screenRect(fr.view, fr.space,
                                Vec3(r.own.lo.x - 0.5, r.own.lo.y - 0.5, r.own.lo.z - 0.5),
                                Vec3(r.own.hi.x, r.own.hi.y, r.own.hi.z), r.rect)) {
                    ++st.bricksCulled;
                    continue;
                }
                uint64_t id = hashMix(fr.viewHash, uint64_t(r.linear));
                id = hashMix(id, r.uniform() ? sb.version : (sb.key.index ^ (sb.version << 1)));
                r.identity = id;
                fr.refs.push_back(std::move(r));
            }
    st.bricksVisited = int64_t(fr.refs.size());

    for (size_t i = 0; i < fr.refs.size(); ++i) {
        BrickRef& r = fr.refs[i];
        if (fr.march) continue;  // the ray marcher draws no tiles
        if (auto hit = tileCache->find(fr.level, r.identity)) {
            r.tile = std::move(hit);
            ++st.tilesReused;
        } else {
            fr.missing.push_back(i);
        }
    }
    st.passes.push_back("setup");
    st.passMs["setup"] += msSince(t0);
    return Status::Ok();
}

void Renderer::Impl::sortBricks(Frame& fr, FrameStats& st) {
    const auto t0 = Clock::now();
    std::vector<std::array<int64_t, 3>> cells(fr.refs.size());
    for (size_t i = 0; i < fr.refs.size(); ++i)
        cells[i] = {fr.refs[i].b[0], fr.refs[i].b[1], fr.refs[i].b[2]};
    fr.order = visibilityOrder(fr.view, fr.space, source->brickSize(), cells, fr.orderKeys);
    st.passes.push_back("sort");
    st.passMs["sort"] = msSince(t0);
}

}  // namespace vs::render
