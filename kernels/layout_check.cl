// Layout checks of the host-shared structs (NanoVDB's validate_strides): the device writes sizeof
// and offsetof of every field, and echoes a by-value struct argument, for the host to compare.
#include "shared/brick_stats.h"

#ifdef __clang__
#define VS_OFFSETOF(T, m) ((uint) __builtin_offsetof(T, m))
#else
#define VS_OFFSETOF(T, m) ((uint)(size_t) & (((T*)0)->m))
#endif

// out: [sizeof(params), offsets of its fields..., sizeof(record), offsets of its fields...]
__kernel void vs_layout_check(__global uint* out) {
    if (get_global_id(0) != 0) return;
    uint i = 0;
#define VS_WRITE_OFFSET(T, m) out[i++] = VS_OFFSETOF(T, m);
    out[i++] = (uint)sizeof(VsBrickStatsParams);
    VS_BRICK_STATS_PARAMS_FIELDS(VS_WRITE_OFFSET)
    out[i++] = (uint)sizeof(VsBrickStatsRecord);
    VS_BRICK_STATS_RECORD_FIELDS(VS_WRITE_OFFSET)
#undef VS_WRITE_OFFSET
}

// Copies a by-value struct argument back, so the host sees how the driver passed it.
__kernel void vs_layout_echo_brick_stats_params(const VsBrickStatsParams p,
                                                __global VsBrickStatsParams* out) {
    if (get_global_id(0) == 0) *out = p;
}
