// The DTHT query side (thesis §3.3.2): a memory-resident active set for (step t, value range),
// updated through the stored arrows on time steps and by whole bins on range changes, with
// optional asynchronous prefetch of the next step's arrows through a BrickLoader.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "volstream/analysis/coherence.h"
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

/// How many of a brick's active voxels lie in one bin.
struct BrickBinCount {
    int32_t bin = 0;  ///< the bin of the voxel's value; -1 for a value outside the store's range
    uint32_t count = 0;
};

/// The voxels of one leaf brick in the current active set: value per local voxel, NaN = absent.
struct ActiveBrick {
    std::vector<float> value;
    int64_t count = 0;
    /// The bins its active voxels are in, ascending, each with a count > 0; the counts sum to
    /// `count`. Kept up to date by every change, so that a bin leaving the range visits only the
    /// bricks that hold it.
    std::vector<BrickBinCount> bins;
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
    /// Optional: every read of a query goes through this loader (its cache, its coalescing with
    /// outstanding prefetches, its store), and prefetch() works. Its store must serve the sets of
    /// the same reader under `storeId` (a DthtSetStore, or a wrapper around one).
    std::shared_ptr<BrickLoader> loader;
    uint32_t storeId = 1;
    int demandPriority = 1000;  ///< priority of reads a query waits for
    /// With a loader: runs one task of the loader's executor on the calling thread, false when
    /// none is pending. A query calls it while a set it needs is not read yet, so a caller that
    /// drives the executor itself (a ManualExecutor: `[&] { return exec.runOne(); }`) does not
    /// wait forever. Empty: the query blocks on the future (the executor has its own threads).
    std::function<bool()> runPending;
    /// Optional: only the leaf bricks with grid coordinates in [lo, hi) per axis are held (a
    /// distributed render's rank: its region, plus the bricks its tiles' overlap reaches); the
    /// leaves of other bricks are skipped as the sets are applied. Sets are still read whole.
    /// Unset: every brick.
    std::optional<std::array<std::array<int64_t, 3>, 2>> region;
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
/// Every query (setTime, setRange, reload, reset) is all or nothing: when it fails (a read error,
/// a damaged set, a loader future that carries an error, a step out of range) the set is exactly
/// as before the call: time(), the bins, every voxel, voxelCount(), changedBricks() (still those
/// of the last successful call) and the outstanding prefetches. The error names the store and the
/// set. A time step or a range change undoes itself by applying the sets it applied the other way
/// round, from their bytes held until the call ends (no per-voxel record, no copy); a query that
/// reloads from stored active sets keeps the old bricks aside instead, so its peak memory is the
/// old plus the new set.
///
/// Cost of queries (S = bytes of the sets named):
/// - setTime(t ± 1): reads the two arrows of each active bin (gradual).
/// - setTime(t) otherwise: at a keyframe the stored active sets; else whichever is fewer steps of
///   (gradual steps from the current t) or (the keyframe at or before t plus the arrows up to t).
/// - setRange: bins that left are dropped from memory without reading, visiting only the bricks
///   whose bin record holds one of them (a brick holding nothing else is freed without a scan);
///   bins that entered are read
///   as active sets when t is a keyframe, otherwise rolled from the keyframe at or before t
///   (one active set plus 2·(t − keyframe) arrows per entering bin).
/// - With a loader, every set goes through it: the sets of one step (and of the next, when a
///   query rolls over several) are requested together at `demandPriority`, so its workers read
///   them in parallel, join reads a prefetch already started and keep them in its cache, while
///   the query applies them in order.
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
    /// Bricks whose contents the last successful call changed (their image tiles are stale),
    /// ascending. A failed call changes nothing, this list included.
    const std::vector<int64_t>& changedBricks() const { return m_changed; }
    /// The represented field c_t on the active voxels, NaN elsewhere (dims().count() values).
    void materialize(float* out) const;
    /// Memory held: the active bricks' values and bin records, the read arena and the undo
    /// records (what a renderer counts against its budget).
    uint64_t heldBytes() const;
    /// Debug check of every resident brick against its voxels: the count, and the bin record
    /// (each bin's count equals the voxels whose value falls in it). kInternal naming the first
    /// brick that disagrees. A pass over every resident voxel: for tests, not for queries.
    Status checkBinRecord() const;

