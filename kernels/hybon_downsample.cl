// vs_hybon_downsample: level n+1 (μ', σ') from level n (μ, σ) per DESIGN §3, for a batch of
// coarse z-slices per launch. One work-item per 8 coarse (x, y) columns (by VS_HYBON_ROWS rows)
// walks its slices in z: each fine slice's xy-partial is computed once and shared by the coarse
// slices whose z taps include it (a window of VS_HYBON_TAPS partials, shifted by two per coarse
// slice). The filter is a build option (-DVS_HYBON_FILTER=0|1|2), so every tap loop has a
// constant trip count and unrolls; taps outside the grid or on background (NaN) samples get
// weight 0 by select. The eight columns are the lanes of float8 / double8 values.
// Numerics: an xy-partial is (W, m, M2, Q, min, max) of its taps — W = Σw, m = Σwμ / W clamped
// to [min, max] (so a constant region keeps m exactly), M2 = Σw(μ − m)², Q = Σwσ². All its sums
// come from one accumulation (vs_hybon_tap8: W, Σw d, Σw d², Q about a shift K), taken about 0
// and then about the mean in the exact two-pass form, or with double once about a shift K taken
// from the data (one pass over the taps). The z taps combine partials by the parallel-axis rule
// M2 = Σ wₗ (M2ₗ + Qₗ + Wₗ (mₗ − μ')²) about μ' = Σ wₗ Wₗ mₗ / Σ wₗ Wₗ, equal to
// Σw(σ² + (μ − μ')²) in exact arithmetic; E[x²] − E[x]² is never formed. With cl_khr_fp64 the
// sums are double (values near ±3e38 square to ~1e77, far inside double). Without it (or with
// -DVS_HYBON_NO_FP64) they are float on values divided by 2^80 first, two-pass only: nothing
// squared overflows, relative precision is that of float, and magnitudes below ~1e-14 lose
// precision.
#include "shared/hybon.h"

// vs_acc8: the sums' type for eight lanes; vs_mask8 its comparison mask; VS_HYBON_SCALED(x) a
// value in the sums' scale and VS_HYBON_UNSCALED(x) back.
#if defined(cl_khr_fp64) && !defined(VS_HYBON_NO_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double vs_acc;
typedef double8 vs_acc8;
typedef long8 vs_mask8;
#define VS_ACC8(x) convert_double8(x)
#define VS_MASK8(int8Mask) convert_long8(int8Mask)
#define VS_INT8(accMask) convert_int8(accMask)
#define VS_HYBON_SCALED(x) (x)
#define VS_HYBON_UNSCALED(x) (x)
#define VS_HYBON_ONE_PASS 1
#else
typedef float vs_acc;
typedef float8 vs_acc8;
typedef int8 vs_mask8;
#define VS_ACC8(x) (x)
#define VS_MASK8(int8Mask) (int8Mask)
#define VS_INT8(accMask) (accMask)
#define VS_HYBON_SCALE 8.271806125530277e-25f /* 2^-80 */
#define VS_HYBON_SCALED(x) ((x)*VS_HYBON_SCALE)
#define VS_HYBON_UNSCALED(x) ((x) / VS_HYBON_SCALE)
#define VS_HYBON_ONE_PASS 0
#endif

#ifndef VS_HYBON_FILTER
#define VS_HYBON_FILTER VS_HYBON_FILTER_BOX
#endif
#if VS_HYBON_FILTER == VS_HYBON_FILTER_BOX
#define VS_HYBON_TAPS 2
__constant float vs_hybon_w[2] = {1, 1};
#elif VS_HYBON_FILTER == VS_HYBON_FILTER_TENT
#define VS_HYBON_TAPS 4
__constant float vs_hybon_w[4] = {1, 3, 3, 1};
#else
#define VS_HYBON_TAPS 8
__constant float vs_hybon_w[8] = {1, 27, 121, 235, 235, 121, 27, 1};
#endif
#define VS_HYBON_FIRST (1 - VS_HYBON_TAPS / 2)
#define VS_HYBON_ROWS VS_HYBON_ROWS_PER_ITEM(VS_HYBON_FILTER)
// A private copy of a fine row under eight columns' taps (the edge path).
#define VS_HYBON_EDGE_ROW (16 + VS_HYBON_TAPS)

