// vs_hybon_downsample: level n+1 (μ', σ') from level n (μ, σ) per DESIGN §3, for a batch of
// coarse z-slices per launch. One work-item per coarse (x, y) column walks its coarse slices in z,
// so that each fine slice's xy-partial is computed once and shared by the coarse slices whose z
// taps include it (a sliding window of `taps` partials). Background / non-finite fine samples are
// NaN and dropped, like taps outside the grid; the used weights are renormalised.
// Numerics: an xy-partial is (W, m, M2, Q, min, max) of its n×n taps — W = Σw, m = Σwμ / W
// clamped to [min, max] (so a constant region keeps m exactly), M2 = Σw(μ − m)², Q = Σwσ², the
// exact two-pass form. The z taps combine partials by the parallel-axis rule
// M2 = Σ wₗ (M2ₗ + Wₗ (mₗ − μ')²) about μ' = Σ wₗ Wₗ mₗ / Σ wₗ Wₗ, which equals
// Σw(σ² + (μ − μ')²) exactly in exact arithmetic and never forms E[x²] − E[x]². With cl_khr_fp64
// the sums are double (values near ±3e38 square to ~1e77, far inside double). Without it (or with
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

__constant int vs_hybon_taps[3][VS_HYBON_MAX_TAPS] = {
    {1, 1, 0, 0, 0, 0, 0, 0}, {1, 3, 3, 1, 0, 0, 0, 0}, {1, 27, 121, 235, 235, 121, 27, 1}};
__constant int vs_hybon_tap_count[3] = {2, 4, 8};

// NaN or +-Inf by the exponent bits (safe under fast-math options).
inline int vs_hybon_invalid(float v) { return (as_uint(v) & 0x7f800000u) == 0x7f800000u; }

__kernel void vs_hybon_downsample(__global const float* restrict mu,
                                  __global const float* restrict sigma, const VsHybonDownParams p,
                                  __global float* restrict outMu,
                                  __global float* restrict outSigma) {
    const int cx = (int)get_global_id(0), cy = (int)get_global_id(1);
    if (cx >= (int)p.coarseX || cy >= (int)p.coarseY) return;
    const int filter = (int)p.filter;
    const int n = vs_hybon_tap_count[filter];
    const int first = 1 - n / 2;
    const int x0 = 2 * cx + first, y0 = 2 * cy + first;
    const int ja = max(0, -x0), jb = min(n, (int)p.fineX - x0);
    const int ka = max(0, -y0), kb = min(n, (int)p.fineY - y0);
    const ulong plane = (ulong)p.fineX * p.fineY;
    const ulong coarsePlane = (ulong)p.coarseX * p.coarseY;
    const vs_acc scale = (vs_acc)VS_HYBON_SCALE;

    // Ring of the xy-partials of the last n fine slices (slot z & (n - 1)); n is a power of two.
    vs_acc rw[VS_HYBON_MAX_TAPS], rm[VS_HYBON_MAX_TAPS], rm2[VS_HYBON_MAX_TAPS];
    vs_acc rq[VS_HYBON_MAX_TAPS];
    float rmn[VS_HYBON_MAX_TAPS], rmx[VS_HYBON_MAX_TAPS];
    int done = 2 * (int)p.coarseZ0 + first - 1;  // the last fine slice whose partial is in the ring

    for (uint s = 0; s < p.slices; ++s) {
        const int cz = (int)(p.coarseZ0 + s);
        const int z0 = 2 * cz + first;
        const int la = max(0, -z0), lb = min(n, (int)p.fineZ - z0);
        // Partials of the fine slices this coarse slice needs that the ring lacks.
        for (int z = max(done + 1, z0 + la); z < z0 + lb; ++z) {
            const ulong base = (ulong)(z - (int)p.fineZ0) * plane;
            vs_acc w = 0, sm = 0;
            float mn = INFINITY, mx = -INFINITY;
            for (int k = ka; k < kb; ++k) {
                const ulong row = base + (ulong)(y0 + k) * p.fineX + x0;
                const int wk = vs_hybon_taps[filter][k];
                for (int j = ja; j < jb; ++j) {
                    const float m = mu[row + j];
                    if (vs_hybon_invalid(m)) continue;
                    const vs_acc wt = (vs_acc)(wk * vs_hybon_taps[filter][j]);
                    w += wt;
                    sm += wt * ((vs_acc)m * scale);
                    mn = fmin(mn, m);
                    mx = fmax(mx, m);
                }
            }
            vs_acc mean = 0, m2 = 0, q = 0;
            if (w > 0) {
                mean = mn == mx ? (vs_acc)mn * scale
                                : clamp(sm / w, (vs_acc)mn * scale, (vs_acc)mx * scale);
                if (mn != mx || p.hasSigma) {
                    for (int k = ka; k < kb; ++k) {
                        const ulong row = base + (ulong)(y0 + k) * p.fineX + x0;
                        const int wk = vs_hybon_taps[filter][k];
                        for (int j = ja; j < jb; ++j) {
                            const float m = mu[row + j];
                            if (vs_hybon_invalid(m)) continue;
                            const vs_acc wt = (vs_acc)(wk * vs_hybon_taps[filter][j]);
                            const vs_acc d = (vs_acc)m * scale - mean;
                            m2 += wt * d * d;
                            if (p.hasSigma) {
                                const vs_acc sg = (vs_acc)sigma[row + j] * scale;
                                q += wt * sg * sg;
                            }
                        }
                    }
                }
            }
            const int slot = z & (n - 1);
            rw[slot] = w;
            rm[slot] = mean;
            rm2[slot] = m2;
            rq[slot] = q;
            rmn[slot] = mn;
            rmx[slot] = mx;
            done = z;
        }
        // Combine the z taps: mean first, then the parallel-axis sum about it.
        vs_acc w = 0, sm = 0;
        float mn = INFINITY, mx = -INFINITY;
        for (int l = la; l < lb; ++l) {
            const int slot = (z0 + l) & (n - 1);
            const vs_acc wl = (vs_acc)vs_hybon_taps[filter][l] * rw[slot];
            w += wl;
            sm += wl * rm[slot];
            mn = fmin(mn, rmn[slot]);
            mx = fmax(mx, rmx[slot]);
        }
        const ulong out = (ulong)s * coarsePlane + (ulong)cy * p.coarseX + cx;
        if (w == 0) {
            outMu[out] = NAN;
            outSigma[out] = NAN;
            continue;
        }
        const vs_acc lo = (vs_acc)mn * scale, hi = (vs_acc)mx * scale;
        const vs_acc mean = mn == mx ? lo : clamp(sm / w, lo, hi);
        vs_acc s2 = 0;
        for (int l = la; l < lb; ++l) {
            const int slot = (z0 + l) & (n - 1);
            if (rw[slot] == 0) continue;
            const vs_acc wl = (vs_acc)vs_hybon_taps[filter][l];
            const vs_acc d = rm[slot] - mean;
            s2 += wl * (rm2[slot] + rq[slot] + rw[slot] * d * d);
        }
        const vs_acc sg = sqrt(s2 / w) / scale;
        outMu[out] = mn == mx ? mn : clamp((float)(mean / scale), mn, mx);
        outSigma[out] = fmin((float)sg, FLT_MAX);
    }
}
