// The image module (libvolstream_image, OpenImageIO) as io sees it: loaded on first use, and the
// temporary-name dance every image write goes through.
#pragma once

#include <functional>
#include <string>

#include "image_module_abi.h"
#include "volstream/core/status.h"

namespace vs::io::detail {

/// The module's table, loaded on the first call (the outcome, success or not, is kept).
Result<const VsImageModule*> imageModule();
/// The file the module was loaded from (loading it if need be).
Result<std::string> imageModuleFile();

/// Collects an error message from a module call (pass `&collector` as the callback's user).
struct ModuleError {
    std::string message;
    static void collect(void* user, const char* m) { static_cast<ModuleError*>(user)->message = m; }
};

/// Runs `write` on a temporary name beside `path` that keeps its extension (the module picks the
/// format by it), then renames it into place; `write` returns the module's result and fills `err`.
/// Nothing is left under either name on failure.
Status writeThroughTemporary(const std::string& path,
                             const std::function<int(const char* tmp, ModuleError& err)>& write);

}  // namespace vs::io::detail
