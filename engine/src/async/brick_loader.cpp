// BrickLoader: the request table, the priority queue and the read tasks.
#include "volstream/async/brick_loader.h"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <exception>
#include <map>
#include <mutex>
#include <unordered_map>
#include <utility>
#include <vector>

namespace vs {

const char* residencyName(Residency r) {
    switch (r) {
        case Residency::kOnDisk:
            return "OnDisk";
        case Residency::kLoading:
            return "Loading";
        case Residency::kHost:
            return "Host";
        case Residency::kDevice:
            return "Device";
        case Residency::kFailed:
            return "Failed";
    }
    return "Unknown";
}

std::string BrickLoaderStats::toString() const {
    char line[400];
    std::snprintf(
        line, sizeof line,
        "loader: requested=%llu hits=%llu coalesced=%llu rejected=%llu cancelled=%llu "
        "read=%llu calls=%llu failed=%llu bytes=%.2f MiB queued=%llu in-flight=%llu",
        static_cast<unsigned long long>(requested), static_cast<unsigned long long>(cacheHits),
        static_cast<unsigned long long>(coalesced), static_cast<unsigned long long>(rejected),
        static_cast<unsigned long long>(cancelled), static_cast<unsigned long long>(read),
        static_cast<unsigned long long>(readCalls), static_cast<unsigned long long>(failed),
        static_cast<double>(bytesRead) / (1024.0 * 1024.0), static_cast<unsigned long long>(queued),
        static_cast<unsigned long long>(inFlight));
    return line;
}

namespace {

using BrickPromise = Promise<Result<Brick>>;
using BrickFuture = Future<Result<Brick>>;

/// One distinct brick that is queued or being read, with everyone waiting for it.
struct Request {
    BrickKey key{};
    int priority = 0;
    uint64_t seq = 0;  // arrival order: FIFO within one priority
    uint64_t hintBytes = 0;
    bool reading = false;
    /// Asked for by prefetch(): read into the cache even with nobody waiting, until
    /// dropPrefetches().
    bool prefetched = false;
    std::vector<BrickPromise> waiters;

    bool needed() const {
        if (prefetched) return true;
        for (const auto& w : waiters) {
            if (w.resultNeeded()) return true;
        }
        return false;
    }
};

/// Queue order: higher priority first, then earlier arrival.
struct QueueKey {
    int priority;
    uint64_t seq;
    bool operator<(const QueueKey& o) const {
        return priority != o.priority ? priority > o.priority : seq < o.seq;
    }
};

/// Promises to complete once the loader's mutex is released (their callbacks may call back in).
struct Completions {
    std::vector<std::pair<BrickPromise, Result<Brick>>> items;

    void add(std::vector<BrickPromise>&& promises, const Result<Brick>& result) {
        for (auto& p : promises) items.emplace_back(std::move(p), result);
        promises.clear();
    }
    void run() {
        for (auto& [p, r] : items) p.set(std::move(r));
        items.clear();
    }
};

}  // namespace

struct BrickLoader::Core : std::enable_shared_from_this<BrickLoader::Core> {
    Core(std::shared_ptr<BrickStore> s, std::shared_ptr<CachePool> c, Executor& e,
         BrickLoaderOptions o)
        : store(std::move(s)), cache(std::move(c)), executor(e), options(o) {
        VS_CHECK(store != nullptr && cache != nullptr);
        options.queueCapacity = std::max<size_t>(options.queueCapacity, 1);
        options.maxConcurrentReads = std::max<size_t>(options.maxConcurrentReads, 1);
        options.maxBatch = std::max<size_t>(options.maxBatch, 1);
    }

    const std::shared_ptr<BrickStore> store;
    const std::shared_ptr<CachePool> cache;
    Executor& executor;
    BrickLoaderOptions options;

