// Sampling helpers shared by the splat kernels (render.cl) and the ray marcher (raymarch.cl):
// eight-lane gathers and reductions, classification through the 1D table or the (mu, sigma)
// table, bilinear sheet samples of a brick's payload, gradient shading and isosurface crossings.
// Included, never built on its own; VS_RENDER_ISO and VS_RENDER_SHADE are the includer's
// options.
#ifndef VS_RENDER_SAMPLING_CL
#define VS_RENDER_SAMPLING_CL

#include "shared/render.h"

#define VS_INLINE static inline __attribute__((always_inline))

// p[i] per lane for the `lanes` lanes in use: with one lane, lane 0's element for all.
VS_INLINE float8 vs_gather8(__global const float* p, int8 i, int lanes) {
    if (lanes == 1) return (float8)(p[i.s0]);
    return (float8)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7]);
}

VS_INLINE uint8 vs_gather8u(__global const uint* p, int8 i, int lanes) {
    if (lanes == 1) return (uint8)(p[i.s0]);
    return (uint8)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7]);
}

// Eight premultiplied RGBA entries of a table, as four channel vectors.
typedef struct VsRgba8 {
    float8 r, g, b, a;
} VsRgba8;

VS_INLINE VsRgba8 vs_gather_rgba8(__global const float4* p, int8 i, int lanes) {
    VsRgba8 c;
    if (lanes == 1) {
        const float4 v = p[i.s0];
        c.r = (float8)(v.x), c.g = (float8)(v.y), c.b = (float8)(v.z), c.a = (float8)(v.w);
        return c;
    }
    const float4 v0 = p[i.s0], v1 = p[i.s1], v2 = p[i.s2], v3 = p[i.s3];
    const float4 v4 = p[i.s4], v5 = p[i.s5], v6 = p[i.s6], v7 = p[i.s7];
    c.r = (float8)(v0.x, v1.x, v2.x, v3.x, v4.x, v5.x, v6.x, v7.x);
    c.g = (float8)(v0.y, v1.y, v2.y, v3.y, v4.y, v5.y, v6.y, v7.y);
    c.b = (float8)(v0.z, v1.z, v2.z, v3.z, v4.z, v5.z, v6.z, v7.z);
    c.a = (float8)(v0.w, v1.w, v2.w, v3.w, v4.w, v5.w, v6.w, v7.w);
    return c;
}

VS_INLINE VsRgba8 vs_mix_rgba8(VsRgba8 x, VsRgba8 y, float8 f) {
    x.r = mix(x.r, y.r, f), x.g = mix(x.g, y.g, f), x.b = mix(x.b, y.b, f), x.a = mix(x.a, y.a, f);
    return x;
}

VS_INLINE int vs_hmin8(int8 v) {
    const int4 a = min(v.lo, v.hi);
    const int2 b = min(a.lo, a.hi);
    return min(b.x, b.y);
}

VS_INLINE int vs_hmax8(int8 v) {
    const int4 a = max(v.lo, v.hi);
    const int2 b = max(a.lo, a.hi);
    return max(b.x, b.y);
}

VS_INLINE float vs_hminf8(float8 v) {
    const float4 a = min(v.lo, v.hi);
    const float2 b = min(a.lo, a.hi);
    return min(b.x, b.y);
}

VS_INLINE float vs_hmaxf8(float8 v) {
    const float4 a = max(v.lo, v.hi);
    const float2 b = max(a.lo, a.hi);
    return max(b.x, b.y);
}

// The number of set lanes of a mask.
VS_INLINE uint vs_count8(int8 mask) {
    const int8 one = mask & 1;
    const int4 a = one.lo + one.hi;
    const int2 b = a.lo + a.hi;
    return (uint)(b.x + b.y);
}

VS_INLINE float8 vs_axis8(float8 x, float8 y, float8 z, int i) {
    return i == 0 ? x : (i == 1 ? y : z);
}

// --- Classification ------------------------------------------------------------------------------

