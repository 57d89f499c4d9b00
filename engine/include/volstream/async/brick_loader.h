// BrickLoader: prioritised, bounded, coalescing, cancellable brick reads on an injected executor,
// answered from and filled into a CachePool.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "volstream/async/brick.h"
#include "volstream/async/brick_store.h"
#include "volstream/async/cache_pool.h"
#include "volstream/async/executor.h"
#include "volstream/async/future.h"

namespace vs {

/// Where a brick is (OpenVDB's explicit residency states).
enum class Residency : uint8_t {
    kOnDisk,   ///< known only to the store
    kLoading,  ///< a request for it is queued or being read
    kHost,     ///< in the cache pool
    kDevice,   ///< marked by the renderer as uploaded to the OpenCL device (markOnDevice)
    kFailed,   ///< the last read failed (a new request retries)
};
const char* residencyName(Residency r);

struct BrickLoaderOptions {
    /// Most distinct bricks waiting to be read. When full, the lowest-priority waiting request
    /// loses: a new request with a higher priority than it evicts it (its futures complete with
    /// ResourceExhausted); otherwise the new request itself is refused the same way. Requests
    /// nobody needs any more are purged first and never count against this.
    size_t queueCapacity = 256;
    /// Most read tasks posted to the executor at once (reads in parallel).
    size_t maxConcurrentReads = 4;
    /// Most bricks per readMany() call (runs the store reports adjacent()).
    size_t maxBatch = 8;
    /// Stop starting reads while the store's byteSizeHint() of those in flight is above this
    /// (0 = no limit; one read always may start).
    uint64_t maxBytesInFlight = 0;
};

/// What BrickLoader::prefetch() did.
enum class PrefetchResult : uint8_t {
    kResident,  ///< already in the cache pool: nothing to read
    kQueued,    ///< a new read queued
    kJoined,    ///< a read already queued or in flight takes it
    kRefused,   ///< the queue is full (or the loader is shutting down): not read
};

/// A snapshot of the loader's counters.
struct BrickLoaderStats {
    uint64_t requested = 0;  ///< request() calls
    uint64_t cacheHits = 0;  ///< answered from the cache pool, no read
    uint64_t coalesced = 0;  ///< joined a request already queued or being read
    uint64_t rejected = 0;   ///< refused or evicted by the full queue (ResourceExhausted)
    uint64_t cancelled =
        0;              ///< queued bricks dropped before their read (unneeded, cancelAll, shutdown)
    uint64_t read = 0;  ///< bricks read successfully
    uint64_t readCalls = 0;  ///< store read()/readMany() calls
    uint64_t failed = 0;     ///< bricks whose read failed
    uint64_t bytesRead = 0;
    uint64_t queued = 0;    ///< bricks waiting now
    uint64_t inFlight = 0;  ///< bricks being read now

    /// "loader: requested=... hits=... coalesced=... ..." on one line.
    std::string toString() const;
};

/// Loads bricks from one store through one cache pool. Thread-safe.
///
/// request() answers from the cache when it can (a ready future, no read); otherwise it joins the
/// read already pending for that key, or queues a new one. Reads are taken highest priority first,
/// FIFO within one priority, when an executor task runs (not when it was posted), so a
/// ManualExecutor shows the exact order. A queued read whose futures have all been dropped or
/// cancelled is discarded before it starts. Read bricks go into the cache pool; failures reach
/// every waiter as the store's Status.
///
/// Destruction cancels everything: every future not yet complete completes with Cancelled at once.
/// It does not wait for reads already inside the store; their tasks keep the internals (and the
/// store and pool) alive until they return, and their results are dropped.
class BrickLoader {
  public:
    /// `executor` must outlive every task this loader posts (a ThreadPoolExecutor destroyed after
    /// the loader, or a ManualExecutor, qualifies).
    BrickLoader(std::shared_ptr<BrickStore> store, std::shared_ptr<CachePool> cache,
                Executor& executor, BrickLoaderOptions options = {});
    ~BrickLoader();
    BrickLoader(const BrickLoader&) = delete;
    BrickLoader& operator=(const BrickLoader&) = delete;

    /// Asks for `key`; higher `priority` is read sooner. The future holds the brick or the error
    /// (the store's, ResourceExhausted from a full queue, or Cancelled).
    Future<Result<Brick>> request(const BrickKey& key, int priority = 0);

    /// Reads `key` into the cache pool with nobody waiting for it (the next view's bricks,
    /// read while the application does something else): the read is not discarded for lack of
    /// futures, and a later request() joins it or finds the brick resident. A full queue
    /// refuses it (no eviction of waiting requests), and a request with a higher priority
    /// evicts it like any other.
    PrefetchResult prefetch(const BrickKey& key, int priority = -1);
    /// Forgets every prefetch(): those still queued with nobody waiting are discarded before
    /// their read (reads in flight still land in the cache). Returns how many were queued.
    size_t dropPrefetches();

    /// Changes the priority of a queued read (the maximum over its requests otherwise applies).
    /// False if `key` is not waiting in the queue.
    bool reprioritize(const BrickKey& key, int priority);

    /// Cancels every pending request whose key matches (for "the playback direction changed"):
    /// queued reads are dropped; waiters of reads already in the store complete with Cancelled
    /// (the read still lands in the cache). Returns how many bricks were affected.
    size_t cancelAll(const std::function<bool(const BrickKey&)>& predicate);

    /// Where `key` is now.
    Residency residency(const BrickKey& key) const;
    /// Records that the renderer uploaded (true) or dropped (false) the device copy of `key`.
    void markOnDevice(const BrickKey& key, bool onDevice);

    BrickLoaderStats stats() const;

  private:
    struct Core;
    std::shared_ptr<Core> m_core;
};

}  // namespace vs
