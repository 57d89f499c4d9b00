// CachePool: one byte budget for every cached item (bricks, DTHT sets, image tiles), sharded for
// concurrent lookups, evicted by clock sweep (TensorStore's CachePool, OpenImageIO's ImageCache).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <typeinfo>
#include <vector>

#include "volstream/async/brick.h"

namespace vs {

/// A snapshot of the pool's counters (each read atomically; the set is not one instant).
struct CacheStats {
    uint64_t hits = 0;        ///< find() calls that returned a value
    uint64_t misses = 0;      ///< find() calls that did not
    uint64_t insertions = 0;  ///< entries added (including replacements)
    uint64_t evictions = 0;   ///< entries removed by the clock sweep
    uint64_t rejected = 0;    ///< inserts refused because pinned entries already fill the budget
    uint64_t entries = 0;
    uint64_t residentBytes = 0;
    uint64_t peakBytes = 0;  ///< highest residentBytes ever
    uint64_t budgetBytes = 0;

    /// "cache: entries=12 resident=1.50 MiB/4.00 MiB peak=3.90 MiB hits=10 misses=3 (76.9% hit)
    /// ..."
    std::string toString() const;
};

/// A byte-budgeted map from BrickKey to immutable shared values of any type (one type per
/// BrickKind). Thread-safe. Lookups lock one of `shards` mutexes; inserts, erases and the sweep
/// are serialised by one more mutex (they run at I/O rate, lookups at render rate).
///
/// Pinning: an entry is pinned while anyone outside the pool holds its value (use_count > 1);
/// pinned entries are never evicted. Holding a Brick pins its entry.
///
/// Eviction: clock sweep (second chance) in one ring over all shards, so the order does not depend
/// on sharding. An entry starts referenced; find() marks it referenced again. The hand clears a
/// referenced entry's bit and moves on, evicts an unreferenced unpinned one, skips pinned ones.
///
/// Budget invariant: at every instant residentBytes <= budget + the size of the most recently
/// inserted entry. insert() first evicts to make room (so with nothing pinned the pool never goes
/// over budget at all); if pinned entries prevent that it still adds the entry, going over by at
/// most that entry, and then sweeps again; an insert that finds the pool still over budget (all of
/// it pinned) is refused (returns false, counted as rejected) instead of going further over.
class CachePool {
  public:
    /// `shards` lookup shards (at least 1).
    explicit CachePool(uint64_t budgetBytes, uint32_t shards = 16);
    ~CachePool();
    CachePool(const CachePool&) = delete;
    CachePool& operator=(const CachePool&) = delete;

    /// Caches `value` under `key`, charged `bytes`, replacing any entry of that key. False when
    /// refused (see the budget invariant); the caller's value is unaffected either way.
    template <typename T>
    bool insert(const BrickKey& key, std::shared_ptr<const T> value, uint64_t bytes) {
        return insertErased(key, std::shared_ptr<const void>(std::move(value)), typeid(T), bytes);
    }

    /// The cached value, or null (counts a hit or a miss; marks the entry referenced). Asking for
    /// a different T than the key was inserted with is a programmer error (VS_CHECK).
    template <typename T>
    std::shared_ptr<const T> find(const BrickKey& key) {
        return std::static_pointer_cast<const T>(findErased(key, typeid(T)));
    }

    /// Whether `key` is resident, without touching counters or the reference bit.
    bool contains(const BrickKey& key) const;
    /// Removes `key`; true if it was there. Holders of the value keep it.
    bool erase(const BrickKey& key);
    /// Removes everything (holders keep their values; they stop being charged).
    void clear();

    /// Changes the budget and sweeps down to it as far as pins allow.
    void setBudget(uint64_t budgetBytes);
    uint64_t budget() const { return m_budget.load(std::memory_order_relaxed); }
    uint64_t residentBytes() const { return m_bytes.load(std::memory_order_relaxed); }
    CacheStats stats() const;

  private:
    struct Entry;
    struct Shard;

    bool insertErased(const BrickKey& key, std::shared_ptr<const void> value,
                      const std::type_info& type, uint64_t bytes);
    std::shared_ptr<const void> findErased(const BrickKey& key, const std::type_info& type);
    Shard& shardOf(const BrickKey& key) const;
    /// Sweeps until residentBytes <= target or two full turns found nothing to evict.
    void sweepLocked(uint64_t target);
    /// Unlinks `entry` from its shard and the ring; caller holds m_writeMutex.
    void removeLocked(const std::shared_ptr<Entry>& entry);

    const uint64_t m_id;  // distinguishes pools in the per-thread last-hit shortcut
    std::unique_ptr<Shard[]> m_shards;
    const uint32_t m_shardCount;

    std::mutex m_writeMutex;  // inserts, erases, the ring and the hand
    std::vector<std::shared_ptr<Entry>> m_ring;
    std::vector<size_t> m_holes;  // free ring slots, reused last-freed first
    size_t m_hand = 0;

    std::atomic<uint64_t> m_budget;
    std::atomic<uint64_t> m_bytes{0};
    std::atomic<uint64_t> m_peak{0};
    std::atomic<uint64_t> m_entries{0};
    std::atomic<uint64_t> m_epoch{0};  // bumped on every removal; invalidates per-thread shortcuts
    std::atomic<uint64_t> m_hits{0}, m_misses{0}, m_insertions{0}, m_evictions{0}, m_rejected{0};
};

}  // namespace vs
