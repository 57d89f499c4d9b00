// The DTHT query side (thesis §3.3.2): a memory-resident active set for (step t, value range),
// updated through the stored arrows on time steps and by whole bins on range changes, with
// optional asynchronous prefetch of the next step's arrows through a BrickLoader.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "volstream/async/brick_loader.h"
#include "volstream/async/brick_store.h"
#include "volstream/core/status.h"
#include "volstream/io/dtht_format.h"

namespace vs::dtht {

/// What one query did. Bytes count whole stored sets (leaves and directories).
struct QueryStats {
    std::string kind;   ///< "gradual", "abrupt", "keyframe", "range", "direct", "none"
    int64_t added = 0;  ///< voxels inserted (a voxel that changes value counts in both)
    int64_t removed = 0;
    uint64_t bytesRead = 0;     ///< read from the store during this call
    uint64_t bytesCached = 0;   ///< served from the prefetch cache instead
    int64_t setsRead = 0;       ///< stored sets decoded (from disk or cache)
    int64_t bricksTouched = 0;  ///< distinct leaf bricks whose contents changed
    double ms = 0;

    QueryStats& operator+=(const QueryStats& o);
};

/// The voxels of one leaf brick in the current active set: value per local voxel, NaN = absent.
struct ActiveBrick {
    std::vector<float> value;
    int64_t count = 0;
};

/// Names a stored set as a loader/cache key: level = set kind, index = t × bins + bin.
BrickKey dthtSetKey(uint32_t storeId, io::DthtSetKind kind, int64_t t, int bin, int bins);

/// The store's sets as a BrickStore, so a BrickLoader can fetch them on worker threads.
class DthtSetStore final : public BrickStore {
  public:
    DthtSetStore(std::shared_ptr<const io::DthtReader> reader, uint32_t storeId)
        : m_reader(std::move(reader)), m_storeId(storeId) {}
    Result<Brick> read(const BrickKey& key) override;
    bool adjacent(const BrickKey& prev, const BrickKey& next) const override;
    uint64_t byteSizeHint(const BrickKey& key) const override;
    uint32_t storeId() const { return m_storeId; }

  private:
    Result<const io::DthtSetEntry*> entryOf(const BrickKey& key) const;
    std::shared_ptr<const io::DthtReader> m_reader;
    uint32_t m_storeId;
};

struct ActiveSetOptions {
    /// Optional: reads go through this loader (and its cache), enabling prefetch(). Its store must
    /// be a DthtSetStore over the same reader with `storeId`.
    std::shared_ptr<BrickLoader> loader;
    uint32_t storeId = 1;
    int demandPriority = 1000;  ///< priority of reads a query waits for
};

/// What prefetch() did.
struct PrefetchStats {
    int64_t requested = 0;  ///< new requests issued
    int64_t kept = 0;       ///< earlier requests still wanted
    int64_t cancelled = 0;  ///< earlier requests dropped as stale
    uint64_t bytes = 0;     ///< bytes of the sets wanted (requested + kept)
    int64_t skippedForBudget = 0;
};

/// The current active set: all voxels v with bin(c_t(v)) in the bins overlapping [lo, hi], with
/// their represented values c_t(v), held per leaf brick of the store's octree. Not thread-safe.
///
/// Cost of queries (S = bytes of the sets named):
/// - setTime(t ± 1): reads the two arrows of each active bin (gradual).
/// - setTime(t) otherwise: at a keyframe the stored active sets; else whichever is fewer steps of
///   (gradual steps from the current t) or (the keyframe at or before t plus the arrows up to t).
/// - setRange: bins that left are dropped from memory without reading; bins that entered are read
///   as active sets when t is a keyframe, otherwise rolled from the keyframe at or before t
///   (one active set plus 2·(t − keyframe) arrows per entering bin).
class ActiveSet {
  public:
    explicit ActiveSet(std::shared_ptr<const io::DthtReader> store, ActiveSetOptions options = {});

    const io::DthtHeader& header() const { return m_reader->header(); }
    int64_t time() const { return m_t; }
    /// Active bins [first, last) (first == last: none).
    int binFirst() const { return m_k0; }
    int binLast() const { return m_k1; }
    /// The bins overlapping [lo, hi] (empty when lo > hi or outside the value range).
    std::pair<int, int> binsFor(double lo, double hi) const;

    /// Moves to step t (0-based) keeping the range.
    Result<QueryStats> setTime(int64_t t);
    /// Changes the value range keeping the step.
    Result<QueryStats> setRange(double lo, double hi);
    /// Discards everything and reloads step t from the store as the thesis' direct loading does
    /// (stored active sets, rolled from the keyframe where t has none).
    Result<QueryStats> reload(int64_t t);
    /// Discards everything and loads step t for [lo, hi] in one go (a first, abrupt query).
    Result<QueryStats> reset(int64_t t, double lo, double hi);

    /// Requests, on the loader's workers, the arrows that the step t + direction (±1) will need
    /// for the active bins, nearest bins first, until `byteBudget`; cancels earlier prefetches
    /// that are no longer wanted. A no-op without a loader.
    PrefetchStats prefetch(int direction, uint64_t byteBudget);
    /// Cancels every outstanding prefetch.
    int64_t cancelPrefetch();
    int64_t prefetchesOutstanding() const { return static_cast<int64_t>(m_prefetch.size()); }

    int64_t voxelCount() const { return m_count; }
    /// Brick `index` (linear brick index), or null when none of its voxels is active.
    const ActiveBrick* brick(int64_t index) const;
    /// Non-empty bricks in octree (depth-first) order.
    std::vector<int64_t> bricks() const;
    /// Bricks whose contents the last call changed (their image tiles are stale), ascending.
    const std::vector<int64_t>& changedBricks() const { return m_changed; }
    /// The represented field c_t on the active voxels, NaN elsewhere (dims().count() values).
    void materialize(float* out) const;

  private:
    using Map = std::vector<std::unique_ptr<ActiveBrick>>;
    Status apply(Map& map, io::DthtSetKind kind, int64_t t, int bin, bool add, QueryStats& q,
                 bool trackChanges);
    Status stepOnce(Map& map, int64_t from, int64_t to, int k0, int k1, QueryStats& q, bool track);
    Status rollFromKeyframe(Map& map, int64_t t, int k0, int k1, QueryStats& q, bool track);
    Result<std::shared_ptr<const BrickBytes>> fetch(io::DthtSetKind kind, int64_t t, int bin,
                                                    QueryStats& q);
    void clear(QueryStats& q);
    /// outOfRange naming the store unless 0 <= t < steps.
    Status checkStep(int64_t t) const;
    void beginCall();
    void endCall(QueryStats& q, std::chrono::steady_clock::time_point t0);
    void markChanged(int64_t brick);
    void dropStalePrefetch();

    std::shared_ptr<const io::DthtReader> m_reader;
    ActiveSetOptions m_options;
    Map m_map;
    int64_t m_t = 0;
    int m_k0 = 0, m_k1 = 0;
    int64_t m_count = 0;
    std::vector<int64_t> m_order;
    std::vector<uint8_t> m_changedFlag;
    std::vector<int64_t> m_changed;
    std::unordered_map<BrickKey, Future<Result<Brick>>, BrickKeyHash> m_prefetch;
};

}  // namespace vs::dtht
