// launch() internals: checked argument setting and the profiled enqueue.
#include "volstream/cl/launch.h"

#include <string>

#include "volstream/cl/error.h"

namespace vs {
namespace {
std::string rangeText(const NDRange& r) {
    std::string s;
    for (cl_uint i = 0; i < r.dims; ++i) {
        if (i) s += 'x';
        s += std::to_string(r.size[i]);
    }
    return s;
}
}  // namespace

Status setKernelArg(ClKernel& kernel, cl_uint index, size_t size, const void* value) {
    cl_int err = clSetKernelArg(kernel.get(), index, size, value);
    if (err == CL_SUCCESS) return Status();
    return clError("clSetKernelArg", err, kernel.name() + ", arg " + std::to_string(index));
}

Status enqueueKernel(ClContext& ctx, ClKernel& kernel, const NDRange& global,
                     const NDRange& local) {
    if (global.dims < 1 || global.dims > 3)
        return invalidArgument("launch of " + kernel.name() + ": global range needs 1 to 3 dims");
    if (local.dims != 0 && local.dims != global.dims)
        return invalidArgument("launch of " + kernel.name() + ": local range has " +
                               std::to_string(local.dims) + " dims, global " +
                               std::to_string(global.dims));
    for (cl_uint i = 0; i < global.dims; ++i) {
        if (global.size[i] == 0)
            return invalidArgument("launch of " + kernel.name() + ": empty global range");
    }
    // The driver would say CL_INVALID_WORK_GROUP_SIZE as well; checking here lets the message
    // say which sizes clashed. Local sizes past the kernel's limit are left to the driver.
    if (local.dims != 0) {
        for (cl_uint i = 0; i < global.dims; ++i) {
            if (local.size[i] == 0 || global.size[i] % local.size[i] != 0) {
                Status s =
                    clError("clEnqueueNDRangeKernel", CL_INVALID_WORK_GROUP_SIZE, kernel.name());
                return Status(s.code(), s.message() + " (global " + rangeText(global) +
                                            " is not a multiple of local " + rangeText(local) +
                                            ")");
            }
        }
    }
    ClEvent ev;
    cl_int err =
        clEnqueueNDRangeKernel(ctx.queue(), kernel.get(), global.dims, nullptr, global.size,
                               local.dims ? local.size : nullptr, 0, nullptr, ev.out());
    if (err != CL_SUCCESS) {
        Status s = clError("clEnqueueNDRangeKernel", err, kernel.name());
        return Status(s.code(), s.message() + " (global " + rangeText(global) + ", local " +
                                    (local.dims ? rangeText(local) : std::string("auto")) + ")");
    }
    ctx.profiler().record(kernel.name(), std::move(ev));
    return Status();
}

}  // namespace vs
