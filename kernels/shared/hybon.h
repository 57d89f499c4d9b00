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

/* Parameters of one vs_hybon_downsample launch: `slices` coarse z-slices from coarseZ0 on, over
 * a global range of (coarseX, coarseY) work-items (rounded up to the work-group size). The fine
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

#ifdef __cplusplus
#include <cstddef>
static_assert(sizeof(VsHybonDownParams) == VS_HYBON_DOWN_PARAMS_SIZE, "VsHybonDownParams size");
static_assert(offsetof(VsHybonDownParams, fineZ0) == 20, "VsHybonDownParams::fineZ0");
static_assert(offsetof(VsHybonDownParams, filter) == 32, "VsHybonDownParams::filter");
static_assert(offsetof(VsHybonDownParams, slices) == 36, "VsHybonDownParams::slices");
#endif

#endif /* VS_SHARED_HYBON_H */
