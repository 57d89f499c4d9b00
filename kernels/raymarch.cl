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

VS_INLINE int8 vs_gather8i(__global const int* p, int8 i) {
    return (int8)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7]);
}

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

    // The rays through the lanes' pixels in the level's voxel space.
    const float8 a = 2.0f * (convert_float8(px) + 0.5f) / (float)f->width - 1.0f;
    const float b = 1.0f - 2.0f * ((float)py + 0.5f) / (float)f->height;
    VsRay8 ray;
    if (ortho) {
        ray.ox = f->origin[0] + a * f->right[0] + b * f->up[0];
        ray.oy = f->origin[1] + a * f->right[1] + b * f->up[1];
        ray.oz = f->origin[2] + a * f->right[2] + b * f->up[2];
        ray.dx = (float8)(f->forward[0]), ray.dy = (float8)(f->forward[1]);
        ray.dz = (float8)(f->forward[2]);
    } else {
        ray.ox = (float8)(f->origin[0]), ray.oy = (float8)(f->origin[1]);
        ray.oz = (float8)(f->origin[2]);
        ray.dx = f->forward[0] + a * f->right[0] + b * f->up[0];
        ray.dy = f->forward[1] + a * f->right[1] + b * f->up[1];
        ray.dz = f->forward[2] + a * f->right[2] + b * f->up[2];
    }
    const float8 worldPerT =
        sqrt(f->worldPerT[0] + f->worldPerT[1] * a * a + f->worldPerT[2] * b * b);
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

    // Each ray clipped to the voxels the chunk's kept cells can reach (in-plane extended by half a
    // voxel at the volume's faces, where the footprints end; sheets clipLo .. clipHi - 1).
    float8 tmin = ortho ? (float8)(-INFINITY) : (float8)(0.0f), tmax = (float8)(INFINITY);
    for (int axis = 0; axis < 3; ++axis) {
        float bl = (float)ch->clipLo[axis], bh = (float)ch->clipHi[axis];
        if (axis != m) {
            if (ch->clipLo[axis] == 0) bl = -0.5f;
            if (ch->clipHi[axis] == f->dims[axis]) bh = (float)f->dims[axis] - 0.5f;
        } else {
            bh -= 1.0f;
        }
        const float8 oc = vs_axis8(ray.ox, ray.oy, ray.oz, axis);
        const float8 dc = vs_axis8(ray.dx, ray.dy, ray.dz, axis);
        const int8 flat = fabs(dc) < 1e-20f;
        tmax = select(tmax, (float8)(-INFINITY), flat & ((oc < bl) | (oc > bh)));
        const float8 t0 = (bl - oc) / dc, t1 = (bh - oc) / dc;
        tmin = select(max(tmin, min(t0, t1)), tmin, flat);
        tmax = select(min(tmax, max(t0, t1)), tmax, flat);
    }
    live &= tmin <= tmax;
    // Lanes that are not live get finite stand-ins, so that nothing below meets inf or NaN.
    const float8 dmL = select((float8)(1.0f), dm, live);
    tmin = select((float8)(0.0f), tmin, live), tmax = select((float8)(0.0f), tmax, live);
    ray.om = select((float8)(0.0f), vs_axis8(ray.ox, ray.oy, ray.oz, m), live);
    int8 k0 = convert_int8(ceil(ray.om + min(tmin * dmL, tmax * dmL) - 1e-4f));
    int8 k1 = convert_int8(floor(ray.om + max(tmin * dmL, tmax * dmL) + 1e-4f));
    k0 = max(k0, ch->clipLo[m]);
    k1 = min(k1, ch->clipHi[m] - 1);
    live &= k0 <= k1;

    uint splats = 0;
    if (any(live)) {
        ray.exponent = worldPerT / fabs(dmL);  // level-0 voxel lengths per sheet
        ray.ou = select((float8)(0.0f), vs_axis8(ray.ox, ray.oy, ray.oz, a1), live);
        ray.ow = select((float8)(0.0f), vs_axis8(ray.ox, ray.oy, ray.oz, a2), live);
        ray.invDm = 1.0f / dmL;
        ray.du = select((float8)(0.0f), vs_axis8(ray.dx, ray.dy, ray.dz, a1) * ray.invDm, live);
        ray.dw = select((float8)(0.0f), vs_axis8(ray.dx, ray.dy, ray.dz, a2) * ray.invDm, live);
#ifdef VS_RENDER_SHADE
        {
            const float8 il = rsqrt(ray.dx * ray.dx + ray.dy * ray.dy + ray.dz * ray.dz);
            ray.view.x = ray.dx * il, ray.view.y = ray.dy * il, ray.view.z = ray.dz * il;
        }
#endif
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
        const int8 forward = dmL > 0.0f;
        for (int pass = 0; pass < 2; ++pass) {
            // The lanes walking this sheet order (front to back, so that a ray can stop early).
            int8 run = live & (pass == 0 ? forward : ~forward);
            if (!any(run)) continue;
            const int step = pass == 0 ? 1 : -1;
            const int kFirst = step > 0 ? vs_hmin8(select((int8)(INT_MAX), k0, run))
                                        : vs_hmax8(select((int8)(INT_MIN), k1, run));
            const int kLast = step > 0 ? vs_hmax8(select((int8)(INT_MIN), k1, run))
                                       : vs_hmin8(select((int8)(INT_MAX), k0, run));
            for (int k = kFirst; step > 0 ? k <= kLast : k >= kLast; k += step) {
                const int layerStart = step > 0 ? (k & (B - 1)) == 0 : (k & (B - 1)) == B - 1;
                if (k == kFirst || layerStart) {
                    // The bricks of this layer the lanes' rays can meet before it ends (a ray's
                    // in-plane position is linear in k): none to draw, the layer is skipped.
                    const int kEnd = step > 0 ? min(k | (B - 1), kLast) : max(k & ~(B - 1), kLast);
                    const float8 ra = (float)k - ray.om, rb = (float)kEnd - ray.om;
                    const float8 ua = ray.ou + ra * ray.du, ub = ray.ou + rb * ray.du;
                    const float8 wa = ray.ow + ra * ray.dw, wb = ray.ow + rb * ray.dw;
                    const float uLo = clamp(vs_hminf8(select((float8)(INFINITY), min(ua, ub), run)),
                                            -1.0f, (float)dimU);
                    const float uHi =
                        clamp(vs_hmaxf8(select((float8)(-INFINITY), max(ua, ub), run)), -1.0f,
                              (float)dimU);
                    const float wLo = clamp(vs_hminf8(select((float8)(INFINITY), min(wa, wb), run)),
                                            -1.0f, (float)dimW);
                    const float wHi =
                        clamp(vs_hmaxf8(select((float8)(-INFINITY), max(wa, wb), run)), -1.0f,
                              (float)dimW);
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
                    vs_gather8i(brickOf, (k >> L) * gk + (iu >> L) * gu + (iw >> L) * gw), act);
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
                        const int ncx =
                            (t->ownHi[0] - t->ownLo[0] + VS_RENDER_CELL - 1) >> VS_RENDER_CELL_LOG2;
                        const int ncxy = ncx * ((t->ownHi[1] - t->ownLo[1] + VS_RENDER_CELL - 1) >>
                                                VS_RENDER_CELL_LOG2);
                        ck = m == 0 ? 1 : (m == 1 ? ncx : ncxy);
                        cu = a1 == 0 ? 1 : (a1 == 1 ? ncx : ncxy);
                        cw = a2 == 0 ? 1 : (a2 == 1 ? ncx : ncxy);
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
