// Rendering kernels (DESIGN §5): the (mu, sigma) transfer-function table, sheet-buffered splatting
// of one brick per tile (isosurfaces and shading compiled in only when a scene asks), and the
// compositor that lays the tiles over each other in visibility order.
//
// Options: -DVS_RENDER_ISO (isosurface crossings inside the splat loop; the kernel is then named
// vs_render_splat_iso), -DVS_RENDER_SHADE (gradient shading; named ..._shade).
#include "shared/render.h"

// --- The (mu, sigma) table ---------------------------------------------------------------------

// Phi(zb) - Phi(za) for za <= zb without cancellation: erfc on the side of the tail.
static float vs_render_gauss_mass(float za, float zb) {
    const float k = 0.70710678118654752f;
    if (za + zb > 0.0f) return 0.5f * (erfc(za * k) - erfc(zb * k));
    return 0.5f * (erfc(-zb * k) - erfc(-za * k));
}

static float vs_render_gauss_pdf(float z) { return 0.39894228040143268f * exp(-0.5f * z * z); }

// T(mu, sigma) = integral of V(s) N(s; mu, sigma) over [valueMin, valueMax] / mass of the range,
// exactly for piecewise-linear V: premultiplied colour a(s) c(s) is quadratic on each segment and
// alpha a(s) linear, and the Gaussian's moments over an interval have closed forms. `points` is
// the function on the range: value, r, g, b, a per point, first at valueMin, last at valueMax.
// Column 0 (sigma = 0) is V(mu) itself. Global size: (muSize, sigmaSize).
__kernel void vs_render_gaussian_table(__global const float* points, uint pointCount,
                                       float valueMin, float valueMax, float sigmaMax, uint muSize,
                                       uint sigmaSize, __global float4* table) {
    const uint i = get_global_id(0), j = get_global_id(1);
    if (i >= muSize || j >= sigmaSize) return;
    const float t = muSize > 1 ? (float)i / (float)(muSize - 1) : 0.0f;
    const float mu = valueMin + t * (valueMax - valueMin);
    const float q = sigmaSize > 1 ? (float)j / (float)(sigmaSize - 1) : 0.0f;
    const float sigma = sigmaMax * q * q;
    float4 acc = (float4)(0.0f);
    if (sigma <= 0.0f) {
        // V(mu): the segment holding mu, linear inside it.
        uint k = 0;
        while (k + 2 < pointCount && points[5 * (k + 1)] < mu) ++k;
        __global const float* p0 = points + 5 * k;
        __global const float* p1 = points + 5 * (k + 1);
        const float span = p1[0] - p0[0];
        const float f = span > 0.0f ? clamp((mu - p0[0]) / span, 0.0f, 1.0f) : 0.0f;
        const float a = mix(p0[4], p1[4], f);
        acc = (float4)(a * mix(p0[1], p1[1], f), a * mix(p0[2], p1[2], f), a * mix(p0[3], p1[3], f),
                       a);
    } else {
        const float inv = 1.0f / sigma;
        for (uint k = 0; k + 1 < pointCount; ++k) {
            __global const float* p0 = points + 5 * k;
            __global const float* p1 = points + 5 * (k + 1);
            const float span = p1[0] - p0[0];
            if (!(span > 0.0f)) continue;
            const float za = clamp((p0[0] - mu) * inv, -40.0f, 40.0f);
            const float zb = clamp((p1[0] - mu) * inv, -40.0f, 40.0f);
            const float i0 = vs_render_gauss_mass(za, zb);
            const float pa = vs_render_gauss_pdf(za), pb = vs_render_gauss_pdf(zb);
            const float i1 = pa - pb;                   // integral of z phi
            const float i2 = i0 - (zb * pb - za * pa);  // integral of z^2 phi
            // Each channel re-centred at mu: x(s) = x0 + x1 (s - mu), s - mu = sigma z.
            const float aSlope = (p1[4] - p0[4]) / span;
            const float a0 = p0[4] + aSlope * (mu - p0[0]);
            const float a1 = aSlope * sigma;
            float4 c;
            for (int ch = 0; ch < 3; ++ch) {
                const float cSlope = (p1[1 + ch] - p0[1 + ch]) / span;
                const float c0 = p0[1 + ch] + cSlope * (mu - p0[0]);
                const float c1 = cSlope * sigma;
                const float v = a0 * c0 * i0 + (a0 * c1 + a1 * c0) * i1 + a1 * c1 * i2;
                if (ch == 0)
                    c.x = v;
                else if (ch == 1)
                    c.y = v;
                else
                    c.z = v;
            }
            c.w = a0 * i0 + a1 * i1;
            acc += c;
        }
        const float za = clamp((valueMin - mu) * inv, -40.0f, 40.0f);
        const float zb = clamp((valueMax - mu) * inv, -40.0f, 40.0f);
        const float mass = vs_render_gauss_mass(za, zb);
        acc = mass > 0.0f ? acc / mass : (float4)(0.0f);
        acc = clamp(acc, 0.0f, 1.0f);
    }
    table[i * sigmaSize + j] = acc;
}