    mutable std::mutex mutex;
    std::atomic<bool> shutdown{false};  // written under mutex
    std::map<QueueKey, std::shared_ptr<Request>> queue;
    std::unordered_map<BrickKey, std::shared_ptr<Request>, BrickKeyHash> requests;
    std::unordered_map<BrickKey, Residency, BrickKeyHash> marks;  // kDevice or kFailed only
    uint64_t nextSeq = 0;
    size_t activeTasks = 0;  // posted and not finished
    size_t idleTasks = 0;    // posted and not yet taken their batch
    size_t inFlight = 0;
    uint64_t bytesInFlight = 0;

    std::atomic<uint64_t> requested{0}, cacheHits{0}, coalesced{0}, rejected{0}, cancelledCount{0},
        readOk{0}, readCalls{0}, failed{0}, bytesRead{0};

    void removeQueuedLocked(const std::shared_ptr<Request>& r) {
        queue.erase(QueueKey{r->priority, r->seq});
        requests.erase(r->key);
    }

    /// Drops queued requests nobody needs; their promises go to `out`.
    void purgeUnneededLocked(Completions& out) {
        for (auto it = queue.begin(); it != queue.end();) {
            auto r = it->second;
            if (r->needed()) {
                ++it;
                continue;
            }
            it = queue.erase(it);
            requests.erase(r->key);
            cancelledCount.fetch_add(1, std::memory_order_relaxed);
            out.add(std::move(r->waiters), cancelledStatus("nobody needs it any more", r->key));
        }
    }

    static Status cancelledStatus(const char* why, const BrickKey& key) {
        return vs::cancelled(toString(key) + ": " + why);
    }

    bool mayStartLocked(uint64_t hint) const {
        return options.maxBytesInFlight == 0 || bytesInFlight == 0 ||
               bytesInFlight + hint <= options.maxBytesInFlight;
    }

    /// Claims task slots for queued work; the caller posts that many tasks after unlocking.
    size_t reserveTasksLocked() {
        if (shutdown.load(std::memory_order_relaxed) || queue.empty()) return 0;
        if (!mayStartLocked(queue.begin()->second->hintBytes)) return 0;
        size_t n = 0;
        while (activeTasks < options.maxConcurrentReads && queue.size() > idleTasks) {
            ++activeTasks;
            ++idleTasks;
            ++n;
        }
        return n;
    }

    void post(size_t n) {
        for (size_t i = 0; i < n; ++i) {
            executor.post([self = shared_from_this()] { self->runTask(); });
        }
    }

    /// Takes the best needed request plus queued ones adjacent to it on disk.
    std::vector<std::shared_ptr<Request>> popBatchLocked(Completions& dropped) {
        std::vector<std::shared_ptr<Request>> batch;
        while (!queue.empty()) {
            auto it = queue.begin();
            auto r = it->second;
            if (!r->needed()) {
                // Cancelled before its read started: the store never sees it.
                removeQueuedLocked(r);
                cancelledCount.fetch_add(1, std::memory_order_relaxed);
                dropped.add(std::move(r->waiters),
                            cancelledStatus("nobody needs it any more", r->key));
                continue;
            }
            if (!mayStartLocked(r->hintBytes)) return batch;
            queue.erase(it);
            batch.push_back(std::move(r));
            break;
        }
        if (batch.empty()) return batch;
        uint64_t bytes = batch.front()->hintBytes;
        while (batch.size() < options.maxBatch) {
            auto found = queue.end();
            for (auto it = queue.begin(); it != queue.end(); ++it) {
                if (store->adjacent(batch.back()->key, it->second->key) && it->second->needed()) {
                    found = it;
                    break;
                }
            }
            if (found == queue.end()) break;
            const uint64_t hint = found->second->hintBytes;
            if (options.maxBytesInFlight != 0 &&
                bytesInFlight + bytes + hint > options.maxBytesInFlight) {
                break;
            }
            bytes += hint;
            batch.push_back(found->second);
            queue.erase(found);
        }
        for (auto& r : batch) {
            r->reading = true;
            ++inFlight;
            bytesInFlight += r->hintBytes;
        }
        return batch;
    }

