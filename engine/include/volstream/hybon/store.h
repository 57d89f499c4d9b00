// Reading a .hybon store: bricks by (level, position) through the async BrickLoader (HybonStore is
// a BrickStore), the branch-on-need lookup that falls back to collapsed ancestors, listing bricks
// by visualization code without touching payloads, and level extraction.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "volstream/async/brick_store.h"
#include "volstream/core/status.h"
#include "volstream/io/hybon_format.h"

namespace vs::hybon {

/// A decoded brick: its box at its level and μ / σ per stored voxel (x fastest, overlap included).
struct HybonBrick {
    uint32_t level = 0;
    Box3 box;
    std::vector<float> mu, sigma;  ///< sigma is all 0 at level 0
    /// Quantized normals (io::hybonDecodeNormal) when the store has them, else empty.
    std::vector<uint16_t> normals;
};

/// Where a brick position's data lives.
struct BrickLookup {
    int64_t record = -1;  ///< the record that covers it (the brick or a collapsed ancestor)
    bool exact = false;   ///< the record is the brick itself
};

class HybonStore : public BrickStore {
  public:
    static Result<std::shared_ptr<HybonStore>> open(const std::string& path, uint32_t storeId = 0);

    const io::HybonFile& file() const { return *m_file; }
    const io::HybonHeader& header() const { return m_file->header(); }
    uint32_t storeId() const { return m_storeId; }
    Dims3 levelDims(uint32_t level) const;
    Dims3 brickGrid(uint32_t level) const;

    /// The key the loader uses for brick (level, bx, by, bz): index = its node index.
    BrickKey key(uint32_t level, int64_t bx, int64_t by, int64_t bz) const;
    /// The record covering a brick position: itself, or the uniform/background leaf above it.
    /// record = -1 when the position is outside the grid.
    BrickLookup lookup(uint32_t level, int64_t bx, int64_t by, int64_t bz) const;

    /// Records of `level` whose histogram code meets `visCode` (code & vis != 0), payload unread.
    std::vector<size_t> bricksMatching(uint32_t level, uint32_t visCode) const;
    /// The visualization code of a value interval (an isovalue: lo == hi).
    uint32_t visualizationCode(double lo, double hi) const;

    /// Decodes record `i` (it must have a payload).
    Result<HybonBrick> readBrick(size_t i) const;
    /// Views a loader Brick from this store as decoded floats (μ plane then σ plane per z).
    static Status unpack(const Brick& brick, const io::HybonHeader& h, HybonBrick& out);

    // BrickStore
    Result<Brick> read(const BrickKey& key) override;
    uint64_t byteSizeHint(const BrickKey& key) const override;

  private:
    HybonStore() = default;
    std::unique_ptr<io::HybonFile> m_file;
    uint32_t m_storeId = 0;
};

/// μ and σ of one whole level, background NaN, read brick by brick through a BrickLoader.
struct ExtractedLevel {
    Dims3 dims;
    std::vector<float> mu, sigma;
    uint64_t bricksRead = 0;
    uint64_t bytesRead = 0;
};
/// Refuses levels over `maxVoxels` before allocating.
Result<ExtractedLevel> extractLevel(std::shared_ptr<HybonStore> store, uint32_t level,
                                    int threads = 2, int64_t maxVoxels = int64_t(1) << 32);
/// Slices [z0, z0 + nz) of one level (dims {x, y, nz}), reading only the brick layers they
/// touch: how exports stream a level larger than memory.
Result<ExtractedLevel> extractSlab(std::shared_ptr<HybonStore> store, uint32_t level, int64_t z0,
                                   int64_t nz, int threads = 2,
                                   int64_t maxVoxels = int64_t(1) << 32);

/// Level 0 as the store keeps its samples (HybonHeader::level0Type, before level0Scale and
/// level0Offset): the input's own integers or doubles where it kept them, float32 otherwise.
struct NativeLevel0 {
    Dims3 dims;
    ScalarType type = ScalarType::kFloat32;
    std::vector<uint8_t> samples;  ///< dims.count() samples of `type`, x fastest
};
/// Level 0's native samples, read brick by brick (HybonFile::readPacked). Background leaves hold
/// the background's raw value (NaN for a floating type). Refused for bricks a lossy codec coded
/// and for uniform leaves (built with ε > 0), which have no samples of their own.
Result<NativeLevel0> extractLevel0Native(const HybonStore& store, int64_t maxVoxels = int64_t(1)
                                                                                      << 32);

}  // namespace vs::hybon
