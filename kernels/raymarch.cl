// The brick ray marcher (issue 15, the scene's "method": "raymarch"): one ray per pixel through
// every brick of a chunk front to back, stopping per sample where the pixel is opaque. It takes
// the same samples as the splat kernels (render.cl) — bilinear on the sheets of a major axis, each
// owned by the brick whose voxel cell it falls in — through the same tables, cell classes and
// opacity correction, so the two methods differ only where a perspective ray's major axis differs
// from its brick's and in rounding. What it saves is the splat pass' cost per tile pixel: a pixel
// covered by n bricks is set up once instead of n times, and a ray stops at its opaque sample
// instead of at the end of the occlusion slab in front.
//
// Options: -DVS_RENDER_ISO, -DVS_RENDER_SHADE, as for the splat kernels; the kernel is named
// vs_render_raymarch[_iso][_shade].
#if defined(VS_RENDER_ISO) && defined(VS_RENDER_SHADE)
#define VS_MARCH_KERNEL vs_render_raymarch_iso_shade
#elif defined(VS_RENDER_ISO)
#define VS_MARCH_KERNEL vs_render_raymarch_iso
#elif defined(VS_RENDER_SHADE)
#define VS_MARCH_KERNEL vs_render_raymarch_shade
#else
#define VS_MARCH_KERNEL vs_render_raymarch
#endif

#include "render_sampling.cl"

