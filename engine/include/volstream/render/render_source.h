// The seam between the renderer and the data it draws (DESIGN §1): levels, bricks classified
// against a visualization code, staging a brick's samples, and change versions. The renderer
// never asks which store it has; HYBON stores, DTHT stores and in-memory volumes implement this.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <utility>

#include "volstream/async/brick.h"
#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs {
class CachePool;
class Executor;
}  // namespace vs

namespace vs::render {

struct SceneData;

/// What one brick position of a level holds, seen through a visualization code.
enum class BrickClass : uint8_t {
    kEmpty,    ///< background, or nothing active: nothing to draw
    kSkipped,  ///< its histogram code misses the visualization code
    kUniform,  ///< one (mu, sigma) over the whole brick: drawn without samples
    kPayload,  ///< samples to stage
};

/// A classified brick. `version` changes whenever what the brick's tile shows changes (its own
/// samples, the overlap layer read from its + neighbours, or its uniform value): a brick changed
/// since a frame is one whose version differs, and the renderer keys tiles and brick summaries
/// by (key, version), so nothing stale is ever drawn.
/// A box of brick coordinates of the drawn level, [lo, hi) per axis (x, y, z).
struct BrickRegion {
    std::array<int64_t, 3> lo{0, 0, 0}, hi{0, 0, 0};
};

struct SourceBrick {
    BrickClass kind = BrickClass::kEmpty;
    float mu = 0.0f, sigma = 0.0f;  ///< kUniform
    BrickKey key{};                 ///< kPayload: names its samples (prefetch, staging, caches)
    uint64_t version = 0;
    /// kPayload: every mu its samples can give lies in [lo, hi] (stored voxels, overlap
    /// included), where the source knows it; NaN where it does not. The renderer skips such a
    /// brick unread when nothing in the span can show.
    float lo = std::numeric_limits<float>::quiet_NaN();
    float hi = std::numeric_limits<float>::quiet_NaN();
};

/// A renderable volume: one or more levels of bricks (level l has extent ceil(dims / 2^l); bricks
/// of brickSize() level voxels a side plus one voxel of overlap on the + faces).
class RenderSource {
  public:
    virtual ~RenderSource() = default;

    virtual uint32_t levels() const = 0;
    virtual Dims3 levelDims(uint32_t level) const = 0;
    Dims3 dims() const { return levelDims(0); }
    /// The range the transfer function's tables span (finite, non-background samples).
    virtual std::pair<double, double> valueRange() const = 0;
    virtual std::array<double, 3> spacing() const = 0;
    virtual std::array<double, 3> origin() const = 0;
    virtual uint32_t brickSize() const = 0;

    /// Brick (bx, by, bz) of `level` against `visCode` (io::hybonHistogramCode bits of what the
    /// transfer function and isovalues can show). Not const: a source may build on first use.
    virtual Result<SourceBrick> classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                         uint32_t visCode) = 0;
    /// Starts reading these payload bricks, the first needed first; replaces the previous
    /// prefetch (reads nobody stages any more are cancelled). Sources in memory ignore it.
    virtual void prefetch(uint32_t level, const std::vector<BrickKey>& keys) {
        (void)level, (void)keys;
    }
    /// Distributed rendering: only the bricks of `region` (of the level drawn) will be drawn
    /// from now on (std::nullopt: all). A source that holds its data in memory may then keep only
    /// what those bricks' tiles read (a DTHT field: the region and its overlap). Called by the
    /// renderer before the first frame after a change.
    virtual Status setRegion(const std::optional<BrickRegion>& region) {
        (void)region;
        return Status::Ok();
    }
    /// Payload bytes read from storage so far (a loader's count); 0 for sources in memory.
    virtual uint64_t storageBytesRead() const { return 0; }
    /// What prefetchAhead() did.
    struct AheadStats {
        int64_t resident = 0;   ///< already in the cache pool
        int64_t requested = 0;  ///< reads started (or joined) for them
        int64_t refused = 0;    ///< not read: the loader's queue was full
        uint64_t bytes = 0;     ///< payload bytes of the requested ones (decoded)
    };
    /// Reads these payload bricks (a later frame's, the first needed first) into the cache pool
    /// with nobody waiting, up to `maxBytes` of them not already resident; replaces the previous
    /// prefetchAhead's reads that have not started. The frame that needs them finds them in
    /// the pool or joins their reads. Sources in memory ignore it.
    virtual AheadStats prefetchAhead(uint32_t level, const std::vector<BrickKey>& keys,
                                     uint64_t maxBytes) {
        (void)level, (void)keys, (void)maxBytes;
        return {};
    }
    /// Writes the samples of payload brick `brick` over `box` (level voxels, overlap included,
    /// x fastest) to `out`: mu per voxel at level 0, (mu, sigma) pairs above it, background NaN.
    /// `out` has room for box.count() (level 0) or 2 box.count() floats. Returns the payload
    /// bytes read from storage for it (0 for data already in memory).
    virtual Result<uint64_t> stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                                   float* out) = 0;

    /// Early ray termination across bricks keeps a tile valid only behind the same tiles in
    /// front of it; a source whose bricks change independently (time steps) turns it off.
    virtual bool occlusionAllowed() const { return true; }

    /// Memory the source itself keeps outside the renderer's shared pool (a materialised DTHT
    /// field, an in-memory source's coarse levels; not the caller's own samples). The renderer
    /// counts it against its memory budget and gives the pool what is left.
    virtual uint64_t heldBytes() const { return 0; }
    /// Changes whenever the samples drawn change other than by setTime (a caller's
    /// MemorySource::bumpVersion): a still view refines again from the budget's level.
    virtual uint64_t contentVersion() const { return 0; }

    // --- Time-varying sources -------------------------------------------------------------------
    virtual bool timeVarying() const { return false; }
    /// The step drawn, -1 for a static source.
    virtual int64_t time() const { return -1; }
    /// Moves to step t (only the bricks that change get new versions).
    virtual Status setTime(int64_t t);
    /// Restricts what is drawn to values in [lo, hi].
    virtual Status setRange(double lo, double hi);
    /// Milliseconds spent in setTime / setRange since the last call.
    virtual double takeUpdateMs() { return 0.0; }
};

/// What sources opened from a scene share with their renderer.
struct SourceResources {
    std::shared_ptr<CachePool> pool;  ///< bricks read from files go through it
    Executor* executor = nullptr;     ///< runs the brick reads
    int ioThreads = 2;
};

/// Opens a scene's data: a .hybon store or a .dtht store (at data.time, over data.range).
Result<std::shared_ptr<RenderSource>> openSceneSource(const SceneData& data,
                                                      const SourceResources& resources);

}  // namespace vs::render
