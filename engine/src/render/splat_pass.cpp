// The splat pass: the tiles without a cached image rendered front to back in occlusion batches;
// per batch, bricks staged from the source and summarised, empty space classified, and one
// launch of the splat kernel over every tile's pixels.
#include <algorithm>
#include <cstring>
#include <limits>

#include "renderer_impl.h"

namespace vs::render {
namespace {
constexpr uint32_t kSummaryStoreId = 0x53554d4d;  // "SUMM": per-brick value ranges
}  // namespace

// Early termination across bricks: the bricks go front to back in batches (the outer slabs of
// the visibility order); each batch's rays start from the opacity its pixels already have from
// the batches in front (`prior`, cached tiles included) and stop as a ray inside a tile does,
// when what is left behind would add under 1/4096. A tile rendered so is only valid behind the
// same tiles in front of it: for a static source those are fixed by what the tile identity
// already holds (level, view, image, transfer function, mode, isosurfaces, shading and the
// source's brick versions; the batches follow from the view), so the tile cache stays exact.
// A time-varying source's bricks change independently from step to step, and a tile must stay
// valid behind changed bricks for step reuse: there tiles are rendered without occlusion, all in
// one batch. The flag is in the frame flags, so in the identity.
Status Renderer::Impl::splatPass(Frame& fr, FrameStats& st) {
    std::vector<size_t> isMissing(fr.refs.size(), SIZE_MAX);  // index into `missing`
    for (size_t m = 0; m < fr.missing.size(); ++m) isMissing[fr.missing[m]] = m;
    {  // all requested together, the first needed first, read while batches render
        std::vector<BrickKey> keys;
        for (size_t i = fr.order.size(); i-- > 0;) {
            const size_t m = isMissing[fr.order[i]];
            if (m != SIZE_MAX && !fr.refs[fr.missing[m]].uniform())
                keys.push_back(fr.refs[fr.missing[m]].source.key);
        }
        source->prefetch(fr.level, keys);
    }
    // prior: the opacity in front of the batch being drawn; priorNext: that under the tiles of
    // the batch drawn so far, the opacity in front of the next batch.
    std::vector<float>& prior = stagePrior;
    std::vector<float>& priorNext = stagePriorNext;
    prior.assign(size_t(fr.width) * size_t(fr.height), 0.0f);
    fr.composedFrom = fr.order.size();
    double loadMs = 0, splatMs = 0;
    for (size_t end = fr.order.size(); end > 0;) {
        // The next batch, front to back: order[begin, end) shares its outer slab.
        size_t begin = end - 1;
        if (fr.occlusion)
            while (begin > 0 &&
                   fr.orderKeys[fr.order[begin - 1]][0] == fr.orderKeys[fr.order[end - 1]][0])
                --begin;
        else
            begin = 0;
        const bool nextPrior = fr.occlusion && begin > 0;
        if (nextPrior) priorNext = prior;
        // Staged in chunks of at most a quarter of the memory budget (at least one brick), so
        // that the staging buffers stay within it out of core (without occlusion the whole frame
        // is one batch). Every chunk sees the same opacity in front, so the tiles, and the
        // image, do not depend on the chunking.
        const uint64_t chunkBytes = std::max<uint64_t>(budget / 4, 1);
        for (size_t hi = end; hi > begin;) {
            size_t lo = hi;
            uint64_t bytes = 0;
            while (lo > begin) {
                const BrickRef& r = fr.refs[fr.order[lo - 1]];
                const uint64_t b = isMissing[fr.order[lo - 1]] == SIZE_MAX || r.uniform()
                                       ? 0
                                       : uint64_t(r.box.count()) * (fr.level > 0 ? 8 : 4);
                if (lo < hi && bytes + b > chunkBytes) break;
                bytes += b;
                --lo;
            }
            VS_RETURN_IF_ERROR(renderBatch(fr, lo, hi, isMissing, prior, loadMs, splatMs, st));
            // The chunk's tiles, front to back, under the opacity for the next batch: the same
            // steps in the same order however the batch is chunked, so that the next batch's
            // tiles (and the tile cache) do not depend on the budget.
            if (nextPrior) {
                for (size_t i = hi; i-- > lo;) {
                    const TileImage& t = *fr.refs[fr.order[i]].tile;
                    for (int y = 0; y < t.h; ++y) {
                        float* row =
                            priorNext.data() + size_t(t.y + y) * size_t(fr.width) + size_t(t.x);
                        const float* a = t.rgba.data() + size_t(y) * size_t(t.w) * 4 + 3;
                        for (int x = 0; x < t.w; ++x) row[x] += (1.0f - row[x]) * a[4 * x];
                    }
                }
            }
            // Once the tiles drawn so far are many, they go into the image and the frame lets go
            // of them.
            VS_RETURN_IF_ERROR(flushTiles(fr, lo, st));
            hi = lo;
        }
        if (nextPrior) prior.swap(priorNext);
        end = begin;
    }
    source->prefetch(fr.level, {});  // nothing left to read
    if (!fr.missing.empty()) {
        recordPasses(fr, "splat", loadMs, splatMs, st);
        if (st.splats > 0) {
            // Refine the automatic level's cost model: ms per composited sample.
            nsPerSample = 0.5 * nsPerSample + 0.5 * (splatMs * 1e6 / double(st.splats));
        }
    }
    return Status::Ok();
}

Result<ClKernel*> Renderer::Impl::drawKernel(const Frame& fr, std::string_view program,
                                             std::string base) {
    std::string options;
    if (fr.iso) options += " -DVS_RENDER_ISO", base += "_iso";
    if (fr.shade) options += " -DVS_RENDER_SHADE", base += "_shade";
    return kernel(program, base, options);
}

void Renderer::Impl::recordPasses(const Frame& fr, const std::string& base, double loadMs,
                                  double drawMs, FrameStats& st) {
    const std::string pass = base + (fr.iso ? "+isosurface" : "") + (fr.shade ? "+shading" : "");
    st.passes.push_back("load");
    st.passMs["load"] = loadMs;
    st.passes.push_back(pass);
    st.passMs[pass] = drawMs;
}

Classifier Renderer::Impl::classifier(const Frame& fr) const {
    Classifier cls;
    // The sampled tables ramp to zero over one step beyond the function's visible interval; a
    // sample there still has a (small) opacity.
    const double step =
        (fr.range.second - fr.range.first) / double(std::min(opt.tfSize, opt.muSize) - 1);
    cls.vis0 = fr.vis0 - step, cls.vis1 = fr.vis1 + step;
    // Exactly transparent at an end of the range: both tables' end entries are V there (the 1D
    // table samples it, the (mu, sigma) table's sigma = 0 column evaluates it), and a sample at
    // or past the end reads that entry alone (clamped index, interpolation weight 0 or 1).
    if (fr.range.first < fr.range.second && fr.vis0 <= fr.vis1) {
        if (fr.vis0 >= fr.range.first) cls.clearAtOrBelow = fr.range.first;
        if (fr.vis1 <= fr.range.second) cls.clearAtOrAbove = fr.range.second;
    }
    cls.gaussian = fr.gaussian;
    cls.f = &fr.params;
    cls.floor = fr.params.opacityFloor;
    if (fr.gaussian && fr.params.opacityFloor > 0.0f && opt.floorCells) cls.alphaMax = &alphaMax;
    if (!opt.skipEmptyCells) {  // every value can show (background alone cannot)
        const double inf = std::numeric_limits<double>::infinity();
        cls.vis0 = -inf, cls.vis1 = inf, cls.clearAtOrBelow = -inf, cls.clearAtOrAbove = inf;
        cls.alphaMax = nullptr;
    }
    return cls;
}

Status Renderer::Impl::renderBatch(Frame& fr, size_t begin, size_t end,
                                   const std::vector<size_t>& isMissing, std::vector<float>& prior,
                                   double& loadMs, double& splatMs, FrameStats& st) {
    Batch batch;
    for (size_t i = end; i-- > begin;)  // front to back
        if (isMissing[fr.order[i]] != SIZE_MAX) batch.refs.push_back(fr.order[i]);
    if (batch.refs.empty()) return Status::Ok();
    auto t0 = Clock::now();
    VS_RETURN_IF_ERROR(stageBatch(fr, batch, st));
    summarizeBatch(fr, batch);
    VS_RETURN_IF_ERROR(layOutBatch(fr, batch));
    loadMs += msSince(t0);
    t0 = Clock::now();
    VS_RETURN_IF_ERROR(launchBatch(fr, batch, prior, st));
    splatMs += msSince(t0);
    keepTiles(fr, batch);
    return Status::Ok();
}

// Tile descriptors, and the payload bricks' samples staged from the source into one buffer.
Status Renderer::Impl::stageBatch(Frame& fr, Batch& batch, FrameStats& st) {
    const uint32_t level = fr.level;
    HostBuffer<float>& data = stageData;
    data.clear();
    batch.descs.assign(batch.refs.size(), VsRenderTile{});
    batch.dataAt.assign(batch.refs.size(), SIZE_MAX);
    const Vec3 eyeVoxel = fr.space.toVoxel(fr.view.eye);
    for (size_t m = 0; m < batch.refs.size(); ++m) {
        const BrickRef& r = fr.refs[batch.refs[m]];
        VsRenderTile& t = batch.descs[m];
        for (int c = 0; c < 4; ++c) t.rect[c] = r.rect[c];
        for (int a = 0; a < 3; ++a) {
            t.boxLo[a] = int32_t(r.box.lo[a]), t.boxHi[a] = int32_t(r.box.hi[a]);
            t.ownLo[a] = int32_t(r.own.lo[a]), t.ownHi[a] = int32_t(r.own.hi[a]);
        }
        // Sheets across the axis the view looks along most at this brick.
        Vec3 dir = fr.view.ortho ? fr.space.dirToVoxel(fr.view.fwd)
                                 : Vec3(r.own.lo.x + r.own.hi.x, r.own.lo.y + r.own.hi.y,
                                        r.own.lo.z + r.own.hi.z) *
                                           0.5 -
                                       eyeVoxel;
        dir = glm::abs(dir);
        t.major = dir.x >= dir.y && dir.x >= dir.z ? 0 : (dir.y >= dir.z ? 1 : 2);
        if (r.uniform()) {
            t.flags = VS_TILE_UNIFORM;
            t.uniformMu = r.source.mu;
            t.uniformSigma = r.source.sigma;
            continue;
        }
        const size_t at = data.size();
        if (at > std::numeric_limits<uint32_t>::max())
            return resourceExhausted("render: more than 2^32 floats of bricks in one frame");
        t.dataOffset = uint32_t(at);
        batch.dataAt[m] = at;
        data.resize(at + size_t(r.box.count()) * (level > 0 ? 2 : 1));
        VS_ASSIGN_OR_RETURN(uint64_t bytes,
                            source->stage(level, r.box, r.source, data.data() + at));
        st.bytesRead += bytes;
        if (level > 0) t.flags |= VS_TILE_SIGMA;
    }
    // The staging may have grown past what the pool was left before the frame (a process' first
    // frame starts with none): the pool gives that up now, not after the frame.
    fitPoolToBudget();
    return Status::Ok();
}

// The bricks' value ranges, once per brick version (kept in the pool; the identity inside guards
// against a hash collision as for tiles); the new ones computed in parallel.
void Renderer::Impl::summarizeBatch(const Frame& fr, Batch& batch) {
    const uint32_t level = fr.level;
    const size_t n = batch.refs.size();
    batch.summaries.assign(n, nullptr);
    std::vector<uint64_t> sids(n);
    std::vector<size_t> fresh;
    auto keyOf = [&](uint64_t sid) {
        return BrickKey{kSummaryStoreId, uint16_t(level), BrickKind::kBrickSummary, sid};
    };
    for (size_t m = 0; m < n; ++m) {
        const BrickRef& r = fr.refs[batch.refs[m]];
        if (r.uniform()) continue;
        sids[m] = hashMix(hashMix(hashMix(0x5553, level), uint64_t(r.linear)),
                          r.source.key.index ^ (r.source.version << 1));
        if (auto hit = pool->find<BrickSummary>(keyOf(sids[m])); hit && hit->identity == sids[m])
            batch.summaries[m] = hit;
        else
            fresh.push_back(m);
    }
    std::vector<std::shared_ptr<BrickSummary>> made(fresh.size());
    parallelFor(*workers, fresh.size(), [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i) {
            const size_t m = fresh[i];
            made[i] =
                summarize(fr.refs[batch.refs[m]], stageData.data() + batch.dataAt[m], level > 0);
            made[i]->identity = sids[m];
        }
    });
    for (size_t i = 0; i < fresh.size(); ++i) {
        const size_t m = fresh[i];
        pool->insert<BrickSummary>(keyOf(sids[m]), made[i], made[i]->bytes());
        batch.summaries[m] = std::move(made[i]);
    }
}

