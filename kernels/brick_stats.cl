// vs_brick_stats: per brick of one z-slab, min/max of the finite samples, the count of NaN/Inf
// samples and of finite samples outside [lo, hi], and a histogram over [lo, hi].
// One work-group per brick: a local-memory histogram with atomic_inc, a tree reduction for the
// rest. Launch: global = bricksInSlab * L, local = L (a power of two).
#include "shared/brick_stats.h"

// NaN or +-Inf: the exponent bits are all ones. A bit test, not isfinite(), so that fast-math
// build options (which let the compiler assume finite values) cannot remove it.
inline int vs_brick_stats_nonfinite(float v) { return (as_uint(v) & 0x7f800000u) == 0x7f800000u; }

// The bin of v in [lo, hi]: a first guess from the scale, then corrected against the host's
// edges (edges[k] = the smallest float of bin k), so that the result is exactly the reference's
// floor((v - lo) / (hi - lo) * bins) whatever the rounding of the guess. The guess is within one
// bin for ordinary ranges; the loops only walk further for degenerate ones.
inline uint vs_brick_stats_bin(float v, float lo, float scale, int bins,
                               __constant const float* edges) {
    int b = clamp(convert_int_sat_rtz((v - lo) * scale), 0, bins - 1);
    while (b > 0 && v < edges[b]) --b;
    while (b + 1 < bins && v >= edges[b + 1]) ++b;
    return (uint)b;
}

__kernel void vs_brick_stats(__global const float* restrict slab, const VsBrickStatsParams p,
                             __constant const float* edges,
                             __global VsBrickStatsRecord* restrict records,
                             __global uint* restrict hist, __local uint* lhist, __local float* lmin,
                             __local float* lmax, __local uint* lcount) {
    const uint lid = get_local_id(0);
    const uint L = get_local_size(0);
    const uint brick = get_group_id(0);
    const uint B = p.brickSize;
    const int bins = (int)p.bins;

    const uint bx = brick % p.bricksX;
    const uint rest = brick / p.bricksX;
    const uint by = rest % p.bricksY;
    const uint bz = rest / p.bricksY;
    const uint x0 = bx * B, y0 = by * B, z0 = bz * B;
    const uint bw = min(B, p.dimX - x0);
    const uint bh = min(B, p.dimY - y0);
    const uint bd = min(B, p.slabZ - z0);

    for (uint i = lid; i < (uint)bins; i += L) lhist[i] = 0;
    barrier(CLK_LOCAL_MEM_FENCE);

    // Work-items cover rows of the brick: tpr of them side by side along x (adjacent items read
    // adjacent floats), stepping over rows together. Powers of two, so tpr divides L.
    const uint tpr = min(p.rowThreads, min(L, B));
    const uint xoff = lid & (tpr - 1);
    const uint rowStep = L / tpr;
    const uint rows = bh * bd;

    float mn = INFINITY, mx = -INFINITY;
    uint nonFinite = 0, outside = 0;
    for (uint r = lid / tpr; r < rows; r += rowStep) {
        const uint y = r % bh, z = r / bh;
        __global const float* row =
            slab + ((ulong)(z0 + z) * p.dimY + (ulong)(y0 + y)) * p.dimX + x0;
        for (uint x = xoff; x < bw; x += tpr) {
            const float v = row[x];
            if (vs_brick_stats_nonfinite(v)) {
                ++nonFinite;
                continue;
            }
            mn = v < mn ? v : mn;
            mx = v > mx ? v : mx;
            if (v >= p.lo && v <= p.hi) {
                atomic_inc(&lhist[vs_brick_stats_bin(v, p.lo, p.scale, bins, edges)]);
            } else {
                ++outside;
            }
        }
    }

    lmin[lid] = mn;
    lmax[lid] = mx;
    lcount[lid] = nonFinite;
    lcount[L + lid] = outside;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint s = L / 2; s > 0; s >>= 1) {
        if (lid < s) {
            lmin[lid] = min(lmin[lid], lmin[lid + s]);
            lmax[lid] = max(lmax[lid], lmax[lid + s]);
            lcount[lid] += lcount[lid + s];
            lcount[L + lid] += lcount[L + lid + s];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }

    if (lid == 0) {
        VsBrickStatsRecord rec;
        rec.min = lmin[0];
        rec.max = lmax[0];
        rec.nonFinite = lcount[0];
        rec.outside = lcount[L];
        records[brick] = rec;
    }
    __global uint* out = hist + (ulong)brick * (ulong)bins;
    for (uint i = lid; i < (uint)bins; i += L) out[i] = lhist[i];
}