// --- Splatting -----------------------------------------------------------------------------------
//
// One algorithm for both splat kernels: a work-item draws L neighbouring pixels of one tile row,
// their rays walking the brick's sheets in lockstep (L = 1: vs_render_splat, one pixel per
// work-item; L = 8: vs_render_splat_x8). On this CPU back end a work-item runs as scalar code (a
// data-dependent ray loop does not vectorise across work-items), so the lanes are explicit:
// float8 values and int8 masks, one lane per pixel, lanes from L on never live. L is a constant
// where each kernel calls vs_render_splat_lanes (always inlined), so each kernel is its own
// specialised copy: the one-pixel copy loads one lane where the eight-lane copy gathers eight.
// Kernel names follow the options: vs_render_splat[_x8][_iso][_shade].
#if defined(VS_RENDER_ISO) && defined(VS_RENDER_SHADE)
#define VS_SPLAT_KERNEL vs_render_splat_iso_shade
#define VS_SPLAT_X8_KERNEL vs_render_splat_x8_iso_shade
#elif defined(VS_RENDER_ISO)
#define VS_SPLAT_KERNEL vs_render_splat_iso
#define VS_SPLAT_X8_KERNEL vs_render_splat_x8_iso
#elif defined(VS_RENDER_SHADE)
#define VS_SPLAT_KERNEL vs_render_splat_shade
#define VS_SPLAT_X8_KERNEL vs_render_splat_x8_shade
#else
#define VS_SPLAT_KERNEL vs_render_splat
#define VS_SPLAT_X8_KERNEL vs_render_splat_x8
#endif

#include "render_sampling.cl"

// --- The splat kernels ---------------------------------------------------------------------------

// The splat kernels' arguments (both kernels take the same, so the host sets them alike).
#define VS_SPLAT_ARGS                                                                          \
    __global const VsRenderTile *tiles, __global const uint *itemStart,                        \
        __global const uint *groupTile, __global const float *data, __global const float4 *tf, \
        __global const float4 *table, __global const VsRenderFrame *f, __global float4 *out,   \
        __global uint *splatCount, __global const uint *cells, __global const float *prior
#define VS_SPLAT_ARG_NAMES \
    tiles, itemStart, groupTile, data, tf, table, f, out, splatCount, cells, prior

