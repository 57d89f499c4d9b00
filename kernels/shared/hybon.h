/* HYBON downsampling: the launch parameters shared by the host (C++) and OpenCL C, and the filter
 * taps of DESIGN §3 as integers (exact; renormalised by the sum of the taps that are used). C99. */
#ifndef VS_SHARED_HYBON_H
#define VS_SHARED_HYBON_H

#include "types.h"

/* Filters (the store header's byte). Coarse voxel i sits between fine samples 2i and 2i+1; tap j
 * (0 <= j < count) reads fine sample 2i - count/2 + 1 + j. Box [1,1]/2 at -0.5, +0.5; tent
 * [1,3,3,1]/8 at -1.5..+1.5; cubic B-spline at half scale sampled at +-0.5..+-3.5 fine samples:
 * B(0.25) : B(0.75) : B(1.25) : B(1.75) = 235 : 121 : 27 : 1 (x 1/384 per side, exactly). */
#define VS_HYBON_FILTER_BOX 0
#define VS_HYBON_FILTER_TENT 1
#define VS_HYBON_FILTER_CUBIC 2
#define VS_HYBON_MAX_TAPS 8

/* Coarse rows per vs_hybon_downsample work-item: the cubic filter's work-items share each fine
 * row's x-partial between the four coarse rows whose y taps read it (14 fine rows of 8 taps for 4
 * coarse rows instead of 4 x 64 taps); box and tent gain little from it (0% and 12% fewer taps)
 * and keep one row. The host rounds the global y range to coarseY / rows. */
#define VS_HYBON_ROWS_PER_ITEM(filter) ((filter) == VS_HYBON_FILTER_CUBIC ? 4 : 1)

/* Parameters of one vs_hybon_downsample launch: `slices` coarse z-slices from coarseZ0 on, over
 * a global range of (ceil(coarseX / 8), ceil(coarseY / VS_HYBON_ROWS_PER_ITEM)) work-items (each
 * rounded up to the work-group size): 8 coarse columns by that many rows per work-item. The fine
 * buffers hold consecutive fine z-slices from fineZ0 on (every slice the coarse slices' taps reach
 * inside the grid); coarse slice coarseZ0 + s is written at slice s of the outputs. */
typedef struct VsHybonDownParams {
    vs_u32 fineX, fineY, fineZ;
    vs_u32 coarseX, coarseY;
    vs_u32 fineZ0;
    vs_u32 coarseZ0;
    vs_u32 hasSigma; /* 0 at level 0: sigma is 0 and the sigma buffer is not read */
    vs_u32 filter;
    vs_u32 slices;
    vs_u32 reserved1, reserved2;
} VsHybonDownParams;

#define VS_HYBON_DOWN_PARAMS_SIZE 48
#define VS_HYBON_DOWN_PARAMS_FIELDS(X) \
    X(VsHybonDownParams, fineX)        \
    X(VsHybonDownParams, fineY)        \
    X(VsHybonDownParams, fineZ)        \
    X(VsHybonDownParams, coarseX)      \
    X(VsHybonDownParams, coarseY)      \
    X(VsHybonDownParams, fineZ0)       \
    X(VsHybonDownParams, coarseZ0)     \
    X(VsHybonDownParams, hasSigma)     \
    X(VsHybonDownParams, filter)       \
    X(VsHybonDownParams, slices)

/* Parameters of one vs_hybon_plane_stats launch over a global range (gridY, slices): one
 * work-item per (brick row, z-slice) of a level's host window (x fastest; the launch's slice 0 is
 * window slice firstSlice). Output: gridX * gridY plane records per slice, x fastest. */
typedef struct VsHybonStatsParams {
    vs_u32 dimX, dimY; /* the level's extent in x and y */
    vs_u32 gridX, gridY;
    vs_u32 brick;      /* B */
    vs_u32 firstSlice; /* window slice of global z = 0 */
    vs_u32 slices;
    vs_u32 hasSigma;   /* 0 at level 0 (span = [min, max], moments computed) */
    vs_f32 codeSigmas; /* k of the coarse span mu +- k sigma */
    vs_u32 reserved1, reserved2, reserved3;
} VsHybonStatsParams;

/* What one brick's z-plane yields (stored box in x and y, overlap included, for mn/mx/lo/hi; the
 * owned part, without the overlap, for valid/mean/sigma). No valid voxel: mn = lo = +INF,
 * mx = hi = -INF, valid = 0. lo/hi are rounded outwards to float, so a histogram code made from
 * them never misses a bin the exact span meets. mean and sigma (population, two-pass) of the owned
 * valid voxels are only computed at level 0; sigma, not M2, keeps values near 3e38 finite. */
typedef struct VsHybonPlaneStats {
    vs_f32 mn, mx; /* of mu */
    vs_f32 lo, hi; /* level 0: mn, mx; coarse: min(mu - k sigma), max(mu + k sigma) */
    vs_f32 mean, sigma;
    vs_u32 valid;
    vs_u32 reserved;
} VsHybonPlaneStats;