// The 1D table (premultiplied) at mu, linear between samples, clamped at the ends; `scale` is
// (tfSize - 1) / (valueMax - valueMin), so that a sample costs no division.
VS_INLINE VsRgba8 vs_render_tf8(__global const float4* tf, __global const VsRenderFrame* f,
                                float scale, float8 mu, int lanes) {
    const float8 x = clamp((mu - f->valueMin) * scale, 0.0f, (float)(f->tfSize - 1));
    const int8 i = convert_int8(min(convert_uint8(x), f->tfSize - 2));
    return vs_mix_rgba8(vs_gather_rgba8(tf, i, lanes), vs_gather_rgba8(tf, i + 1, lanes),
                        x - convert_float8(i));
}

// The 2D table at (mu, sigma): bilinear, sigma axis quadratic (finer near 0). `muScale` is
// (muSize - 1) / (valueMax - valueMin) and `sigmaScale` 1 / sigmaMax, set up once per work-item,
// so that a sample costs no division.
VS_INLINE VsRgba8 vs_render_table8(__global const float4* table, __global const VsRenderFrame* f,
                                   float muScale, float sigmaScale, float8 mu, float8 sigma,
                                   int lanes) {
    const float8 x = clamp((mu - f->valueMin) * muScale, 0.0f, (float)(f->muSize - 1));
    const float8 y =
        min(native_sqrt(max(sigma, 0.0f) * sigmaScale), 1.0f) * (float)(f->sigmaSize - 1);
    const int8 i = convert_int8(min(convert_uint8(x), f->muSize - 2));
    const int8 j = convert_int8(min(convert_uint8(y), f->sigmaSize - 2));
    const float8 fx = x - convert_float8(i), fy = y - convert_float8(j);
    const int8 r0 = i * (int)f->sigmaSize + j, r1 = r0 + (int)f->sigmaSize;
    return vs_mix_rgba8(
        vs_mix_rgba8(vs_gather_rgba8(table, r0, lanes), vs_gather_rgba8(table, r0 + 1, lanes), fy),
        vs_mix_rgba8(vs_gather_rgba8(table, r1, lanes), vs_gather_rgba8(table, r1 + 1, lanes), fy),
        fx);
}

// --- Sheets --------------------------------------------------------------------------------------

// One tile's payload in its sheet axes: k along the major axis m, u and w along m+1 and m+2. Set
// up once per work-item, so that the loop over sheets does no axis selection, no division and no
// stride arithmetic of its own.
typedef struct VsSheet8 {
    __global const float* d;           // the tile's payload
    int sk, su, sw;                    // payload strides (voxels) along k, u, w
    int loK, hiK, loU, hiU, loW, hiW;  // the payload box (half-open)
    float maxU, maxW;                  // the level's last voxel index along u, w
    int sigma;                         // (mu, sigma) pairs, else mu alone
} VsSheet8;

// Bilinear sample of (mu, sigma) on sheet k at in-plane (u, w) per lane: mu, and sigma into *sg
// (0 without sigma). The four voxels are offsets from one base index, the + neighbours clamped
// into the box.
VS_INLINE float8 vs_render_sheet8(const VsSheet8* r, int k, float8 u, float8 w, float8* sg,
                                  int lanes) {
    const float8 uc = clamp(u, 0.0f, r->maxU), wc = clamp(w, 0.0f, r->maxW);
    int8 ju = convert_int8(uc), jw = convert_int8(wc);
    const float8 fu = uc - convert_float8(ju), fw = wc - convert_float8(jw);
    ju = clamp(ju, r->loU, r->hiU - 1);
    jw = clamp(jw, r->loW, r->hiW - 1);
    const int ck = clamp(k, r->loK, r->hiK - 1);
    const int8 ou1 = select((int8)(0), (int8)(r->su), ju + 1 < r->hiU);
    const int8 ow1 = select((int8)(0), (int8)(r->sw), jw + 1 < r->hiW);
    const int8 base = (ck - r->loK) * r->sk + (ju - r->loU) * r->su + (jw - r->loW) * r->sw;
    __global const float* d = r->d;
    if (r->sigma) {
        const int8 b0 = 2 * base, b1 = 2 * (base + ou1), b2 = 2 * (base + ow1),
                   b3 = 2 * (base + ou1 + ow1);
        *sg = mix(mix(vs_gather8(d, b0 + 1, lanes), vs_gather8(d, b1 + 1, lanes), fu),
                  mix(vs_gather8(d, b2 + 1, lanes), vs_gather8(d, b3 + 1, lanes), fu), fw);
        return mix(mix(vs_gather8(d, b0, lanes), vs_gather8(d, b1, lanes), fu),
                   mix(vs_gather8(d, b2, lanes), vs_gather8(d, b3, lanes), fu), fw);
    }
    *sg = (float8)(0.0f);
    return mix(mix(vs_gather8(d, base, lanes), vs_gather8(d, base + ou1, lanes), fu),
               mix(vs_gather8(d, base + ow1, lanes), vs_gather8(d, base + ou1 + ow1, lanes), fu),
               fw);
}

