// vs_hybon_downsample: level n+1 (μ', σ') from level n (μ, σ) per DESIGN §3, for a batch of
// coarse z-slices per launch. One work-item per 8 coarse (x, y) columns walks its slices in z:
// each fine slice's xy-partial is computed once and shared by the coarse slices whose z taps
// include it (a window of VS_HYBON_TAPS partials, shifted by two per coarse slice). The filter is
// a build option (-DVS_HYBON_FILTER=0|1|2), so every tap loop has a constant trip count, unrolls,
// and has no branches: taps outside the grid or on background (NaN) samples get weight 0 by
// select, which lets PoCL vectorise across work-items.
// Numerics: an xy-partial is (W, m, M2, Q, min, max) of its taps — W = Σw, m = Σwμ / W clamped
// to [min, max] (so a constant region keeps m exactly), M2 = Σw(μ − m)², Q = Σwσ², the exact
// two-pass form. The z taps combine partials by the parallel-axis rule
// M2 = Σ wₗ (M2ₗ + Qₗ + Wₗ (mₗ − μ')²) about μ' = Σ wₗ Wₗ mₗ / Σ wₗ Wₗ, equal to
// Σw(σ² + (μ − μ')²) in exact arithmetic; E[x²] − E[x]² is never formed. With cl_khr_fp64 the
// sums are double (values near ±3e38 square to ~1e77, far inside double). Without it (or with
// -DVS_HYBON_NO_FP64) they are float on values divided by 2^80 first: nothing squared overflows,
// relative precision is that of float, and magnitudes below ~1e-14 lose precision.
#include "shared/hybon.h"

#if defined(cl_khr_fp64) && !defined(VS_HYBON_NO_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double vs_acc;
#define VS_HYBON_SCALE 1.0
#else
typedef float vs_acc;
#define VS_HYBON_SCALE 8.271806125530277e-25f /* 2^-80 */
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

// Background (NaN) or +-Inf, by the exponent bits (safe under fast-math options).
inline int vs_hybon_valid(float v) { return (as_uint(v) & 0x7f800000u) != 0x7f800000u; }

typedef struct {
    vs_acc w, m, m2, q;
    float mn, mx;
} VsHybonPartial;

// The xy-partial of fine slice z (inside the grid) for the column's taps.
inline VsHybonPartial vs_hybon_partial(__global const float* restrict mu,
                                       __global const float* restrict sigma, ulong base,
                                       const int* xi, const float* xw, const int* yi,
                                       const float* yw, uint fineX, int hasSigma) {
    const vs_acc scale = (vs_acc)VS_HYBON_SCALE;
    VsHybonPartial p;
    vs_acc w = 0, sm = 0;
    float mn = INFINITY, mx = -INFINITY;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        const ulong row = base + (ulong)yi[k] * fineX;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float m = mu[row + xi[j]];
            const int ok = vs_hybon_valid(m) && yw[k] * xw[j] > 0.0f;
            const vs_acc wt = ok ? (vs_acc)(yw[k] * xw[j]) : (vs_acc)0;
            w += wt;
            sm += wt * (ok ? (vs_acc)m * scale : (vs_acc)0);
            mn = ok ? fmin(mn, m) : mn;
            mx = ok ? fmax(mx, m) : mx;
        }
    }
    const vs_acc lo = (vs_acc)mn * scale, hi = (vs_acc)mx * scale;
    const vs_acc mean = w > 0 ? (mn == mx ? lo : clamp(sm / w, lo, hi)) : (vs_acc)0;
    vs_acc m2 = 0, q = 0;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        const ulong row = base + (ulong)yi[k] * fineX;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float m = mu[row + xi[j]];
            const int ok = vs_hybon_valid(m) && yw[k] * xw[j] > 0.0f;
            const vs_acc wt = ok ? (vs_acc)(yw[k] * xw[j]) : (vs_acc)0;
            const vs_acc d = ok ? (vs_acc)m * scale - mean : (vs_acc)0;
            m2 += wt * d * d;
            if (hasSigma) {
                const float sg = sigma[row + xi[j]];
                const vs_acc s = ok ? (vs_acc)sg * scale : (vs_acc)0;
                q += wt * s * s;
            }
        }
    }
    p.w = w;
    p.m = mean;
    p.m2 = m2;
    p.q = q;
    p.mn = mn;
    p.mx = mx;
    return p;
}

