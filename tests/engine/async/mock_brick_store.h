// MockBrickStore: a BrickStore whose reads the test answers one by one (TensorStore's
// MockKeyValueStore), or answers at once with content derived from the key.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "volstream/async/brick.h"
#include "volstream/async/brick_store.h"
#include "volstream/async/future.h"

namespace vs::test {

/// Payload size implied by a key: 32..96 bytes, never all equal, never zero.
inline size_t contentSize(const BrickKey& key) { return 32 + (key.index % 5) * 16; }

/// Payload bytes implied by a key (pseudo-random, not all zeros).
inline BrickBytes contentFor(const BrickKey& key) {
    BrickBytes bytes(contentSize(key));
    const uint64_t seed = hashBrickKey(key);
    for (size_t i = 0; i < bytes.size(); ++i) {
        bytes[i] = static_cast<std::byte>(mixBits64(seed + i) & 0xff);
    }
    return bytes;
}

/// True when `b` is exactly what its key implies.
inline bool hasContentFor(const Brick& b) { return b.payload && *b.payload == contentFor(b.key); }

inline BrickKey brickKey(uint64_t index, uint16_t level = 0, uint32_t store = 1) {
    return BrickKey{store, level, BrickKind::kBrick, index};
}

class MockBrickStore final : public BrickStore {
  public:
    enum class Mode {
        kBlocking,   ///< every read() waits until the test answers it
        kImmediate,  ///< reads answer at once with contentFor(key) or the error set by failKey()
    };

    /// One call into the store (read() or readMany()) waiting for its answer.
    class PendingRead {
      public:
        explicit PendingRead(std::vector<BrickKey> k) : keys(std::move(k)) {}
        const std::vector<BrickKey> keys;

        /// Answers every key with the content it implies.
        void respondWithContent() {
            std::vector<Result<Brick>> out;
            for (const auto& k : keys) out.push_back(Brick::make(k, contentFor(k)));
            respond(std::move(out));
        }
        /// Answers every key with `error`.
        void fail(const Status& error) {
            respond(std::vector<Result<Brick>>(keys.size(), Result<Brick>(error)));
        }
        void respond(std::vector<Result<Brick>> results) { m_promise.set(std::move(results)); }

      private:
        friend class MockBrickStore;
        Promise<Result<std::vector<Result<Brick>>>> m_promise;
    };

    explicit MockBrickStore(Mode mode = Mode::kBlocking) : m_mode(mode) {}

    Result<Brick> read(const BrickKey& key) override {
        std::vector<Result<Brick>> r = call({key});
        return std::move(r.front());
    }

    std::vector<Result<Brick>> readMany(std::span<const BrickKey> keys) override {
        return call(std::vector<BrickKey>(keys.begin(), keys.end()));
    }

    bool adjacent(const BrickKey& prev, const BrickKey& next) const override {
        return m_adjacency && prev.storeId == next.storeId && prev.level == next.level &&
               prev.kind == next.kind && next.index == prev.index + 1;
    }

    uint64_t byteSizeHint(const BrickKey& key) const override { return contentSize(key); }

    // --- test side ---

    /// The oldest unanswered read, waiting up to `timeout` for one; null on timeout.
    std::shared_ptr<PendingRead> nextRead(
        std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
        std::unique_lock<std::mutex> lock(m_mutex);
        if (!m_cv.wait_for(lock, timeout, [this] { return !m_pending.empty(); })) return nullptr;
        auto r = m_pending.front();
        m_pending.pop_front();
        return r;
    }
    size_t pendingCount() const {
        std::lock_guard<std::mutex> lock(m_mutex);
        return m_pending.size();
    }
    /// Answers everything still pending with Cancelled (teardown).
    void failAllPending() {
        std::deque<std::shared_ptr<PendingRead>> pending;
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            pending.swap(m_pending);
        }
        for (auto& p : pending) p->fail(cancelled("mock: torn down"));
    }

    /// Every key the store was asked for, in call order.
    std::vector<BrickKey> log() const {
        std::lock_guard<std::mutex> lock(m_mutex);
        return m_log;
    }
    /// The keys of each call, in call order.
    std::vector<std::vector<BrickKey>> calls() const {
        std::lock_guard<std::mutex> lock(m_mutex);
        return m_calls;
    }
    /// Immediate mode: reads of `key` return `error`.
    void failKey(const BrickKey& key, Status error) {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_failures[key] = std::move(error);
    }
    void setAdjacency(bool on) { m_adjacency = on; }

  private:
    std::vector<Result<Brick>> call(std::vector<BrickKey> keys) {
        std::shared_ptr<PendingRead> pending;
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            m_log.insert(m_log.end(), keys.begin(), keys.end());
            m_calls.push_back(keys);
            if (m_mode == Mode::kImmediate) {
                std::vector<Result<Brick>> out;
                for (const auto& k : keys) {
                    auto f = m_failures.find(k);
                    if (f != m_failures.end()) {
                        out.emplace_back(f->second);
                    } else {
                        out.emplace_back(Brick::make(k, contentFor(k)));
                    }
                }
                return out;
            }
            pending = std::make_shared<PendingRead>(std::move(keys));
            m_pending.push_back(pending);
        }
        m_cv.notify_all();
        Future<Result<std::vector<Result<Brick>>>> answer = pending->m_promise.future();
        // A test that forgets to answer fails instead of hanging forever.
        if (!answer.waitFor(std::chrono::seconds(60))) {
            return std::vector<Result<Brick>>(pending->keys.size(),
                                              Result<Brick>(internalError("mock: never answered")));
        }
        const auto& r = answer.get();
        if (!r.ok())
            return std::vector<Result<Brick>>(pending->keys.size(), Result<Brick>(r.status()));
        return *r;
    }

    const Mode m_mode;
    std::atomic<bool> m_adjacency{false};
    mutable std::mutex m_mutex;
    std::condition_variable m_cv;
    std::deque<std::shared_ptr<PendingRead>> m_pending;
    std::vector<BrickKey> m_log;
    std::vector<std::vector<BrickKey>> m_calls;
    std::unordered_map<BrickKey, Status, BrickKeyHash> m_failures;
};

}  // namespace vs::test
