// The renderer (DESIGN §5) and its embedding API: open a scene's store, render frames into the
// caller's RGBA buffer, change camera / transfer function / time / level between frames, and read
// what each frame ran and cost. Bricks and image tiles share one byte budget (one CachePool).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "volstream/async/cache_pool.h"
#include "volstream/cl/context.h"
#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/render/render_source.h"
#include "volstream/render/scene.h"

namespace vs::render {

struct RendererOptions {
    /// The memory budget (DESIGN §5: one budget): everything the renderer keeps between frames
    /// counts against it — bricks and image tiles (the shared pool), spare tile storage, the
    /// cell-class cache, host staging and device buffers, and what the source holds itself (a
    /// DTHT field). The pool gets what the others leave. A scene's `memory_budget` and
    /// Renderer::setMemoryBudget change it.
    uint64_t memoryBudget = uint64_t(1) << 30;
    /// Worker threads reading bricks.
    int ioThreads = 2;
    /// Used when no context is passed to create().
    ClContextOptions cl;
    /// Samples of the 1D table and of the (mu, sigma) table's two axes.
    uint32_t tfSize = 1024, muSize = 256, sigmaSize = 64;
    /// Early ray termination across bricks (HYBON stores): bricks render front to back in
    /// slabs, and a ray stops where the tiles in front of it have made it opaque. Off, every
    /// tile is rendered on its own (what DTHT stores always do).
    bool occlusion = true;
    /// Eight pixels of a tile row per work-item, their sheets in lockstep (vs_render_splat_x8,
    /// with _iso and _shade variants); off, one pixel per work-item (vs_render_splat...). The
    /// images agree; the option exists to compare them.
    bool splatLanes = true;
    /// Under a scene's opacity floor in Gaussian mode, skip the cells whose (mu, sigma) the
    /// table maps to opacities at most the floor (samples there would be dropped anyway). Off,
    /// such cells are sampled and every sample dropped; the images agree, the option exists
    /// to compare them.
    bool floorCells = true;
    /// Skip empty space inside drawn bricks: sheets and VS_RENDER_CELL^3 cells whose samples can
    /// show nothing under the transfer function (their values outside its visible interval, or
    /// all at an end of the range where it is transparent: a CT's air under a ramp from the
    /// minimum) are not sampled, and each tile shrinks to its kept cells. Off, every voxel of a
    /// drawn brick is sampled; the images agree, the option exists to compare them.
    bool skipEmptyCells = true;
};

/// Where the renderer's memory is, after a frame: the parts that count against the budget.
struct MemoryUse {
    uint64_t budget = 0;       ///< the memory budget
    uint64_t poolBudget = 0;   ///< what the shared pool was given: budget minus the rest
    uint64_t pool = 0;         ///< bricks and tiles resident in the pool
    uint64_t spareTiles = 0;   ///< recycled tile storage not in use
    uint64_t cellClasses = 0;  ///< the cell-class cache
    uint64_t staging = 0;      ///< host staging buffers (capacity)
    uint64_t device = 0;       ///< device buffers: tables and the splat pass's outputs
    uint64_t source = 0;       ///< RenderSource::heldBytes()
    uint64_t total() const { return pool + spareTiles + cellClasses + staging + device + source; }
};

/// What one frame did. Times in milliseconds.
struct FrameStats {
    double frameMs = 0;  ///< render() call, store already open
    uint32_t level = 0;
    /// How the level was chosen: "fixed" (the scene's), "budget" (an automatic level's finest
    /// that the cost model fits in budget_ms), "refine" (automatic, nothing changed since the
    /// last frame: one level finer than it, down to 0).
    std::string levelChoice = "fixed";
    std::string distribution;  ///< "mean" or "gaussian" (as drawn: level 0 = V(mu))
    std::string method;        ///< "splat" or "raymarch": what drew the frame
    /// Why: "scene" (the scene named it); automatic: "auto: time-varying store" (splat),
    /// "auto: measuring" (a frame that measures a method's cost), "auto: lower cost per sample".
    std::string methodChoice;
    /// The automatic method's measured costs after this frame: ns of frame time per composited
    /// sample, splatting and ray marching (0 = not measured yet); the next automatic frame of a
    /// static store takes the lower, but every 32nd, which measures the other.
    std::array<double, 2> methodCostNs{0.0, 0.0};
    std::vector<std::string> passes;        ///< in the order they ran
    std::map<std::string, double> passMs;   ///< wall time per pass
    std::vector<std::string> kernelsBuilt;  ///< kernel variants this renderer built so far
    int64_t bricksTotal = 0;                ///< bricks of the level
    int64_t bricksVisited = 0;              ///< drawn (their tile rendered or reused)
    int64_t bricksSkipped = 0;              ///< unread: histogram code or span of mu shows nothing
    int64_t bricksEmpty = 0;                ///< background / no active voxel
    int64_t bricksCulled = 0;               ///< outside the image
    int64_t tilesRendered = 0;
    int64_t tilesReused = 0;
    int64_t splats = 0;      ///< sheet samples composited (opacity > floor)
    uint64_t bytesRead = 0;  ///< brick payload bytes staged (read now or found in the pool)
    /// Payload bytes the source read from storage during the frame (its loader's reads that
    /// completed meanwhile: a prefetchView's that finish during the frame count, those done
    /// before it do not); 0 for sources in memory.
    uint64_t storageBytesRead = 0;
    uint64_t tileBytes = 0;  ///< pixels of the frame's tiles, bytes
    /// The most tile bytes the frame held at once before compositing them: all of tileBytes in
    /// core; out of core a sixteenth of the budget plus one staging chunk's tiles, as the splat
    /// pass composites early what it has drawn (the tiles the cache keeps count in its pool).
    uint64_t tileBytesHeld = 0;
    /// The most the renderer's parts (MemoryUse::total) held during the frame, taken after each
    /// staging of bricks, when the pool has given up what the staging took, and at the end.
    uint64_t memoryPeak = 0;
    CacheStats cache;
    MemoryUse memory;
    Camera camera;                ///< the camera drawn (autoFit resolved)
    int64_t time = -1;            ///< the DTHT step drawn (-1: a HYBON scene)
    double updateMs = 0;          ///< DTHT: the active-set update before this frame
    double opacityFloor = 0;      ///< the scene's opacity floor drawn with
    std::string device;           ///< the OpenCL device that drew the frame
    std::string poclAffinity;     ///< POCL_AFFINITY as the process had it ("": unset)
    double rmseVsReference = -1;  ///< set by callers that compare (render --compare)
    /// The process' peak resident set so far, bytes; set by callers that measure it (`volstream
    /// render` does, after its frames: the whole process, not the renderer alone), else 0.
    uint64_t processPeakRss = 0;
    std::vector<double> frameMsEach;  ///< set by callers that repeat (render --repeat)

