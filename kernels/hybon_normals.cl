// vs_hybon_normals: quantized normals of one HYBON level (shared/hybon.h's encoding), computed
// only for stores built with --normals: the central-difference gradient of μ (one-sided where a
// neighbour is outside the level or background), divided by the voxel spacing, normalised and
// stored as 8-bit polar angle and 8-bit azimuth. One work-item per voxel.
#include "shared/hybon.h"

inline int vs_hybon_n_valid(float v) { return (as_uint(v) & 0x7f800000u) != 0x7f800000u; }

// d/d(axis) at a voxel from its neighbours a (at -1) and b (at +1) and the centre c.
inline float vs_hybon_n_diff(float a, int okA, float b, int okB, float c) {
    if (okA && okB) return 0.5f * (b - a);
    if (okB) return b - c;
    if (okA) return c - a;
    return 0.0f;
}

__kernel void vs_hybon_normals(__global const float* restrict mu, const VsHybonNormalParams p,
                               __global ushort* restrict out) {
    const uint x = (uint)get_global_id(0), y = (uint)get_global_id(1);
    const uint s = (uint)get_global_id(2);
    if (x >= p.dimX || y >= p.dimY || s >= p.slices) return;
    const uint z = p.z0 + s;
    const ulong plane = (ulong)p.dimX * p.dimY;
    const ulong c = (ulong)(z - p.winZ0) * plane + (ulong)y * p.dimX + x;
    const float m = mu[c];
    const ulong o = (ulong)s * plane + (ulong)y * p.dimX + x;
    if (!vs_hybon_n_valid(m)) {
        out[o] = (ushort)VS_HYBON_NO_NORMAL;
        return;
    }
    const int hasXm = x > 0, hasXp = x + 1 < p.dimX;
    const int hasYm = y > 0, hasYp = y + 1 < p.dimY;
    const int hasZm = z > 0 && z > p.winZ0, hasZp = z + 1 < p.dimZ && z + 1 < p.winZ0 + p.winCount;
    const float xm = hasXm ? mu[c - 1] : 0.0f, xp = hasXp ? mu[c + 1] : 0.0f;
    const float ym = hasYm ? mu[c - p.dimX] : 0.0f, yp = hasYp ? mu[c + p.dimX] : 0.0f;
    const float zm = hasZm ? mu[c - plane] : 0.0f, zp = hasZp ? mu[c + plane] : 0.0f;
    float3 g;
    g.x = vs_hybon_n_diff(xm, hasXm && vs_hybon_n_valid(xm), xp, hasXp && vs_hybon_n_valid(xp), m);
    g.y = vs_hybon_n_diff(ym, hasYm && vs_hybon_n_valid(ym), yp, hasYp && vs_hybon_n_valid(yp), m);
    g.z = vs_hybon_n_diff(zm, hasZm && vs_hybon_n_valid(zm), zp, hasZp && vs_hybon_n_valid(zp), m);
    g *= (float3)(p.invSpacingX, p.invSpacingY, p.invSpacingZ);
    // Scale by the largest component first: differences near 3e38 would overflow the length.
    const float big = fmax(fabs(g.x), fmax(fabs(g.y), fabs(g.z)));
    if (!(big > 0.0f) || !isfinite(big)) {
        out[o] = (ushort)VS_HYBON_NO_NORMAL;
        return;
    }
    const float3 n = normalize(g / big);
    const float theta = acos(clamp(n.z, -1.0f, 1.0f));
    const float phi = atan2(n.y, n.x);
    const uint tq = (uint)rint(theta * (VS_HYBON_THETA_STEPS / M_PI_F));
    const uint pq = ((uint)rint((phi + M_PI_F) * (VS_HYBON_PHI_STEPS / (2.0f * M_PI_F)))) & 255u;
    out[o] = (ushort)((min(tq, (uint)VS_HYBON_THETA_STEPS) << 8) | pq);
}
