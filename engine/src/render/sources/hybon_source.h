// A .hybon store as a render source: records classify bricks, payloads come through the async
// BrickLoader (reads start at prefetch and run on the workers while the renderer draws). The
// reads run ahead of staging by a window of bytes, an eighth of the pool's budget: a read brick
// is held by its future until it is staged, so an unbounded read-ahead would hold a frame's
// whole payload outside the budget (a level-0 frame of an 8 GiB store grew the resident set by
// 400 MiB past a 256 MiB budget). What the window holds counts in heldBytes().
#pragma once

#include <deque>
#include <string>
#include <unordered_map>
#include <unordered_set>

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
    AheadStats prefetchAhead(uint32_t level, const std::vector<BrickKey>& keys,
                             uint64_t maxBytes) override;
    Result<uint64_t> stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                           float* out) override;
    uint64_t heldBytes() const override { return m_pendingBytes; }
    uint64_t storageBytesRead() const override { return m_loader->stats().bytesRead; }

  private:
    HybonSource() = default;
    /// Requests the next prefetched keys while the window has room (at least one read ahead).
    void topUp();
    /// A brick's decoded payload bytes, from its record (the window's unit).
    uint64_t payloadBytes(const BrickKey& key) const;

    std::shared_ptr<hybon::HybonStore> m_store;
    std::shared_ptr<BrickLoader> m_loader;
    std::shared_ptr<CachePool> m_pool;  // its budget sizes the window
    struct Pending {
        Future<Result<Brick>> future;
        uint64_t bytes = 0;
    };
    std::unordered_map<BrickKey, Pending, BrickKeyHash> m_pending;  // requested, not staged
    std::deque<BrickKey> m_ahead;                                   // prefetched, not requested
    std::unordered_set<BrickKey, BrickKeyHash> m_staged;  // staged since the last prefetch
    uint64_t m_pendingBytes = 0;
    HostBuffer<float> m_scratch;
};

}  // namespace vs::render
