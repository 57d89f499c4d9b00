// Image files through OpenImageIO: the renderer's PNG / EXR output (written under a temporary name
// and renamed) and reading images back for golden comparisons. OIIO lives in a module
// (libvolstream_image) loaded on the first call, so programs that never touch an image never load
// it.
#pragma once

#include <string>
#include <vector>

#include "volstream/core/status.h"

namespace vs::io {

/// Writes `width` x `height` premultiplied RGBA floats (rows top to bottom) to `path`; the
/// format follows the extension (.png: 8-bit straight alpha; .exr: half, premultiplied as EXR
/// expects; anything OIIO writes). Nothing is left under `path` on failure.
Status writeRgbaImage(const std::string& path, int width, int height, const float* rgba);

struct RgbaImage {
    int width = 0, height = 0;
    std::vector<float> rgba;  ///< premultiplied, 4 per pixel
};
/// Reads any image OIIO reads as premultiplied RGBA floats (missing alpha = 1).
Result<RgbaImage> readRgbaImage(const std::string& path);

/// Loads the image module now (the first image call does otherwise) and returns the file it came
/// from: $VOLSTREAM_IMAGE_PLUGIN when set (and nothing else then), else the build tree's module,
/// else the installed one, else libvolstream_image.so through the dynamic loader's search. The
/// error names what was tried and dlerror()'s reason for each.
Result<std::string> loadImageModule();

}  // namespace vs::io
