// vs_hybon_plane_stats: per brick z-plane of one HYBON level, the μ range, the histogram-code
// span (μ ± kσ above level 0) and, at level 0, the two-pass mean and σ of the owned voxels; the
// host merges planes into bricks (Chan's formula), so brick statistics never leave the device
// path. One work-item per (brick row, slice); rows are read eight floats at a time.
// vs_hybon_layout_check writes sizeof/offsetof of the shared structs back for the host's test.
#include "shared/hybon.h"

#if defined(cl_khr_fp64) && !defined(VS_HYBON_NO_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define VS_HYBON_STATS_FP64 1
typedef double vs_sacc;
typedef double8 vs_sacc8;
#define vs_convert_sacc8 convert_double8
#define vs_smask8(ok) convert_long8(ok)
#else
#define VS_HYBON_STATS_FP64 0
typedef float vs_sacc;
typedef float8 vs_sacc8;
#define vs_convert_sacc8 convert_float8
#define vs_smask8(ok) (ok)
#endif

// Background (NaN) is skipped by comparisons: every comparison with NaN is false.
typedef struct {
    float mn, mx;
    vs_sacc lo, hi;
    vs_sacc sum;
    uint valid;
} VsHybonStatsAcc;

// Row segment [x0, x1) of a row starting at `row`; `owned` adds its valid voxels to the moments.
inline void vs_hybon_stats_row(__global const float* restrict mu,
                               __global const float* restrict sigma, ulong row, uint x0, uint x1,
                               int owned, int hasSigma, vs_sacc k, VsHybonStatsAcc* a) {
    uint x = x0;
    if (!hasSigma) {
        float8 mn8 = (float8)INFINITY, mx8 = (float8)(-INFINITY);
        vs_sacc8 sum8 = (vs_sacc8)0;
        int8 cnt8 = (int8)0;
        for (; x + 8 <= x1; x += 8) {
            const float8 m = vload8(0, mu + row + x);
            const int8 ok = m == m;
            mn8 = select(mn8, fmin(mn8, m), ok);
            mx8 = select(mx8, fmax(mx8, m), ok);
            sum8 += vs_convert_sacc8(select((float8)0.0f, m, ok));  // NaN lanes add 0
            cnt8 -= ok;                                             // true is -1
        }
        float mn = fmin(fmin(fmin(mn8.s0, mn8.s1), fmin(mn8.s2, mn8.s3)),
                        fmin(fmin(mn8.s4, mn8.s5), fmin(mn8.s6, mn8.s7)));
        float mx = fmax(fmax(fmax(mx8.s0, mx8.s1), fmax(mx8.s2, mx8.s3)),
                        fmax(fmax(mx8.s4, mx8.s5), fmax(mx8.s6, mx8.s7)));
        vs_sacc sum = ((sum8.s0 + sum8.s1) + (sum8.s2 + sum8.s3)) +
                      ((sum8.s4 + sum8.s5) + (sum8.s6 + sum8.s7));
        uint cnt =
            (uint)(cnt8.s0 + cnt8.s1 + cnt8.s2 + cnt8.s3 + cnt8.s4 + cnt8.s5 + cnt8.s6 + cnt8.s7);
        for (; x < x1; ++x) {
            const float m = mu[row + x];
            const int ok = m == m;
            mn = ok ? fmin(mn, m) : mn;
            mx = ok ? fmax(mx, m) : mx;
            sum += ok ? (vs_sacc)m : (vs_sacc)0;
            cnt += ok ? 1u : 0u;
        }
        a->mn = fmin(a->mn, mn);
        a->mx = fmax(a->mx, mx);
        if (owned) {
            a->sum += sum;
            a->valid += cnt;
        }
        return;
    }
    // Coarse levels: the span in the accumulator type (μ − kσ may leave float's range).
    for (; x < x1; ++x) {
        const float m = mu[row + x];
        const int ok = m == m;
        const vs_sacc md = (vs_sacc)m, sd = k * (vs_sacc)sigma[row + x];
        a->mn = ok ? fmin(a->mn, m) : a->mn;
        a->mx = ok ? fmax(a->mx, m) : a->mx;
        a->lo = ok ? fmin(a->lo, md - sd) : a->lo;
        a->hi = ok ? fmax(a->hi, md + sd) : a->hi;
        a->valid += (owned && ok) ? 1u : 0u;
    }
}

