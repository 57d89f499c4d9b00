// The renderer's private state and its phases, one method (and file) per phase: view and
// camera (view.cpp), transfer-function tables (tables.cpp), brick classification and its cache
// (bricks.cpp, brick_classes.cpp), the tile cache (tile_cache.cpp), the splat pass
// (splat_pass.cpp), compositing (composite.cpp), frame statistics (frame_stats.cpp) and the
// memory budget over all of it (memory_budget.cpp).
#pragma once

#include <array>
#include <chrono>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "brick_classes.h"
#include "tile_cache.h"
#include "view.h"
#include "volstream/async/executor.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/launch.h"
#include "volstream/core/host_buffer.h"
#include "volstream/core/parallel_for.h"
#include "volstream/render/render_source.h"
#include "volstream/render/renderer.h"
#include "volstream/render/table_bound.h"

namespace vs::render {

using Clock = std::chrono::steady_clock;

inline double msSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// One occlusion batch of the splat pass: its missing tiles, front to back.
struct Batch {
    std::vector<size_t> refs;         // into Frame::refs
    std::vector<VsRenderTile> descs;  // per ref
    std::vector<size_t> dataAt;       // per ref: its samples in the staging buffer
    std::vector<std::shared_ptr<const BrickSummary>> summaries;  // per ref (null: uniform)
    std::vector<VsRenderTile> launchTiles;                       // the non-empty tiles
    std::vector<size_t> launchOf;  // per ref: its launch tile, or SIZE_MAX
    std::vector<uint32_t> itemStart, groupTile;
    uint64_t pixels = 0;
};

/// Everything one frame works out before and while drawing.
struct Frame {
    Clock::time_point start;
    int width = 0, height = 0;
    Camera camera;  // autoFit resolved
    View view;
    uint32_t level = 0;
    bool gaussian = false, iso = false, shade = false, occlusion = false;
    bool straightAlpha = false;  // the caller's pixels: straight instead of premultiplied
    bool march = false;          // drawn by the ray marcher (raymarch_pass.cpp), not splatted
    std::pair<double, double> range{0, 1};
    LevelSpace space;
    Dims3 levelDims;
    VsRenderFrame params{};
    uint64_t viewHash = 0;
    uint32_t visCode = 0;         // the visualization code: what can show plus the isovalues
    double vis0 = 0, vis1 = -1;   // the transfer function's visible interval
    std::vector<BrickRef> refs;   // the level's bricks that are drawn
    std::vector<size_t> missing;  // refs without a cached tile
    std::vector<size_t> order;    // refs back to front
    std::vector<std::array<int64_t, 3>> orderKeys;  // per ref; [0] = its occlusion batch
    // The tiles of order[composedFrom, end) are composited into compositeOut (front to back)
    // and let go of; composedAny: at least one launch has written it this frame.
    size_t composedFrom = 0;
    bool composedAny = false;
    double composeMs = 0;
};

struct Renderer::Impl {
    RendererOptions opt;
    std::unique_ptr<ClContext> ownContext;
    ClContext* ctx = nullptr;
    std::shared_ptr<CachePool> pool;
    uint64_t budget = 0;  // the memory budget; the pool gets what the other parts leave
    std::unique_ptr<ThreadPoolExecutor> executor;
    std::unique_ptr<WorkerPool> workers;  // host passes over a frame's bricks

    Scene scene;
    bool haveScene = false;

    // The open data: a scene's store, or a source the caller set.
    std::shared_ptr<RenderSource> source;
    bool callerSource = false;
    std::string openPath;
    SceneData::Kind openKind = SceneData::Kind::kHybon;

    // Device tables.
    uint64_t tfUploaded = 0;
    bool tfValid = false;
    ClBuffer tf1d;
    uint64_t tableBuilt = 0;
    bool tableValid = false;
    ClBuffer table2d;
    TableOpacityBound alphaMax;  // of table2d, built while a scene has an opacity floor
    uint64_t alphaMaxFor = 0;    // the function hash alphaMax was built for
    ClBuffer dummy;

