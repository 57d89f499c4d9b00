// launch(): the one way kernels are enqueued — named kernel, 1D/2D/3D range, optional local
// size, checked arguments, and a profiling event per launch folded into the context's profiler.
#pragma once

#include <CL/cl.h>

#include <cstddef>
#include <mutex>
#include <string_view>
#include <type_traits>

#include "volstream/cl/buffer.h"
#include "volstream/cl/context.h"
#include "volstream/cl/program_cache.h"
#include "volstream/core/status.h"

namespace vs {

/// A 1D, 2D or 3D size in work-items. A default-constructed NDRange (0 dimensions) as a local
/// size means "let the driver choose".
struct NDRange {
    cl_uint dims = 0;
    size_t size[3] = {1, 1, 1};

    NDRange() = default;
    explicit NDRange(size_t x) : dims(1), size{x, 1, 1} {}
    NDRange(size_t x, size_t y) : dims(2), size{x, y, 1} {}
    NDRange(size_t x, size_t y, size_t z) : dims(3), size{x, y, z} {}
    size_t total() const { return size[0] * size[1] * size[2]; }
};

/// A `__local` kernel argument of `bytes`.
struct LocalMemory {
    size_t bytes = 0;
};

/// Names a kernel for launch(): kernel `kernel` of program file `program` built with `options`.
struct KernelName {
    std::string_view program;
    std::string_view kernel;
    std::string_view options = {};
};

/// clSetKernelArg, checked: "clSetKernelArg(vs_brick_stats, arg 3): CL_INVALID_ARG_SIZE".
Status setKernelArg(ClKernel& kernel, cl_uint index, size_t size, const void* value);

/// Enqueues `kernel` over `global` with `local` (or the driver's choice) and records its
/// profiling event. Checks that dims agree and that global is a multiple of local (OpenCL 1.2
/// needs uniform work-groups) before the driver does, naming the kernel.
Status enqueueKernel(ClContext& ctx, ClKernel& kernel, const NDRange& global, const NDRange& local);

namespace detail {
inline Status setArg(ClKernel& k, cl_uint i, const ClBuffer& b) {
    cl_mem m = b.mem();
    return setKernelArg(k, i, sizeof(cl_mem), &m);
}
inline Status setArg(ClKernel& k, cl_uint i, cl_mem m) {
    return setKernelArg(k, i, sizeof(cl_mem), &m);
}
inline Status setArg(ClKernel& k, cl_uint i, const LocalMemory& l) {
    return setKernelArg(k, i, l.bytes, nullptr);
}
template <typename T>
Status setArg(ClKernel& k, cl_uint i, const T& v) {
    static_assert(std::is_trivially_copyable_v<T> && !std::is_pointer_v<T>,
                  "kernel arguments are buffers, LocalMemory or plain values");
    return setKernelArg(k, i, sizeof(T), &v);
}
}  // namespace detail

/// Sets `args` in order and enqueues `kernel`. The kernel's argument lock is held throughout,
/// so concurrent launches of one kernel object never see each other's arguments.
template <typename... Args>
Status launch(ClContext& ctx, ClKernel& kernel, const NDRange& global, const NDRange& local,
              const Args&... args) {
    std::lock_guard<std::mutex> lock(kernel.argMutex());
    if constexpr (sizeof...(Args) > 0) {
        cl_uint index = 0;
        Status status;
        // Stops at the first failing argument: the fold's && short-circuits.
        (void)((status = detail::setArg(kernel, index++, args), status.ok()) && ...);
        VS_RETURN_IF_ERROR(status);
    }
    return enqueueKernel(ctx, kernel, global, local);
}

/// launch() of a kernel named by program file and kernel name (built and cached on first use).
template <typename... Args>
Status launch(ClContext& ctx, const KernelName& name, const NDRange& global, const NDRange& local,
              const Args&... args) {
    VS_ASSIGN_OR_RETURN(ClKernel * kernel,
                        ctx.programs().kernel(name.program, name.kernel, name.options));
    return launch(ctx, *kernel, global, local, args...);
}

}  // namespace vs
