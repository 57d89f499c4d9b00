// Brick classification and its cache: which bricks of a level a frame draws, and the empty space
// inside each drawn brick (sheets and cells where nothing can show), from a per-brick summary
// that does not depend on the transfer function (computed once per brick version).
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <unordered_map>
#include <vector>

#include "tile_cache.h"
#include "volstream/core/types.h"
#include "volstream/kernels/shared/render.h"
#include "volstream/render/render_source.h"
#include "volstream/render/table_bound.h"

namespace vs::render {

/// One brick of the level that may be drawn.
struct BrickRef {
    int64_t b[3] = {0, 0, 0};
    int64_t linear = 0;
    Box3 box, own;       // stored (overlap included) and owned voxels
    SourceBrick source;  // what the source said of it: uniform value, or payload key; version
    bool uniform() const { return source.kind == BrickClass::kUniform; }
    int rect[4] = {0, 0, 0, 0};
    uint64_t identity = 0;  // the tile's full cache identity
    std::shared_ptr<const TileImage> tile;
};

/// What a tile's brick can show, classified against the transfer function and the isovalues.
/// A value span [lo, hi] can show something when it meets the visible interval [vis0, vis1]
/// (widened by one table step, over which the sampled 1D table ramps to zero, and in Gaussian
/// mode by 3 max sigma, where the table's weight is not negligible), or holds an isovalue.
///
/// Spans that stay at or beyond an end of the table's range where the function is transparent
/// (a CT's air at its minimum under a ramp that starts there) show nothing when sigma is 0: the
/// kernels clamp such a sample to the table's first (or last) entry, which is exactly zero, so
/// that widening by a step does not apply to them.
struct Classifier {
    double vis0 = 0, vis1 = -1;  // already widened
    // Values <= clearAtOrBelow (>= clearAtOrAbove) read an exactly transparent end entry.
    double clearAtOrBelow = -std::numeric_limits<double>::infinity();
    double clearAtOrAbove = std::numeric_limits<double>::infinity();
    bool gaussian = false;
    const VsRenderFrame* f = nullptr;
    // With an opacity floor in Gaussian mode: what the table can give at most must exceed it.
    const TableOpacityBound* alphaMax = nullptr;
    float floor = 0.0f;
    bool isoIn(float lo, float hi) const;
    bool visible(float lo, float hi, float sigma) const;
    /// A hash of everything the classes depend on (`table`: the (mu, sigma) table's identity).
    uint64_t identity(uint64_t table) const;
};

/// What a brick holds, independent of the transfer function, so computed once per brick (and
/// kept in the pool next to it): per sheet of each axis the span of mu and the largest sigma,
/// and per cell (VS_RENDER_CELL = C voxels a side) of the owned voxels the same over every voxel
/// a sample owned by the cell reads — its bilinear corners, voxels [Cc, Cc + C] per axis, inside
/// the payload box's disjoint cells c and c + 1 (C >= 2). Isosurface crossings reach a voxel
/// further (classifyCells takes cells c - 1 and c together for them).
struct BrickSummary {
    uint64_t identity = 0;
    std::array<std::vector<float>, 3> sheetLo, sheetHi, sheetSigma;
    int64_t cells[3] = {0, 0, 0};  // owned cells per axis
    std::vector<float> cellLo, cellHi, cellSigma;
    size_t bytes() const;
};

/// The summary of a staged brick (`mu`: mu per voxel, or (mu, sigma) pairs when hasSigma).
std::shared_ptr<BrickSummary> summarize(const BrickRef& r, const float* mu, bool hasSigma);

/// Empty space inside a drawn brick, classified from its summary against one classifier: per
/// axis the sheet mask that axis' tiles use (sheet k kept when it or the cell to sheet k+1 can
/// show something), one bit per cell of the owned voxels, and the owned voxels of the kept
/// cells' bounding box (empty when no cell is kept). Independent of the view, so kept across
/// frames while the transfer function, mode and isovalues stay (a camera move re-renders every
/// tile but classifies nothing).
struct CellClasses {
    Box3 kept;
    uint32_t sheetMask[3][4] = {};
    std::vector<uint32_t> bits;
};

CellClasses classifyCells(const BrickRef& r, const BrickSummary& sum, const Classifier& cls);

/// The tile's share of its brick's classes: the sheet mask of its major axis and its cell bits
/// (appended to `cellBits`; VS_TILE_CELLS). Returns the kept box (empty: nothing can show).
Box3 classifyBrick(const BrickRef& r, VsRenderTile& t, const CellClasses* classes,
                   const Classifier& cls, std::vector<uint32_t>& cellBits);

/// Cell classes per brick summary, for one classifier at a time.
class CellClassCache {
  public:
    /// Forgets everything when the classifier changed (or the cache reached its byte limit).
    void use(uint64_t classifierIdentity);
    const CellClasses* find(uint64_t summaryIdentity) const;
    const CellClasses& insert(uint64_t summaryIdentity, CellClasses classes);
    /// What the classes hold, counted against the renderer's memory budget.
    size_t bytes() const { return m_bytes; }
    /// Past this many bytes the next use() starts afresh (the classes of one frame always stay).
    void setLimit(size_t bytes) { m_limit = bytes; }

  private:
    static size_t bytesOf(const CellClasses& c) {
        return sizeof(CellClasses) + c.bits.capacity() * sizeof(uint32_t) + 32;  // + map node
    }
    std::unordered_map<uint64_t, CellClasses> m_classes;
    uint64_t m_for = 0;
    size_t m_bytes = 0;
    size_t m_limit = size_t(64) << 20;
};

}  // namespace vs::render