// One coarse column (cx, cy), any position (taps clamped with weight 0 outside the grid).
inline void vs_hybon_column(__global const float* restrict mu, __global const float* restrict sigma,
                            const VsHybonDownParams p, __global float* restrict outMu,
                            __global float* restrict outSigma, int cx, int cy) {
    const vs_acc scale = (vs_acc)VS_HYBON_SCALE;
    const int hasSigma = (int)p.hasSigma;
    // Tap positions clamped into the grid, with weight 0 where they were outside.
    int xi[VS_HYBON_TAPS], yi[VS_HYBON_TAPS];
    float xw[VS_HYBON_TAPS], yw[VS_HYBON_TAPS];
#pragma unroll
    for (int j = 0; j < VS_HYBON_TAPS; ++j) {
        const int x = 2 * cx + VS_HYBON_FIRST + j, y = 2 * cy + VS_HYBON_FIRST + j;
        xi[j] = clamp(x, 0, (int)p.fineX - 1);
        yi[j] = clamp(y, 0, (int)p.fineY - 1);
        xw[j] = (x >= 0 && x < (int)p.fineX) ? vs_hybon_w[j] : 0.0f;
        yw[j] = (y >= 0 && y < (int)p.fineY) ? vs_hybon_w[j] : 0.0f;
    }
    const ulong plane = (ulong)p.fineX * p.fineY;
    const ulong coarsePlane = (ulong)p.coarseX * p.coarseY;
    // win[i] is the partial of fine slice 2 cz + FIRST + i for the current coarse slice cz.
    VsHybonPartial win[VS_HYBON_TAPS];
    const int zFirst = 2 * (int)p.coarseZ0 + VS_HYBON_FIRST;
#pragma unroll
    for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) {
        const int z = zFirst + i;
        if (z >= 0 && z < (int)p.fineZ) {
            win[i] = vs_hybon_partial(mu, sigma, (ulong)(z - (int)p.fineZ0) * plane, xi, xw, yi,
                                      yw, p.fineX, hasSigma);
        } else {
            win[i].w = 0;
        }
    }
    for (uint s = 0; s < p.slices; ++s) {
        const int z0 = zFirst + 2 * (int)s;
#pragma unroll
        for (int i = VS_HYBON_TAPS - 2; i < VS_HYBON_TAPS; ++i) {
            const int z = z0 + i;
            if (z >= 0 && z < (int)p.fineZ) {
                win[i] = vs_hybon_partial(mu, sigma, (ulong)(z - (int)p.fineZ0) * plane, xi, xw,
                                          yi, yw, p.fineX, hasSigma);
            } else {
                win[i].w = 0;
            }
        }
        // Combine the z taps: mean first, then the parallel-axis sum about it.
        vs_acc w = 0, sm = 0;
        float mn = INFINITY, mx = -INFINITY;
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS; ++i) {
            const int ok = win[i].w > 0;
            const vs_acc wl = ok ? (vs_acc)vs_hybon_w[i] * win[i].w : (vs_acc)0;
            w += wl;
            sm += ok ? wl * win[i].m : (vs_acc)0;
            mn = ok ? fmin(mn, win[i].mn) : mn;
            mx = ok ? fmax(mx, win[i].mx) : mx;
        }
        const vs_acc lo = (vs_acc)mn * scale, hi = (vs_acc)mx * scale;
        const vs_acc mean = w > 0 ? (mn == mx ? lo : clamp(sm / w, lo, hi)) : (vs_acc)0;
        vs_acc s2 = 0;
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS; ++i) {
            const int ok = win[i].w > 0;
            const vs_acc d = ok ? win[i].m - mean : (vs_acc)0;
            s2 += ok ? (vs_acc)vs_hybon_w[i] * (win[i].m2 + win[i].q + win[i].w * d * d)
                     : (vs_acc)0;
        }
        const ulong out = (ulong)s * coarsePlane + (ulong)cy * p.coarseX + cx;
        const float sg = fmin((float)(sqrt(s2 / w) / scale), FLT_MAX);
        outMu[out] = w > 0 ? (mn == mx ? mn : clamp((float)(mean / scale), mn, mx)) : NAN;
        outSigma[out] = w > 0 ? sg : NAN;
        // Slide the window by two fine slices.
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) win[i] = win[i + 2];
    }
}