// A hint to the cache: the payload lines that lanes 0 and 7 will read on sheet k (the near and
// far bilinear corners; nothing when k is outside the box). A walk meets new lines at every
// sheet, and the hardware prefetchers do not follow a stride across sheets: issued a few sheets
// ahead, it made frames 9% faster (median of 18 scenes, docs/BENCHMARKS.md). A hint changes no
// result, and a prefetch never faults: the far corner of the box's last row may point one row
// past it.
#define VS_RENDER_PREFETCH_SHEETS 3  // 2 and 3 measured alike, 5 slower

VS_INLINE void vs_render_prefetch8(const VsSheet8* r, int k, float8 u, float8 w) {
    if (k < r->loK || k >= r->hiK) return;
    const int at = (k - r->loK) * r->sk, pairs = r->sigma ? 2 : 1, next = r->su + r->sw;
    const int u0 = clamp((int)clamp(u.s0, 0.0f, r->maxU), r->loU, r->hiU - 1) - r->loU;
    const int w0 = clamp((int)clamp(w.s0, 0.0f, r->maxW), r->loW, r->hiW - 1) - r->loW;
    const int u7 = clamp((int)clamp(u.s7, 0.0f, r->maxU), r->loU, r->hiU - 1) - r->loU;
    const int w7 = clamp((int)clamp(w.s7, 0.0f, r->maxW), r->loW, r->hiW - 1) - r->loW;
    const int c0 = at + u0 * r->su + w0 * r->sw, c7 = at + u7 * r->su + w7 * r->sw;
    __builtin_prefetch(r->d + pairs * c0);
    __builtin_prefetch(r->d + pairs * (c0 + next));
    __builtin_prefetch(r->d + pairs * c7);
    __builtin_prefetch(r->d + pairs * (c7 + next));
}

#ifdef VS_RENDER_SHADE
typedef struct VsVec8 {
    float8 x, y, z;
} VsVec8;

// mu of the tile's payload at voxel (x, y, z) per lane, coordinates clamped into its box.
VS_INLINE float8 vs_render_voxel8(__global const float* data, __global const VsRenderTile* t,
                                  int8 x, int8 y, int8 z, int lanes) {
    if (t->flags & VS_TILE_UNIFORM) return (float8)(t->uniformMu);
    x = clamp(x, t->boxLo[0], t->boxHi[0] - 1) - t->boxLo[0];
    y = clamp(y, t->boxLo[1], t->boxHi[1] - 1) - t->boxLo[1];
    z = clamp(z, t->boxLo[2], t->boxHi[2] - 1) - t->boxLo[2];
    const int sx = t->boxHi[0] - t->boxLo[0], sy = t->boxHi[1] - t->boxLo[1];
    const int8 at = (z * sy + y) * sx + x;
    return vs_gather8(data + t->dataOffset, (t->flags & VS_TILE_SIGMA) ? 2 * at : at, lanes);
}

// Central-difference gradient of mu at the voxel nearest p (one-sided at the box edges); p is
// clamped first, so that any lane converts a finite float.
VS_INLINE VsVec8 vs_render_gradient8(__global const float* data, __global const VsRenderTile* t,
                                     VsVec8 p, int lanes) {
    const int8 x = convert_int8(round(clamp(p.x, -2.0f, 1e7f)));
    const int8 y = convert_int8(round(clamp(p.y, -2.0f, 1e7f)));
    const int8 z = convert_int8(round(clamp(p.z, -2.0f, 1e7f)));
    VsVec8 g;
    g.x = vs_render_voxel8(data, t, x + 1, y, z, lanes) -
          vs_render_voxel8(data, t, x - 1, y, z, lanes);
    g.y = vs_render_voxel8(data, t, x, y + 1, z, lanes) -
          vs_render_voxel8(data, t, x, y - 1, z, lanes);
    g.z = vs_render_voxel8(data, t, x, y, z + 1, lanes) -
          vs_render_voxel8(data, t, x, y, z - 1, lanes);
    return g;
}

