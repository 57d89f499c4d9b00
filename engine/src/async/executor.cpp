// ThreadPoolExecutor and ManualExecutor.
#include "volstream/async/executor.h"

#include <algorithm>
#include <utility>

namespace vs {

ThreadPoolExecutor::ThreadPoolExecutor(size_t threads) {
    threads = std::max<size_t>(threads, 1);
    m_threads.reserve(threads);
    for (size_t i = 0; i < threads; ++i) m_threads.emplace_back([this] { workerLoop(); });
}

ThreadPoolExecutor::~ThreadPoolExecutor() {
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_stopping = true;
    }
    m_cv.notify_all();
    for (auto& t : m_threads) t.join();
}

void ThreadPoolExecutor::post(Task task) {
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_queue.push_back(std::move(task));
    }
    m_cv.notify_one();
}

void ThreadPoolExecutor::workerLoop() {
    for (;;) {
        Task task;
        {
            std::unique_lock<std::mutex> lock(m_mutex);
            m_cv.wait(lock, [this] { return m_stopping || !m_queue.empty(); });
            // Drain before stopping: a posted task may be the one that completes someone's promise.
            if (m_queue.empty()) return;
            task = std::move(m_queue.front());
            m_queue.pop_front();
        }
        task();
    }
}

void ManualExecutor::post(Task task) {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_queue.push_back(std::move(task));
}

bool ManualExecutor::runOne() {
    Task task;
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        if (m_queue.empty()) return false;
        task = std::move(m_queue.front());
        m_queue.pop_front();
    }
    task();  // outside the lock: the task may post more work
    return true;
}

size_t ManualExecutor::runAll() {
    size_t n = 0;
    while (runOne()) ++n;
    return n;
}

size_t ManualExecutor::pending() const {
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_queue.size();
}

}  // namespace vs