#if defined(cl_khr_fp64) && !defined(VS_HYBON_NO_FP64)
#define VS_HYBON_VECTOR 1
#else
#define VS_HYBON_VECTOR 0
#endif
#if VS_HYBON_VECTOR
// Eight coarse columns cx0 .. cx0 + 7 whose x taps all lie inside the grid: the same algorithm
// on float8 / double8 lanes, rows read with vload16 (even lanes = the tap of each column).
typedef struct {
    double8 w, m, m2, q;
    float8 mn, mx;
} VsHybonPartial8;

#define VS_L8(c) convert_long8(c)

inline VsHybonPartial8 vs_hybon_partial8(__global const float* restrict mu,
                                         __global const float* restrict sigma, ulong base,
                                         int xs, const int* yi, const float* yw, uint fineX,
                                         int hasSigma) {
    VsHybonPartial8 p;
    double8 w = 0, sm = 0;
    float8 mn = INFINITY, mx = -INFINITY;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
        const ulong row = base + (ulong)yi[k] * fineX + (ulong)xs;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float8 m = vload16(0, mu + row + j).even;
            const int8 ok = (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
            const double8 wt = convert_double8(select((float8)0.0f, (float8)(yw[k] * vs_hybon_w[j]), ok));
            w += wt;
            sm += wt * convert_double8(select((float8)0.0f, m, ok));
            mn = select(mn, fmin(mn, m), ok);
            mx = select(mx, fmax(mx, m), ok);
        }
    }
    const double8 lo = convert_double8(mn), hi = convert_double8(mx);
    const long8 has = w > 0;
    const double8 mean =
        select((double8)0, select(clamp(sm / select((double8)1, w, has), lo, hi), lo, VS_L8(mn == mx)), has);
    double8 m2 = 0, q = 0;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
        const ulong row = base + (ulong)yi[k] * fineX + (ulong)xs;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float8 m = vload16(0, mu + row + j).even;
            const int8 ok = (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
            const long8 okl = VS_L8(ok);
            const double8 wt = convert_double8(select((float8)0.0f, (float8)(yw[k] * vs_hybon_w[j]), ok));
            const double8 d = select((double8)0, convert_double8(m) - mean, okl);
            m2 += wt * d * d;
            if (hasSigma) {
                const float8 sg = vload16(0, sigma + row + j).even;
                const double8 s = convert_double8(select((float8)0.0f, sg, ok));
                q += wt * s * s;
            }
        }
    }
    p.w = w;
    p.m = mean;
    p.m2 = m2;
    p.q = q;
    p.mn = mn;
    p.mx = mx;
    return p;
}