// Not background (NaN) nor +-Inf, by the exponent bits (safe under fast-math options).
inline int8 vs_hybon_valid8(float8 m) {
    return (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
}

// The partial of one fine slice's taps under eight columns.
typedef struct {
    vs_acc8 w, m, m2, q;
    float8 mn, mx;
} VsHybonPartial8;

// Running sums of a partial's taps about a shift K: W = Σw, S = Σw d, S2 = Σw d², Q = Σw σ²
// with d = μ − K (in the sums' scale), and the taps' min and max.
typedef struct {
    vs_acc8 w, s, s2, q;
    float8 mn, mx;
} VsHybonSums8;

inline VsHybonSums8 vs_hybon_sums8(void) {
    VsHybonSums8 a;
    a.w = a.s = a.s2 = a.q = (vs_acc8)0;
    a.mn = (float8)INFINITY;
    a.mx = (float8)-INFINITY;
    return a;
}

// One tap per lane: value m (dropped where background or Inf) of weight wt, about K; σ = sg.
inline void vs_hybon_tap8(VsHybonSums8* a, float8 m, float8 sg, float wt, vs_acc8 K, int hasSigma) {
    const int8 ok = vs_hybon_valid8(m);
    const vs_acc8 w8 = VS_ACC8(select((float8)0.0f, (float8)(wt), ok));
    const vs_acc8 d = select((vs_acc8)0, VS_HYBON_SCALED(VS_ACC8(m)) - K, VS_MASK8(ok));
    a->w += w8;
    a->s += w8 * d;
    a->s2 += w8 * d * d;
    a->mn = select(a->mn, fmin(a->mn, m), ok);
    a->mx = select(a->mx, fmax(a->mx, m), ok);
    if (hasSigma) {
        const vs_acc8 sv = VS_HYBON_SCALED(VS_ACC8(select((float8)0.0f, sg, ok)));
        a->q += w8 * sv * sv;
    }
}

// The mean S / W (sums about 0) clamped to [min, max], min itself where min == max, 0 where
// W = 0.
inline vs_acc8 vs_hybon_mean8(vs_acc8 w, vs_acc8 s, float8 mn, float8 mx) {
    const vs_mask8 has = w > 0;
    const vs_acc8 lo = VS_HYBON_SCALED(VS_ACC8(mn)), hi = VS_HYBON_SCALED(VS_ACC8(mx));
    return select((vs_acc8)0,
                  select(clamp(s / select((vs_acc8)1, w, has), lo, hi), lo, VS_MASK8(mn == mx)),
                  has);
}

#if VS_HYBON_ONE_PASS
// The partial from sums about a shift K taken from the data: mean K + S / W clamped, and
// M2 = S2 − 2 c S + c² W about it (c = mean − K). In double, d is exact and of the size of the
// taps' spread, so the subtraction loses at most a factor W / w_K (< 400² even for a corner K) of
// double's precision, far below float's; a flat partial (min == max) gets M2 = 0 exactly.
inline VsHybonPartial8 vs_hybon_shifted8(VsHybonSums8 a, vs_acc8 K) {
    const vs_mask8 has = a.w > 0;
    const vs_acc8 lo = VS_ACC8(a.mn), hi = VS_ACC8(a.mx);
    const vs_mask8 flat = VS_MASK8(a.mn == a.mx);
    const vs_acc8 md = a.s / select((vs_acc8)1, a.w, has);
    const vs_acc8 mean = select((vs_acc8)0, select(clamp(K + md, lo, hi), lo, flat), has);
    const vs_acc8 c = mean - K;
    VsHybonPartial8 p;
    p.w = a.w;
    p.m = mean;
    p.m2 = select((vs_acc8)0, fmax(a.s2 - 2.0 * c * a.s + c * c * a.w, (vs_acc8)0), has & ~flat);
    p.q = a.q;
    p.mn = a.mn;
    p.mx = a.mx;
    return p;
}
#endif

// The two-pass partial of eight columns cx0 .. cx0 + 7 (fine x from xs on, even lanes of each
// row read = the tap of each column) for the fine slice at `base`: the sums about 0 give the
// mean, the sums about the mean M2 and Q, the exact form. At the x edges of the grid (edge = 1)
// each tap row is first copied into private memory with NaN (= dropped, weight 0) where it leaves
// the grid, then read like a row inside it. (The per-column scalar path cost as much as all
// inner columns together for cubic.)
inline VsHybonPartial8 vs_hybon_partial8(__global const float* restrict mu,
                                         __global const float* restrict sigma, ulong base, int xs,
                                         const int* yi, const float* yw, uint fineX, int hasSigma,
                                         int edge) {
    float rm[VS_HYBON_TAPS][VS_HYBON_EDGE_ROW], rs[VS_HYBON_TAPS][VS_HYBON_EDGE_ROW];
    if (edge) {
        for (int k = 0; k < VS_HYBON_TAPS; ++k) {
            const ulong row = base + (ulong)yi[k] * fineX;
            for (int t = 0; t < VS_HYBON_EDGE_ROW; ++t) {
                const int x = xs + t;
                const int in = x >= 0 && x < (int)fineX && yw[k] > 0.0f;
                rm[k][t] = in ? mu[row + (ulong)x] : NAN;
                rs[k][t] = in && hasSigma ? sigma[row + (ulong)x] : 0.0f;
            }
        }
    }
#define VS_HYBON_AT(k, j) (base + (ulong)yi[k] * fineX + (ulong)xs + (ulong)(j))
#define VS_HYBON_MU8(k, j) \
    (edge ? vload16(0, &rm[k][j]).even : vload16(0, mu + VS_HYBON_AT(k, j)).even)
#define VS_HYBON_SIGMA8(k, j)               \
    (!hasSigma ? (float8)0.0f               \
     : edge    ? vload16(0, &rs[k][j]).even \
               : vload16(0, sigma + VS_HYBON_AT(k, j)).even)
    VsHybonSums8 a = vs_hybon_sums8();
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j)
            vs_hybon_tap8(&a, VS_HYBON_MU8(k, j), (float8)0.0f, yw[k] * vs_hybon_w[j], (vs_acc8)0,
                          0);
    }
    const vs_acc8 mean = vs_hybon_mean8(a.w, a.s, a.mn, a.mx);
    VsHybonSums8 b = vs_hybon_sums8();
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j)
            vs_hybon_tap8(&b, VS_HYBON_MU8(k, j), VS_HYBON_SIGMA8(k, j), yw[k] * vs_hybon_w[j],
                          mean, hasSigma);
    }