// A work-group belongs to one tile (groupTile[g] is the tile of work-group g); tile t's
// work-items are numbered from itemStart[t], one per run of `lanes` pixels of a tile row, padded
// to whole work-groups. Each pixel composites, front to back, the sheets of its brick that its ray
// crosses: on sheet k (the slice k of the tile's major axis) the voxels' footprints are bilinear,
// so the sheet's value at the ray is the bilinear interpolation of its voxels there (Westover's
// sheet buffer, gathered per pixel instead of scattered per voxel). Each sheet sample belongs to
// the brick owning the voxel cell it falls in, so every sample of the volume is drawn exactly once
// over all tiles. Opacity is corrected for the world distance between sheets along the ray:
// alpha' = 1 - (1 - alpha)^(distance / level-0 voxel length). `prior` (VS_RENDER_OCCLUSION) is the
// image's opacity in front of this tile, per pixel. With VS_TILE_CELLS, `cells` holds one bit per
// VS_RENDER_CELL^3 cell of the owned voxels (at the tile's cellOffset, x fastest): a sample in a
// clear cell can show nothing and is not taken (one lane: a slab of clear cells is skipped at
// once). Lanes whose rays run towards opposite ends of the major axis (a perspective
// eye beside the brick's sheets) cannot share a sheet order: the lanes running towards +k walk
// first, then the others, each group in lockstep.
VS_INLINE void vs_render_splat_lanes(VS_SPLAT_ARGS, const int lanes) {
    const uint tile = groupTile[get_group_id(0)];
    __global const VsRenderTile* t = tiles + tile;
    const uint inTile = (uint)get_global_id(0) - itemStart[tile];
    const int runs = (t->rect[2] + lanes - 1) / lanes;
    if (inTile >= (uint)(runs * t->rect[3])) return;  // the group's padding
    const int ly = (int)(inTile / (uint)runs), lx0 = lanes * (int)(inTile % (uint)runs);
    const int py = t->rect[1] + ly;
    const int8 lane = (int8)(0, 1, 2, 3, 4, 5, 6, 7);
    const int8 lx = lx0 + lane;
    const int8 valid = (lane < lanes) & (lx < t->rect[2]);
    const int8 px = t->rect[0] + min(lx, t->rect[2] - 1);  // lanes past the row repeat its end
    const int ortho = (f->flags & VS_RENDER_ORTHO) != 0;

    VsRay8 ray;
    const float8 worldPerT = vs_render_rays8(f, px, py, &ray);
    const int m = t->major, a1 = (m + 1) % 3, a2 = (m + 2) % 3;
    const float8 dm = vs_axis8(ray.dx, ray.dy, ray.dz, m);
    // Early ray termination: stop when what is left behind would add under 1/4096 to the
    // pixel, counting (VS_RENDER_OCCLUSION) the opacity of the tiles in front of this one.
    float8 stop = (float8)(0.99976f);
    if (f->flags & VS_RENDER_OCCLUSION)
        stop = 1.0f - (1.0f - 0.99976f) /
                          max(1.0f - vs_gather8(prior, py * (int)f->width + px, lanes), 1e-30f);
    int8 live = valid & (fabs(dm) > 1e-12f) & (stop > 0.0f);
    // The sheets whose samples can fall in the owned region where something can show.
    int8 k0, k1;
    live = vs_render_clip8(f, t->clipLo, t->clipHi, m, live, worldPerT, &ray, &k0, &k1);

    VsRgba8 acc;
    acc.r = acc.g = acc.b = acc.a = (float8)(0.0f);
    uint splats = 0;
    if (any(live)) {
        const float8 om = ray.om, ou = ray.ou, ow = ray.ow, du = ray.du, dw = ray.dw;
        const float8 invDm = ray.invDm;
        const int dimU = f->dims[a1], dimW = f->dims[a2];
        const VsSheet8 r = vs_render_sheet_setup(f, data, t, m);
        const int ownLoK = t->ownLo[m], ownLoU = t->ownLo[a1], ownHiU = t->ownHi[a1];
        const int ownLoW = t->ownLo[a2], ownHiW = t->ownHi[a2];
        // The cell bits: cell (cx, cy, cz) of the owned voxels, strides in the sheet axes.
        const int useCells = (t->flags & VS_TILE_CELLS) != 0;
        const int3 cs = vs_render_cell_strides(t, m);
        const int ck = cs.x, cu = cs.y, cw = cs.z;
        const int ncu = (ownHiU - ownLoU + VS_RENDER_CELL - 1) >> VS_RENDER_CELL_LOG2;
        const int ncw = (ownHiW - ownLoW + VS_RENDER_CELL - 1) >> VS_RENDER_CELL_LOG2;
        __global const uint* cellBits = cells + t->cellOffset;
        for (int pass = 0; pass < 2; ++pass) {
            // The lanes walking this sheet order (front to back, so that a ray can stop early).
            int kFirst, kLast;
            int8 run = vs_render_walk8(live, pass, k0, k1, &ray, &kFirst, &kLast);
            if (!any(run)) continue;
            const int step = pass == 0 ? 1 : -1;
            for (int k = kFirst; step > 0 ? k <= kLast : k >= kLast; k += step) {
                const int bit = k - ownLoK;
                const int slabStart = step > 0 ? (bit & (VS_RENDER_CELL - 1)) == 0
                                               : (bit & (VS_RENDER_CELL - 1)) == VS_RENDER_CELL - 1;
                if (lanes == 1 && useCells && (k == kFirst || slabStart)) {
                    // A whole slab of cells (VS_RENDER_CELL sheets) first: the cells the ray
                    // passes in its sheets lie between its cells at the slab's first and last
                    // sheet on the walk (a ray's in-plane position is linear in k); when all are
                    // clear the slab is skipped at once. (Written for any lane count, over the
                    // rectangle of the lanes' cells; for eight lanes that rectangle's test cost
                    // more than it saved, so they take the per-sheet test below alone.)
                    const int slab = bit >> VS_RENDER_CELL_LOG2;
                    const int kEnd =
                        step > 0 ? min(ownLoK + VS_RENDER_CELL * slab + VS_RENDER_CELL - 1, kLast)
                                 : max(ownLoK + VS_RENDER_CELL * slab, kLast);
                    float uLo, uHi, wLo, wHi;
                    vs_render_span8(&ray, run, k, kEnd, dimU, dimW, &uLo, &uHi, &wLo, &wHi);
                    const int u0 =
                        clamp(((int)floor(uLo) - ownLoU) >> VS_RENDER_CELL_LOG2, 0, ncu - 1);
                    const int u1 =
                        clamp(((int)floor(uHi) - ownLoU) >> VS_RENDER_CELL_LOG2, 0, ncu - 1);
                    const int w0 =
                        clamp(((int)floor(wLo) - ownLoW) >> VS_RENDER_CELL_LOG2, 0, ncw - 1);
                    const int w1 =
                        clamp(((int)floor(wHi) - ownLoW) >> VS_RENDER_CELL_LOG2, 0, ncw - 1);
                    uint open = 0;
                    for (int cwi = w0; cwi <= w1; ++cwi)
                        for (int cui = u0; cui <= u1; ++cui) {
                            const int c = slab * ck + cui * cu + cwi * cw;
                            open |= (cellBits[c >> 5] >> (c & 31)) & 1u;
                        }
                    if (!open) {
                        k = kEnd;
                        continue;
                    }
                }
                if (!((t->sheetMask[bit >> 5] >> (bit & 31)) & 1u)) continue;
                int8 act = run & (k0 <= k) & (k <= k1);
                const float8 rel = (float)k - om;  // ray parameter times dm
                {
                    const float8 ahead = rel + (float)(VS_RENDER_PREFETCH_SHEETS * step);
                    vs_render_prefetch8(&r, k + VS_RENDER_PREFETCH_SHEETS * step, ou + ahead * du,
                                        ow + ahead * dw);
                }
                if (!ortho) act &= rel * invDm > 0.0f;  // in front of the eye
                const float8 u = ou + rel * du, w = ow + rel * dw;
                act &= ~((u < -0.5f) | (w < -0.5f) | (u > (float)dimU - 0.5f) |
                         (w > (float)dimW - 0.5f));
                // Ownership of the sample: the voxel cell it falls in. (u, w) clamped first, so
                // that a lane off the sheet converts a finite float; a lane on it keeps its value.
                const int8 iu =
                    clamp(convert_int8(floor(clamp(u, -1.0f, (float)dimU))), 0, dimU - 1);
                const int8 iw =
                    clamp(convert_int8(floor(clamp(w, -1.0f, (float)dimW))), 0, dimW - 1);
                act &= (iu >= ownLoU) & (iu < ownHiU) & (iw >= ownLoW) & (iw < ownHiW);
                if (useCells && any(act)) {
                    const int8 c =
                        (bit >> VS_RENDER_CELL_LOG2) * ck +
                        ((clamp(iu, ownLoU, ownHiU - 1) - ownLoU) >> VS_RENDER_CELL_LOG2) * cu +
                        ((clamp(iw, ownLoW, ownHiW - 1) - ownLoW) >> VS_RENDER_CELL_LOG2) * cw;
                    act &= ((vs_gather8u(cellBits, c >> 5, lanes) >> as_uint8(c & 31)) & 1u) != 0u;
                }
                if (!any(act)) continue;
                const int8 take = act;  // the lanes that take a sample at sheet k
                act = vs_render_take8(f, tf, table, data, t, &r, &ray, m, k, rel, u, w, take, step,
                                      lanes, &acc, &splats);
#ifndef VS_RENDER_ISO
                if (!any(act)) continue;
#endif
                run &= ~(take & (acc.a > stop));  // early ray termination, per lane
                if (!any(run)) break;
            }
        }
    }
    float rr[8], gg[8], bb[8], aa[8];
    vstore8(acc.r, 0, rr), vstore8(acc.g, 0, gg), vstore8(acc.b, 0, bb), vstore8(acc.a, 0, aa);
    const int n = min(lanes, t->rect[2] - lx0);
    __global float4* row = out + t->pixelOffset + (uint)(ly * t->rect[2] + lx0);
    for (int i = 0; i < n; ++i) row[i] = (float4)(rr[i], gg[i], bb[i], aa[i]);
    if (splats) atomic_add(splatCount, splats);
}