// The same partial in one pass over the taps: sums of d = μ − K about a shift K taken from the
// data (the first valid sample of a central tap column), M2 = Σw d² − (Σw d)² / W. In double, d
// is exact and of the size of the taps' spread, so the subtraction loses at most a factor
// W / w_K (< 400² even for a corner K) of double's precision, far below float's; a constant
// region gives d = 0 and M2 = 0 exactly. Lanes with no valid central sample (but some valid tap)
// fall back to the two-pass partial above.
inline VsHybonPartial8 vs_hybon_partial8_shifted(__global const float* restrict mu,
                                                 __global const float* restrict sigma, ulong base,
                                                 int xs, const int* yi, const float* yw,
                                                 uint fineX, int hasSigma) {
    double8 K = 0;
    long8 haveK = 0;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
        const ulong row = base + (ulong)yi[k] * fineX + (ulong)xs;
        const float8 m = vload16(0, mu + row + (VS_HYBON_TAPS / 2 - 1)).even;
        const long8 ok = VS_L8((as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u);
        K = select(K, convert_double8(m), ok & ~haveK);
        haveK |= ok;
    }
    double8 w = 0, sd = 0, s2 = 0, q = 0;
    float8 mn = INFINITY, mx = -INFINITY;
#pragma unroll
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        if (yw[k] == 0.0f) continue;
        const ulong row = base + (ulong)yi[k] * fineX + (ulong)xs;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float8 m = vload16(0, mu + row + j).even;
            const int8 ok = (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
            const long8 okl = VS_L8(ok);
            const double8 wt =
                convert_double8(select((float8)0.0f, (float8)(yw[k] * vs_hybon_w[j]), ok));
            const double8 d = select((double8)0, convert_double8(m) - K, okl);
            w += wt;
            sd += wt * d;
            s2 += wt * d * d;
            mn = select(mn, fmin(mn, m), ok);
            mx = select(mx, fmax(mx, m), ok);
            if (hasSigma) {
                const float8 sg = vload16(0, sigma + row + j).even;
                const double8 sv = convert_double8(select((float8)0.0f, sg, ok));
                q += wt * sv * sv;
            }
        }
    }
    const long8 has = w > 0;
    if (any(has & ~haveK))
        return vs_hybon_partial8(mu, sigma, base, xs, yi, yw, fineX, hasSigma);
    const double8 lo = convert_double8(mn), hi = convert_double8(mx);
    const double8 md = sd / select((double8)1, w, has);
    const double8 mean =
        select((double8)0, select(clamp(K + md, lo, hi), lo, VS_L8(mn == mx)), has);
    VsHybonPartial8 p;
    p.w = w;
    p.m = mean;
    // M2 about the clamped mean: Σw (d − (mean − K))² = s2 − 2 c sd + c² w with c = mean − K.
    const double8 c = mean - K;
    p.m2 = select((double8)0, fmax(s2 - 2.0 * c * sd + c * c * w, (double8)0), has);
    p.q = q;
    p.mn = mn;
    p.mx = mx;
    return p;
}

