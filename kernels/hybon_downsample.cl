// vs_hybon_downsample: level n+1 (μ', σ') from level n (μ, σ) per DESIGN §3. One work-item per
// coarse voxel; global = (coarseX, coarseY, slices). Background / non-finite fine samples are NaN
// and dropped, like taps outside the grid; the used weights are renormalised.
// Numerics: two passes over the taps — μ' = Σwμ / Σw first (clamped to [min μ, max μ] so that a
// constant region gives μ' = μ exactly), then σ'² = Σw(σ² + (μ − μ')²) / Σw, which never forms
// E[x²] − E[x]². With cl_khr_fp64 the sums are double (values near ±3e38 square to ~1e77, far
// inside double). Without it (or with -DVS_HYBON_NO_FP64) they are float with every μ and σ
// divided by s = the largest |μ|, σ among the taps first, so nothing squared exceeds ~4.
#include "shared/hybon.h"

#if defined(cl_khr_fp64) && !defined(VS_HYBON_NO_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double vs_acc;
#define VS_HYBON_SCALED 0
#else
typedef float vs_acc;
#define VS_HYBON_SCALED 1
#endif

__constant int vs_hybon_taps[3][VS_HYBON_MAX_TAPS] = {
    {1, 1, 0, 0, 0, 0, 0, 0}, {1, 3, 3, 1, 0, 0, 0, 0}, {1, 27, 121, 235, 235, 121, 27, 1}};
__constant int vs_hybon_tap_count[3] = {2, 4, 8};

// NaN or +-Inf by the exponent bits (safe under fast-math options).
inline int vs_hybon_invalid(float v) { return (as_uint(v) & 0x7f800000u) == 0x7f800000u; }

__kernel void vs_hybon_downsample(__global const float* restrict muRing,
                                  __global const float* restrict sigmaRing,
                                  const VsHybonDownParams p, __global float* restrict outMu,
                                  __global float* restrict outSigma) {
    const int cx = (int)get_global_id(0), cy = (int)get_global_id(1);
    const int slice = (int)get_global_id(2);
    if (cx >= (int)p.coarseX || cy >= (int)p.coarseY) return;
    const int cz = (int)p.coarseZ0 + slice;
    const int n = vs_hybon_tap_count[p.filter];
    const int first = 1 - n / 2;
    // The tap range inside the grid, per axis.
    const int x0 = 2 * cx + first, y0 = 2 * cy + first, z0 = 2 * cz + first;
    const int ja = max(0, -x0), jb = min(n, (int)p.fineX - x0);
    const int ka = max(0, -y0), kb = min(n, (int)p.fineY - y0);
    const int la = max(0, -z0), lb = min(n, (int)p.fineZ - z0);
    const ulong plane = (ulong)p.fineX * p.fineY;

    float mn = INFINITY, mx = -INFINITY, scale = 1.0f;
#if VS_HYBON_SCALED
    float amax = 0.0f;
    for (int l = la; l < lb; ++l) {
        const ulong base = (ulong)((uint)(z0 + l) % p.ringSlots) * plane;
        for (int k = ka; k < kb; ++k) {
            const ulong row = base + (ulong)(y0 + k) * p.fineX + x0;
            for (int j = ja; j < jb; ++j) {
                const float m = muRing[row + j];
                if (vs_hybon_invalid(m)) continue;
                amax = fmax(amax, fabs(m));
                if (p.hasSigma) amax = fmax(amax, sigmaRing[row + j]);
            }
        }
    }
    scale = amax > 0.0f ? amax : 1.0f;
#endif
    const vs_acc inv = (vs_acc)1 / (vs_acc)scale;
    vs_acc sw = 0, swm = 0;
    for (int l = la; l < lb; ++l) {
        const ulong base = (ulong)((uint)(z0 + l) % p.ringSlots) * plane;
        const int wz = vs_hybon_taps[p.filter][l];
        for (int k = ka; k < kb; ++k) {
            const ulong row = base + (ulong)(y0 + k) * p.fineX + x0;
            const int wzy = wz * vs_hybon_taps[p.filter][k];
            for (int j = ja; j < jb; ++j) {
                const float m = muRing[row + j];
                if (vs_hybon_invalid(m)) continue;
                const vs_acc w = (vs_acc)(wzy * vs_hybon_taps[p.filter][j]);
                sw += w;
                swm += w * ((vs_acc)m * inv);
                mn = fmin(mn, m);
                mx = fmax(mx, m);
            }
        }
    }
    const ulong out = ((ulong)slice * p.coarseY + cy) * p.coarseX + cx;
    if (sw == 0) {
        outMu[out] = NAN;
        outSigma[out] = NAN;
        return;
    }
    vs_acc mu = swm / sw;  // in units of scale
    mu = clamp(mu, (vs_acc)mn * inv, (vs_acc)mx * inv);
    vs_acc s2 = 0;
    for (int l = la; l < lb; ++l) {
        const ulong base = (ulong)((uint)(z0 + l) % p.ringSlots) * plane;
        const int wz = vs_hybon_taps[p.filter][l];
        for (int k = ka; k < kb; ++k) {
            const ulong row = base + (ulong)(y0 + k) * p.fineX + x0;
            const int wzy = wz * vs_hybon_taps[p.filter][k];
            for (int j = ja; j < jb; ++j) {
                const float m = muRing[row + j];
                if (vs_hybon_invalid(m)) continue;
                const vs_acc w = (vs_acc)(wzy * vs_hybon_taps[p.filter][j]);
                const vs_acc d = (vs_acc)m * inv - mu;
                const vs_acc s = p.hasSigma ? (vs_acc)sigmaRing[row + j] * inv : (vs_acc)0;
                s2 += w * (s * s + d * d);
            }
        }
    }
    const vs_acc sigma = sqrt(s2 / sw);
    outMu[out] = mn == mx ? mn : clamp((float)(mu * (vs_acc)scale), mn, mx);
    outSigma[out] = fmin((float)(sigma * (vs_acc)scale), FLT_MAX);
}