// Blinn-Phong on premultiplied colour, two-sided (a surface seen from behind is lit too).
VS_INLINE VsRgba8 vs_render_shade8(VsRgba8 c, VsVec8 g, VsVec8 view,
                                   __global const VsRenderFrame* f) {
    const float8 len = sqrt(g.x * g.x + g.y * g.y + g.z * g.z);
    const int8 lit = len > 0.0f;
    const float8 il = 1.0f / select((float8)(1.0f), len, lit);
    const float8 nx = g.x * il, ny = g.y * il, nz = g.z * il;
    const float lx = f->lightDir[0], ly = f->lightDir[1], lz = f->lightDir[2];
    const float8 nl = fabs(nx * lx + ny * ly + nz * lz);
    float8 hx = lx - view.x, hy = ly - view.y, hz = lz - view.z;
    const float8 h2 = hx * hx + hy * hy + hz * hz;
    const float8 ih =
        select((float8)(0.0f), rsqrt(select((float8)(1.0f), h2, h2 > 0.0f)), h2 > 0.0f);
    hx *= ih, hy *= ih, hz *= ih;
    const float8 spec =
        f->specular * pow(fabs(nx * hx + ny * hy + nz * hz), (float8)(f->shininess));
    const float8 k = f->ambient + f->diffuse * nl;
    c.r = select(c.r, c.r * k + spec * c.a, lit);
    c.g = select(c.g, c.g * k + spec * c.a, lit);
    c.b = select(c.b, c.b * k + spec * c.a, lit);
    return c;
}
#endif

#ifdef VS_RENDER_ISO
// The isosurface crossings of each lane's cell from the far sheet value farV to the near one
// nearV, composited far to near: a selection per lane of the crossings in ascending position,
// ties in isovalue order. Lit, each crossing is shaded at its point between the far sheet's point
// and the near one's.
#ifdef VS_RENDER_SHADE
#define VS_ISO8_LIGHT                                                                        \
    , __global const float *data, __global const VsRenderTile *t, VsVec8 pFar, VsVec8 pNear, \
        VsVec8 view
#else
#define VS_ISO8_LIGHT
#endif
VS_INLINE VsRgba8 vs_render_iso8(__global const VsRenderFrame* f, int8 take, float8 farV,
                                 float8 nearV, int lanes VS_ISO8_LIGHT) {
    float8 pos[VS_RENDER_MAX_ISO];
    int8 hit[VS_RENDER_MAX_ISO];
    const uint n = min(f->isoCount, (uint)VS_RENDER_MAX_ISO);
    for (uint s = 0; s < n; ++s) {
        const float v = f->isoValue[s];
        hit[s] = take & (((farV - v) * (nearV - v) < 0.0f) | ((nearV == v) & (farV != v)));
        pos[s] = (v - farV) / (nearV - farV);
    }
    VsRgba8 iso;
    iso.r = iso.g = iso.b = iso.a = (float8)(0.0f);
    for (uint q = 0; q < n; ++q) {
        float8 best = (float8)(INFINITY);
        int8 pick = (int8)(-1);
        for (uint s = 0; s < n; ++s) {
            const int8 better = hit[s] & ((pos[s] < best) | (pick < 0));
            best = select(best, pos[s], better);
            pick = select(pick, (int8)((int)s), better);
        }
        if (!any(pick >= 0)) break;
        VsRgba8 ic;
        ic.r = ic.g = ic.b = ic.a = (float8)(0.0f);
        for (uint s = 0; s < n; ++s) {
            const int8 is = pick == (int)s;
            __global const float* c = f->isoColor + 4 * s;
            ic.r = select(ic.r, (float8)(c[0]), is), ic.g = select(ic.g, (float8)(c[1]), is);
            ic.b = select(ic.b, (float8)(c[2]), is), ic.a = select(ic.a, (float8)(c[3]), is);
            hit[s] &= ~is;
        }
        const int8 some = pick >= 0;
#ifdef VS_RENDER_SHADE
        VsVec8 pc;
        const float8 at = select((float8)(0.0f), best, some);  // lanes without a pick: finite
        pc.x = mix(pFar.x, pNear.x, at), pc.y = mix(pFar.y, pNear.y, at);
        pc.z = mix(pFar.z, pNear.z, at);
        ic = vs_render_shade8(ic, vs_render_gradient8(data, t, pc, lanes), view, f);
#endif
        const float8 wgt = 1.0f - ic.a;
        iso.r = select(iso.r, ic.r + wgt * iso.r, some);
        iso.g = select(iso.g, ic.g + wgt * iso.g, some);
        iso.b = select(iso.b, ic.b + wgt * iso.b, some);
        iso.a = select(iso.a, ic.a + wgt * iso.a, some);
    }
    return iso;
}
#endif

