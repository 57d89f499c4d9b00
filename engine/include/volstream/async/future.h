// Future<T> / Promise<T>: one-shot results that cross threads, with "result needed" tracking so a
// producer can skip work nobody waits for (TensorStore's Future, Promise and result_needed()).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <type_traits>
#include <utility>
#include <vector>

#include "volstream/core/check.h"
#include "volstream/core/status.h"

namespace vs {

template <typename T>
class Future;
template <typename T>
class Promise;

namespace detail {

/// The state one Promise and any number of Future copies share.
template <typename T>
class FutureState {
  public:
    /// Stores the value and runs the callbacks unless already completed; false if it was.
    bool complete(T value) {
        std::vector<Callback> callbacks;
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            if (m_ready.load(std::memory_order_relaxed)) return false;
            m_value.emplace(std::move(value));
            m_ready.store(true, std::memory_order_release);
            callbacks.swap(m_callbacks);
        }
        m_cv.notify_all();
        // The value is immutable from here on, so callbacks read it without the lock.
        for (auto& cb : callbacks) cb.run(*m_value);
        return true;
    }

    bool ready() const { return m_ready.load(std::memory_order_acquire); }

    void wait() {
        if (ready()) return;
        std::unique_lock<std::mutex> lock(m_mutex);
        m_cv.wait(lock, [this] { return m_ready.load(std::memory_order_relaxed); });
    }

    bool waitFor(std::chrono::nanoseconds timeout) {
        if (ready()) return true;
        std::unique_lock<std::mutex> lock(m_mutex);
        return m_cv.wait_for(lock, timeout,
                             [this] { return m_ready.load(std::memory_order_relaxed); });
    }

    const T& value() {
        wait();
        return *m_value;
    }

    /// `needed` says whether the callback still wants the value; an empty one always does.
    void addCallback(std::function<void(const T&)> run, std::function<bool()> needed) {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            if (!m_ready.load(std::memory_order_relaxed)) {
                m_callbacks.push_back({std::move(run), std::move(needed)});
                return;
            }
        }
        run(*m_value);
    }

    /// True while not completed and some Future handle or a callback that wants it exists.
    bool resultNeeded() {
        if (ready()) return false;
        if (m_futures.load(std::memory_order_acquire) > 0) return true;
        // Lock order: a source state locks before the state chained from it, never the reverse.
        std::lock_guard<std::mutex> lock(m_mutex);
        for (const auto& cb : m_callbacks) {
            if (!cb.needed || cb.needed()) return true;
        }
        return false;
    }

    void addFuture() { m_futures.fetch_add(1, std::memory_order_relaxed); }
    void releaseFuture() { m_futures.fetch_sub(1, std::memory_order_acq_rel); }

  private:
    struct Callback {
        std::function<void(const T&)> run;
        std::function<bool()> needed;
    };

    std::mutex m_mutex;
    std::condition_variable m_cv;
    std::atomic<bool> m_ready{false};
    std::atomic<int> m_futures{0};
    std::optional<T> m_value;
    std::vector<Callback> m_callbacks;
};

}  // namespace detail

/// The consumer side of a one-shot result. Copyable: every copy counts as someone waiting. T must
/// be constructible from a Status (Result<X> or Status) so cancellation and abandonment can be
/// reported as values rather than as hangs.
template <typename T>
class Future {
    static_assert(std::is_constructible_v<T, Status>,
                  "Future<T> needs a T that can hold an error: use Result<X> or Status");

  public:
    Future() = default;
    Future(const Future& o) : m_state(o.m_state) {
        if (m_state) m_state->addFuture();
    }
    Future(Future&& o) noexcept : m_state(std::move(o.m_state)) {}
    Future& operator=(Future o) noexcept {
        std::swap(m_state, o.m_state);
        return *this;
    }
    ~Future() { reset(); }

    /// False for a default-constructed or moved-from Future.
    bool valid() const { return m_state != nullptr; }
    bool ready() const { return state().ready(); }
    /// Blocks until the result is there.
    void wait() const { state().wait(); }
    /// Blocks at most `timeout`; true if the result is there.
    template <typename Rep, typename Period>
    bool waitFor(std::chrono::duration<Rep, Period> timeout) const {
        return state().waitFor(std::chrono::duration_cast<std::chrono::nanoseconds>(timeout));
    }
    /// Waits, then returns the result (valid as long as any handle to it lives).
    const T& get() const { return state().value(); }

