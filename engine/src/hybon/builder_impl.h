// The HYBON builder's private parts, shared by its stage files: the slab pipeline
// (builder_slab.cpp), brick cutting (builder_cut.cpp), collapse into the index
// (builder_collapse.cpp) and the memory plan (builder_plan.cpp).
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "payload_writer.h"
#include "volstream/cl/buffer.h"
#include "volstream/core/host_buffer.h"
#include "volstream/core/parallel_for.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/parts.h"
#include "volstream/hybon/reference.h"
#include "volstream/kernels/shared/hybon.h"

namespace vs::hybon::detail {

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

/// Count, mean and M2 of a set of samples; merged with Chan et al.'s pairwise formula, which has
/// no catastrophic cancellation (no Σx² anywhere).
struct Moments {
    double count = 0, mean = 0, m2 = 0;
    void merge(const Moments& o);
    double sigma() const { return count > 0 ? std::sqrt(std::max(0.0, m2 / count)) : 0.0; }
};

/// What the builder remembers of every brick until the index is written.
struct BrickInfo {
    PayloadRef payload;                   // where the payload went, once written
    uint32_t part = 0;                    // a build in parts: the part holding the payload
    float mn = INFINITY, mx = -INFINITY;  // μ over stored voxels
    double spanLo = INFINITY, spanHi = -INFINITY;
    int64_t ownedValid = 0, ownedTotal = 0;  // owned = not overlap
    Moments agg;                             // of the level-0 samples in the extent
    double aggMin = INFINITY, aggMax = -INFINITY;
};

/// One brick of the layer being cut plane by plane.
struct BrickAcc {
    uint64_t stream = 0;  // codec none: the payload being written
    size_t filled = 0;    // a codec: bytes of it gathered into the level's batch so far
};

struct Level {
    uint32_t index = 0;
    Dims3 dims, grid;
    std::vector<BrickInfo> bricks;
    // Window: this level's slices [winZ0, winZ0 + winCount), x fastest; σ only above level 0.
    // Written by pread and the device before anything reads them, hence not zero-filled.
    HostBuffer<float> winMu, winSigma;
    // Level 0 kept native (io::hybonKeepsLevel0Native): the same slices as read, which bricks
    // copy instead of μ.
    HostBuffer<uint8_t> winNative;
    int64_t winZ0 = 0, winCount = 0;
    // Downsampling towards index + 1:
    ClBuffer outMu, outSigma;  // device outputs, outSlices coarse slices each
    int64_t outSlices = 0;
    int64_t nextCoarse = 0;
    ClBuffer statsOut;  // vs_hybon_plane_stats output
    int64_t statsSlices = 0;
    std::vector<VsHybonPlaneStats> stats;
    // Plane mode: the open layer, its bricks, one brick's plane being gathered (codec none) and
    // the staged payloads (a codec).
    int64_t layer = -1;
    std::vector<BrickAcc> acc;  // grid.x * grid.y while a layer is open
    std::vector<float> plane;
    std::vector<uint8_t> packedPlane;  // plane mode, a stream: one brick's plane packed
    PayloadBatch staging;
    int64_t nextLayer = 0;  // layer mode: the next brick layer to cut
    // The brick layers this builder cuts, [layerLo, layerHi): all of them but in a build in
    // parts (BuildShare).
    int64_t layerLo = 0, layerHi = 0;
    bool cuts() const { return layerLo < layerHi; }
    bool owns(int64_t layer) const { return layer >= layerLo && layer < layerHi; }
};
static_assert(std::is_trivially_copyable_v<BrickInfo>, "brick summaries travel between ranks");

/// The share of a build one Builder does. A single-process build does all of it (the default);
/// in a build in parts (parts.h) a rank's builder runs levels 0..top over its slab and the
/// halos around it, cutting only its own brick layers, and part 0's runs the levels above top
/// from every rank's level top, cutting none of level top.
struct BuildShare {
    uint32_t firstLevel = 0;
    uint32_t lastLevel = std::numeric_limits<uint32_t>::max();  // clamped to the store's
    /// Per level (empty: every level): the brick layers cut, and the first slice the level's
    /// window holds (level 0: the first slice pushed; coarser ones: the first computed).
    std::vector<int64_t> layerLo, layerHi, firstSlice;
    /// Level-0 slices whose non-finite and background samples are counted (the rank's own).
    int64_t countLo = 0, countHi = std::numeric_limits<int64_t>::max();
    /// Copy lastLevel's slices [exportLo, exportHi) out as they arrive (exported()).
    bool exportLast = false;
    int64_t exportLo = 0, exportHi = 0;
};

/// Collapse's results: the header, the index, the summary.
struct Collapsed {
    io::HybonHeader header;
    std::vector<io::HybonRecord> records;
    BuildSummary summary;
};

/// The header fields a store's payload packing follows (io::HybonPacking::fromHeader).
io::HybonHeader packingHeader(const BuildOptions& o);

/// Extra slices around a brick layer the normals' z differences read.
inline int64_t normalHalo(const BuildOptions& o) { return o.normals ? 1 : 0; }

// The memory plan (builder_plan.cpp).
/// Level-0 slices per slab (the first slab has one more).
int64_t slabSlices(const Dims3& dims, const BuildOptions& o);
/// Layer mode gathers at most this many payload bytes before one write.
uint64_t layerChunkBytes(const BuildOptions& o);
/// The working memory of a build; `layers`: windows hold whole brick layers (layer mode).
uint64_t planMemory(const Dims3& dims, const BuildOptions& o, bool layers);
/// Whether whole brick layers fit in the budget (and plane mode is not forced).
bool layerModeFits(const Dims3& dims, const BuildOptions& o);

class Builder;
/// Reads level-0 slices [zBegin, zEnd) in slabs into the builder, the first slab ending at
/// alignAt + slabSlices + 1 (so that every slab ends on a brick layer's overlap slice), the
/// next slab read while the builder takes one (builder.cpp).
Status pushSlabs(Builder& b, const Dims3& dims, const Level0Reader& read,
                 const BuildOptions& options, size_t nativeBytes, int64_t zBegin, int64_t zEnd,
                 int64_t alignAt);

/// Streams level-0 slabs through the levels. With a PayloadWriter it cuts every level into
/// bricks and writes the store; without one it copies every level's μ and σ into `capture`
/// as the slices arrive (buildLevelsInMemory), with the same windows and kernels.
class Builder {
  public:
    Builder(ClContext& ctx, const Dims3& dims, const BuildOptions& o, PayloadWriter* writer,
            std::vector<LevelArrays>* capture, BuildShare share = {})
        : m_ctx(ctx),
          m_dims(dims),
          m_opt(o),
          m_writer(writer),
          m_capture(capture),
          m_taps(filterTaps(o.filter)),
          m_share(std::move(share)) {}