#undef VS_HYBON_AT
#undef VS_HYBON_MU8
#undef VS_HYBON_SIGMA8
    VsHybonPartial8 p;
    p.w = a.w;
    p.m = mean;
    p.m2 = b.s2;
    p.q = b.q;
    p.mn = a.mn;
    p.mx = a.mx;
    return p;
}

#if VS_HYBON_ONE_PASS
// The same partial inside the grid in one pass over the taps, about a shift K taken from the
// data (the first valid sample of a central tap column). Lanes with no valid central sample (but
// some valid tap) fall back to the two-pass partial.
inline VsHybonPartial8 vs_hybon_partial8_shifted(__global const float* restrict mu,
                                                 __global const float* restrict sigma, ulong base,
                                                 int xs, const int* yi, const float* yw, uint fineX,
                                                 int hasSigma) {
    vs_acc8 K = 0;
    vs_mask8 haveK = 0;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
        const ulong row = base + (ulong)yi[k] * fineX + (ulong)xs;
        const float8 m = vload16(0, mu + row + (VS_HYBON_TAPS / 2 - 1)).even;
        const vs_mask8 ok = VS_MASK8(vs_hybon_valid8(m));
        K = select(K, VS_ACC8(m), ok & ~haveK);
        haveK |= ok;
    }
    VsHybonSums8 a = vs_hybon_sums8();
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
        const ulong row = base + (ulong)yi[k] * fineX + (ulong)xs;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j)
            vs_hybon_tap8(&a, vload16(0, mu + row + j).even,
                          hasSigma ? vload16(0, sigma + row + j).even : (float8)0.0f,
                          yw[k] * vs_hybon_w[j], K, hasSigma);
    }
    if (any((a.w > 0) & ~haveK))
        return vs_hybon_partial8(mu, sigma, base, xs, yi, yw, fineX, hasSigma, 0);
    return vs_hybon_shifted8(a, K);
}
#endif