// A work-item marches eight neighbouring pixels of one row of the chunk's rectangle (their rays in
// lockstep over the sheets of one axis: the one their middle rays run along most; any axis gives
// the right opacity, since the exponent is the world spacing of the sheets along each ray). Global
// size: ceil(w / 8) * h, padded to whole work-groups. `acc` holds each pixel's premultiplied colour
// from the chunks in front (zero before the first) and gets it back with this chunk's samples
// under it. Per sample the brick is looked up in brickOf; lanes in different bricks (at a brick
// seam) take their samples brick by brick. At each brick layer of the walk, a layer whose bricks
// under the lanes' rays all hold nothing to draw is skipped at once.
__kernel void VS_MARCH_KERNEL(__global const VsRenderFrame* f, __global const VsMarchChunk* ch,
                              __global const int* brickOf, __global const VsRenderTile* bricks,
                              __global const float* data, __global const uint* cells,
                              __global const float4* tf, __global const float4* table,
                              __global float4* acc, __global uint* splatCount) {
    const int lanes = 8;
    const int runs = (ch->rect[2] + lanes - 1) / lanes;
    const uint item = (uint)get_global_id(0);
    if (item >= (uint)(runs * ch->rect[3])) return;  // the padding
    const int ly = (int)(item / (uint)runs), lx0 = lanes * (int)(item % (uint)runs);
    const int py = ch->rect[1] + ly;
    const int8 lane = (int8)(0, 1, 2, 3, 4, 5, 6, 7);
    const int8 lx = lx0 + lane;
    const int8 valid = lx < ch->rect[2];
    const int8 px = ch->rect[0] + min(lx, ch->rect[2] - 1);  // lanes past the row repeat its end
    const int ortho = (f->flags & VS_RENDER_ORTHO) != 0;

    VsRay8 ray;
    const float8 worldPerT = vs_render_rays8(f, px, py, &ray);
    const float ax = fabs(ray.dx.s3 + ray.dx.s4), ay = fabs(ray.dy.s3 + ray.dy.s4);
    const float az = fabs(ray.dz.s3 + ray.dz.s4);
    const int m = ax >= ay && ax >= az ? 0 : (ay >= az ? 1 : 2), a1 = (m + 1) % 3, a2 = (m + 2) % 3;
    const float8 dm = vs_axis8(ray.dx, ray.dy, ray.dz, m);

    // What the chunks in front left in the pixels; a ray stops when what is left behind would add
    // under 1/4096 to its pixel.
    const int8 pix = py * (int)f->width + px;
    VsRgba8 c = vs_gather_rgba8(acc, pix, lanes);
    const float stop = 0.99976f;
    int8 live = valid & (fabs(dm) > 1e-12f) & (c.a <= stop);

    // Each ray clipped to the voxels the chunk's kept cells can reach.
    int8 k0, k1;
    live = vs_render_clip8(f, ch->clipLo, ch->clipHi, m, live, worldPerT, &ray, &k0, &k1);

    uint splats = 0;
    if (any(live)) {
        const int dimU = f->dims[a1], dimW = f->dims[a2];
        const int L = ch->brickLog2, B = 1 << L;
        const int gk = m == 0 ? 1 : (m == 1 ? ch->grid[0] : ch->grid[0] * ch->grid[1]);
        const int gu = a1 == 0 ? 1 : (a1 == 1 ? ch->grid[0] : ch->grid[0] * ch->grid[1]);
        const int gw = a2 == 0 ? 1 : (a2 == 1 ? ch->grid[0] : ch->grid[0] * ch->grid[1]);
        const int nU = ch->grid[a1], nW = ch->grid[a2];
        // The brick the last samples came from, and its layout in the sheet axes.
        int cur = -1;
        VsSheet8 r = vs_render_sheet_setup(f, data, bricks, m);
        int ownLoK = 0, ownLoU = 0, ownHiU = 0, ownLoW = 0, ownHiW = 0, useCells = 0;
        int ck = 0, cu = 0, cw = 0, useSheets = 0;
        __global const uint* cellBits = cells;
        for (int pass = 0; pass < 2; ++pass) {
            // The lanes walking this sheet order (front to back, so that a ray can stop early).
            int kFirst, kLast;
            int8 run = vs_render_walk8(live, pass, k0, k1, &ray, &kFirst, &kLast);
            if (!any(run)) continue;
            const int step = pass == 0 ? 1 : -1;
            for (int k = kFirst; step > 0 ? k <= kLast : k >= kLast; k += step) {
                const int layerStart = step > 0 ? (k & (B - 1)) == 0 : (k & (B - 1)) == B - 1;
                if (k == kFirst || layerStart) {
                    // The bricks of this layer the lanes' rays can meet before it ends (a ray's
                    // in-plane position is linear in k): none to draw, the layer is skipped.
                    const int kEnd = step > 0 ? min(k | (B - 1), kLast) : max(k & ~(B - 1), kLast);
                    float uLo, uHi, wLo, wHi;
                    vs_render_span8(&ray, run, k, kEnd, dimU, dimW, &uLo, &uHi, &wLo, &wHi);
                    const int u0 = clamp((int)floor(uLo) >> L, 0, nU - 1);
                    const int u1 = clamp((int)floor(uHi) >> L, 0, nU - 1);
                    const int w0 = clamp((int)floor(wLo) >> L, 0, nW - 1);
                    const int w1 = clamp((int)floor(wHi) >> L, 0, nW - 1);
                    const int layer = (k >> L) * gk;
                    int open = 0;
                    for (int bw = w0; bw <= w1 && !open; ++bw)
                        for (int bu = u0; bu <= u1; ++bu)
                            open |= brickOf[layer + bu * gu + bw * gw] >= 0;
                    if (!open) {
                        k = kEnd;
                        continue;
                    }
                }
                int8 act = run & (k0 <= k) & (k <= k1);
                const float8 rel = (float)k - ray.om;       // ray parameter times dm
                if (!ortho) act &= rel * ray.invDm > 0.0f;  // in front of the eye
                const float8 u = ray.ou + rel * ray.du, w = ray.ow + rel * ray.dw;
                if (cur >= 0) {  // within the brick the last samples came from
                    const float8 ahead = rel + (float)(VS_RENDER_PREFETCH_SHEETS * step);
                    vs_render_prefetch8(&r, k + VS_RENDER_PREFETCH_SHEETS * step,
                                        ray.ou + ahead * ray.du, ray.ow + ahead * ray.dw);
                }
                act &= ~((u < -0.5f) | (w < -0.5f) | (u > (float)dimU - 0.5f) |
                         (w > (float)dimW - 0.5f));
                // The voxel cell the sample falls in, and its brick. (u, w) clamped first, so
                // that a lane off the sheet converts a finite float; a lane on it keeps its value.
                const int8 iu =
                    clamp(convert_int8(floor(clamp(u, -1.0f, (float)dimU))), 0, dimU - 1);
                const int8 iw =
                    clamp(convert_int8(floor(clamp(w, -1.0f, (float)dimW))), 0, dimW - 1);
                const int8 bid = select(
                    (int8)(-1),
                    as_int8(vs_gather8u((__global const uint*)brickOf,
                                        (k >> L) * gk + (iu >> L) * gu + (iw >> L) * gw, lanes)),
                    act);
                int8 todo = act & (bid >= 0);
                while (any(todo)) {
                    // The lanes in one brick (all of them, but at a brick seam).
                    const int id = vs_hmin8(select((int8)(INT_MAX), bid, todo));
                    int8 sub = todo & (bid == id);
                    todo &= ~sub;
                    __global const VsRenderTile* t = bricks + id;
                    if (id != cur) {
                        cur = id;
                        r = vs_render_sheet_setup(f, data, t, m);
                        ownLoK = t->ownLo[m], ownLoU = t->ownLo[a1], ownHiU = t->ownHi[a1];
                        ownLoW = t->ownLo[a2], ownHiW = t->ownHi[a2];
                        useCells = (t->flags & VS_TILE_CELLS) != 0;
                        useSheets = t->major == m;  // the sheet mask is of the brick's major axis
                        const int3 cs = vs_render_cell_strides(t, m);
                        ck = cs.x, cu = cs.y, cw = cs.z;
                        cellBits = cells + t->cellOffset;
                    }
                    const int bit = k - ownLoK;
                    if (useSheets && !((t->sheetMask[bit >> 5] >> (bit & 31)) & 1u)) continue;
                    if (useCells) {
                        const int8 cell =
                            (bit >> VS_RENDER_CELL_LOG2) * ck +
                            ((clamp(iu, ownLoU, ownHiU - 1) - ownLoU) >> VS_RENDER_CELL_LOG2) * cu +
                            ((clamp(iw, ownLoW, ownHiW - 1) - ownLoW) >> VS_RENDER_CELL_LOG2) * cw;
                        sub &= ((vs_gather8u(cellBits, cell >> 5, lanes) >> as_uint8(cell & 31)) &
                                1u) != 0u;
                    }
                    if (!any(sub)) continue;
                    vs_render_take8(f, tf, table, data, t, &r, &ray, m, k, rel, u, w, sub, step,
                                    lanes, &c, &splats);
                    run &= ~(sub & (c.a > stop));  // early ray termination, per lane
                }
                if (!any(run)) break;
            }
        }
    }
    float rr[8], gg[8], bb[8], aa[8];
    vstore8(c.r, 0, rr), vstore8(c.g, 0, gg), vstore8(c.b, 0, bb), vstore8(c.a, 0, aa);
    const int n = min(lanes, ch->rect[2] - lx0);
    __global float4* row = acc + py * (int)f->width + ch->rect[0] + lx0;
    for (int i = 0; i < n; ++i) row[i] = (float4)(rr[i], gg[i], bb[i], aa[i]);
    if (splats) atomic_add(splatCount, splats);
}
