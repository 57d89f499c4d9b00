// Double-precision references the renderer's tests compare its kernels against. Not installed:
// they exist for tests (tests/engine/render), which add this folder to their include path.
#pragma once

#include <array>
#include <vector>

#include "tile_cache.h"
#include "volstream/cl/context.h"
#include "volstream/core/status.h"
#include "volstream/render/transfer_function.h"

namespace vs::render {

/// T(mu, sigma) in double by dense numerical integration (premultiplied RGBA), renormalised over
/// [lo, hi]; sigma = 0 gives V(mu) premultiplied.
std::array<double, 4> gaussianTableReference(const TransferFunction& tf, double lo, double hi,
                                             double mu, double sigma);

/// Lays `tiles` (back to front) over `background` (straight RGBA) as the compositor kernel does,
/// in double. Returns width * height * 4 premultiplied floats.
std::vector<float> compositeReference(const std::vector<TileImage>& tiles, int width, int height,
                                      const std::array<float, 4>& background);
/// The OpenCL compositor on the same input (tests compare the two).
Result<std::vector<float>> compositeOnDevice(ClContext& ctx, const std::vector<TileImage>& tiles,
                                             int width, int height,
                                             const std::array<float, 4>& background);

}  // namespace vs::render
