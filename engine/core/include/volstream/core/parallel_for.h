// The one worker pool and parallel-for of the engine and io: threads kept for a whole job (a
// build, a reader, a renderer), so short parallel steps do not pay for thread starts.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace vs {

/// A fixed set of threads that run one job at a time. Starting threads per step cost about half
/// a second of a 512³ build (hundreds of clone3 calls with their stacks), hence kept threads.
class WorkerPool {
  public:
    /// `threads` workers in all, the caller of run() counting as one (0 is taken as 1).
    explicit WorkerPool(unsigned threads);
    ~WorkerPool();
    WorkerPool(const WorkerPool&) = delete;
    WorkerPool& operator=(const WorkerPool&) = delete;

    unsigned size() const { return m_size; }
    /// Runs f(t) for every t in [0, size()), t = 0 on the calling thread, and returns when all
    /// have returned. Callers on several threads take turns; f must not call run() on this pool.
    void run(const std::function<void(unsigned)>& f);

  private:
    void loop(unsigned t);

    const unsigned m_size;
    std::vector<std::thread> m_workers;
    std::mutex m_runMutex;  // one job at a time
    std::mutex m_mutex;
    std::condition_variable m_wake, m_done;
    const std::function<void(unsigned)>* m_job = nullptr;
    uint64_t m_generation = 0;
    unsigned m_pending = 0;
    bool m_stop = false;
};

/// A pool of `threads` workers, or of the hardware's threads when `threads` is 0 or less.
unsigned workerCount(int threads);

/// Calls f(begin, end) on contiguous ranges that cover [0, n) exactly once, spread over the
/// pool's threads (each thread takes the next range when it finishes one, so uneven items still
/// balance), and returns when all are done. Runs f(0, n) inline when the pool has one thread or
/// n is below 2 * minPerRange: a range never holds fewer than `minPerRange` items except when n
/// does. f must not call parallelFor on the same pool.
void parallelFor(WorkerPool& pool, size_t n, const std::function<void(size_t begin, size_t end)>& f,
                 size_t minPerRange = 1);

}  // namespace vs
