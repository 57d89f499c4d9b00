// A scene: what to render (data, camera, image, transfer function, mode, level, isosurfaces,
// shading), parsed from JSON (docs/SCENE.md) with errors that name the key at fault.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/render/transfer_function.h"

namespace vs::render {

/// The data a scene shows: a .hybon store, or one step and value range of a .dtht store.
struct SceneData {
    enum class Kind : uint8_t { kHybon, kDtht };
    Kind kind = Kind::kHybon;
    std::string path;  ///< resolved against the scene file's folder when relative
    int64_t time = 0;  ///< DTHT step
    std::optional<std::array<double, 2>> range;  ///< DTHT value range; unset = the whole range
};

/// World space = level-0 voxel index space scaled by the store's spacing, plus its origin.
/// No camera in the file (`autoFit`) frames the whole volume from a default direction.
struct Camera {
    std::array<double, 3> eye{0, 0, 1};
    std::array<double, 3> center{0, 0, 0};
    std::array<double, 3> up{0, 1, 0};
    bool orthographic = false;
    double fovDegrees = 30.0;  ///< vertical field of view (perspective)
    double orthoHeight = 1.0;  ///< world height of the image (orthographic)
    bool autoFit = false;
};

struct ImageSpec {
    int width = 512;
    int height = 512;
    std::array<float, 4> background{0, 0, 0, 0};  ///< RGBA, not premultiplied
};

enum class Distribution : uint8_t { kMean, kGaussian };
const char* distributionName(Distribution d);

/// How a frame is drawn (`method`). Splat: the thesis' sheet splatting, one tile per brick,
/// cached while its brick and the view stay (a time step redraws only the changed bricks).
/// Raymarch: one ray per pixel through the bricks front to back, with early termination per
/// sample (no tiles). Auto: splatting for a time-varying store, whose tiles a step reuses; for a
/// static one, the method whose frames measured the lower cost per composited sample (both are
/// tried). The two agree within the RMSE docs/SCENE.md states.
enum class RenderMethod : uint8_t { kSplat, kRaymarch, kAuto };
const char* methodName(RenderMethod m);

/// `level`: a fixed level, or automatic: the finest level whose estimated frame time fits
/// `budgetMs`.
struct LevelChoice {
    bool automatic = false;
    int level = 0;
    double budgetMs = 100.0;
};

struct Isosurface {
    double value = 0.0;
    Rgba color{1, 1, 1, 0.5f};  ///< alpha: opacity of one crossing
};

struct Shading {
    bool enabled = false;
    std::array<double, 3> lightDirection{-1, -1, -1};  ///< world direction the light travels
    float ambient = 0.3f, diffuse = 0.7f, specular = 0.2f, shininess = 20.0f;
};

struct Scene {
    SceneData data;
    Camera camera;
    ImageSpec image;
    TransferFunction transferFunction;
    Distribution distribution = Distribution::kGaussian;
    RenderMethod method = RenderMethod::kSplat;
    /// Samples whose transfer-function opacity (per level-0 voxel, before the spacing
    /// correction) is at most this are left out, and cells whose (mu, sigma) can give no more are
    /// skipped. 0 (the default) leaves out only samples of opacity 0: the exact image. Above 0 it
    /// trades accuracy for time (docs/BENCHMARKS.md measures both); in Gaussian mode it is what
    /// skips cells whose opacity comes from the far tails of N(mu, sigma).
    double opacityFloor = 0.0;
    LevelChoice level;
    std::vector<Isosurface> isosurfaces;
    Shading shading;
    /// The renderer's memory budget in bytes (`memory_budget`: a number, or a size such as
    /// "256M"); 0 = the renderer's own (RendererOptions::memoryBudget).
    uint64_t memoryBudget = 0;
};

/// Parses scene JSON. `baseDir` resolves relative paths (data, ParaView preset). Errors are
/// InvalidArgument "SCENE: key 'camera.fov': must be a number in (0, 180)" style, with `what`
/// (usually the file name) first. Unknown top-level keys are an error (typos should not pass).
Result<Scene> parseScene(const std::string& json, const std::string& baseDir,
                         const std::string& what = "scene");
/// Reads and parses a scene file (baseDir = its folder). Refuses files over 16 MiB.
Result<Scene> loadScene(const std::string& path);

}  // namespace vs::render