#define VS_HYBON_STATS_PARAMS_SIZE 48
#define VS_HYBON_PLANE_STATS_SIZE 32
#define VS_HYBON_STATS_PARAMS_FIELDS(X) \
    X(VsHybonStatsParams, dimX)         \
    X(VsHybonStatsParams, dimY)         \
    X(VsHybonStatsParams, gridX)        \
    X(VsHybonStatsParams, gridY)        \
    X(VsHybonStatsParams, brick)        \
    X(VsHybonStatsParams, firstSlice)   \
    X(VsHybonStatsParams, slices)       \
    X(VsHybonStatsParams, hasSigma)     \
    X(VsHybonStatsParams, codeSigmas)
#define VS_HYBON_PLANE_STATS_FIELDS(X) \
    X(VsHybonPlaneStats, mn)           \
    X(VsHybonPlaneStats, mx)           \
    X(VsHybonPlaneStats, lo)           \
    X(VsHybonPlaneStats, hi)           \
    X(VsHybonPlaneStats, mean)         \
    X(VsHybonPlaneStats, sigma)        \
    X(VsHybonPlaneStats, valid)

/* Quantized normals (u16 per voxel): n = grad(mu) / |grad(mu)| (towards increasing mu), polar
 * angle theta = acos(n.z) in [0, pi] as round(theta / pi * 254) in the high byte, azimuth
 * phi = atan2(n.y, n.x) in [-pi, pi] as round((phi + pi) / (2 pi) * 256) mod 256 in the low byte.
 * 0xFFFF: no normal (background voxel or zero gradient). */
#define VS_HYBON_NO_NORMAL 0xFFFFu
#define VS_HYBON_THETA_STEPS 254
#define VS_HYBON_PHI_STEPS 256

/* Parameters of one vs_hybon_normals launch over (dimX, dimY, slices): normals of level slices
 * z0 .. z0 + slices - 1, from a window holding level slices winZ0 .. winZ0 + winCount - 1 (which
 * must include each slice's z neighbours inside the level). invSpacing: 1 / voxel spacing per axis,
 * so that anisotropic grids get geometric normals. */
typedef struct VsHybonNormalParams {
    vs_u32 dimX, dimY, dimZ;
    vs_u32 winZ0, winCount;
    vs_u32 z0, slices;
    vs_f32 invSpacingX, invSpacingY, invSpacingZ;
    vs_u32 reserved1, reserved2;
} VsHybonNormalParams;

#define VS_HYBON_NORMAL_PARAMS_SIZE 48
#define VS_HYBON_NORMAL_PARAMS_FIELDS(X) \
    X(VsHybonNormalParams, dimX)         \
    X(VsHybonNormalParams, dimY)         \
    X(VsHybonNormalParams, dimZ)         \
    X(VsHybonNormalParams, winZ0)        \
    X(VsHybonNormalParams, winCount)     \
    X(VsHybonNormalParams, z0)           \
    X(VsHybonNormalParams, slices)       \
    X(VsHybonNormalParams, invSpacingX)  \
    X(VsHybonNormalParams, invSpacingY)  \
    X(VsHybonNormalParams, invSpacingZ)

#ifdef __cplusplus
#include <cstddef>
static_assert(sizeof(VsHybonDownParams) == VS_HYBON_DOWN_PARAMS_SIZE, "VsHybonDownParams size");
static_assert(offsetof(VsHybonDownParams, fineZ0) == 20, "VsHybonDownParams::fineZ0");
static_assert(offsetof(VsHybonDownParams, filter) == 32, "VsHybonDownParams::filter");
static_assert(offsetof(VsHybonDownParams, slices) == 36, "VsHybonDownParams::slices");
static_assert(sizeof(VsHybonStatsParams) == VS_HYBON_STATS_PARAMS_SIZE, "VsHybonStatsParams size");
static_assert(offsetof(VsHybonStatsParams, codeSigmas) == 32, "VsHybonStatsParams::codeSigmas");
static_assert(sizeof(VsHybonPlaneStats) == VS_HYBON_PLANE_STATS_SIZE, "VsHybonPlaneStats size");
static_assert(offsetof(VsHybonPlaneStats, mean) == 16, "VsHybonPlaneStats::mean");
static_assert(offsetof(VsHybonPlaneStats, valid) == 24, "VsHybonPlaneStats::valid");
static_assert(sizeof(VsHybonNormalParams) == VS_HYBON_NORMAL_PARAMS_SIZE, "VsHybonNormalParams");
static_assert(offsetof(VsHybonNormalParams, invSpacingX) == 28, "VsHybonNormalParams::invSpacingX");
#endif

#endif /* VS_SHARED_HYBON_H */
