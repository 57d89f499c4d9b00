// The ray-marched frame ("method": "raymarch"): instead of the splat pass and compositing, rays
// through the drawn bricks. The bricks go in chunks, contiguous runs of the visibility order front
// to back (a valid order for every ray, so a ray's samples in one chunk all lie in front of its
// samples in the next), each at most a quarter of the memory budget of payload; per chunk the
// bricks are staged, summarised and classified as for splatting (the same summaries and cell
// classes, so the same empty space is skipped), and one launch of vs_render_raymarch continues
// every pixel of the chunk's rectangle from the colour the chunks in front left.
#include <algorithm>
#include <limits>

#include "renderer_impl.h"

namespace vs::render {

Status Renderer::Impl::raymarchPass(Frame& fr, float* rgba, FrameStats& st) {
    {  // all requested together, the first needed first, read while chunks march
        std::vector<BrickKey> keys;
        for (size_t i = fr.order.size(); i-- > 0;)
            if (!fr.refs[fr.order[i]].uniform()) keys.push_back(fr.refs[fr.order[i]].source.key);
        source->prefetch(fr.level, keys);
    }
    const size_t pixels = size_t(fr.width) * size_t(fr.height);
    VS_ASSIGN_OR_RETURN(ClBuffer * accBuf, grown(marchAcc, std::max<size_t>(pixels, 1) * 16));
    VS_RETURN_IF_ERROR(accBuf->fill(0));
    const Dims3 ld = fr.levelDims;
    const int64_t B = source->brickSize();
    marchGrid.assign(size_t(((ld.x + B - 1) / B) * ((ld.y + B - 1) / B) * ((ld.z + B - 1) / B)),
                     -1);
    double loadMs = 0, marchMs = 0;
    const uint64_t chunkBytes = std::max<uint64_t>(budget / 4, 1);
    for (size_t hi = fr.order.size(); hi > 0;) {  // front to back: order is back to front
        Batch chunk;
        uint64_t bytes = 0;
        size_t lo = hi;
        while (lo > 0) {
            const BrickRef& r = fr.refs[fr.order[lo - 1]];
            const uint64_t b = r.uniform() ? 0 : uint64_t(r.box.count()) * (fr.level > 0 ? 8 : 4);
            if (lo < hi && bytes + b > chunkBytes) break;
            bytes += b;
            chunk.refs.push_back(fr.order[--lo]);
        }
        hi = lo;
        auto t0 = Clock::now();
        VS_RETURN_IF_ERROR(stageBatch(fr, chunk, st));
        summarizeBatch(fr, chunk);
        loadMs += msSince(t0);
        t0 = Clock::now();
        VS_RETURN_IF_ERROR(marchChunk(fr, chunk, st));
        marchMs += msSince(t0);
    }
    source->prefetch(fr.level, {});  // nothing left to read
    // The pixels out, the background under them, straight alpha where the caller wants it.
    const auto t0 = Clock::now();
    VS_RETURN_IF_ERROR(accBuf->download(rgba, pixels * 16));
    const std::array<float, 4>& bg = scene.image.background;
    const float bgp[4] = {bg[0] * bg[3], bg[1] * bg[3], bg[2] * bg[3], bg[3]};
    parallelFor(*workers, pixels, [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i) {
            float* p = rgba + 4 * i;
            const float rest = 1.0f - p[3];
            for (int c = 0; c < 4; ++c) p[c] += rest * bgp[c];
            if (fr.straightAlpha) {
                if (p[3] > 0.0f)
                    for (int c = 0; c < 3; ++c) p[c] /= p[3];
                else
                    p[0] = p[1] = p[2] = 0.0f;
            }
        }
    });
    recordPasses(fr, "raymarch", loadMs, marchMs, st);
    st.passes.push_back("finish");
    st.passMs["finish"] = msSince(t0);
    return Status::Ok();
}

