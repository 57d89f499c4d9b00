// A volume held in the caller's memory as a render source (what embedding applications and the
// Python module draw): level 0 is read in place; the coarse (mu, sigma) levels are built in memory
// by the HYBON builder's kernels on first use, so its images equal those of a HYBON store built
// from the same samples (same brick size and filter, epsilon 0, no background, codec none).
#pragma once

#include <array>
#include <memory>
#include <mutex>
#include <vector>

#include "volstream/hybon/builder.h"
#include "volstream/io/hybon_format.h"
#include "volstream/render/render_source.h"

namespace vs {
class ClContext;
}

namespace vs::render {

/// The caller's samples: dims.count() float32 values, x fastest. NaN samples are not drawn.
struct MemoryVolume {
    Dims3 dims;
    const float* samples = nullptr;  ///< owned by the caller; must outlive the source
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
};

struct MemorySourceOptions {
    uint32_t brickSize = 32;  ///< B: a power of two, 8 to 128
    io::HybonFilter filter = io::HybonFilter::kBox;
};

class MemorySource final : public RenderSource {
  public:
    /// `ctx` builds the coarse levels and must outlive the source.
    static Result<std::shared_ptr<MemorySource>> create(ClContext& ctx, const MemoryVolume& volume,
                                                        const MemorySourceOptions& options = {});

    /// Call after changing the samples: every brick gets a new version (no stale tile is drawn),
    /// the value range is measured again and the coarse levels are rebuilt on their next use.
    void bumpVersion();
    /// Starts at 1; bumpVersion() adds one.
    uint64_t version() const { return m_version; }
    uint64_t contentVersion() const override { return m_version; }
    /// Whether the coarse levels are built for the current version (tests, statistics).
    bool coarseLevelsBuilt() const { return !m_levels.empty(); }
    /// The coarse levels built so far (the caller's level 0 is not counted: it is theirs).
    uint64_t heldBytes() const override;

    uint32_t levels() const override { return m_levelCount; }
    Dims3 levelDims(uint32_t level) const override;
    std::pair<double, double> valueRange() const override { return m_range; }
    std::array<double, 3> spacing() const override { return m_volume.spacing; }
    std::array<double, 3> origin() const override { return m_volume.origin; }
    uint32_t brickSize() const override { return m_options.brickSize; }

    Result<SourceBrick> classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                 uint32_t visCode) override;
    Result<uint64_t> stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                           float* out) override;

  private:
    MemorySource(ClContext& ctx, const MemoryVolume& volume, const MemorySourceOptions& options)
        : m_ctx(ctx), m_volume(volume), m_options(options) {}
    /// The value range and level-0 codes for the current samples.
    void measure();
    /// Every level's (mu, sigma) and codes, built once per version.
    Status ensureLevels();

    ClContext& m_ctx;
    MemoryVolume m_volume;
    MemorySourceOptions m_options;
    uint32_t m_levelCount = 1;
    uint64_t m_version = 1;
    std::pair<double, double> m_range{0.0, 0.0};
    std::vector<uint32_t> m_level0Codes;       // per level-0 brick, grid order
    std::vector<hybon::LevelArrays> m_levels;  // empty until a coarse level is used
};

}  // namespace vs::render