    std::set<std::string> kernelsBuilt;
    std::unique_ptr<TileCache> tileCache;
    CellClassCache cellClasses;
    // Host staging kept across frames: fresh allocations cost a page fault per 4 KiB, which on
    // this kind of machine costs more than the copy itself.
    HostBuffer<float> stageData, stageOut, stagePix;
    std::vector<uint32_t> stageCells;
    std::vector<float> stagePrior, stagePriorNext;
    // Device outputs kept across frames too, grown when a frame needs more.
    ClBuffer splatOut, priorDev, compositeOut;
    // The ray marcher's: each pixel's colour so far (device) and the brick grid of a chunk.
    ClBuffer marchAcc;
    std::vector<int32_t> marchGrid;
    // The automatic level's cost model. Before any measurement: samples ~ pixels x depth at
    // nsPerSample. After: the last frame drawn in full (no tile reused) at its level, scaled by
    // stepFactor per level (learned from full frames at adjacent levels; until then 4, between
    // the footprint pixels (2x a level) and the voxels (8x) one level finer composites).
    double nsPerSample = 20.0;
    struct LevelCost {
        double ms = 0;
        uint64_t frame = 0;  // frameCount when measured; 0 = never
    };
    std::array<LevelCost, 64> levelCost{};
    uint64_t frameCount = 0;
    int lastMeasured = -1;
    double stepFactor = 4.0;
    // The automatic method's costs: frame ns per composited sample, splatting [0] and ray
    // marching [1] (0 = not measured yet), and the automatic frames drawn.
    std::array<double, 2> methodNs{0.0, 0.0};
    uint64_t autoFrames = 0;
    // Stillness: what the last frame showed (camera, image, content, level choice) and its level.
    uint64_t lastStillKey = 0;
    uint32_t lastLevel = 0;
    bool haveLast = false;
    // Distributed rendering: the bricks this renderer draws (all when unset), and the last
    // frame's view and voxel space, which order the ranks' regions for compositing.
    std::optional<BrickRegion> region;
    bool regionSent = false;  // the source has been told `region` (RenderSource::setRegion)
    View lastView;
    LevelSpace lastSpace;
    uint32_t lastViewLevel = 0;
    bool haveView = false;

    Result<ClBuffer*> grown(ClBuffer& b, size_t bytes);
    Result<ClKernel*> kernel(std::string_view program, std::string_view name,
                             std::string_view options);
    Status openData(const SceneData& d);
    void useSource(std::shared_ptr<RenderSource> s);

    /// The frame: its phases in order.
    Result<FrameStats> render(float* rgba, Alpha alpha);
    Result<PrefetchStats> prefetchView(const Camera& camera, uint64_t maxBytes);  // renderer.cpp
    // Phases. setUpView (renderer.cpp) resolves camera and level, builds the tables and the
    // kernels' frame parameters with view.cpp's helpers.
    Status setUpView(Frame& fr, FrameStats& st);
    Status ensureTables(uint32_t level, bool gaussian, FrameStats& st);  // tables.cpp
    uint32_t chooseLevel(const View& view, std::string& why);            // renderer.cpp
    bool chooseMethod(std::string& why);              // renderer.cpp: true = ray march
    uint64_t stillKey() const;                        // renderer.cpp
    void learnLevelCost(uint32_t level, double ms);   // renderer.cpp
    Status collectBricks(Frame& fr, FrameStats& st);  // bricks.cpp
    void sortBricks(Frame& fr, FrameStats& st);       // bricks.cpp
    Status splatPass(Frame& fr, FrameStats& st);      // splat_pass.cpp
    // composite.cpp: the frame's last tiles composited and the image finished into `rgba`;
    // flushTiles composites order[lo, composedFrom) early, after a staging chunk, when the frame
    // holds more tiles than a sixteenth of the budget.
    Status composite(Frame& fr, float* rgba, FrameStats& st);
    Status flushTiles(Frame& fr, size_t lo, FrameStats& st);
    Status compositeRange(Frame& fr, size_t lo, uint64_t held, float* rgba, FrameStats& st);
    uint64_t heldTileBytes(const Frame& fr, size_t lo) const;
    // Instead of the splat pass and compositing: rays through the bricks, in chunks of whole
    // bricks front to back (raymarch_pass.cpp).
    Status raymarchPass(Frame& fr, float* rgba, FrameStats& st);
    Status marchChunk(Frame& fr, Batch& chunk, FrameStats& st);
    void finishStats(const Frame& fr, FrameStats& st);  // frame_stats.cpp
    // Around each frame (memory_budget.cpp): the parts held outside the pool, and the pool's
    // budget set to what they leave.
    MemoryUse memoryUse() const;
    void balanceMemory();
    // Mid-frame: the pool shrinks to what the other parts leave when they have grown (it grows
    // back only in balanceMemory, between frames).
    void fitPoolToBudget();
    uint64_t framePeak = 0;  // the most memoryUse().total() after a fit, this frame

    // Inside the splat pass, one occlusion batch: order[begin, end), in steps.
    Status renderBatch(Frame& fr, size_t begin, size_t end, const std::vector<size_t>& isMissing,
                       std::vector<float>& prior, double& loadMs, double& splatMs, FrameStats& st);
    Status stageBatch(Frame& fr, Batch& batch, FrameStats& st);
    void summarizeBatch(const Frame& fr, Batch& batch);
    Status layOutBatch(Frame& fr, Batch& batch);
    void classifyBatchCells(const Frame& fr, const Batch& batch, const Classifier& cls);
    Status launchBatch(Frame& fr, Batch& batch, std::vector<float>& prior, FrameStats& st);
    void keepTiles(Frame& fr, const Batch& batch);
    Classifier classifier(const Frame& fr) const;  // splat_pass.cpp
    /// The kernel variant `base`[_iso][_shade] the frame needs, built on first use.
    Result<ClKernel*> drawKernel(const Frame& fr, std::string_view program, std::string base);
    /// The frame's "load" pass and its drawing pass (`base`[+isosurface][+shading]) in the stats.
    static void recordPasses(const Frame& fr, const std::string& base, double loadMs, double drawMs,
                             FrameStats& st);
};

}  // namespace vs::render
