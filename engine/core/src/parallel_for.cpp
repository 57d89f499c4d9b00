// WorkerPool and parallelFor (volstream/core/parallel_for.h).
#include "volstream/core/parallel_for.h"

#include <algorithm>
#include <atomic>

namespace vs {

WorkerPool::WorkerPool(unsigned threads) : m_size(std::max(1u, threads)) {
    m_workers.reserve(m_size - 1);
    for (unsigned t = 1; t < m_size; ++t) m_workers.emplace_back([this, t] { loop(t); });
}

WorkerPool::~WorkerPool() {
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_stop = true;
    }
    m_wake.notify_all();
    for (auto& w : m_workers) w.join();
}

void WorkerPool::run(const std::function<void(unsigned)>& f) {
    if (m_size == 1) {
        f(0);
        return;
    }
    std::lock_guard<std::mutex> turn(m_runMutex);
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_job = &f;
        m_pending = m_size - 1;
        ++m_generation;
    }
    m_wake.notify_all();
    f(0);
    std::unique_lock<std::mutex> lock(m_mutex);
    m_done.wait(lock, [&] { return m_pending == 0; });
    m_job = nullptr;
}

void WorkerPool::loop(unsigned t) {
    uint64_t seen = 0;
    std::unique_lock<std::mutex> lock(m_mutex);
    for (;;) {
        m_wake.wait(lock, [&] { return m_stop || m_generation != seen; });
        if (m_stop) return;
        seen = m_generation;
        const auto* job = m_job;
        lock.unlock();
        (*job)(t);
        lock.lock();
        if (--m_pending == 0) m_done.notify_all();
    }
}

unsigned workerCount(int threads) {
    return threads > 0 ? unsigned(threads) : std::max(1u, std::thread::hardware_concurrency());
}

void parallelFor(WorkerPool& pool, size_t n, const std::function<void(size_t, size_t)>& f,
                 size_t minPerRange) {
    if (n == 0) return;
    minPerRange = std::max<size_t>(1, minPerRange);
    if (pool.size() == 1 || n < 2 * minPerRange) {
        f(0, n);
        return;
    }
    // A few ranges per thread: enough to even out uneven items, few enough that taking one
    // (an atomic increment) costs nothing next to the work.
    const size_t ranges = std::min(n / minPerRange, size_t(pool.size()) * 4);
    std::atomic<size_t> next{0};
    pool.run([&](unsigned) {
        for (size_t r; (r = next.fetch_add(1, std::memory_order_relaxed)) < ranges;)
            f(r * n / ranges, (r + 1) * n / ranges);
    });
}

}  // namespace vs