  private:
    using Map = std::vector<std::unique_ptr<ActiveBrick>>;
    using Clock = std::chrono::steady_clock;
    /// The bytes of one set: a loader's payload, or (direct reads) a range of m_arena.
    struct SetBytes {
        std::shared_ptr<const BrickBytes> payload;
        size_t offset = 0;
        size_t size = 0;
    };
    /// A set this call applied to m_map: undone by applying it the other way (a time step's
    /// arrows are their own inverse), from the bytes kept here, so an undo reads nothing.
    struct UndoSet {
        io::DthtSetKind kind;
        int64_t t;
        int bin;
        bool add;
        uint32_t leaves;     ///< leaves applied (fewer than stored when decoding failed)
        size_t valuesBegin;  ///< first of its records in m_undoValues
        SetBytes bytes;
    };
    /// A voxel whose old value the inverse would not restore (a store whose sets disagree with
    /// each other): kept explicitly. None for a consistent store.
    struct UndoValue {
        int64_t brick;
        uint32_t index;
        float value;
    };
    /// A read requested ahead of its use by the call in progress.
    struct AheadRead {
        Future<Result<Brick>> future;
        bool cached;  ///< resident before the request: no read on this call's behalf
    };

    /// `live`: `map` is m_map (changes are tracked and, unless it was cleared, undone on error).
    Status apply(Map& map, io::DthtSetKind kind, int64_t t, int bin, bool add, QueryStats& q,
                 bool live);
    Status stepOnce(Map& map, int64_t from, int64_t to, int k0, int k1, QueryStats& q, bool live);
    Status rollFromKeyframe(Map& map, int64_t t, int k0, int k1, QueryStats& q, bool live);
    /// `keep`: the bytes stay valid until the call ends (an undo may need them); otherwise a
    /// direct read's bytes are valid until the next fetch.
    Result<SetBytes> fetch(io::DthtSetKind kind, int64_t t, int bin, QueryStats& q, bool keep);
    std::span<const uint8_t> view(const SetBytes& b) const;
    /// With a loader: requests the non-empty sets (kind, t, k0..k1) now, so that they are read in
    /// parallel (and adjacent ones together) while earlier sets are applied.
    void requestAhead(io::DthtSetKind kind, int64_t t, int k0, int k1);
    /// requestAhead for both arrows of the step from -> to.
    void requestStep(int64_t from, int64_t to, int k0, int k1);
    void waitFor(const Future<Result<Brick>>& f) const;
    /// `s` with the store and the set named (unless its message already names the set).
    Status nameSet(const Status& s, io::DthtSetKind kind, int64_t t, int bin) const;

    /// The bodies of the queries: they change m_map (undoably) and leave m_t and the bins alone.
    Status timeBody(int64_t t, QueryStats& q);
    Status loadBody(int64_t t, int k0, int k1, QueryStats& q);
    Status rangeBody(int k0, int k1, QueryStats& q);
    /// Empties m_map undoably: the old bricks move to m_saved until the call ends.
    void clearUndoably(QueryStats& q);

    /// outOfRange naming the store unless 0 <= t < steps.
    Status checkStep(int64_t t) const;
    void beginCall();
    /// Commits (time t, bins [k0, k1)) when `s` is ok, otherwise restores the state before the
    /// call and returns `s`.
    Result<QueryStats> endCall(const Status& s, QueryStats& q, Clock::time_point t0, int64_t t,
                               int k0, int k1);
    void rollback();
    void markChanged(int64_t brick);
    void dropStalePrefetch();

    std::shared_ptr<const io::DthtReader> m_reader;
    ActiveSetOptions m_options;
    analysis::EqualBins m_binning;  ///< the store's bins, for the bricks' bin records
    Map m_map;
    int64_t m_t = 0;
    int m_k0 = 0, m_k1 = 0;
    int64_t m_count = 0;
    std::vector<int64_t> m_order;
    std::vector<uint8_t> m_keep;  // options.region: 1 for the bricks held; empty = every brick
    bool holds(int64_t brick) const {
        return m_keep.empty() || m_keep[static_cast<size_t>(brick)] != 0;
    }
    std::vector<int64_t> m_changed;
    // The call in progress: bricks it changed (m_changedGen[b] == m_gen marks one), undo records,
    // the bricks of a cleared map (all null outside a call), the voxel count before it.
    uint64_t m_gen = 0;
    std::vector<uint64_t> m_changedGen;
    std::vector<int64_t> m_pending;
    std::vector<UndoSet> m_undoSets;
    std::vector<UndoValue> m_undoValues;
    Map m_saved;
    bool m_cleared = false;
    int64_t m_countBefore = 0;
    std::unordered_map<BrickKey, AheadRead, BrickKeyHash> m_ahead;
    // Direct reads land here; [0, m_arenaUsed) are kept for the undo. Reused from call to call
    // so that a time step neither allocates nor faults in fresh pages for its sets.
    std::vector<std::byte> m_arena;
    size_t m_arenaUsed = 0;
    std::unordered_map<BrickKey, Future<Result<Brick>>, BrickKeyHash> m_prefetch;
};

}  // namespace vs::dtht
