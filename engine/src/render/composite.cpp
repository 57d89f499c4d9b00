// Compositing: the frame's tiles, back to front, laid over the background by the compositor
// kernel, which walks per 16x16 screen block the list of tiles that cover it (front to back);
// plus the double reference the tests compare it with. Under a tight memory budget the splat pass
// composites the tiles it has drawn so far and lets go of them (flushTiles), so that a frame
// never holds all its tiles at once: a level-0 frame of an 8 GiB store held 147.5 MB of tiles,
// and a copy of them here, past its 256 MiB budget that way.
#include <algorithm>
#include <cstring>
#include <limits>
#include <numeric>

#include "references.h"
#include "renderer_impl.h"

namespace vs::render {
namespace {

constexpr int kBlock = 16;  // compositor screen blocks (kernel constant)

/// Packs `tiles` (back to front) and the per-block lists (front to back) and runs the compositor:
/// under what `out` holds from the last launch with `resume`, from nothing without. With `rgba`
/// the launch finishes the frame (background, straight alpha if asked) and downloads width *
/// height RGBA into it; without, `out` keeps the premultiplied pixels for the next launch. `pix`
/// and `out` are reused staging. Returns the bytes of tile pixels composited.
Result<uint64_t> compositeTiles(ClContext& ctx, ClKernel& k,
                                const std::vector<const TileImage*>& tiles, int W, int H,
                                const std::array<float, 4>& bg, bool straight, bool resume,
                                HostBuffer<float>& pix, ClBuffer& out, float* rgba) {
    std::vector<VsRenderTile> desc(tiles.size());
    uint64_t total = 0;
    for (size_t i = 0; i < tiles.size(); ++i) {
        const TileImage& t = *tiles[i];
        desc[i].rect[0] = t.x, desc[i].rect[1] = t.y, desc[i].rect[2] = t.w, desc[i].rect[3] = t.h;
        desc[i].pixelOffset = uint32_t(total);
        total += uint64_t(t.w) * uint64_t(t.h);
    }
    if (total > std::numeric_limits<uint32_t>::max())
        return resourceExhausted("render: more than 2^32 tile pixels in one frame");
    pix.resize(std::max<uint64_t>(total, 1) * 4);
    for (size_t i = 0; i < tiles.size(); ++i)
        std::memcpy(pix.data() + size_t(desc[i].pixelOffset) * 4, tiles[i]->rgba.data(),
                    tiles[i]->rgba.size() * sizeof(float));
    const int bx = (W + kBlock - 1) / kBlock, by = (H + kBlock - 1) / kBlock;
    std::vector<uint32_t> count(size_t(bx) * by + 1, 0);
    auto forBlocks = [&](const VsRenderTile& t, auto&& f) {
        for (int y = t.rect[1] / kBlock; y <= (t.rect[1] + t.rect[3] - 1) / kBlock; ++y)
            for (int x = t.rect[0] / kBlock; x <= (t.rect[0] + t.rect[2] - 1) / kBlock; ++x)
                f(size_t(y) * bx + x);
    };
    for (const VsRenderTile& t : desc) forBlocks(t, [&](size_t b) { ++count[b + 1]; });
    std::partial_sum(count.begin(), count.end(), count.begin());
    std::vector<uint32_t> list(std::max<uint32_t>(count.back(), 1));
    std::vector<uint32_t> fill(count.begin(), count.end() - 1);
    for (size_t ii = tiles.size(); ii-- > 0;)  // front to back
        forBlocks(desc[ii], [&](size_t b) { list[fill[b]++] = uint32_t(ii); });
    if (desc.empty()) desc.resize(1);
    VS_ASSIGN_OR_RETURN(ClBuffer pixBuf,
                        ClBuffer::wrapHost(ctx, pix.data(), pix.size() * sizeof(float)));
    VS_ASSIGN_OR_RETURN(ClBuffer descBuf, ClBuffer::fromVector(ctx, desc, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer startBuf,
                        ClBuffer::fromVector(ctx, count, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer listBuf, ClBuffer::fromVector(ctx, list, BufferAccess::kReadOnly));
    const cl_float4 bgp = {{bg[0] * bg[3], bg[1] * bg[3], bg[2] * bg[3], bg[3]}};
    VS_RETURN_IF_ERROR(launch(ctx, k, NDRange(size_t(bx) * kBlock, size_t(by) * kBlock),
                              NDRange(kBlock, kBlock), pixBuf, descBuf, startBuf, listBuf,
                              cl_uint(bx), cl_uint(W), cl_uint(H), bgp, cl_uint(straight ? 1 : 0),
                              cl_uint(resume ? 1 : 0), cl_uint(rgba ? 1 : 0), out));
    // The launch reads `pix` in place (a host buffer): it must be done before the next launch
    // refills it (the download waits for it when the frame is finished).
    VS_RETURN_IF_ERROR(rgba ? out.download(rgba, size_t(W) * H * 16) : ctx.finish());
    return total * 16;
}

}  // namespace

Status Renderer::Impl::compositeRange(Frame& fr, size_t lo, uint64_t held, float* rgba,
                                      FrameStats& st) {
    const auto t0 = Clock::now();
    st.tileBytesHeld = std::max(st.tileBytesHeld, held);
    std::vector<const TileImage*> sorted;  // order[lo, composedFrom), back to front
    sorted.reserve(fr.composedFrom - lo);
    for (size_t o = lo; o < fr.composedFrom; ++o) {
        const TileImage* t = fr.refs[fr.order[o]].tile.get();
        if (t->w > 0 && t->h > 0) sorted.push_back(t);
    }
    VS_ASSIGN_OR_RETURN(ClKernel * k, kernel("render", "vs_render_composite", ""));
    VS_ASSIGN_OR_RETURN(ClBuffer * out, grown(compositeOut, size_t(fr.width) * fr.height * 16));
    VS_ASSIGN_OR_RETURN(
        const uint64_t bytes,
        compositeTiles(*ctx, *k, sorted, fr.width, fr.height, scene.image.background,
                       fr.straightAlpha, fr.composedAny, stagePix, *out, rgba));
    st.tileBytes += bytes;
    fr.composedAny = true;
    if (!rgba)  // composited: the frame lets go of them (the tile cache may still keep them)
        for (size_t o = lo; o < fr.composedFrom; ++o) fr.refs[fr.order[o]].tile.reset();
    fr.composedFrom = lo;
    fr.composeMs += msSince(t0);
    return Status::Ok();
}

uint64_t Renderer::Impl::heldTileBytes(const Frame& fr, size_t lo) const {
    uint64_t bytes = 0;
    for (size_t o = lo; o < fr.composedFrom; ++o)
        bytes += fr.refs[fr.order[o]].tile->rgba.size() * sizeof(float);
    return bytes;
}

Status Renderer::Impl::flushTiles(Frame& fr, size_t lo, FrameStats& st) {
    // A sixteenth of the budget: a frame in core (the tiles of a 256^3 volume at 512x512 are
    // about 15 MiB, the default budget 1 GiB) composites once, at the end, as before.
    const uint64_t held = heldTileBytes(fr, lo);
    if (held <= std::max<uint64_t>(budget / 16, 1)) return Status::Ok();
    return compositeRange(fr, lo, held, nullptr, st);
}

Status Renderer::Impl::composite(Frame& fr, float* rgba, FrameStats& st) {
    VS_RETURN_IF_ERROR(compositeRange(fr, 0, heldTileBytes(fr, 0), rgba, st));
    st.passes.push_back("composite");
    st.passMs["composite"] = fr.composeMs;
    return Status::Ok();
}

std::vector<float> compositeReference(const std::vector<TileImage>& tiles, int width, int height,
                                      const std::array<float, 4>& bg) {
    std::vector<double> acc(size_t(width) * height * 4);
    const double b[4] = {double(bg[0]) * bg[3], double(bg[1]) * bg[3], double(bg[2]) * bg[3],
                         double(bg[3])};
    for (size_t p = 0; p < size_t(width) * height; ++p)
        for (int c = 0; c < 4; ++c) acc[4 * p + c] = b[c];
    for (const TileImage& t : tiles)  // back to front: over
        for (int y = 0; y < t.h; ++y)
            for (int x = 0; x < t.w; ++x) {
                const int X = t.x + x, Y = t.y + y;
                if (X < 0 || Y < 0 || X >= width || Y >= height) continue;
                const float* s = t.rgba.data() + 4 * (size_t(y) * t.w + x);
                double* d = acc.data() + 4 * (size_t(Y) * width + X);
                for (int c = 0; c < 4; ++c) d[c] = s[c] + (1.0 - s[3]) * d[c];
            }
    return std::vector<float>(acc.begin(), acc.end());
}

Result<std::vector<float>> compositeOnDevice(ClContext& ctx, const std::vector<TileImage>& tiles,
                                             int width, int height,
                                             const std::array<float, 4>& bg) {
    std::vector<const TileImage*> ptrs;
    for (size_t i = 0; i < tiles.size(); ++i) {
        const TileImage& t = tiles[i];
        if (t.x < 0 || t.y < 0 || t.w <= 0 || t.h <= 0 || t.x + t.w > width || t.y + t.h > height ||
            t.rgba.size() != size_t(t.w) * t.h * 4)
            return invalidArgument("compositeOnDevice: tile " + std::to_string(i) +
                                   " is not a rectangle inside the image");
        ptrs.push_back(&t);
    }
    VS_ASSIGN_OR_RETURN(ClKernel * k, ctx.programs().kernel("render", "vs_render_composite"));
    VS_ASSIGN_OR_RETURN(ClBuffer out, ClBuffer::create(ctx, size_t(width) * height * 16));
    HostBuffer<float> pix;
    std::vector<float> rgba(size_t(width) * height * 4);
    VS_RETURN_IF_ERROR(
        compositeTiles(ctx, *k, ptrs, width, height, bg, false, false, pix, out, rgba.data())
            .status());
    return rgba;
}

}  // namespace vs::render