    std::vector<Result<Brick>> readBatch(const std::vector<BrickKey>& keys) {
        std::vector<Result<Brick>> results;
        try {
            if (keys.size() == 1) {
                results.push_back(store->read(keys[0]));
            } else {
                results = store->readMany(keys);
            }
        } catch (const std::exception& e) {
            results.clear();
            results.resize(keys.size(),
                           internalError(std::string("store read threw: ") + e.what()));
        } catch (...) {
            results.clear();
            results.resize(keys.size(), internalError("store read threw a non-standard exception"));
        }
        if (results.size() != keys.size()) {
            const std::string what = "store returned " + std::to_string(results.size()) +
                                     " results for " + std::to_string(keys.size()) + " bricks";
            results.clear();
            results.resize(keys.size(), internalError(what));
        }
        for (size_t i = 0; i < keys.size(); ++i) {
            if (results[i].ok() && !(results[i]->key == keys[i] && results[i]->payload)) {
                results[i] = internalError(toString(keys[i]) + ": store returned another brick");
            }
        }
        return results;
    }

    void runTask() {
        Completions done;
        std::vector<std::shared_ptr<Request>> batch;
        size_t toPost = 0;
        {
            std::lock_guard<std::mutex> lock(mutex);
            --idleTasks;
            if (!shutdown.load(std::memory_order_relaxed)) batch = popBatchLocked(done);
            if (batch.empty()) {
                --activeTasks;
                toPost = reserveTasksLocked();
            }
        }
        done.run();
        if (batch.empty()) {
            post(toPost);
            return;
        }

        std::vector<BrickKey> keys;
        keys.reserve(batch.size());
        for (const auto& r : batch) keys.push_back(r->key);
        readCalls.fetch_add(1, std::memory_order_relaxed);
        std::vector<Result<Brick>> results = readBatch(keys);

        // Into the cache before the request leaves the table: a request arriving in between then
        // either coalesces onto it or finds the brick cached, never starts a second read.
        if (!shutdown.load(std::memory_order_acquire)) {
            for (const auto& r : results) {
                if (r.ok()) cache->insert<BrickBytes>(r->key, r->payload, r->size());
            }
        }

        {
            std::lock_guard<std::mutex> lock(mutex);
            for (size_t i = 0; i < batch.size(); ++i) {
                const auto& r = batch[i];
                --inFlight;
                bytesInFlight -= r->hintBytes;
                auto it = requests.find(r->key);
                if (it != requests.end() && it->second == r) requests.erase(it);
                if (results[i].ok()) {
                    readOk.fetch_add(1, std::memory_order_relaxed);
                    bytesRead.fetch_add(results[i]->size(), std::memory_order_relaxed);
                    auto m = marks.find(r->key);
                    if (m != marks.end() && m->second == Residency::kFailed) marks.erase(m);
                } else {
                    failed.fetch_add(1, std::memory_order_relaxed);
                    auto [m, inserted] = marks.emplace(r->key, Residency::kFailed);
                    if (!inserted && m->second != Residency::kDevice)
                        m->second = Residency::kFailed;
                }
                done.add(std::move(r->waiters), results[i]);
            }
            --activeTasks;
            toPost = reserveTasksLocked();
        }
        done.run();
        post(toPost);
    }

    BrickFuture request(const BrickKey& key, int priority) {
        requested.fetch_add(1, std::memory_order_relaxed);
        if (auto payload = cache->find<BrickBytes>(key)) {
            cacheHits.fetch_add(1, std::memory_order_relaxed);
            return makeReadyFuture<Result<Brick>>(Brick{key, std::move(payload)});
        }
        BrickPromise promise;
        BrickFuture future = promise.future();
        if (enqueue(key, priority, &promise) == PrefetchResult::kResident) {
            if (auto payload = cache->find<BrickBytes>(key)) {
                cacheHits.fetch_add(1, std::memory_order_relaxed);
                return makeReadyFuture<Result<Brick>>(Brick{key, std::move(payload)});
            }
            return request(key, priority);  // evicted again in between: start over
        }
        return future;
    }