__kernel void VS_SPLAT_KERNEL(VS_SPLAT_ARGS) { vs_render_splat_lanes(VS_SPLAT_ARG_NAMES, 1); }

__kernel void VS_SPLAT_X8_KERNEL(VS_SPLAT_ARGS) { vs_render_splat_lanes(VS_SPLAT_ARG_NAMES, 8); }

// --- Compositing ---------------------------------------------------------------------------------

// One work-item per image pixel of one 16x16 block grid: the pixel's block lists the tiles that
// may cover it, front to back; each covering tile goes under what is already there (premultiplied
// "under" = "over" read back to front). A frame may composite its tiles in several launches, front
// to back, so that it need not hold them all (composite.cpp): with `resume` a launch starts from
// the premultiplied pixel the last one left in `out`, else from nothing; with `finish` it puts
// the background under everything and writes the frame's pixel. Each pixel takes the same steps
// in the same order however the tiles are split. Global size: (width, height) rounded up to 16.
__kernel void vs_render_composite(__global const float4* tilePixels,
                                  __global const VsRenderTile* tiles,
                                  __global const uint* blockStart, __global const uint* blockTiles,
                                  uint blocksX, uint width, uint height, float4 background,
                                  uint straight, uint resume, uint finish, __global float4* out) {
    const uint x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    const uint block = (y / 16) * blocksX + x / 16;
    float4 acc = resume ? out[y * width + x] : (float4)(0.0f);
    for (uint i = blockStart[block]; i < blockStart[block + 1]; ++i) {
        __global const VsRenderTile* t = tiles + blockTiles[i];
        const int lx = (int)x - t->rect[0], ly = (int)y - t->rect[1];
        if (lx < 0 || ly < 0 || lx >= t->rect[2] || ly >= t->rect[3]) continue;
        const float4 c = tilePixels[t->pixelOffset + (uint)(ly * t->rect[2] + lx)];
        acc += (1.0f - acc.w) * c;
    }
    if (!finish) {
        out[y * width + x] = acc;
        return;
    }
    const float4 px = acc + (1.0f - acc.w) * background;
    // Straight alpha for callers that want it (PNG, numpy): divided here, while the pixel is in
    // a register, instead of in a second pass over the image on the host.
    out[y * width + x] =
        straight ? (px.w > 0.0f ? (float4)(px.xyz / px.w, px.w) : (float4)(0.0f)) : px;
}

