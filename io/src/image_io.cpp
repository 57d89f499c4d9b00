// PNG / EXR output and input through the image module (OpenImageIO, loaded on the first call).
#include "volstream/io/image_io.h"

#include <cstdint>
#include <filesystem>

#include "image_module.h"

namespace vs::io {

Status writeRgbaImage(const std::string& path, int width, int height, const float* rgba) {
    if (width <= 0 || height <= 0) return invalidArgument(path + ": empty image");
    VS_ASSIGN_OR_RETURN(const VsImageModule* m, detail::imageModule());
    const std::string ext = std::filesystem::path(path).extension().string();
    const bool exr = ext == ".exr" || ext == ".EXR";
    return detail::writeThroughTemporary(path, [&](const char* tmp, detail::ModuleError& err) {
        return m->writeRgba(tmp, width, height, rgba, exr ? 1 : 0, &detail::ModuleError::collect,
                            &err);
    });
}

Result<RgbaImage> readRgbaImage(const std::string& path) {
    VS_ASSIGN_OR_RETURN(const VsImageModule* m, detail::imageModule());
    struct Target {
        detail::ModuleError err;
        std::vector<float> raw;
        int width = 0, height = 0, channels = 0;
    } t;
    const VsImageAllocFn alloc = [](void* user, int w, int h, int n) -> float* {
        auto* target = static_cast<Target*>(user);
        target->width = w, target->height = h, target->channels = n;
        target->raw.resize(size_t(w) * size_t(h) * size_t(n));
        return target->raw.data();
    };
    const VsImageErrorFn error = [](void* user, const char* message) {
        static_cast<Target*>(user)->err.message = message;
    };
    switch (m->read(path.c_str(), int64_t(1) << 28, alloc, error, &t)) {
        case VS_IMAGE_OK:
            break;
        case VS_IMAGE_CORRUPT:
            return corrupt(path + ": " + t.err.message);
        case VS_IMAGE_TOO_LARGE:
            return resourceExhausted(path + ": " + t.err.message);
        default:
            return ioError(path + ": " + t.err.message);
    }
    const int n = t.channels;
    RgbaImage img;
    img.width = t.width;
    img.height = t.height;
    img.rgba.resize(size_t(t.width) * t.height * 4);
    for (size_t i = 0; i < size_t(t.width) * t.height; ++i) {
        const float* s = t.raw.data() + i * n;
        const float a = n == 4 ? s[3] : (n == 2 ? s[1] : 1.0f);
        const int colours = n >= 3 ? 3 : 1;
        for (int c = 0; c < 3; ++c) img.rgba[4 * i + c] = s[colours == 3 ? c : 0];
        img.rgba[4 * i + 3] = a;
    }
    // OIIO hands back associated alpha unless the file says otherwise (PNG is unassociated on
    // disk; OIIO premultiplies on read by default).
    return img;
}

Result<std::string> loadImageModule() { return detail::imageModuleFile(); }

}  // namespace vs::io