    PrefetchResult prefetch(const BrickKey& key, int priority) {
        if (cache->contains(key)) return PrefetchResult::kResident;
        return enqueue(key, priority, nullptr);
    }

    /// Queues a read of `key` for `promise`, or (null) as a prefetch nobody waits for; joins a
    /// read already queued or in flight. kResident: it is in the cache after all (nothing done;
    /// the promise is untouched). A refused or cancelled request completes its promise.
    PrefetchResult enqueue(const BrickKey& key, int priority, BrickPromise* promise) {
        const uint64_t hint = store->byteSizeHint(key);
        Completions losers;
        size_t toPost = 0;
        PrefetchResult result = PrefetchResult::kQueued;
        {
            std::lock_guard<std::mutex> lock(mutex);
            if (shutdown.load(std::memory_order_relaxed)) {
                if (promise)
                    losers.items.emplace_back(std::move(*promise),
                                              cancelledStatus("the loader is shutting down", key));
                result = PrefetchResult::kRefused;
            } else if (auto it = requests.find(key); it != requests.end()) {
                auto& r = it->second;
                coalesced.fetch_add(1, std::memory_order_relaxed);
                if (promise)
                    r->waiters.push_back(std::move(*promise));
                else
                    r->prefetched = true;
                if (!r->reading && priority > r->priority) requeueLocked(r, priority);
                result = PrefetchResult::kJoined;
            } else if (cache->contains(key)) {
                // Double-checked: a read completed between the lookup above and this lock.
                result = PrefetchResult::kResident;
            } else {
                bool refused = false;
                if (queue.size() >= options.queueCapacity) purgeUnneededLocked(losers);
                if (queue.size() >= options.queueCapacity) {
                    auto last = std::prev(queue.end());
                    rejected.fetch_add(1, std::memory_order_relaxed);
                    if (last->second->priority < priority) {
                        auto loser = last->second;
                        removeQueuedLocked(loser);
                        losers.add(std::move(loser->waiters),
                                   resourceExhausted(toString(loser->key) +
                                                     ": load queue full, evicted by a "
                                                     "higher-priority request"));
                    } else {
                        refused = true;
                        result = PrefetchResult::kRefused;
                        if (promise)
                            losers.items.emplace_back(
                                std::move(*promise),
                                resourceExhausted(toString(key) + ": load queue full (" +
                                                  std::to_string(options.queueCapacity) +
                                                  " bricks waiting)"));
                    }
                }
                if (!refused) {
                    auto r = std::make_shared<Request>();
                    r->key = key;
                    r->priority = priority;
                    r->seq = nextSeq++;
                    r->hintBytes = hint;
                    if (promise)
                        r->waiters.push_back(std::move(*promise));
                    else
                        r->prefetched = true;
                    queue.emplace(QueueKey{r->priority, r->seq}, r);
                    requests.emplace(key, std::move(r));
                    toPost = reserveTasksLocked();
                }
            }
        }
        losers.run();
        post(toPost);
        return result;
    }

    size_t dropPrefetches() {
        std::lock_guard<std::mutex> lock(mutex);
        size_t n = 0;
        for (auto& [key, r] : requests) {
            n += r->prefetched && !r->reading;
            r->prefetched = false;  // a queued one nobody waits for is discarded before its read
        }
        return n;
    }

    void requeueLocked(const std::shared_ptr<Request>& r, int priority) {
        queue.erase(QueueKey{r->priority, r->seq});
        r->priority = priority;
        queue.emplace(QueueKey{r->priority, r->seq}, r);
    }

