// Finds and loads the image module with dlopen: $VOLSTREAM_IMAGE_PLUGIN, the build tree's, the
// installed one, then the plain name through the loader's own search.
#include "image_module.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <system_error>
#include <vector>

namespace vs::io::detail {

namespace {

struct Loaded {
    const VsImageModule* module = nullptr;
    std::string path;
    Status error;
};

// Either the module's table or why `path` does not provide one (dlerror's words).
Result<const VsImageModule*> tryLoad(const std::string& path) {
    void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        const char* e = ::dlerror();
        return notFound(e ? e : path + ": dlopen failed");
    }
    auto entry = reinterpret_cast<VsImageModuleEntryFn>(::dlsym(handle, VS_IMAGE_MODULE_ENTRY));
    if (!entry) {
        // Copied first: dlclose reuses the buffer dlerror's message lives in.
        const char* e = ::dlerror();
        std::string why = e ? e : path + ": no " VS_IMAGE_MODULE_ENTRY;
        ::dlclose(handle);
        return notFound(std::move(why));
    }
    const VsImageModule* module = entry(VS_IMAGE_MODULE_ABI);
    if (!module) {
        ::dlclose(handle);
        return unsupported(path + ": not image module ABI version " +
                           std::to_string(VS_IMAGE_MODULE_ABI) +
                           " (a module from another volstream build)");
    }
    // Never closed: the table and OIIO's own plugins live until the process ends.
    return module;
}

Loaded load() {
    Loaded out;
    if (const char* env = std::getenv("VOLSTREAM_IMAGE_PLUGIN"); env && *env) {
        // An explicit choice that fails is an error, not a reason to take another module.
        auto m = tryLoad(env);
        if (m.ok()) {
            out.module = *m;
            out.path = env;
        } else {
            out.error =
                notFound("cannot load the image module VOLSTREAM_IMAGE_PLUGIN=" + std::string(env) +
                         ": " + m.status().message());
        }
        return out;
    }
    const std::vector<std::string> candidates = {VOLSTREAM_IMAGE_MODULE_BUILD_PATH,
                                                 VOLSTREAM_IMAGE_MODULE_INSTALL_PATH,
                                                 VOLSTREAM_IMAGE_MODULE_NAME};
    std::string tried;
    for (const std::string& c : candidates) {
        auto m = tryLoad(c);
        if (m.ok()) {
            out.module = *m;
            out.path = c;
            return out;
        }
        tried += (tried.empty() ? " " : "; ") + m.status().message();
    }
    out.error = notFound("cannot load the image module " VOLSTREAM_IMAGE_MODULE_NAME
                         " (OpenImageIO), needed to read or write images; set "
                         "VOLSTREAM_IMAGE_PLUGIN to its path; tried:" +
                         tried);
    return out;
}

const Loaded& loaded() {
    static const Loaded l = load();
    return l;
}

}  // namespace

Result<const VsImageModule*> imageModule() {
    const Loaded& l = loaded();
    if (!l.module) return l.error;
    return l.module;
}

Result<std::string> imageModuleFile() {
    const Loaded& l = loaded();
    if (!l.module) return l.error;
    return l.path;
}

Status writeThroughTemporary(const std::string& path,
                             const std::function<int(const char* tmp, ModuleError& err)>& write) {
    const std::filesystem::path p(path);
    const std::string tmp =
        (p.parent_path() /
         ("." + p.stem().string() + ".tmp-" + std::to_string(::getpid()) + p.extension().string()))
            .string();
    ModuleError err;
    if (write(tmp.c_str(), err) != VS_IMAGE_OK) {
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
        return ioError(path + ": " + err.message);
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) {
        std::filesystem::remove(tmp, ec);
        return ioError(path + ": cannot rename the finished image into place: " + ec.message());
    }
    return Status::Ok();
}

}  // namespace vs::io::detail