// Stores the first `lanes` of eight coarse (μ, σ): the row's last, partial group stores no lane
// past the row's end.
inline void vs_hybon_store8(float8 m, float8 sg, __global float* restrict outMu,
                            __global float* restrict outSigma, int lanes) {
    if (lanes == 8) {
        vstore8(m, 0, outMu);
        vstore8(sg, 0, outSigma);
        return;
    }
    float lm[8], ls[8];
    vstore8(m, 0, lm);
    vstore8(sg, 0, ls);
    for (int c = 0; c < lanes; ++c) {
        outMu[c] = lm[c];
        outSigma[c] = ls[c];
    }
}

// One coarse slice of eight columns from the partials of its z taps (win[i * stride] for tap i):
// the mean first, then the parallel-axis sum about it; stored for the first `lanes` columns.
inline void vs_hybon_combine8(const VsHybonPartial8* win, int stride,
                              __global float* restrict outMu, __global float* restrict outSigma,
                              int lanes) {
    vs_acc8 w = 0, sm = 0;
    float8 mn = INFINITY, mx = -INFINITY;
#pragma unroll
    for (int i = 0; i < VS_HYBON_TAPS; ++i) {
        const VsHybonPartial8* p = win + i * stride;
        const vs_mask8 ok = p->w > 0;
        const vs_acc8 wl = select((vs_acc8)0, (vs_acc)vs_hybon_w[i] * p->w, ok);
        w += wl;
        sm += select((vs_acc8)0, wl * p->m, ok);
        const int8 oki = VS_INT8(ok);
        mn = select(mn, fmin(mn, p->mn), oki);
        mx = select(mx, fmax(mx, p->mx), oki);
    }
    const vs_mask8 has = w > 0;
    const vs_acc8 mean = vs_hybon_mean8(w, sm, mn, mx);
    vs_acc8 s2 = 0;
#pragma unroll
    for (int i = 0; i < VS_HYBON_TAPS; ++i) {
        const VsHybonPartial8* p = win + i * stride;
        const vs_mask8 ok = p->w > 0;
        const vs_acc8 d = select((vs_acc8)0, p->m - mean, ok);
        s2 += select((vs_acc8)0, (vs_acc)vs_hybon_w[i] * (p->m2 + p->q + p->w * d * d), ok);
    }
    const int8 hasi = VS_INT8(has);
    const float8 sg = fmin(convert_float8(VS_HYBON_UNSCALED(sqrt(s2 / select((vs_acc8)1, w, has)))),
                           (float8)FLT_MAX);
    const float8 outm =
        select(clamp(convert_float8(VS_HYBON_UNSCALED(mean)), mn, mx), mn, mn == mx);
    vs_hybon_store8(select((float8)NAN, outm, hasi), select((float8)NAN, sg, hasi), outMu, outSigma,
                    lanes);
}