    size_t cancelMatching(const std::function<bool(const BrickKey&)>& predicate, const Status& why,
                          bool all) {
        Completions done;
        size_t affected = 0;
        {
            std::lock_guard<std::mutex> lock(mutex);
            for (auto it = requests.begin(); it != requests.end();) {
                auto r = it->second;
                if (!all && !predicate(r->key)) {
                    ++it;
                    continue;
                }
                ++affected;
                done.add(std::move(r->waiters), why);
                if (r->reading) {
                    // Stays in the table: the read lands in the cache, later requests join it.
                    ++it;
                    continue;
                }
                cancelledCount.fetch_add(1, std::memory_order_relaxed);
                queue.erase(QueueKey{r->priority, r->seq});
                it = requests.erase(it);
            }
            if (all) {
                shutdown.store(true, std::memory_order_release);
                requests.clear();
                queue.clear();
            }
        }
        done.run();
        return affected;
    }
};

BrickLoader::BrickLoader(std::shared_ptr<BrickStore> store, std::shared_ptr<CachePool> cache,
                         Executor& executor, BrickLoaderOptions options)
    : m_core(std::make_shared<Core>(std::move(store), std::move(cache), executor, options)) {}

BrickLoader::~BrickLoader() {
    m_core->cancelMatching({}, cancelled("the brick loader was destroyed"), /*all=*/true);
}

Future<Result<Brick>> BrickLoader::request(const BrickKey& key, int priority) {
    return m_core->request(key, priority);
}

PrefetchResult BrickLoader::prefetch(const BrickKey& key, int priority) {
    return m_core->prefetch(key, priority);
}

size_t BrickLoader::dropPrefetches() { return m_core->dropPrefetches(); }

bool BrickLoader::reprioritize(const BrickKey& key, int priority) {
    std::lock_guard<std::mutex> lock(m_core->mutex);
    auto it = m_core->requests.find(key);
    if (it == m_core->requests.end() || it->second->reading) return false;
    m_core->requeueLocked(it->second, priority);
    return true;
}

size_t BrickLoader::cancelAll(const std::function<bool(const BrickKey&)>& predicate) {
    return m_core->cancelMatching(predicate, cancelled("cancelled by cancelAll"), /*all=*/false);
}

Residency BrickLoader::residency(const BrickKey& key) const {
    std::lock_guard<std::mutex> lock(m_core->mutex);
    if (m_core->requests.count(key)) return Residency::kLoading;
    auto m = m_core->marks.find(key);
    if (m != m_core->marks.end() && m->second == Residency::kDevice) return Residency::kDevice;
    if (m_core->cache->contains(key)) return Residency::kHost;
    if (m != m_core->marks.end()) return m->second;
    return Residency::kOnDisk;
}

void BrickLoader::markOnDevice(const BrickKey& key, bool onDevice) {
    std::lock_guard<std::mutex> lock(m_core->mutex);
    auto m = m_core->marks.find(key);
    if (onDevice) {
        m_core->marks[key] = Residency::kDevice;
    } else if (m != m_core->marks.end() && m->second == Residency::kDevice) {
        m_core->marks.erase(m);
    }
}

BrickLoaderStats BrickLoader::stats() const {
    const Core& c = *m_core;
    BrickLoaderStats s;
    s.requested = c.requested.load(std::memory_order_relaxed);
    s.cacheHits = c.cacheHits.load(std::memory_order_relaxed);
    s.coalesced = c.coalesced.load(std::memory_order_relaxed);
    s.rejected = c.rejected.load(std::memory_order_relaxed);
    s.cancelled = c.cancelledCount.load(std::memory_order_relaxed);
    s.read = c.readOk.load(std::memory_order_relaxed);
    s.readCalls = c.readCalls.load(std::memory_order_relaxed);
    s.failed = c.failed.load(std::memory_order_relaxed);
    s.bytesRead = c.bytesRead.load(std::memory_order_relaxed);
    std::lock_guard<std::mutex> lock(c.mutex);
    s.queued = c.queue.size();
    s.inFlight = c.inFlight;
    return s;
}

}  // namespace vs