// --- One sheet sample along the lanes' rays ------------------------------------------------------

// The lanes' rays in a brick's sheet axes (k along the major axis m, u and w along m+1, m+2), set
// up once per work-item: in-plane position u = ou + (k - om) du (w alike), ray parameter
// (k - om) invDm, and the opacity exponent (level-0 voxel lengths per sheet).
typedef struct VsRay8 {
    float8 ox, oy, oz, dx, dy, dz;  // origin and direction in the level's voxel space
    float8 om, ou, ow, du, dw, invDm, exponent;
#ifdef VS_RENDER_SHADE
    VsVec8 view;  // normalize(d)
#endif
} VsRay8;

// The rays through the lanes' pixels (px, py) in the level's voxel space into ray's origin and
// direction; returns the world length of one unit of the ray parameter (level-0 voxel lengths).
VS_INLINE float8 vs_render_rays8(__global const VsRenderFrame* f, int8 px, int py, VsRay8* ray) {
    const float8 a = 2.0f * (convert_float8(px) + 0.5f) / (float)f->width - 1.0f;
    const float b = 1.0f - 2.0f * ((float)py + 0.5f) / (float)f->height;
    if (f->flags & VS_RENDER_ORTHO) {
        ray->ox = f->origin[0] + a * f->right[0] + b * f->up[0];
        ray->oy = f->origin[1] + a * f->right[1] + b * f->up[1];
        ray->oz = f->origin[2] + a * f->right[2] + b * f->up[2];
        ray->dx = (float8)(f->forward[0]), ray->dy = (float8)(f->forward[1]);
        ray->dz = (float8)(f->forward[2]);
    } else {
        ray->ox = (float8)(f->origin[0]), ray->oy = (float8)(f->origin[1]);
        ray->oz = (float8)(f->origin[2]);
        ray->dx = f->forward[0] + a * f->right[0] + b * f->up[0];
        ray->dy = f->forward[1] + a * f->right[1] + b * f->up[1];
        ray->dz = f->forward[2] + a * f->right[2] + b * f->up[2];
    }
    return sqrt(f->worldPerT[0] + f->worldPerT[1] * a * a + f->worldPerT[2] * b * b);
}

