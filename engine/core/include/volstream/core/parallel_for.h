// TEMPORARY shim (replaced by the builder branch's WorkerPool on merge).
#pragma once
#include <functional>
#include <thread>
#include <vector>
namespace vs {
class WorkerPool {
  public:
    explicit WorkerPool(unsigned threads) : m_size(threads ? threads : 1) {}
    unsigned size() const { return m_size; }
    void run(const std::function<void(unsigned)>& f) {
        std::vector<std::thread> t;
        for (unsigned i = 1; i < m_size; ++i) t.emplace_back([&, i] { f(i); });
        f(0);
        for (auto& x : t) x.join();
    }

  private:
    unsigned m_size;
};
inline void parallelFor(WorkerPool& pool, size_t n,
                        const std::function<void(size_t, size_t)>& f) {
    const size_t k = pool.size();
    if (k <= 1 || n < 2) {
        if (n) f(0, n);
        return;
    }
    pool.run([&](unsigned t) {
        const size_t b = n * t / k, e = n * (t + 1) / k;
        if (b < e) f(b, e);
    });
}
}  // namespace vs