    Status init();
    /// Room for `slices` more level-0 slices at the end of level 0's window.
    float* level0Room(int64_t slices) { return room(m_L[0], slices).first; }
    /// Where the native samples of those slices go, after level0Room(); null unless level 0 is
    /// kept native.
    uint8_t* level0NativeRoom() {
        Level& L = m_L[0];
        return m_nativeBytes
                   ? L.winNative.data() + size_t(L.winCount * m_dims.sliceCount()) * m_nativeBytes
                   : nullptr;
    }
    /// The `nz` level-0 slices from z0 just written at level0Room(): background and non-finite
    /// samples become NaN, then they go through every level.
    Status pushLevel0(int64_t z0, int64_t nz);
    /// Writes the index and the header (a writer's build only).
    Result<BuildSummary> finish();

    // A build in parts (builder_parts.cpp).
    /// Room for `slices` more slices of level `n` (μ, and σ above level 0), then pushAt().
    std::pair<float*, float*> levelRoom(uint32_t n, int64_t slices) { return room(m_L[n], slices); }
    /// The `nz` slices of level `n` from z0 just written at levelRoom() go up the levels.
    Status pushAt(uint32_t n, int64_t z0, int64_t nz);
    /// The export of BuildShare::exportLast so far: μ, and σ above level 0.
    const std::vector<float>& exportedMu() const { return m_exportMu; }
    const std::vector<float>& exportedSigma() const { return m_exportSigma; }
    /// What part 0 needs of this builder's share: the summaries of the bricks it cut, its
    /// sample counts (no brick payloads, no slices).
    std::vector<uint8_t> brickSummaries() const;
    /// Part 0: takes another share's summaries (from brickSummaries()), its payloads in `part`.
    Status takeBrickSummaries(const uint8_t* bytes, size_t n, uint32_t part);
    /// Moments, collapse and the index, without writing it (finish() writes it).
    Collapsed collapseAll();