// Each live lane's ray clipped to the owned voxels clipLo..clipHi where something can show
// (in-plane extended by half a voxel at the volume's faces, where the footprints end; along the
// major axis m, the sheets clipLo .. clipHi - 1): the sheets [*k0, *k1] it can sample, and the
// ray's sheet-axis fields, set up once. Lanes that are not live get finite stand-ins, so that
// nothing after meets inf or NaN. Returns the lanes still live.
VS_INLINE int8 vs_render_clip8(__global const VsRenderFrame* f, __global const int* clipLo,
                               __global const int* clipHi, int m, int8 live, float8 worldPerT,
                               VsRay8* ray, int8* k0, int8* k1) {
    const int a1 = (m + 1) % 3, a2 = (m + 2) % 3;
    float8 tmin = (f->flags & VS_RENDER_ORTHO) ? (float8)(-INFINITY) : (float8)(0.0f);
    float8 tmax = (float8)(INFINITY);
    for (int ax = 0; ax < 3; ++ax) {
        float bl = (float)clipLo[ax], bh = (float)clipHi[ax];
        if (ax != m) {
            if (clipLo[ax] == 0) bl = -0.5f;
            if (clipHi[ax] == f->dims[ax]) bh = (float)f->dims[ax] - 0.5f;
        } else {
            bh -= 1.0f;
        }
        const float8 oc = vs_axis8(ray->ox, ray->oy, ray->oz, ax);
        const float8 dc = vs_axis8(ray->dx, ray->dy, ray->dz, ax);
        const int8 flat = fabs(dc) < 1e-20f;
        tmax = select(tmax, (float8)(-INFINITY), flat & ((oc < bl) | (oc > bh)));
        const float8 t0 = (bl - oc) / dc, t1 = (bh - oc) / dc;
        tmin = select(max(tmin, min(t0, t1)), tmin, flat);
        tmax = select(min(tmax, max(t0, t1)), tmax, flat);
    }
    live &= tmin <= tmax;
    const float8 dmL = select((float8)(1.0f), vs_axis8(ray->dx, ray->dy, ray->dz, m), live);
    tmin = select((float8)(0.0f), tmin, live), tmax = select((float8)(0.0f), tmax, live);
    ray->om = select((float8)(0.0f), vs_axis8(ray->ox, ray->oy, ray->oz, m), live);
    *k0 = max(convert_int8(ceil(ray->om + min(tmin * dmL, tmax * dmL) - 1e-4f)), clipLo[m]);
    *k1 = min(convert_int8(floor(ray->om + max(tmin * dmL, tmax * dmL) + 1e-4f)), clipHi[m] - 1);
    live &= *k0 <= *k1;
    ray->exponent = worldPerT / fabs(dmL);  // level-0 voxel lengths per sheet
    ray->ou = select((float8)(0.0f), vs_axis8(ray->ox, ray->oy, ray->oz, a1), live);
    ray->ow = select((float8)(0.0f), vs_axis8(ray->ox, ray->oy, ray->oz, a2), live);
    ray->invDm = 1.0f / dmL;
    ray->du = select((float8)(0.0f), vs_axis8(ray->dx, ray->dy, ray->dz, a1) * ray->invDm, live);
    ray->dw = select((float8)(0.0f), vs_axis8(ray->dx, ray->dy, ray->dz, a2) * ray->invDm, live);
#ifdef VS_RENDER_SHADE
    const float8 il = rsqrt(ray->dx * ray->dx + ray->dy * ray->dy + ray->dz * ray->dz);
    ray->view.x = ray->dx * il, ray->view.y = ray->dy * il, ray->view.z = ray->dz * il;
#endif
    return live;
}

// The walks over the sheets, front to back: pass 0 the lanes whose rays run towards +k, pass 1
// the others (lanes of a perspective eye beside the sheets cannot share one order). Returns the
// pass' lanes and their first and last sheet in walking order.
VS_INLINE int8 vs_render_walk8(int8 live, int pass, int8 k0, int8 k1, const VsRay8* ray,
                               int* kFirst, int* kLast) {
    const int8 run = live & (pass == 0 ? (ray->invDm > 0.0f) : (ray->invDm <= 0.0f));
    *kFirst = pass == 0 ? vs_hmin8(select((int8)(INT_MAX), k0, run))
                        : vs_hmax8(select((int8)(INT_MIN), k1, run));
    *kLast = pass == 0 ? vs_hmax8(select((int8)(INT_MIN), k1, run))
                       : vs_hmin8(select((int8)(INT_MAX), k0, run));
    return run;
}

// The in-plane rectangle the `run` lanes' rays cross from sheet k to sheet kEnd (a ray's in-plane
// position is linear in k), clamped to [-1, dim] so that a ray nearly along the sheets converts a
// finite float in range.
VS_INLINE void vs_render_span8(const VsRay8* ray, int8 run, int k, int kEnd, int dimU, int dimW,
                               float* uLo, float* uHi, float* wLo, float* wHi) {
    const float8 ra = (float)k - ray->om, rb = (float)kEnd - ray->om;
    const float8 ua = ray->ou + ra * ray->du, ub = ray->ou + rb * ray->du;
    const float8 wa = ray->ow + ra * ray->dw, wb = ray->ow + rb * ray->dw;
    *uLo = clamp(vs_hminf8(select((float8)(INFINITY), min(ua, ub), run)), -1.0f, (float)dimU);
    *uHi = clamp(vs_hmaxf8(select((float8)(-INFINITY), max(ua, ub), run)), -1.0f, (float)dimU);
    *wLo = clamp(vs_hminf8(select((float8)(INFINITY), min(wa, wb), run)), -1.0f, (float)dimW);
    *wHi = clamp(vs_hmaxf8(select((float8)(-INFINITY), max(wa, wb), run)), -1.0f, (float)dimW);
}