// --- Layout check
// ----------------------------------------------------------------------------------

// sizeof and the offsets of the shared render structs as this compiler lays them out, for the
// host to compare with its own (the splat kernel indexes VsRenderTile arrays by its size).
__kernel void vs_render_layout(__global uint* out) {
    if (get_global_id(0) != 0) return;
    out[0] = (uint)sizeof(VsRenderFrame);
    out[1] = (uint) __builtin_offsetof(VsRenderFrame, width);
    out[2] = (uint) __builtin_offsetof(VsRenderFrame, isoValue);
    out[3] = (uint) __builtin_offsetof(VsRenderFrame, isoColor);
    out[4] = (uint)sizeof(VsRenderTile);
    out[5] = (uint) __builtin_offsetof(VsRenderTile, boxLo);
    out[6] = (uint) __builtin_offsetof(VsRenderTile, uniformMu);
    out[7] = (uint) __builtin_offsetof(VsRenderTile, cellOffset);
    out[8] = (uint) __builtin_offsetof(VsRenderTile, sheetMask);
    out[9] = (uint) __builtin_offsetof(VsRenderTile, clipLo);
    out[10] = (uint) __builtin_offsetof(VsRenderTile, clipHi);
    out[11] = (uint) __builtin_offsetof(VsRenderFrame, opacityFloor);
}