  private:
    // The slab pipeline (builder_slab.cpp).
    std::pair<float*, float*> room(Level& L, int64_t slices);
    Status pushSlab(uint32_t n, int64_t z0, int64_t nz);
    int64_t coarseSlicesReady(const Level& L, int64_t have) const;
    Status launchPlaneStats(Level& L, const ClBuffer& mu, const ClBuffer& sigma, int64_t z0,
                            int64_t nz, ClEvent* ready);
    Status launchDownsample(Level& L, const ClBuffer& mu, const ClBuffer& sigma, int64_t first,
                            int64_t count, ClEvent* ready);
    void mergePlaneStats(Level& L, int64_t z0, int64_t nz);
    void captureSlices(const Level& L, int64_t z0, int64_t nz);
    void exportSlices(const Level& L, int64_t z0, int64_t nz);
    // Brick cutting (builder_cut.cpp).
    Status cutSlices(Level& L, int64_t z0, int64_t nz);
    Status cutLayer(Level& L, int64_t layer);
    /// One brick of a complete layer into `out` as the writer takes it (packed or float).
    Status gatherBrick(const Level& L, int64_t layer, int64_t bx, int64_t by, uint8_t* out) const;
    Status layerNormals(Level& L, int64_t layer);
    /// One slice of plane mode: μ, σ (above level 0) and level 0's native samples (or null).
    struct SliceData {
        const float* mu = nullptr;
        const float* sigma = nullptr;
        const uint8_t* native = nullptr;
    };
    Status cutSlice(Level& L, int64_t z, const SliceData& d);
    void openLayer(Level& L, int64_t layer);
    Status addToLayer(Level& L, int64_t layer, const SliceData& d);
    Status closeLayer(Level& L);
    // Collapse into the index (builder_collapse.cpp).
    void aggregateMoments();
    void collapse(std::vector<io::HybonRecord>& records, BuildSummary& s);
    io::HybonHeader header() const;

    BrickInfo& brickAt(uint32_t n, int64_t bx, int64_t by, int64_t bz) {
        const Level& L = m_L[n];
        return m_L[n].bricks[static_cast<size_t>((bz * L.grid.y + by) * L.grid.x + bx)];
    }

    ClContext& m_ctx;
    Dims3 m_dims;
    BuildOptions m_opt;
    PayloadWriter* m_writer;              // null: capture instead
    std::vector<LevelArrays>* m_capture;  // buildLevelsInMemory's output
    FilterTaps m_taps;
    BuildShare m_share;
    uint32_t m_levels = 1, m_root = 0;
    uint32_t m_first = 0, m_last = 0;  // the levels this builder runs (m_share, clamped)
    std::vector<float> m_exportMu, m_exportSigma;
    std::vector<Level> m_L;
    uint64_t m_nonFinite = 0, m_background = 0;
    double m_min = INFINITY, m_max = -INFINITY;
    bool m_layerMode = false;         // whole brick layers stay in the windows (see layerModeFits)
    size_t m_nativeBytes = 0;         // level 0 kept native: its sample size; else 0
    PayloadBatch m_chunk;             // layer mode: bricks gathered for one write
    std::vector<uint16_t> m_normals;  // --normals: the layer being cut
    ClBuffer m_normalsOut;
    std::unique_ptr<WorkerPool> m_pool;
};

}  // namespace vs::hybon::detail