// The strides of brick t's cell bits (one per VS_RENDER_CELL^3 cell of its owned voxels, x
// fastest) along the sheet axes k, u, w of major axis m.
VS_INLINE int3 vs_render_cell_strides(__global const VsRenderTile* t, int m) {
    const int ncx = (t->ownHi[0] - t->ownLo[0] + VS_RENDER_CELL - 1) >> VS_RENDER_CELL_LOG2;
    const int ncxy =
        ncx * ((t->ownHi[1] - t->ownLo[1] + VS_RENDER_CELL - 1) >> VS_RENDER_CELL_LOG2);
    const int a1 = (m + 1) % 3, a2 = (m + 2) % 3;
    return (int3)(m == 0 ? 1 : (m == 1 ? ncx : ncxy), a1 == 0 ? 1 : (a1 == 1 ? ncx : ncxy),
                  a2 == 0 ? 1 : (a2 == 1 ? ncx : ncxy));
}

// Sheet k of brick t's payload in the sheet axes of major axis m.
VS_INLINE VsSheet8 vs_render_sheet_setup(__global const VsRenderFrame* f,
                                         __global const float* data, __global const VsRenderTile* t,
                                         int m) {
    const int a1 = (m + 1) % 3, a2 = (m + 2) % 3;
    const int sx = t->boxHi[0] - t->boxLo[0], sxy = sx * (t->boxHi[1] - t->boxLo[1]);
    VsSheet8 r;
    r.d = data + t->dataOffset;
    r.sk = m == 0 ? 1 : (m == 1 ? sx : sxy);
    r.su = a1 == 0 ? 1 : (a1 == 1 ? sx : sxy);
    r.sw = a2 == 0 ? 1 : (a2 == 1 ? sx : sxy);
    r.loK = t->boxLo[m], r.hiK = t->boxHi[m];
    r.loU = t->boxLo[a1], r.hiU = t->boxHi[a1];
    r.loW = t->boxLo[a2], r.hiW = t->boxHi[a2];
    r.maxU = (float)(f->dims[a1] - 1), r.maxW = (float)(f->dims[a2] - 1);
    r.sigma = (t->flags & VS_TILE_SIGMA) != 0;
    return r;
}