// One chunk: its bricks classified (cell bits, kept box), entered in the brick grid, and the rays
// of its screen rectangle marched through them.
Status Renderer::Impl::marchChunk(Frame& fr, Batch& chunk, FrameStats& st) {
    const Classifier cls = classifier(fr);
    classifyBatchCells(fr, chunk, cls);
    stageCells.clear();
    VsMarchChunk ch{};
    const Dims3 ld = fr.levelDims;
    const int64_t B = source->brickSize();
    const Dims3 grid{(ld.x + B - 1) / B, (ld.y + B - 1) / B, (ld.z + B - 1) / B};
    ch.grid[0] = int32_t(grid.x), ch.grid[1] = int32_t(grid.y), ch.grid[2] = int32_t(grid.z);
    while ((int64_t(1) << ch.brickLog2) < B) ++ch.brickLog2;
    std::array<int64_t, 3> clipLo{ld.x, ld.y, ld.z}, clipHi{0, 0, 0};
    int rect[4] = {fr.width, fr.height, 0, 0};  // x0, y0, x1, y1 while collecting
    std::vector<VsRenderTile> drawn;
    std::vector<int64_t> entered;  // grid cells set, cleared after the launch
    for (size_t m = 0; m < chunk.refs.size(); ++m) {
        BrickRef& r = fr.refs[chunk.refs[m]];
        VsRenderTile& t = chunk.descs[m];
        const CellClasses* classes =
            (t.flags & VS_TILE_UNIFORM) ? nullptr : cellClasses.find(chunk.summaries[m]->identity);
        const Box3 kept = classifyBrick(r, t, classes, cls, stageCells);
        if (kept.empty()) continue;
        // The screen rectangle of the kept cells' samples (in-plane from -0.5 at the volume's
        // faces; the union over the axes a ray may take as its major one).
        Vec3 lo, hi;
        for (int a = 0; a < 3; ++a) {
            lo[a] = kept.lo[a] == 0 ? -0.5 : double(kept.lo[a]);
            hi[a] = kept.hi[a] == ld[a] ? double(ld[a]) - 0.5 : double(kept.hi[a]);
        }
        int br[4];
        if (!screenRect(fr.view, fr.space, lo, hi, br)) continue;
        rect[0] = std::min(rect[0], br[0]), rect[1] = std::min(rect[1], br[1]);
        rect[2] = std::max(rect[2], br[0] + br[2]), rect[3] = std::max(rect[3], br[1] + br[3]);
        for (int a = 0; a < 3; ++a) {
            clipLo[size_t(a)] = std::min(clipLo[size_t(a)], kept.lo[a]);
            clipHi[size_t(a)] = std::max(clipHi[size_t(a)], kept.hi[a]);
            t.clipLo[a] = int32_t(kept.lo[a]), t.clipHi[a] = int32_t(kept.hi[a]);
        }
        marchGrid[size_t(r.linear)] = int32_t(drawn.size());
        entered.push_back(r.linear);
        drawn.push_back(t);
    }
    if (drawn.empty()) return Status::Ok();
    for (int a = 0; a < 3; ++a)
        ch.clipLo[a] = int32_t(clipLo[size_t(a)]), ch.clipHi[a] = int32_t(clipHi[size_t(a)]);
    // Work-items march eight pixels of a row that share a sheet axis; starting each chunk's runs
    // at a multiple of eight keeps the runs, so the samples, the same in every chunk.
    rect[0] &= ~7;
    ch.rect[0] = rect[0], ch.rect[1] = rect[1];
    ch.rect[2] = rect[2] - rect[0], ch.rect[3] = rect[3] - rect[1];
    if (stageCells.empty()) stageCells.push_back(0u);
    if (stageData.empty()) stageData.push_back(0.0f);

    VS_ASSIGN_OR_RETURN(ClKernel * k, drawKernel(fr, "raymarch", "vs_render_raymarch"));
    VS_ASSIGN_OR_RETURN(ClBuffer dataBuf, ClBuffer::wrapHost(*ctx, stageData.data(),
                                                             stageData.size() * sizeof(float)));
    VS_ASSIGN_OR_RETURN(ClBuffer brickBuf,
                        ClBuffer::fromVector(*ctx, drawn, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer gridBuf,
                        ClBuffer::fromVector(*ctx, marchGrid, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer cellBuf,
                        ClBuffer::fromVector(*ctx, stageCells, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer chunkBuf,
                        ClBuffer::fromHost(*ctx, &ch, sizeof ch, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer frame, ClBuffer::fromHost(*ctx, &fr.params, sizeof fr.params,
                                                           BufferAccess::kReadOnly));
    uint32_t count = 0;
    VS_ASSIGN_OR_RETURN(ClBuffer countBuf, ClBuffer::fromHost(*ctx, &count, sizeof count));
    if (!dummy.valid()) {  // mean mode reads no table, but the argument must be a buffer
        VS_ASSIGN_OR_RETURN(dummy, ClBuffer::create(*ctx, 16));
    }
    const ClBuffer& tableArg = fr.gaussian ? table2d : dummy;
    constexpr size_t kGroup = 16;
    const size_t items = size_t((ch.rect[2] + 7) / 8) * size_t(ch.rect[3]);
    if (items > std::numeric_limits<uint32_t>::max())
        return resourceExhausted("render: more than 2^32 ray-march work-items in one chunk");
    if (items > 0)
        VS_RETURN_IF_ERROR(launch(*ctx, *k, NDRange((items + kGroup - 1) / kGroup * kGroup),
                                  NDRange(kGroup), frame, chunkBuf, gridBuf, brickBuf, dataBuf,
                                  cellBuf, tf1d, tableArg, marchAcc, countBuf));
    VS_RETURN_IF_ERROR(countBuf.download(&count, sizeof count));
    st.splats += count;
    for (int64_t g : entered) marchGrid[size_t(g)] = -1;
    return Status::Ok();
}

}  // namespace vs::render