    /// Completes this request with Cancelled now, unless it already completed (then false). The
    /// producer sees resultNeeded() == false and drops the work; other requests are not affected.
    bool cancel() { return state().complete(T(cancelled("request cancelled by its caller"))); }

    /// Runs `f(const T&)` once the result is there: inline now if it already is, else on the thread
    /// that completes the promise. The callback counts as someone who needs the result.
    template <typename F>
    void onReady(F&& f) const {
        state().addCallback(std::function<void(const T&)>(std::forward<F>(f)), {});
    }

    /// Chains `f(const T&) -> U` (U also Result or Status) and returns the Future of its value. The
    /// source stays needed only while the chained Future is.
    template <typename F>
    auto then(F&& f) const -> Future<std::invoke_result_t<F&, const T&>>;

    /// Drops this handle (like destroying it).
    void reset() {
        if (m_state) m_state->releaseFuture();
        m_state.reset();
    }

  private:
    friend class Promise<T>;
    template <typename U>
    friend class Future;

    explicit Future(std::shared_ptr<detail::FutureState<T>> s) : m_state(std::move(s)) {
        m_state->addFuture();
    }
    detail::FutureState<T>& state() const {
        VS_CHECK(m_state != nullptr);
        return *m_state;
    }

    std::shared_ptr<detail::FutureState<T>> m_state;
};

/// The producer side. Move-only; destroying an uncompleted Promise completes it with Cancelled
/// ("abandoned"), so no waiter hangs on a producer that went away.
template <typename T>
class Promise {
  public:
    Promise() : m_state(std::make_shared<detail::FutureState<T>>()) {}
    Promise(Promise&&) noexcept = default;
    Promise& operator=(Promise&& o) noexcept {
        abandon();
        m_state = std::move(o.m_state);
        return *this;
    }
    Promise(const Promise&) = delete;
    Promise& operator=(const Promise&) = delete;
    ~Promise() { abandon(); }

    /// A new consumer handle (call it before completing so the result counts as needed).
    Future<T> future() const { return Future<T>(m_state); }
    /// Completes with `value`; false if already completed (for example cancelled by the caller).
    bool set(T value) const { return m_state->complete(std::move(value)); }
    bool ready() const { return m_state->ready(); }
    /// False once every Future is gone (and no callback wants the value), or it was cancelled
    /// or completed: the producer may then skip the work.
    bool resultNeeded() const { return m_state->resultNeeded(); }

  private:
    template <typename U>
    friend class Future;

    void abandon() {
        if (m_state && !m_state->ready()) {
            m_state->complete(T(cancelled("abandoned: the producer went away before completing")));
        }
    }

    std::shared_ptr<detail::FutureState<T>> m_state;
};

/// A pair whose Future counts as needed from the start.
template <typename T>
std::pair<Promise<T>, Future<T>> makePromiseFuture() {
    Promise<T> p;
    Future<T> f = p.future();
    return {std::move(p), std::move(f)};
}

/// A Future that is already complete.
template <typename T>
Future<T> makeReadyFuture(T value) {
    Promise<T> p;
    Future<T> f = p.future();
    p.set(std::move(value));
    return f;
}

template <typename T>
template <typename F>
auto Future<T>::then(F&& f) const -> Future<std::invoke_result_t<F&, const T&>> {
    using U = std::invoke_result_t<F&, const T&>;
    Promise<U> chained;
    Future<U> out = chained.future();
    std::weak_ptr<detail::FutureState<U>> weak = chained.m_state;
    auto sharedPromise = std::make_shared<Promise<U>>(std::move(chained));
    state().addCallback([p = std::move(sharedPromise),
                         fn = std::forward<F>(f)](const T& v) mutable { p->set(fn(v)); },
                        [weak] {
                            auto s = weak.lock();
                            return s && s->resultNeeded();
                        });
    return out;
}

}  // namespace vs
