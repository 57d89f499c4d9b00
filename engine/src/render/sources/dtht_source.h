// A .dtht store as a render source: the active set of (step, value range), materialised into one
// field (over every brick, or over a distributed rank's region and the brick layer its overlap
// reads); a time step or range change gives new versions to just the bricks it changed.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "volstream/dtht/active_set.h"
#include "volstream/io/dtht_format.h"
#include "volstream/render/render_source.h"

namespace vs::render {

class DthtSource final : public RenderSource {
  public:
    static Result<std::shared_ptr<DthtSource>> open(const std::string& path, int64_t time,
                                                    std::optional<std::array<double, 2>> range);

    uint32_t levels() const override { return 1; }
    Dims3 levelDims(uint32_t) const override { return m_reader->header().dims; }
    std::pair<double, double> valueRange() const override {
        return {m_reader->header().rangeMin, m_reader->header().rangeMax};
    }
    std::array<double, 3> spacing() const override { return m_reader->header().spacing; }
    std::array<double, 3> origin() const override { return m_reader->header().origin; }
    uint32_t brickSize() const override { return uint32_t(m_reader->header().brick); }

    Result<SourceBrick> classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                 uint32_t visCode) override;
    Result<uint64_t> stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                           float* out) override;

    /// A tile must stay valid behind changed bricks for step-to-step reuse.
    bool occlusionAllowed() const override { return false; }
    /// The materialised field, the brick versions and the active set's own storage.
    uint64_t heldBytes() const override;
    bool timeVarying() const override { return true; }
    int64_t time() const override { return m_active->time(); }
    Status setTime(int64_t t) override;
    Status setRange(double lo, double hi) override;
    double takeUpdateMs() override;
    /// Holds only the region's bricks and the + neighbours its tiles' overlap reads: a new
    /// active set restricted to them, loaded at the current step and range, and a field over
    /// their voxels alone.
    Status setRegion(const std::optional<BrickRegion>& region) override;

  private:
    DthtSource() = default;
    /// After a query: new versions for the bricks it changed, copied into the field.
    void updateActive();

    std::shared_ptr<io::DthtReader> m_reader;
    std::unique_ptr<dtht::ActiveSet> m_active;
    std::vector<uint64_t> m_brickVersion;
    uint64_t m_versionCounter = 1;
    /// Loads the active set at (time, range) for `region` (null: every brick) and materialises
    /// its field; on failure nothing changes.
    Status load(int64_t time, std::array<double, 2> range,
                const std::optional<BrickRegion>& region);

    /// Writes brick `index` of the active set (NaN where absent) into m_field.
    void copyBrick(int64_t index);

    std::vector<float> m_field;  // the active set over m_fieldBox, materialised (NaN = not active)
    Box3 m_fieldBox;             // the voxels m_field covers: all of them, or a region's
    std::array<double, 2> m_range{0, 0};  // the value range asked for
    std::optional<BrickRegion> m_region;
    double m_updateMs = 0;
};

}  // namespace vs::render