// Σ(μ − mean)² over the valid voxels of row segment [x0, x1) (level 0's second pass).
inline vs_sacc vs_hybon_stats_m2(__global const float* restrict mu, ulong row, uint x0, uint x1,
                                 vs_sacc mean) {
    uint x = x0;
    vs_sacc8 m28 = (vs_sacc8)0;
    for (; x + 8 <= x1; x += 8) {
        const float8 m = vload8(0, mu + row + x);
        const vs_sacc8 d = vs_convert_sacc8(m) - (vs_sacc8)mean;
        m28 += select((vs_sacc8)0, d * d, vs_smask8(m == m));
    }
    vs_sacc m2 = ((m28.s0 + m28.s1) + (m28.s2 + m28.s3)) + ((m28.s4 + m28.s5) + (m28.s6 + m28.s7));
    for (; x < x1; ++x) {
        const float m = mu[row + x];
        const vs_sacc d = (vs_sacc)m - mean;
        m2 += m == m ? d * d : (vs_sacc)0;
    }
    return m2;
}

// Rounds outwards to float (lo down, hi up), so codes made from the float span stay conservative.
inline float vs_hybon_down(vs_sacc v) {
#if VS_HYBON_STATS_FP64
    return convert_float_rtn(v);
#else
    return v;
#endif
}
inline float vs_hybon_up(vs_sacc v) {
#if VS_HYBON_STATS_FP64
    return convert_float_rtp(v);
#else
    return v;
#endif
}

