// Image files through OpenImageIO: the renderer's PNG / EXR output (written under a temporary name
// and renamed) and reading images back for golden comparisons.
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

}  // namespace vs::io