// The two-pass partial for eight columns at the x edges of the grid: each tap row is copied into
// private memory with NaN (= dropped, weight 0) where it leaves the grid, then read like a row
// inside it. (The per-column scalar path cost as much as all inner columns together for cubic.)
#define VS_HYBON_EDGE_ROW (16 + VS_HYBON_TAPS)
inline VsHybonPartial8 vs_hybon_partial8_edge(__global const float* restrict mu,
                                              __global const float* restrict sigma, ulong base,
                                              int xs, const int* yi, const float* yw, uint fineX,
                                              int hasSigma) {
    float rm[VS_HYBON_TAPS][VS_HYBON_EDGE_ROW], rs[VS_HYBON_TAPS][VS_HYBON_EDGE_ROW];
    for (int k = 0; k < VS_HYBON_TAPS; ++k) {
        const ulong row = base + (ulong)yi[k] * fineX;
        for (int t = 0; t < VS_HYBON_EDGE_ROW; ++t) {
            const int x = xs + t;
            const int in = x >= 0 && x < (int)fineX && yw[k] > 0.0f;
            rm[k][t] = in ? mu[row + (ulong)x] : NAN;
            rs[k][t] = in && hasSigma ? sigma[row + (ulong)x] : 0.0f;
        }
    }
    double8 w = 0, sm = 0;
    float8 mn = INFINITY, mx = -INFINITY;
    for (int k = 0; k < VS_HYBON_TAPS; ++k)
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float8 m = vload16(0, &rm[k][j]).even;
            const int8 ok = (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
            const double8 wt =
                convert_double8(select((float8)0.0f, (float8)(yw[k] * vs_hybon_w[j]), ok));
            w += wt;
            sm += wt * convert_double8(select((float8)0.0f, m, ok));
            mn = select(mn, fmin(mn, m), ok);
            mx = select(mx, fmax(mx, m), ok);
        }
    const double8 lo = convert_double8(mn), hi = convert_double8(mx);
    const long8 has = w > 0;
    const double8 mean = select(
        (double8)0, select(clamp(sm / select((double8)1, w, has), lo, hi), lo, VS_L8(mn == mx)),
        has);
    double8 m2 = 0, q = 0;
    for (int k = 0; k < VS_HYBON_TAPS; ++k)
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float8 m = vload16(0, &rm[k][j]).even;
            const int8 ok = (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
            const long8 okl = VS_L8(ok);
            const double8 wt =
                convert_double8(select((float8)0.0f, (float8)(yw[k] * vs_hybon_w[j]), ok));
            const double8 d = select((double8)0, convert_double8(m) - mean, okl);
            m2 += wt * d * d;
            const double8 sv =
                convert_double8(select((float8)0.0f, vload16(0, &rs[k][j]).even, ok));
            q += wt * sv * sv;
        }
    VsHybonPartial8 p;
    p.w = w;
    p.m = mean;
    p.m2 = m2;
    p.q = q;
    p.mn = mn;
    p.mx = mx;
    return p;
}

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
    VsHybonPartial8 win[VS_HYBON_TAPS];
    const int zFirst = 2 * (int)p.coarseZ0 + VS_HYBON_FIRST;
#pragma unroll
    for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) {
        const int z = zFirst + i;
        if (z >= 0 && z < (int)p.fineZ) {
            const ulong at = (ulong)(z - (int)p.fineZ0) * plane;
            win[i] = edge ? vs_hybon_partial8_edge(mu, sigma, at, xs, yi, yw, p.fineX, hasSigma)
                          : vs_hybon_partial8_shifted(mu, sigma, at, xs, yi, yw, p.fineX,
                                                      hasSigma);
        } else {
            win[i].w = 0;
        }
    }
    for (uint s = 0; s < p.slices; ++s) {
        const int z0 = zFirst + 2 * (int)s;
#pragma unroll
        for (int i = VS_HYBON_TAPS - 2; i < VS_HYBON_TAPS; ++i) {
            const int z = z0 + i;
            if (z >= 0 && z < (int)p.fineZ) {
                const ulong at = (ulong)(z - (int)p.fineZ0) * plane;
                win[i] = edge
                             ? vs_hybon_partial8_edge(mu, sigma, at, xs, yi, yw, p.fineX, hasSigma)
                             : vs_hybon_partial8_shifted(mu, sigma, at, xs, yi, yw, p.fineX,
                                                         hasSigma);
            } else {
                win[i].w = 0;
            }
        }
        double8 w = 0, sm = 0;
        float8 mn = INFINITY, mx = -INFINITY;
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS; ++i) {
            const long8 ok = win[i].w > 0;
            const double8 wl = select((double8)0, (double)vs_hybon_w[i] * win[i].w, ok);
            w += wl;
            sm += select((double8)0, wl * win[i].m, ok);
            const int8 oki = convert_int8(ok);
            mn = select(mn, fmin(mn, win[i].mn), oki);
            mx = select(mx, fmax(mx, win[i].mx), oki);
        }
        const long8 has = w > 0;
        const double8 lo = convert_double8(mn), hi = convert_double8(mx);
        const long8 flat = VS_L8(mn == mx);
        const double8 mean =
            select((double8)0, select(clamp(sm / select((double8)1, w, has), lo, hi), lo, flat), has);
        double8 s2 = 0;
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS; ++i) {
            const long8 ok = win[i].w > 0;
            const double8 d = select((double8)0, win[i].m - mean, ok);
            s2 += select((double8)0,
                         (double)vs_hybon_w[i] * (win[i].m2 + win[i].q + win[i].w * d * d), ok);
        }
        const int8 hasi = convert_int8(has);
        const float8 sg = fmin(convert_float8(sqrt(s2 / select((double8)1, w, has))), (float8)FLT_MAX);
        const float8 outm = select(clamp(convert_float8(mean), mn, mx), mn, mn == mx);
        const ulong out = (ulong)s * coarsePlane + (ulong)cy * p.coarseX + (ulong)cx0;
        vs_hybon_store8(select((float8)NAN, outm, hasi), select((float8)NAN, sg, hasi),
                        outMu + out, outSigma + out, min(8, (int)p.coarseX - cx0));
