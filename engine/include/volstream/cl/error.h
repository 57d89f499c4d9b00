// OpenCL error names and the Status every failed cl* call turns into.
#pragma once

#include <CL/cl.h>

#include <string_view>

#include "volstream/core/status.h"

namespace vs {

/// "CL_OUT_OF_RESOURCES" for -5, ...; codes outside the table give "CL_UNKNOWN_ERROR".
const char* clErrorName(cl_int err);

/// The Status of a failed OpenCL call: "call(what): CL_NAME" (code kOpenCL). `what` names the
/// kernel, program or buffer involved; empty gives "call: CL_NAME". Unknown codes print the number.
Status clError(std::string_view call, cl_int err, std::string_view what = {});

/// Ok when err == CL_SUCCESS, else clError(call, err, what). The one way cl* results are checked.
inline Status clCheck(cl_int err, std::string_view call, std::string_view what = {}) {
    return err == CL_SUCCESS ? Status() : clError(call, err, what);
}

}  // namespace vs

/// Returns from the enclosing function when the cl* call `expr` (a cl_int) fails, naming the call
/// by its function name and `what` (the kernel, program or buffer).
#define VS_CL_RETURN_IF_ERROR(call, expr, what) \
    VS_RETURN_IF_ERROR(::vs::clCheck((expr), call, what))
