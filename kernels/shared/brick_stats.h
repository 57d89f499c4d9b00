/* Brick statistics structs shared by the host (C++) and OpenCL C: launch parameters and the
 * per-brick record of vs_brick_stats. C99; fixed-width 4-byte fields only, so both sides agree on
 * the layout (checked by static_assert here and by kernels/layout_check.cl at run time). */
#ifndef VS_SHARED_BRICK_STATS_H
#define VS_SHARED_BRICK_STATS_H

#include "types.h"

/* Parameters of one vs_brick_stats launch, which covers one z-slab of whole brick layers. The
 * slab buffer holds dimX * dimY * slabZ floats, x fastest. */
typedef struct VsBrickStatsParams {
    vs_u32 dimX;       /* volume extent in x */
    vs_u32 dimY;       /* volume extent in y */
    vs_u32 slabZ;      /* voxel layers in this slab (the last slab may end inside a brick) */
    vs_u32 brickSize;  /* B: a power of two, 8..128 */
    vs_u32 bricksX;    /* ceil(dimX / B) */
    vs_u32 bricksY;    /* ceil(dimY / B) */
    vs_u32 bins;       /* histogram bins per brick */
    vs_u32 rowThreads; /* work-items side by side along x: a power of two <= min(B, local size);
                          GPUs want min(B, L) (coalesced loads), CPUs 1 (each item walks rows) */
    vs_f32 lo;         /* histogram range [lo, hi], both ends included */
    vs_f32 hi;
    vs_f32 scale; /* bins / (hi - lo): only a first guess of the bin, see the kernel */
    vs_u32 reserved1;
} VsBrickStatsParams;

/* What one brick yields besides its histogram (histograms live in a flat uint buffer at
 * brick * bins). With no finite sample, min = +INF and max = -INF. */
typedef struct VsBrickStatsRecord {
    vs_f32 min; /* over finite samples */
    vs_f32 max;
    vs_u32 nonFinite; /* NaN and +-Inf samples */
    vs_u32 outside;   /* finite samples outside [lo, hi]: in no bin */
} VsBrickStatsRecord;

/* Field lists for the layout checks on both sides: X(struct, field). */
#define VS_BRICK_STATS_PARAMS_FIELDS(X) \
    X(VsBrickStatsParams, dimX)         \
    X(VsBrickStatsParams, dimY)         \
    X(VsBrickStatsParams, slabZ)        \
    X(VsBrickStatsParams, brickSize)    \
    X(VsBrickStatsParams, bricksX)      \
    X(VsBrickStatsParams, bricksY)      \
    X(VsBrickStatsParams, bins)         \
    X(VsBrickStatsParams, rowThreads)   \
    X(VsBrickStatsParams, lo)           \
    X(VsBrickStatsParams, hi)           \
    X(VsBrickStatsParams, scale)        \
    X(VsBrickStatsParams, reserved1)
#define VS_BRICK_STATS_RECORD_FIELDS(X) \
    X(VsBrickStatsRecord, min)          \
    X(VsBrickStatsRecord, max)          \
    X(VsBrickStatsRecord, nonFinite)    \
    X(VsBrickStatsRecord, outside)

#define VS_BRICK_STATS_PARAMS_SIZE 48
#define VS_BRICK_STATS_RECORD_SIZE 16

#ifdef __cplusplus
#include <cstddef>
static_assert(sizeof(VsBrickStatsParams) == VS_BRICK_STATS_PARAMS_SIZE, "VsBrickStatsParams size");
static_assert(offsetof(VsBrickStatsParams, bins) == 24, "VsBrickStatsParams::bins offset");
static_assert(offsetof(VsBrickStatsParams, lo) == 32, "VsBrickStatsParams::lo offset");
static_assert(offsetof(VsBrickStatsParams, scale) == 40, "VsBrickStatsParams::scale offset");
static_assert(sizeof(VsBrickStatsRecord) == VS_BRICK_STATS_RECORD_SIZE, "VsBrickStatsRecord size");
static_assert(offsetof(VsBrickStatsRecord, nonFinite) == 8, "VsBrickStatsRecord::nonFinite");
static_assert(offsetof(VsBrickStatsRecord, outside) == 12, "VsBrickStatsRecord::outside");
#endif

#endif /* VS_SHARED_BRICK_STATS_H */