// Eight columns cx0 .. cx0 + 7 of coarse row cy: the z walk, a window of TAPS partials.
inline void vs_hybon_columns8(__global const float* restrict mu,
                              __global const float* restrict sigma, const VsHybonDownParams p,
                              __global float* restrict outMu, __global float* restrict outSigma,
                              int cx0, int cy, int edge) {
    const int hasSigma = (int)p.hasSigma;
    const int xs = 2 * cx0 + VS_HYBON_FIRST;
    int yi[VS_HYBON_TAPS];
    float yw[VS_HYBON_TAPS];
#pragma unroll
    for (int j = 0; j < VS_HYBON_TAPS; ++j) {
        const int y = 2 * cy + VS_HYBON_FIRST + j;
        yi[j] = clamp(y, 0, (int)p.fineY - 1);
        yw[j] = (y >= 0 && y < (int)p.fineY) ? vs_hybon_w[j] : 0.0f;
    }
    const ulong plane = (ulong)p.fineX * p.fineY;
    const ulong coarsePlane = (ulong)p.coarseX * p.coarseY;
    // win[i] is the partial of fine slice 2 cz + FIRST + i for the current coarse slice cz.
    VsHybonPartial8 win[VS_HYBON_TAPS];
#if VS_HYBON_ONE_PASS
#define VS_HYBON_SLICE(at)                                                     \
    (edge ? vs_hybon_partial8(mu, sigma, at, xs, yi, yw, p.fineX, hasSigma, 1) \
          : vs_hybon_partial8_shifted(mu, sigma, at, xs, yi, yw, p.fineX, hasSigma))
#else
#define VS_HYBON_SLICE(at) vs_hybon_partial8(mu, sigma, at, xs, yi, yw, p.fineX, hasSigma, edge)
#endif
    const int zFirst = 2 * (int)p.coarseZ0 + VS_HYBON_FIRST;
#pragma unroll
    for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) {
        const int z = zFirst + i;
        if (z >= 0 && z < (int)p.fineZ)
            win[i] = VS_HYBON_SLICE((ulong)(z - (int)p.fineZ0) * plane);
        else
            win[i].w = 0;
    }
    for (uint s = 0; s < p.slices; ++s) {
        const int z0 = zFirst + 2 * (int)s;
#pragma unroll
        for (int i = VS_HYBON_TAPS - 2; i < VS_HYBON_TAPS; ++i) {
            const int z = z0 + i;
            if (z >= 0 && z < (int)p.fineZ)
                win[i] = VS_HYBON_SLICE((ulong)(z - (int)p.fineZ0) * plane);
            else
                win[i].w = 0;
        }
        const ulong out = (ulong)s * coarsePlane + (ulong)cy * p.coarseX + (ulong)cx0;
        vs_hybon_combine8(win, 1, outMu + out, outSigma + out, min(8, (int)p.coarseX - cx0));
        // Slide the window by two fine slices.
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) win[i] = win[i + 2];
    }
#undef VS_HYBON_SLICE
}

