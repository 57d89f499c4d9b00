/* The fixed-width type shim every kernels/shared header uses: OpenCL C has uint/int/float built in,
 * the host takes them from stdint. C99; no bool, size_t, pointers or float3 in shared structs. */
#ifndef VS_SHARED_TYPES_H
#define VS_SHARED_TYPES_H

#ifdef __OPENCL_VERSION__
typedef uint vs_u32;
typedef int vs_i32;
typedef float vs_f32;
#else
#include <stdint.h>
typedef uint32_t vs_u32;
typedef int32_t vs_i32;
typedef float vs_f32;
#endif

#endif /* VS_SHARED_TYPES_H */