    /// The --stats JSON object.
    std::string toJson() const;
};

/// What Renderer::prefetchView() started.
struct PrefetchStats {
    uint32_t level = 0;     ///< the level the view would draw
    int64_t bricks = 0;     ///< payload bricks that view needs (no cached tile)
    int64_t resident = 0;   ///< of those, already in the pool
    int64_t requested = 0;  ///< reads started or joined (within the byte limit)
    int64_t refused = 0;    ///< not read: the loader's queue was full
    uint64_t bytes = 0;     ///< decoded payload bytes requested
    double ms = 0;          ///< the call itself (it does not wait for the reads)
};

/// Not thread-safe: one thread drives a renderer (brick reads run on its own workers).
class Renderer {
  public:
    /// A renderer on its own OpenCL context.
    static Result<std::unique_ptr<Renderer>> create(const RendererOptions& options = {});
    /// A renderer on the caller's context (which must outlive it).
    static Result<std::unique_ptr<Renderer>> create(ClContext& context,
                                                    const RendererOptions& options = {});
    ~Renderer();
    Renderer(const Renderer&) = delete;
    Renderer& operator=(const Renderer&) = delete;

    /// Takes a whole scene; opens its data when the path (or kind) changed. Cheap otherwise.
    /// After setSource(), a scene whose data path is empty keeps drawing that source.
    Status setScene(const Scene& scene);
    /// Draws `source` (an in-memory volume, or any other RenderSource) instead of a scene's
    /// store, from the next frame on; the scene's other settings still apply.
    Status setSource(std::shared_ptr<RenderSource> source);
    Status setCamera(const Camera& camera);
    Status setTransferFunction(const TransferFunction& tf);
    Status setDistribution(Distribution d);
    Status setLevel(const LevelChoice& level);
    Status setIsosurfaces(const std::vector<Isosurface>& isos);
    Status setMethod(RenderMethod method);
    /// Time-varying sources (DTHT scenes): moves to step t (differential update of the active set);
    /// bricks it leaves untouched keep their tiles.
    Status setTime(int64_t t);
    /// Time-varying sources (DTHT scenes): the value range of the active set.
    Status setRange(double lo, double hi);
    /// The memory budget (RendererOptions::memoryBudget), from the next frame on; lowering it
    /// evicts at once what nothing holds. A scene's `memory_budget`, when set, replaces it.
    Status setMemoryBudget(uint64_t bytes);
    uint64_t memoryBudget() const;