// Separable partials for VS_HYBON_ROWS coarse rows cy0 .. cy0 + ROWS - 1 (cubic): per fine
// slice, each of the 2 ROWS + TAPS - 2 fine rows under them gets its x-partial (8 taps) once,
// about a shift K shared by all the rows (the first valid central x tap among them), so the
// y taps combine x-partials by plain weighted sums of (W, Σw d, Σw d², Q). K lies inside the
// taps' neighbourhood, so M2 = Σw d² − (Σw d)² / W in double loses at most about ε_double times
// the squared spread of that neighbourhood (σ error ~1e-8 of it next to a sharp edge); a flat
// row (min == max) gets M2 = 0 exactly, as in the one-row path. A row with a valid tap but no
// valid K anywhere falls back to the two-pass partial.
// At the x edges of the grid (edge = 1, a constant at each call site) the fine rows are first
// copied into private rows padded with NaN (dropped taps), as vs_hybon_partial8 does, and
// lanes past the grid's last coarse column (lane >= lanes) are ignored.
#define VS_HYBON_FINE_ROWS (2 * VS_HYBON_ROWS + VS_HYBON_TAPS - 2)
#if VS_HYBON_ONE_PASS && VS_HYBON_ROWS > 1
inline void vs_hybon_partials8_rows(__global const float* restrict mu,
                                    __global const float* restrict sigma, ulong base, int xs,
                                    int y0, uint fineX, uint fineY, int hasSigma, int edge,
                                    int lanes, VsHybonPartial8* out) {
    float rm[VS_HYBON_FINE_ROWS][VS_HYBON_EDGE_ROW], rs[VS_HYBON_FINE_ROWS][VS_HYBON_EDGE_ROW];
    if (edge) {
        for (int f = 0; f < VS_HYBON_FINE_ROWS; ++f) {
            const int y = y0 + f;
            const ulong row = base + (ulong)clamp(y, 0, (int)fineY - 1) * fineX;
            for (int t = 0; t < VS_HYBON_EDGE_ROW; ++t) {
                const int x = xs + t;
                const int in = x >= 0 && x < (int)fineX && y >= 0 && y < (int)fineY;
                rm[f][t] = in ? mu[row + (ulong)x] : NAN;
                rs[f][t] = in && hasSigma ? sigma[row + (ulong)x] : 0.0f;
            }
        }
    }
#define VS_HYBON_AT(f, j) (base + (ulong)(y0 + (f)) * fineX + (ulong)xs + (ulong)(j))
#define VS_HYBON_MU8(f, j) \
    (edge ? vload16(0, &rm[f][j]).even : vload16(0, mu + VS_HYBON_AT(f, j)).even)
#define VS_HYBON_SIGMA8(f, j)               \
    (!hasSigma ? (float8)0.0f               \
     : edge    ? vload16(0, &rs[f][j]).even \
               : vload16(0, sigma + VS_HYBON_AT(f, j)).even)
    const vs_mask8 inside =
        edge ? VS_MASK8((int8)(0, 1, 2, 3, 4, 5, 6, 7) < (int8)lanes) : (vs_mask8)-1;
    vs_acc8 K = 0;
    vs_mask8 haveK = 0;
#pragma unroll
    for (int f = 0; f < VS_HYBON_FINE_ROWS; ++f) {
        const int y = y0 + f;
        if (y < 0 || y >= (int)fineY) continue;
        const float8 m = VS_HYBON_MU8(f, VS_HYBON_TAPS / 2 - 1);
        const vs_mask8 ok = VS_MASK8(vs_hybon_valid8(m));
        K = select(K, VS_ACC8(m), ok & ~haveK);
        haveK |= ok;
    }
    VsHybonSums8 acc[VS_HYBON_ROWS];
#pragma unroll
    for (int r = 0; r < VS_HYBON_ROWS; ++r) acc[r] = vs_hybon_sums8();
#pragma unroll
    for (int f = 0; f < VS_HYBON_FINE_ROWS; ++f) {
        const int y = y0 + f;
        if (y < 0 || y >= (int)fineY) continue;
        VsHybonSums8 x = vs_hybon_sums8();
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j)
            vs_hybon_tap8(&x, VS_HYBON_MU8(f, j), VS_HYBON_SIGMA8(f, j), vs_hybon_w[j], K,
                          hasSigma);
            // Fine row f is y tap k = f - 2 r of coarse row r (a constant once unrolled).
#pragma unroll
        for (int r = 0; r < VS_HYBON_ROWS; ++r) {
            const int k = f - 2 * r;
            if (k < 0 || k >= VS_HYBON_TAPS) continue;
            const vs_acc yk = (vs_acc)vs_hybon_w[k];
            acc[r].w += yk * x.w;
            acc[r].s += yk * x.s;
            acc[r].s2 += yk * x.s2;
            acc[r].q += yk * x.q;
            acc[r].mn = fmin(acc[r].mn, x.mn);  // fmin ignores the +-INF of a row with no valid tap
            acc[r].mx = fmax(acc[r].mx, x.mx);
        }
    }
#undef VS_HYBON_AT
#undef VS_HYBON_MU8
#undef VS_HYBON_SIGMA8
#pragma unroll
    for (int r = 0; r < VS_HYBON_ROWS; ++r) {
        if (any((acc[r].w > 0) & ~haveK & inside)) {
            int yi[VS_HYBON_TAPS];
            float yw[VS_HYBON_TAPS];
            for (int k = 0; k < VS_HYBON_TAPS; ++k) {
                const int y = y0 + 2 * r + k;
                yi[k] = clamp(y, 0, (int)fineY - 1);
                yw[k] = (y >= 0 && y < (int)fineY) ? vs_hybon_w[k] : 0.0f;
            }
            out[r] = vs_hybon_partial8(mu, sigma, base, xs, yi, yw, fineX, hasSigma, edge);
            continue;
        }
        out[r] = vs_hybon_shifted8(acc[r], K);
    }
}