#pragma unroll
        for (int i = 0; i < VS_HYBON_TAPS - 2; ++i) win[i] = win[i + 2];
    }
}

// Separable partials for VS_HYBON_ROWS coarse rows cy0 .. cy0 + ROWS - 1 (cubic): per fine
// slice, each of the 2 ROWS + TAPS - 2 fine rows under them gets its x-partial (8 taps) once,
// about a shift K shared by all the rows (the first valid central x tap among them), so the
// y taps combine x-partials by plain weighted sums of (W, Σw d, Σw d², Q). K lies inside the
// taps' neighbourhood, so M2 = Σw d² − (Σw d)² / W in double loses at most about ε_double times
// the squared spread of that neighbourhood (σ error ~1e-8 of it next to a sharp edge); a flat
// row (min == max) gets M2 = 0 exactly, as in the one-row path. A row with a valid tap but no
// valid K anywhere falls back to the two-pass partial of vs_hybon_partial8.
// At the x edges of the grid (edge = 1, a constant at each call site) the fine rows are first
// copied into private rows padded with NaN (dropped taps), as vs_hybon_partial8_edge does, and
// lanes past the grid's last coarse column (lane >= lanes) are ignored.
#define VS_HYBON_ROWS VS_HYBON_ROWS_PER_ITEM(VS_HYBON_FILTER)
#define VS_HYBON_FINE_ROWS (2 * VS_HYBON_ROWS + VS_HYBON_TAPS - 2)
#if VS_HYBON_ROWS > 1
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
#define VS_HYBON_MU8(f, j) \
    (edge ? vload16(0, &rm[f][j]).even : vload16(0, mu + base + (ulong)(y0 + (f)) * fineX + (ulong)xs + (j)).even)
#define VS_HYBON_SIGMA8(f, j) \
    (edge ? vload16(0, &rs[f][j]).even : vload16(0, sigma + base + (ulong)(y0 + (f)) * fineX + (ulong)xs + (j)).even)
    const long8 inside = edge ? VS_L8((int8)(0, 1, 2, 3, 4, 5, 6, 7) < (int8)lanes) : (long8)-1;
    double8 K = 0;
    long8 haveK = 0;
