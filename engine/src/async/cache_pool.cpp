// CachePool: sharded lookup maps, one clock ring, a per-thread last-hit shortcut.
#include "volstream/async/cache_pool.h"

#include <algorithm>
#include <cstdio>
#include <unordered_map>

#include "volstream/core/check.h"

namespace vs {

struct CachePool::Entry {
    BrickKey key{};
    std::shared_ptr<const void> value;  // never reassigned: the shortcut reads it without locks
    const std::type_info* type = nullptr;
    uint64_t bytes = 0;
    size_t ringPos = 0;  // guarded by m_writeMutex
    std::atomic<bool> referenced{true};
};

// Own cache line each, so lookups on different shards do not contend on one line.
struct alignas(64) CachePool::Shard {
    mutable std::mutex mutex;
    std::unordered_map<BrickKey, std::shared_ptr<Entry>, BrickKeyHash> map;
};

namespace {

std::atomic<uint64_t> g_nextPoolId{1};

// The last entry this thread found (OpenImageIO's per-thread microcache). A weak reference, so it
// pins nothing; valid only while the pool's removal epoch is unchanged.
struct LastHit {
    uint64_t pool = 0;
    uint64_t epoch = 0;
    BrickKey key{};
    std::weak_ptr<void> entry;
};
thread_local LastHit t_lastHit;

void formatBytes(char* out, size_t size, uint64_t bytes) {
    if (bytes < 1024) {
        std::snprintf(out, size, "%llu B", static_cast<unsigned long long>(bytes));
        return;
    }
    const char* units[] = {"KiB", "MiB", "GiB", "TiB"};
    double v = static_cast<double>(bytes) / 1024.0;
    int u = 0;
    while (v >= 1024.0 && u < 3) {
        v /= 1024.0;
        ++u;
    }
    std::snprintf(out, size, "%.2f %s", v, units[u]);
}

}  // namespace

std::string CacheStats::toString() const {
    char resident[32], budget[32], peak[32];
    formatBytes(resident, sizeof resident, residentBytes);
    formatBytes(budget, sizeof budget, budgetBytes);
    formatBytes(peak, sizeof peak, peakBytes);
    const uint64_t lookups = hits + misses;
    const double rate = lookups ? 100.0 * static_cast<double>(hits) / lookups : 0.0;
    char line[320];
    std::snprintf(line, sizeof line,
                  "cache: entries=%llu resident=%s/%s peak=%s hits=%llu misses=%llu (%.1f%% hit) "
                  "insertions=%llu evictions=%llu rejected=%llu",
                  static_cast<unsigned long long>(entries), resident, budget, peak,
                  static_cast<unsigned long long>(hits), static_cast<unsigned long long>(misses),
                  rate, static_cast<unsigned long long>(insertions),
                  static_cast<unsigned long long>(evictions),
                  static_cast<unsigned long long>(rejected));
    return line;
}

CachePool::CachePool(uint64_t budgetBytes, uint32_t shards)
    : m_id(g_nextPoolId.fetch_add(1)),
      m_shards(new Shard[std::max<uint32_t>(shards, 1)]),
      m_shardCount(std::max<uint32_t>(shards, 1)),
      m_budget(budgetBytes) {}

CachePool::~CachePool() = default;

CachePool::Shard& CachePool::shardOf(const BrickKey& key) const {
    // High bits: the unordered_map buckets use the low ones.
    return m_shards[(hashBrickKey(key) >> 40) % m_shardCount];
}

bool CachePool::insertErased(const BrickKey& key, std::shared_ptr<const void> value,
                             const std::type_info& type, uint64_t bytes) {
    VS_CHECK(value != nullptr);
    std::lock_guard<std::mutex> write(m_writeMutex);
    Shard& shard = shardOf(key);
    std::shared_ptr<Entry> old;
    {
        std::lock_guard<std::mutex> lock(shard.mutex);
        auto it = shard.map.find(key);
        if (it != shard.map.end()) old = it->second;
    }
    if (old) removeLocked(old);

    // Make room first, so that with nothing pinned the budget is never exceeded at all.
    const uint64_t budget = m_budget.load(std::memory_order_relaxed);
    const uint64_t target = bytes <= budget ? budget - bytes : 0;
    if (m_bytes.load(std::memory_order_relaxed) > target) sweepLocked(target);
    if (m_bytes.load(std::memory_order_relaxed) > budget) {
        // Everything left is pinned and already over: adding more would break the invariant.
        m_rejected.fetch_add(1, std::memory_order_relaxed);
        return false;
    }

    auto entry = std::make_shared<Entry>();
    entry->key = key;
    entry->value = std::move(value);
    entry->type = &type;
    entry->bytes = bytes;
    if (!m_holes.empty()) {
        entry->ringPos = m_holes.back();
        m_holes.pop_back();
        m_ring[entry->ringPos] = entry;
    } else {
        entry->ringPos = m_ring.size();
        m_ring.push_back(entry);
    }
    {
        std::lock_guard<std::mutex> lock(shard.mutex);
        shard.map.emplace(key, entry);
    }
    const uint64_t now = m_bytes.fetch_add(bytes, std::memory_order_relaxed) + bytes;
    if (now > m_peak.load(std::memory_order_relaxed)) m_peak.store(now, std::memory_order_relaxed);
    m_entries.fetch_add(1, std::memory_order_relaxed);
    m_insertions.fetch_add(1, std::memory_order_relaxed);

    // Over only if pins kept the first sweep from making room (or the entry alone exceeds it).
    if (now > budget) sweepLocked(budget);
    return true;
}

std::shared_ptr<const void> CachePool::findErased(const BrickKey& key, const std::type_info& type) {
    LastHit& last = t_lastHit;
    const uint64_t epoch = m_epoch.load(std::memory_order_acquire);
    if (last.pool == m_id && last.epoch == epoch && last.key == key) {
        if (auto locked = last.entry.lock()) {
            auto entry = std::static_pointer_cast<Entry>(locked);
            VS_CHECK(*entry->type == type);
            entry->referenced.store(true, std::memory_order_relaxed);
            m_hits.fetch_add(1, std::memory_order_relaxed);
            return entry->value;
        }
    }
    Shard& shard = shardOf(key);
    std::shared_ptr<const void> value;
    {
        std::lock_guard<std::mutex> lock(shard.mutex);
        auto it = shard.map.find(key);
        if (it == shard.map.end()) {
            m_misses.fetch_add(1, std::memory_order_relaxed);
            return nullptr;
        }
        Entry& e = *it->second;
        VS_CHECK(*e.type == type);
        e.referenced.store(true, std::memory_order_relaxed);
        value = e.value;
        last.pool = m_id;
        last.epoch = epoch;
        last.key = key;
        last.entry = it->second;
    }
    m_hits.fetch_add(1, std::memory_order_relaxed);
    return value;
}

bool CachePool::contains(const BrickKey& key) const {
    Shard& shard = shardOf(key);
    std::lock_guard<std::mutex> lock(shard.mutex);
    return shard.map.count(key) != 0;
}

void CachePool::removeLocked(const std::shared_ptr<Entry>& entry) {
    Shard& shard = shardOf(entry->key);
    {
        std::lock_guard<std::mutex> lock(shard.mutex);
        auto it = shard.map.find(entry->key);
        if (it != shard.map.end() && it->second == entry) shard.map.erase(it);
    }
    m_epoch.fetch_add(1, std::memory_order_release);
    m_ring[entry->ringPos].reset();
    m_holes.push_back(entry->ringPos);
    m_bytes.fetch_sub(entry->bytes, std::memory_order_relaxed);
    m_entries.fetch_sub(1, std::memory_order_relaxed);
}

void CachePool::sweepLocked(uint64_t target) {
    // Two full turns: the first may only clear reference bits, the second then evicts.
    const size_t limit = 2 * m_ring.size();
    for (size_t step = 0; step < limit && m_bytes.load(std::memory_order_relaxed) > target;
         ++step) {
        if (m_hand >= m_ring.size()) m_hand = 0;
        const size_t pos = m_hand++;
        Entry* e = m_ring[pos].get();
        if (!e) continue;
        Shard& shard = shardOf(e->key);
        {
            // Under the shard lock no lookup can be copying the value, so use_count() == 1 means
            // nobody outside the pool holds it.
            std::lock_guard<std::mutex> lock(shard.mutex);
            if (e->value.use_count() > 1) continue;                                  // pinned
            if (e->referenced.exchange(false, std::memory_order_relaxed)) continue;  // 2nd chance
            shard.map.erase(e->key);
        }
        m_epoch.fetch_add(1, std::memory_order_release);
        m_bytes.fetch_sub(e->bytes, std::memory_order_relaxed);
        m_entries.fetch_sub(1, std::memory_order_relaxed);
        m_evictions.fetch_add(1, std::memory_order_relaxed);
        m_ring[pos].reset();  // e is gone from here on
        m_holes.push_back(pos);
    }
}

bool CachePool::erase(const BrickKey& key) {
    std::lock_guard<std::mutex> write(m_writeMutex);
    Shard& shard = shardOf(key);
    std::shared_ptr<Entry> entry;
    {
        std::lock_guard<std::mutex> lock(shard.mutex);
        auto it = shard.map.find(key);
        if (it == shard.map.end()) return false;
        entry = it->second;
    }
    removeLocked(entry);
    return true;
}

void CachePool::clear() {
    std::lock_guard<std::mutex> write(m_writeMutex);
    for (uint32_t i = 0; i < m_shardCount; ++i) {
        std::lock_guard<std::mutex> lock(m_shards[i].mutex);
        m_shards[i].map.clear();
    }
    m_epoch.fetch_add(1, std::memory_order_release);
    m_ring.clear();
    m_holes.clear();
    m_hand = 0;
    m_bytes.store(0, std::memory_order_relaxed);
    m_entries.store(0, std::memory_order_relaxed);
}

void CachePool::setBudget(uint64_t budgetBytes) {
    std::lock_guard<std::mutex> write(m_writeMutex);
    m_budget.store(budgetBytes, std::memory_order_relaxed);
    sweepLocked(budgetBytes);
}

CacheStats CachePool::stats() const {
    CacheStats s;
    s.hits = m_hits.load(std::memory_order_relaxed);
    s.misses = m_misses.load(std::memory_order_relaxed);
    s.insertions = m_insertions.load(std::memory_order_relaxed);
    s.evictions = m_evictions.load(std::memory_order_relaxed);
    s.rejected = m_rejected.load(std::memory_order_relaxed);
    s.entries = m_entries.load(std::memory_order_relaxed);
    s.residentBytes = m_bytes.load(std::memory_order_relaxed);
    s.peakBytes = m_peak.load(std::memory_order_relaxed);
    s.budgetBytes = m_budget.load(std::memory_order_relaxed);
    return s;
}

}  // namespace vs