// VS_HYBON_ROWS coarse rows of eight columns: the z walk of vs_hybon_columns8, with a window of
// TAPS partials per row.
inline void vs_hybon_rows8(__global const float* restrict mu, __global const float* restrict sigma,
                           const VsHybonDownParams p, __global float* restrict outMu,
                           __global float* restrict outSigma, int cx0, int cy0, int edge) {
    const int hasSigma = (int)p.hasSigma;
    const int lanes = min(8, (int)p.coarseX - cx0);
    const int xs = 2 * cx0 + VS_HYBON_FIRST, y0 = 2 * cy0 + VS_HYBON_FIRST;
    const int rows = min(VS_HYBON_ROWS, (int)p.coarseY - cy0);
    const ulong plane = (ulong)p.fineX * p.fineY;
    const ulong coarsePlane = (ulong)p.coarseX * p.coarseY;
    VsHybonPartial8 win[VS_HYBON_TAPS][VS_HYBON_ROWS];
    const int zFirst = 2 * (int)p.coarseZ0 + VS_HYBON_FIRST;
#pragma unroll
    for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) {
        const int z = zFirst + i;
        if (z >= 0 && z < (int)p.fineZ) {
            vs_hybon_partials8_rows(mu, sigma, (ulong)(z - (int)p.fineZ0) * plane, xs, y0, p.fineX,
                                    p.fineY, hasSigma, edge, lanes, win[i]);
        } else {
            for (int r = 0; r < VS_HYBON_ROWS; ++r) win[i][r].w = 0;
        }
    }
    for (uint s = 0; s < p.slices; ++s) {
        const int z0 = zFirst + 2 * (int)s;
        for (int i = VS_HYBON_TAPS - 2; i < VS_HYBON_TAPS; ++i) {
            const int z = z0 + i;
            if (z >= 0 && z < (int)p.fineZ) {
                vs_hybon_partials8_rows(mu, sigma, (ulong)(z - (int)p.fineZ0) * plane, xs, y0,
                                        p.fineX, p.fineY, hasSigma, edge, lanes, win[i]);
            } else {
                for (int r = 0; r < VS_HYBON_ROWS; ++r) win[i][r].w = 0;
            }
        }
        for (int r = 0; r < rows; ++r) {
            const ulong out = (ulong)s * coarsePlane + (ulong)(cy0 + r) * p.coarseX + (ulong)cx0;
            vs_hybon_combine8(&win[0][r], VS_HYBON_ROWS, outMu + out, outSigma + out, lanes);
        }
        for (int i = 0; i < VS_HYBON_TAPS - 2; ++i)
            for (int r = 0; r < VS_HYBON_ROWS; ++r) win[i][r] = win[i + 2][r];
    }
}
#endif  // VS_HYBON_ONE_PASS && VS_HYBON_ROWS > 1

// Work-item (g, h) covers coarse columns 8 g .. 8 g + 7 of rows ROWS h .. ROWS h + ROWS - 1:
// inside the grid one-pass shifted partials with double (separable across the rows for cubic),
// two-pass ones without; at the x edges private padded rows.
__kernel void vs_hybon_downsample(__global const float* restrict mu,
                                  __global const float* restrict sigma, const VsHybonDownParams p,
                                  __global float* restrict outMu,
                                  __global float* restrict outSigma) {
    const int cx0 = 8 * (int)get_global_id(0), cy0 = VS_HYBON_ROWS * (int)get_global_id(1);
    if (cx0 >= (int)p.coarseX || cy0 >= (int)p.coarseY) return;
    // The eight columns read fine x from 2 cx0 + FIRST to 2 cx0 + FIRST + 15 + TAPS - 1.
    const int lo = 2 * cx0 + VS_HYBON_FIRST, hi = lo + 15 + VS_HYBON_TAPS - 1;
    const int edge = !(cx0 + 8 <= (int)p.coarseX && lo >= 0 && hi < (int)p.fineX);
#if VS_HYBON_ONE_PASS && VS_HYBON_ROWS > 1
    // Two call sites with constant edge flags: two specialised copies once inlined.
    if (edge)
        vs_hybon_rows8(mu, sigma, p, outMu, outSigma, cx0, cy0, 1);
    else
        vs_hybon_rows8(mu, sigma, p, outMu, outSigma, cx0, cy0, 0);
#else
    const int cy1 = min(cy0 + VS_HYBON_ROWS, (int)p.coarseY);
    for (int cy = cy0; cy < cy1; ++cy)
        vs_hybon_columns8(mu, sigma, p, outMu, outSigma, cx0, cy, edge);
#endif
}