#pragma unroll
    for (int f = 0; f < VS_HYBON_FINE_ROWS; ++f) {
        const int y = y0 + f;
        if (y < 0 || y >= (int)fineY) continue;
        const float8 m = VS_HYBON_MU8(f, VS_HYBON_TAPS / 2 - 1);
        const long8 ok = VS_L8((as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u);
        K = select(K, convert_double8(m), ok & ~haveK);
        haveK |= ok;
    }
    double8 w[VS_HYBON_ROWS], sd[VS_HYBON_ROWS], s2[VS_HYBON_ROWS], q[VS_HYBON_ROWS];
    float8 mn[VS_HYBON_ROWS], mx[VS_HYBON_ROWS];
#pragma unroll
    for (int r = 0; r < VS_HYBON_ROWS; ++r) {
        w[r] = sd[r] = s2[r] = q[r] = 0;
        mn[r] = INFINITY;
        mx[r] = -INFINITY;
    }
#pragma unroll
    for (int f = 0; f < VS_HYBON_FINE_ROWS; ++f) {
        const int y = y0 + f;
        if (y < 0 || y >= (int)fineY) continue;
        double8 xw = 0, xd = 0, x2 = 0, xq = 0;
        float8 xmn = INFINITY, xmx = -INFINITY;
#pragma unroll
        for (int j = 0; j < VS_HYBON_TAPS; ++j) {
            const float8 m = VS_HYBON_MU8(f, j);
            const int8 ok = (as_uint8(m) & (uint8)0x7f800000u) != (uint8)0x7f800000u;
            const double8 wt = convert_double8(select((float8)0.0f, (float8)vs_hybon_w[j], ok));
            const double8 d = select((double8)0, convert_double8(m) - K, VS_L8(ok));
            xw += wt;
            xd += wt * d;
            x2 += wt * d * d;
            xmn = select(xmn, fmin(xmn, m), ok);
            xmx = select(xmx, fmax(xmx, m), ok);
            if (hasSigma) {
                const float8 sg = VS_HYBON_SIGMA8(f, j);
                const double8 sv = convert_double8(select((float8)0.0f, sg, ok));
                xq += wt * sv * sv;
            }
        }
        // Fine row f is y tap k = f - 2 r of coarse row r (a constant once unrolled).
#pragma unroll
        for (int r = 0; r < VS_HYBON_ROWS; ++r) {
            const int k = f - 2 * r;
            if (k < 0 || k >= VS_HYBON_TAPS) continue;
            const double yk = (double)vs_hybon_w[k];
            w[r] += yk * xw;
            sd[r] += yk * xd;
            s2[r] += yk * x2;
            q[r] += yk * xq;
            mn[r] = fmin(mn[r], xmn);  // fmin ignores the +-INF of a row with no valid tap
            mx[r] = fmax(mx[r], xmx);
        }
    }
#pragma unroll
    for (int r = 0; r < VS_HYBON_ROWS; ++r) {
        const long8 has = w[r] > 0;
        if (any(has & ~haveK & inside)) {
            int yi[VS_HYBON_TAPS];
            float yw[VS_HYBON_TAPS];
            for (int k = 0; k < VS_HYBON_TAPS; ++k) {
                const int y = y0 + 2 * r + k;
                yi[k] = clamp(y, 0, (int)fineY - 1);
                yw[k] = (y >= 0 && y < (int)fineY) ? vs_hybon_w[k] : 0.0f;
            }
            out[r] = edge ? vs_hybon_partial8_edge(mu, sigma, base, xs, yi, yw, fineX, hasSigma)
                          : vs_hybon_partial8(mu, sigma, base, xs, yi, yw, fineX, hasSigma);
            continue;
        }
        const double8 lo = convert_double8(mn[r]), hi = convert_double8(mx[r]);
        const long8 flat = VS_L8(mn[r] == mx[r]);
        const double8 md = sd[r] / select((double8)1, w[r], has);
        const double8 mean = select((double8)0, select(clamp(K + md, lo, hi), lo, flat), has);
        const double8 c = mean - K;
        out[r].w = w[r];
        out[r].m = mean;
        out[r].m2 = select((double8)0, fmax(s2[r] - 2.0 * c * sd[r] + c * c * w[r], (double8)0),
                           has & ~flat);
        out[r].q = q[r];
        out[r].mn = mn[r];
        out[r].mx = mx[r];
    }
#undef VS_HYBON_MU8
#undef VS_HYBON_SIGMA8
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
            vs_hybon_partials8_rows(mu, sigma, (ulong)(z - (int)p.fineZ0) * plane, xs, y0,
                                    p.fineX, p.fineY, hasSigma, edge, lanes, win[i]);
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
            double8 w = 0, sm = 0;
            float8 mn = INFINITY, mx = -INFINITY;
#pragma unroll
            for (int i = 0; i < VS_HYBON_TAPS; ++i) {
                const long8 ok = win[i][r].w > 0;
                const double8 wl = select((double8)0, (double)vs_hybon_w[i] * win[i][r].w, ok);
                w += wl;
                sm += select((double8)0, wl * win[i][r].m, ok);
                const int8 oki = convert_int8(ok);
                mn = select(mn, fmin(mn, win[i][r].mn), oki);
                mx = select(mx, fmax(mx, win[i][r].mx), oki);
            }
            const long8 has = w > 0;
            const double8 lo = convert_double8(mn), hi = convert_double8(mx);
            const long8 flat = VS_L8(mn == mx);
            const double8 mean = select(
                (double8)0, select(clamp(sm / select((double8)1, w, has), lo, hi), lo, flat), has);
            double8 s2 = 0;
#pragma unroll
            for (int i = 0; i < VS_HYBON_TAPS; ++i) {
                const long8 ok = win[i][r].w > 0;
                const double8 d = select((double8)0, win[i][r].m - mean, ok);
                s2 += select((double8)0, (double)vs_hybon_w[i] *
                                             (win[i][r].m2 + win[i][r].q + win[i][r].w * d * d),
                             ok);
            }
            const int8 hasi = convert_int8(has);
            const float8 sg =
                fmin(convert_float8(sqrt(s2 / select((double8)1, w, has))), (float8)FLT_MAX);
            const float8 outm = select(clamp(convert_float8(mean), mn, mx), mn, mn == mx);
            const ulong out = (ulong)s * coarsePlane + (ulong)(cy0 + r) * p.coarseX + (ulong)cx0;
            vs_hybon_store8(select((float8)NAN, outm, hasi), select((float8)NAN, sg, hasi),
                            outMu + out, outSigma + out, lanes);
        }
        for (int i = 0; i < VS_HYBON_TAPS - 2; ++i)
            for (int r = 0; r < VS_HYBON_ROWS; ++r) win[i][r] = win[i + 2][r];
    }
}
#endif  // VS_HYBON_ROWS > 1