// Work-item (by, s): every brick of brick row `by` in slice `s`, VS_HYBON_STATS_BLOCK bricks at
// a time, walking each row of the block from left to right: whole rows stream through the cache
// (one work-item per brick read 33 short rows 2 KiB apart and was twice as slow, latency-bound).
#define VS_HYBON_STATS_BLOCK 16
__kernel void vs_hybon_plane_stats(__global const float* restrict mu,
                                   __global const float* restrict sigma, const VsHybonStatsParams p,
                                   __global VsHybonPlaneStats* restrict out) {
    const uint by = (uint)get_global_id(0), s = (uint)get_global_id(1);
    if (by >= p.gridY || s >= p.slices) return;
    const uint B = p.brick;
    const uint y0 = by * B;
    const uint oy1 = min(p.dimY, y0 + B), y1 = min(p.dimY, y0 + B + 1);  // owned, stored
    const ulong base = (ulong)(p.firstSlice + s) * p.dimX * p.dimY;
    const int hasSigma = (int)p.hasSigma;
    const vs_sacc k = (vs_sacc)p.codeSigmas;
    for (uint bx0 = 0; bx0 < p.gridX; bx0 += VS_HYBON_STATS_BLOCK) {
        const uint nb = min((uint)VS_HYBON_STATS_BLOCK, p.gridX - bx0);
        VsHybonStatsAcc a[VS_HYBON_STATS_BLOCK];
        for (uint j = 0; j < nb; ++j) {
            a[j].mn = INFINITY;
            a[j].mx = -INFINITY;
            a[j].lo = (vs_sacc)INFINITY;
            a[j].hi = (vs_sacc)(-INFINITY);
            a[j].sum = 0;
            a[j].valid = 0;
        }
        for (uint y = y0; y < y1; ++y) {
            const ulong row = base + (ulong)y * p.dimX;
            const int ownedRow = y < oy1;
            for (uint j = 0; j < nb; ++j) {
                const uint x0 = (bx0 + j) * B;
                const uint ox1 = min(p.dimX, x0 + B), x1 = min(p.dimX, x0 + B + 1);
                vs_hybon_stats_row(mu, sigma, row, x0, ox1, ownedRow, hasSigma, k, &a[j]);
                if (x1 > ox1) vs_hybon_stats_row(mu, sigma, row, ox1, x1, 0, hasSigma, k, &a[j]);
            }
        }
        vs_sacc mean[VS_HYBON_STATS_BLOCK], m2[VS_HYBON_STATS_BLOCK];
        if (!hasSigma) {
            // Two passes: the mean, then Σ(μ − mean)² about it (no E[x²] − E[x]²); the rows of
            // the second pass are still in cache.
            for (uint j = 0; j < nb; ++j) {
                mean[j] = a[j].valid > 0 ? a[j].sum / (vs_sacc)a[j].valid : (vs_sacc)0;
                m2[j] = 0;
            }
            for (uint y = y0; y < oy1; ++y)
                for (uint j = 0; j < nb; ++j) {
                    const uint x0 = (bx0 + j) * B;
                    if (a[j].valid > 0)
                        m2[j] += vs_hybon_stats_m2(mu, base + (ulong)y * p.dimX, x0,
                                                   min(p.dimX, x0 + B), mean[j]);
                }
        }
        for (uint j = 0; j < nb; ++j) {
            VsHybonPlaneStats r;
            r.mn = a[j].mn;
            r.mx = a[j].mx;
            r.valid = a[j].valid;
            r.reserved = 0;
            r.mean = 0.0f;
            r.sigma = 0.0f;
            if (hasSigma) {
                r.lo = vs_hybon_down(a[j].lo);
                r.hi = vs_hybon_up(a[j].hi);
            } else {
                r.lo = a[j].mn;
                r.hi = a[j].mx;
                if (a[j].valid > 0) {
                    // A constant plane keeps its exact value (the mean of equal floats can round
                    // off it).
                    const int flat = a[j].mn == a[j].mx;
                    r.mean = flat ? a[j].mn : clamp((float)mean[j], a[j].mn, a[j].mx);
                    r.sigma = flat ? 0.0f : (float)sqrt(m2[j] / (vs_sacc)a[j].valid);
                }
            }
            out[((ulong)s * p.gridY + by) * p.gridX + bx0 + j] = r;
        }
    }
}

#ifdef __clang__
#define VS_HYBON_OFFSETOF(T, m) ((uint) __builtin_offsetof(T, m))
#else
#define VS_HYBON_OFFSETOF(T, m) ((uint)(size_t) & (((T*)0)->m))
#endif

// out: [sizeof(down params), its offsets..., sizeof(stats params), offsets..., sizeof(plane
// stats), offsets..., sizeof(normal params), offsets...] in the order of the field lists in
// shared/hybon.h.
__kernel void vs_hybon_layout_check(__global uint* out) {
    if (get_global_id(0) != 0) return;
    uint i = 0;
#define VS_HYBON_WRITE_OFFSET(T, m) out[i++] = VS_HYBON_OFFSETOF(T, m);
    out[i++] = (uint)sizeof(VsHybonDownParams);
    VS_HYBON_DOWN_PARAMS_FIELDS(VS_HYBON_WRITE_OFFSET)
    out[i++] = (uint)sizeof(VsHybonStatsParams);
    VS_HYBON_STATS_PARAMS_FIELDS(VS_HYBON_WRITE_OFFSET)
    out[i++] = (uint)sizeof(VsHybonPlaneStats);
    VS_HYBON_PLANE_STATS_FIELDS(VS_HYBON_WRITE_OFFSET)
    out[i++] = (uint)sizeof(VsHybonNormalParams);
    VS_HYBON_NORMAL_PARAMS_FIELDS(VS_HYBON_WRITE_OFFSET)
#undef VS_HYBON_WRITE_OFFSET
}
