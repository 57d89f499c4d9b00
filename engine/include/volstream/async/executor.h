// Executors: where the loader's work runs, injected so tests can run it inline or step by step.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace vs {

/// A unit of work. Tasks must not throw (an escaping exception terminates the program).
using Task = std::function<void()>;

/// Runs posted tasks at some later point, on some thread. Implementations are thread-safe.
class Executor {
  public:
    virtual ~Executor() = default;
    /// Schedules `task`; it runs exactly once unless the executor is destroyed first (see each
    /// implementation for what destruction does with pending tasks).
    virtual void post(Task task) = 0;
};

/// Runs each task immediately on the posting thread (tests, single-threaded tools).
class InlineExecutor final : public Executor {
  public:
    void post(Task task) override { task(); }
};

/// A fixed pool of N worker threads sharing one FIFO queue.
class ThreadPoolExecutor final : public Executor {
  public:
    /// Starts `threads` workers (at least 1).
    explicit ThreadPoolExecutor(size_t threads);
    /// Runs every task already posted (and any they post while draining), then joins the workers.
    ~ThreadPoolExecutor() override;
    ThreadPoolExecutor(const ThreadPoolExecutor&) = delete;
    ThreadPoolExecutor& operator=(const ThreadPoolExecutor&) = delete;

    void post(Task task) override;
    size_t threadCount() const { return m_threads.size(); }

  private:
    void workerLoop();

    std::mutex m_mutex;
    std::condition_variable m_cv;
    std::deque<Task> m_queue;
    bool m_stopping = false;
    std::vector<std::thread> m_threads;
};

/// Queues tasks until the test runs them, one at a time, on the test's thread: fully
/// deterministic ordering. post() may be called from any thread.
class ManualExecutor final : public Executor {
  public:
    /// Pending tasks are destroyed without running.
    ~ManualExecutor() override = default;

    void post(Task task) override;
    /// Runs the oldest pending task; false when there was none.
    bool runOne();
    /// Runs tasks (including those posted meanwhile) until none is pending; returns how many ran.
    size_t runAll();
    /// Number of tasks posted and not yet run.
    size_t pending() const;

  private:
    mutable std::mutex m_mutex;
    std::deque<Task> m_queue;
};

}  // namespace vs