#endif  // VS_HYBON_VECTOR

// Work-item (g, h) covers coarse columns 8 g .. 8 g + 7 of rows ROWS h .. ROWS h + ROWS - 1: with
// double, the vector path (one-pass shifted partials inside the grid, separable across the rows
// for cubic; private padded rows at the x edges); without it, the per-column path.
__kernel void vs_hybon_downsample(__global const float* restrict mu,
                                  __global const float* restrict sigma, const VsHybonDownParams p,
                                  __global float* restrict outMu,
                                  __global float* restrict outSigma) {
    const int cx0 = 8 * (int)get_global_id(0), cy0 = VS_HYBON_ROWS * (int)get_global_id(1);
    if (cx0 >= (int)p.coarseX || cy0 >= (int)p.coarseY) return;
    const int cy1 = min(cy0 + VS_HYBON_ROWS, (int)p.coarseY);
    // The vector path reads fine x from 2 cx0 + FIRST to 2 cx0 + FIRST + 15 + TAPS - 1.
    const int lo = 2 * cx0 + VS_HYBON_FIRST, hi = lo + 15 + VS_HYBON_TAPS - 1;
#if VS_HYBON_VECTOR
    const int edge = !(cx0 + 8 <= (int)p.coarseX && lo >= 0 && hi < (int)p.fineX);
#if VS_HYBON_ROWS > 1
    // Two call sites with constant edge flags: two specialised copies once inlined.
    if (edge)
        vs_hybon_rows8(mu, sigma, p, outMu, outSigma, cx0, cy0, 1);
    else
        vs_hybon_rows8(mu, sigma, p, outMu, outSigma, cx0, cy0, 0);
#else
    vs_hybon_columns8(mu, sigma, p, outMu, outSigma, cx0, cy0, edge);
#endif
    return;
#endif
    for (int cy = cy0; cy < cy1; ++cy)
        for (int cx = cx0; cx < min(cx0 + 8, (int)p.coarseX); ++cx)
            vs_hybon_column(mu, sigma, p, outMu, outSigma, cx, cy);
}