// The cell classes of the batch's bricks that the cache does not hold yet, in parallel.
void Renderer::Impl::classifyBatchCells(const Frame& fr, const Batch& batch,
                                        const Classifier& cls) {
    cellClasses.use(cls.identity(tableBuilt));
    std::vector<size_t> todo;
    for (size_t m = 0; m < batch.refs.size(); ++m)
        if (batch.summaries[m] && !cellClasses.find(batch.summaries[m]->identity))
            todo.push_back(m);
    std::vector<CellClasses> classes(todo.size());
    parallelFor(*workers, todo.size(), [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i)
            classes[i] =
                classifyCells(fr.refs[batch.refs[todo[i]]], *batch.summaries[todo[i]], cls);
    });
    for (size_t i = 0; i < todo.size(); ++i)
        cellClasses.insert(batch.summaries[todo[i]]->identity, std::move(classes[i]));
}

// Empty space inside the drawn bricks: sheets and cells where nothing can show are skipped, and
// each tile shrinks to the screen rectangle of its kept cells (a brick whose code admitted it but
// whose voxels show nothing gets an empty tile). Then the work-items: each tile's pixels (or runs
// of eight pixels of a row, for the lane kernel) padded to whole work-groups, so that a group
// belongs to one tile (groupTile) and no work-item searches for its tile.
Status Renderer::Impl::layOutBatch(Frame& fr, Batch& batch) {
    const Dims3 ld = fr.levelDims;
    const Classifier cls = classifier(fr);
    classifyBatchCells(fr, batch, cls);
    std::vector<uint32_t>& cellBits = stageCells;
    cellBits.clear();
    const bool lanes = opt.splatLanes;
    const uint32_t kGroup = lanes ? 16 : 64;
    batch.itemStart.clear(), batch.groupTile.clear(), batch.launchTiles.clear();
    batch.launchOf.assign(batch.refs.size(), SIZE_MAX);
    batch.pixels = 0;
    for (size_t m = 0; m < batch.refs.size(); ++m) {
        BrickRef& r = fr.refs[batch.refs[m]];
        VsRenderTile& t = batch.descs[m];
        const CellClasses* classes =
            (t.flags & VS_TILE_UNIFORM) ? nullptr : cellClasses.find(batch.summaries[m]->identity);
        const Box3 kept = classifyBrick(r, t, classes, cls, cellBits);
        const int mj = t.major;
        Vec3 lo, hi;
        for (int a = 0; a < 3; ++a) {
            if (a == mj) {
                lo[a] = double(kept.lo[a]), hi[a] = double(kept.hi[a] - 1);
            } else {
                lo[a] = kept.lo[a] == 0 ? -0.5 : double(kept.lo[a]);
                hi[a] = kept.hi[a] == ld[a] ? double(ld[a]) - 0.5 : double(kept.hi[a]);
            }
        }
        if (kept.empty() || !screenRect(fr.view, fr.space, lo, hi, r.rect)) {
            r.rect[2] = r.rect[3] = 0;
            continue;
        }
        for (int c = 0; c < 4; ++c) t.rect[c] = r.rect[c];
        for (int a = 0; a < 3; ++a)
            t.clipLo[a] = int32_t(kept.lo[a]), t.clipHi[a] = int32_t(kept.hi[a]);
        t.pixelOffset = uint32_t(batch.pixels);
        const uint64_t n =
            (lanes ? uint64_t(r.rect[2] + 7) / 8 : uint64_t(r.rect[2])) * uint64_t(r.rect[3]);
        batch.itemStart.push_back(uint32_t(batch.groupTile.size() * kGroup));
        batch.groupTile.insert(batch.groupTile.end(), size_t((n + kGroup - 1) / kGroup),
                               uint32_t(batch.launchTiles.size()));
        batch.launchOf[m] = batch.launchTiles.size();
        batch.launchTiles.push_back(t);
        batch.pixels += uint64_t(r.rect[2]) * uint64_t(r.rect[3]);
    }
    if (batch.groupTile.empty()) batch.groupTile.push_back(0), batch.itemStart.push_back(0);
    if (uint64_t(batch.groupTile.size()) * kGroup > std::numeric_limits<uint32_t>::max())
        return resourceExhausted("render: more than 2^32 tile pixels in one frame");
    if (cellBits.empty()) cellBits.push_back(0u);
    if (batch.launchTiles.empty()) batch.launchTiles.resize(1);  // a buffer needs bytes
    if (stageData.empty()) stageData.push_back(0.0f);
    return Status::Ok();
}