// The lanes `act` take their sample on sheet k (major axis m) of brick t (at ray parameter rel *
// invDm, in-plane (u, w)): (mu, sigma) bilinear on the sheet, classified through the 1D table or
// the (mu, sigma) table, its opacity corrected for the sheet spacing, shaded when lit, composited
// under *acc; with isosurfaces, the crossings in the cell to sheet k+1 too, on the side of the
// sample the walk
// (`step`) meets them. Returns the lanes whose sample was composited (opacity above the floor).
VS_INLINE int8 vs_render_take8(__global const VsRenderFrame* f, __global const float4* tf,
                               __global const float4* table, __global const float* data,
                               __global const VsRenderTile* t, const VsSheet8* r, const VsRay8* ray,
                               int m, int k, float8 rel, float8 u, float8 w, int8 act, int step,
                               int lanes, VsRgba8* acc, uint* splats) {
    const int uniform = (t->flags & VS_TILE_UNIFORM) != 0;
    float8 mu, sg;
    if (uniform)
        mu = (float8)(t->uniformMu), sg = (float8)(t->uniformSigma);
    else
        mu = vs_render_sheet8(r, k, u, w, &sg, lanes);
#ifdef VS_RENDER_ISO
    // Crossings in the cell from sheet k to k+1 (this sample owns that cell): they lie behind
    // sheet k when the rays run towards +k, in front of it otherwise.
    VsRgba8 iso;
    iso.r = iso.g = iso.b = iso.a = (float8)(0.0f);
    if (k + 1 < f->dims[m]) {
        const float8 reln = rel + 1.0f;
        float8 sgn;
        const float8 mun = uniform ? (float8)(t->uniformMu)
                                   : vs_render_sheet8(r, k + 1, ray->ou + reln * ray->du,
                                                      ray->ow + reln * ray->dw, &sgn, lanes);
#ifdef VS_RENDER_SHADE
        VsVec8 p, pn;  // the sample's point and the next sheet's
        const float8 tk = rel * ray->invDm, tn = reln * ray->invDm;
        p.x = fma(tk, ray->dx, ray->ox), p.y = fma(tk, ray->dy, ray->oy);
        p.z = fma(tk, ray->dz, ray->oz);
        pn.x = fma(tn, ray->dx, ray->ox), pn.y = fma(tn, ray->dy, ray->oy);
        pn.z = fma(tn, ray->dz, ray->oz);
        iso = step > 0 ? vs_render_iso8(f, act, mun, mu, lanes, data, t, pn, p, ray->view)
                       : vs_render_iso8(f, act, mu, mun, lanes, data, t, p, pn, ray->view);
#else
        iso = step > 0 ? vs_render_iso8(f, act, mun, mu, lanes)
                       : vs_render_iso8(f, act, mu, mun, lanes);
#endif
    }
    if (step < 0) {
        const float8 wgt = 1.0f - acc->a;
        acc->r += wgt * iso.r, acc->g += wgt * iso.g, acc->b += wgt * iso.b;
        acc->a += wgt * iso.a;
    }
#endif
    act &= ~isnan(mu);
    mu = select(mu, (float8)(f->valueMin), isnan(mu));  // keep table indices in range
    const int gauss = (f->flags & VS_RENDER_GAUSSIAN) != 0;
    const VsRgba8 c =
        gauss
            ? vs_render_table8(table, f, (float)(f->muSize - 1) / (f->valueMax - f->valueMin),
                               1.0f / f->sigmaMax, mu, select(sg, (float8)(0.0f), isnan(sg)), lanes)
            : vs_render_tf8(tf, f, (float)(f->tfSize - 1) / (f->valueMax - f->valueMin), mu, lanes);
    act &= c.a > f->opacityFloor;
    if (any(act)) {
        // 1 - (1 - alpha)^exponent. The native base-2 pair costs a fraction of expm1/log1p (a
        // third of the splat pass with them); their relative error, ~1e-7 / alpha from rounding
        // 1 - alpha, is far under what an 8-bit image or the 1% slab tolerance resolves.
        const float8 ca = select((float8)(1.0f), c.a, act);
        const float8 al =
            1.0f - native_exp2(ray->exponent * native_log2(1.0f - min(ca, 0.99999994f)));
        const float8 q = native_divide(al, ca), wgt = 1.0f - acc->a;
        VsRgba8 sm;
        sm.r = c.r * q, sm.g = c.g * q, sm.b = c.b * q, sm.a = al;
#ifdef VS_RENDER_SHADE
        VsVec8 ps;
        const float8 tk = rel * ray->invDm;
        ps.x = fma(tk, ray->dx, ray->ox), ps.y = fma(tk, ray->dy, ray->oy);
        ps.z = fma(tk, ray->dz, ray->oz);
        sm = vs_render_shade8(sm, vs_render_gradient8(data, t, ps, lanes), ray->view, f);
#endif
        // Under: the sample is behind what is there.
        acc->r = select(acc->r, acc->r + wgt * sm.r, act);
        acc->g = select(acc->g, acc->g + wgt * sm.g, act);
        acc->b = select(acc->b, acc->b + wgt * sm.b, act);
        acc->a = select(acc->a, acc->a + wgt * sm.a, act);
        *splats += vs_count8(act);
    }
#ifdef VS_RENDER_ISO
    if (step > 0) {
        const float8 wgt = 1.0f - acc->a;
        acc->r += wgt * iso.r, acc->g += wgt * iso.g, acc->b += wgt * iso.b;
        acc->a += wgt * iso.a;
    }
#endif
    return act;
}

#endif /* VS_RENDER_SAMPLING_CL */
