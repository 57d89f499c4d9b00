// The view phase: the camera as a frame and projection, a level's voxel space, the frame
// parameters the kernels read, screen rectangles of voxel boxes, and the bricks' visibility order.
#pragma once

#include <array>
#include <cstdint>
#include <glm/glm.hpp>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/kernels/shared/render.h"
#include "volstream/render/scene.h"

namespace vs::render {

using Vec3 = glm::dvec3;

inline Vec3 vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

/// The camera as an orthonormal frame plus its projection.
struct View {
    Vec3 eye, fwd, right, up;
    bool ortho = false;
    double tanX = 0, tanY = 0;    // perspective half-extent per unit depth
    double halfW = 0, halfH = 0;  // orthographic half-extent
    int width = 0, height = 0;

    /// Pixel coordinates (continuous; pixel centres at integers) and depth of a world point.
    glm::dvec3 project(const Vec3& w) const;
};

View makeView(const Camera& c, int width, int height);

/// Level voxel space <-> world: voxel i of level l sits at level-0 index (i + 0.5) 2^l - 0.5.
struct LevelSpace {
    Vec3 spacing, origin;
    double scale = 1;  // 2^l
    Vec3 toWorld(const Vec3& v) const { return origin + spacing * ((v + 0.5) * scale - 0.5); }
    Vec3 toVoxel(const Vec3& w) const { return ((w - origin) / spacing + 0.5) / scale - 0.5; }
    Vec3 dirToVoxel(const Vec3& d) const { return d / (spacing * scale); }
};

/// The pixel rectangle {x, y, w, h} a box of level voxel space [lo, hi] projects to, padded for
/// rounding; the whole image when a corner lies behind the eye. False when it misses the image.
bool screenRect(const View& view, const LevelSpace& space, const Vec3& lo, const Vec3& hi,
                int rect[4]);

/// What the kernels read of a frame: camera in level voxel space, image, mode, tables, shading
/// and isosurfaces. `range` is the source's value range.
Result<VsRenderFrame> frameParameters(const Scene& scene, const View& view, const LevelSpace& space,
                                      const Dims3& levelDims, std::pair<double, double> range,
                                      bool gaussian, bool occlusion, uint32_t tfSize,
                                      uint32_t muSize, uint32_t sigmaSize);

/// A 64-bit hash of everything a tile depends on besides its own brick.
uint64_t viewIdentity(const Scene& scene, const VsRenderFrame& f, uint32_t level,
                      uint64_t tfIdentity);

/// Bricks of a regular grid (`cells`: brick coordinates) in back-to-front order for rays from
/// the eye. Returns the order; keys[i][0] is brick i's outer slab (the occlusion batches).
std::vector<size_t> visibilityOrder(const View& view, const LevelSpace& space, uint32_t brickSize,
                                    const std::vector<std::array<int64_t, 3>>& cells,
                                    std::vector<std::array<int64_t, 3>>& keys);

uint64_t hashMix(uint64_t h, uint64_t v);
uint64_t hashDouble(uint64_t h, double v);

}  // namespace vs::render
