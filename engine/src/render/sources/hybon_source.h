// A .hybon store as a render source: records classify bricks, payloads come through the async
// BrickLoader (reads start at prefetch and run on the workers while the renderer draws).
#pragma once

#include <string>
#include <unordered_map>

#include "volstream/async/brick_loader.h"
#include "volstream/core/host_buffer.h"
#include "volstream/hybon/store.h"
#include "volstream/render/render_source.h"

namespace vs::render {

class HybonSource final : public RenderSource {
  public:
    static Result<std::shared_ptr<HybonSource>> open(const std::string& path,
                                                     const SourceResources& resources);
    ~HybonSource() override;

    uint32_t levels() const override { return m_store->header().levels; }
    Dims3 levelDims(uint32_t level) const override { return m_store->levelDims(level); }
    std::pair<double, double> valueRange() const override {
        return {m_store->header().valueMin, m_store->header().valueMax};
    }
    std::array<double, 3> spacing() const override { return m_store->header().spacing; }
    std::array<double, 3> origin() const override { return m_store->header().origin; }
    uint32_t brickSize() const override { return m_store->header().brickSize; }

    Result<SourceBrick> classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                 uint32_t visCode) override;
    void prefetch(uint32_t level, const std::vector<BrickKey>& keys) override;
    Result<uint64_t> stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                           float* out) override;

  private:
    HybonSource() = default;
    std::shared_ptr<hybon::HybonStore> m_store;
    std::shared_ptr<BrickLoader> m_loader;
    std::unordered_map<BrickKey, Future<Result<Brick>>, BrickKeyHash> m_pending;
    HostBuffer<float> m_scratch;
};

}  // namespace vs::render