    const Scene& scene() const;
    /// The open data's level-0 extent, levels, and value range.
    Dims3 dims() const;
    uint32_t levels() const;
    std::pair<double, double> valueRange() const;

    /// How render() hands over its pixels.
    enum class Alpha { kPremultiplied, kStraight };
    /// Renders the scene into `rgba` (width * height * 4 floats, rows top to bottom), with
    /// premultiplied alpha (as EXR stores it) or straight alpha (as PNG and numpy users expect;
    /// colour 0 where alpha is 0), the conversion done while compositing.
    Result<FrameStats> render(float* rgba, Alpha alpha = Alpha::kPremultiplied);
    /// Starts reading the payload bricks a frame from `camera` (the scene otherwise as it is)
    /// would draw, nearest first, into the pool on the loader's workers, up to `maxBytes` (0:
    /// half the memory budget) of bricks not already there; returns without waiting. For the
    /// time between frames: when the camera gets there, that frame finds its bricks resident or
    /// joins their reads. Replaces the previous call's reads that have not started. Stores
    /// held in memory (and DTHT stores, which prefetch by time step) read nothing.
    Result<PrefetchStats> prefetchView(const Camera& camera, uint64_t maxBytes = 0);
    /// The same, converted to 8-bit straight-alpha RGBA.
    Result<FrameStats> renderRgba8(uint8_t* rgba);

    /// Distributed rendering: from the next frame on, only the bricks inside `region` are
    /// classified and drawn (each rank its own); std::nullopt draws every brick again.
    void setBrickRegion(const std::optional<BrickRegion>& region);
    /// The brick grid of `level` of the open data (bricks per axis).
    Result<Dims3> brickGrid(uint32_t level) const;
    /// Slabs of the brick grid along `axis` (regions that differ only along it, disjoint), in
    /// front-to-back order for the last frame's camera: the order their images blend in.
    Result<std::vector<size_t>> slabsFrontToBack(const std::vector<BrickRegion>& slabs,
                                                 int axis) const;

    /// Forgets every cached tile (bricks stay): the next frame renders all of its tiles again.
    void dropTiles();

    ClContext& context();
    CachePool& cache();

  private:
    Renderer();
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

/// The camera an autoFit scene gets: looking at the centre of `dims` (level-0 voxels, times
/// `spacing`, plus `origin`) from a fixed oblique direction, the whole volume in view.
Camera fitCamera(const Dims3& dims, const std::array<double, 3>& spacing,
                 const std::array<double, 3>& origin, double aspect);

}  // namespace vs::render