// One launch of the splat kernel variant the scene needs over every tile of the batch.
Status Renderer::Impl::launchBatch(Frame& fr, Batch& batch, std::vector<float>& prior,
                                   FrameStats& st) {
    const bool lanes = opt.splatLanes;
    const uint32_t kGroup = lanes ? 16 : 64;
    VS_ASSIGN_OR_RETURN(ClKernel * k,
                        drawKernel(fr, "render", lanes ? "vs_render_splat_x8" : "vs_render_splat"));
    HostBuffer<float>& data = stageData;
    VS_ASSIGN_OR_RETURN(ClBuffer dataBuf,
                        ClBuffer::wrapHost(*ctx, data.data(), data.size() * sizeof(float)));
    VS_ASSIGN_OR_RETURN(ClBuffer tileBuf,
                        ClBuffer::fromVector(*ctx, batch.launchTiles, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer cellBuf,
                        ClBuffer::fromVector(*ctx, stageCells, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer startBuf,
                        ClBuffer::fromVector(*ctx, batch.itemStart, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer groupBuf,
                        ClBuffer::fromVector(*ctx, batch.groupTile, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer frame, ClBuffer::fromHost(*ctx, &fr.params, sizeof fr.params,
                                                           BufferAccess::kReadOnly));
    const uint64_t pixels = batch.pixels;
    VS_ASSIGN_OR_RETURN(ClBuffer * outBufP, grown(splatOut, std::max<uint64_t>(pixels, 1) * 16));
    ClBuffer& outBuf = *outBufP;
    VS_ASSIGN_OR_RETURN(ClBuffer * priorBufP, grown(priorDev, prior.size() * sizeof(float)));
    ClBuffer& priorBuf = *priorBufP;
    if (fr.occlusion)
        VS_RETURN_IF_ERROR(priorBuf.upload(prior.data(), prior.size() * sizeof(float)));
    uint32_t count = 0;
    VS_ASSIGN_OR_RETURN(ClBuffer countBuf, ClBuffer::fromHost(*ctx, &count, sizeof count));
    if (!dummy.valid()) {  // mean mode reads no table, but the argument must be a buffer
        VS_ASSIGN_OR_RETURN(dummy, ClBuffer::create(*ctx, 16));
    }
    const ClBuffer& tableArg = fr.gaussian ? table2d : dummy;
    if (pixels > 0)
        VS_RETURN_IF_ERROR(launch(*ctx, *k, NDRange(batch.groupTile.size() * kGroup),
                                  NDRange(kGroup), tileBuf, startBuf, groupBuf, dataBuf, tf1d,
                                  tableArg, frame, outBuf, countBuf, cellBuf, priorBuf));
    stageOut.resize(pixels * 4);
    if (pixels) VS_RETURN_IF_ERROR(outBuf.download(stageOut.data(), pixels * 16));
    VS_RETURN_IF_ERROR(countBuf.download(&count, sizeof count));
    st.splats += count;
    st.tilesRendered += int64_t(batch.refs.size());
    return Status::Ok();
}

// The batch's tiles out of the kernel's output into the tile cache (an empty tile for a brick
// that showed nothing, so that the next frame does not look at it again).
void Renderer::Impl::keepTiles(Frame& fr, const Batch& batch) {
    for (size_t m = 0; m < batch.refs.size(); ++m) {
        BrickRef& r = fr.refs[batch.refs[m]];
        const bool drawn = batch.launchOf[m] != SIZE_MAX;
        const size_t n = drawn ? size_t(r.rect[2]) * size_t(r.rect[3]) * 4 : 0;
        std::shared_ptr<TileImage> img = tileCache->make(n);
        img->x = r.rect[0], img->y = r.rect[1], img->w = r.rect[2], img->h = r.rect[3];
        if (drawn) {
            const size_t from = size_t(batch.launchTiles[batch.launchOf[m]].pixelOffset) * 4;
            img->rgba.assign(stageOut.data() + from, stageOut.data() + from + n);
        }
        r.tile = img;
        tileCache->insert(fr.level, r.identity, std::move(img));
    }
}

}  // namespace vs::render
