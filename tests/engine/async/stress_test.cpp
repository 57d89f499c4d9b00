// A short bounded stress run: several client threads request, drop, cancel and wait against a
// small cache budget; every brick must carry its key's content and the budget must hold.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <random>
#include <thread>
#include <vector>

#include "mock_brick_store.h"
#include "volstream/async/brick_loader.h"

namespace vs {
namespace {

using test::brickKey;

TEST(AsyncStress, RandomRequestsAndCancelsAgainstASmallBudget) {
    constexpr uint64_t kBudget = 2048;  // about 30 of the 32..96-byte bricks; 400 keys exist
    constexpr uint64_t kMaxEntry = 96;
    constexpr uint64_t kKeys = 400;
    ThreadPoolExecutor pool(2);
    auto store = std::make_shared<test::MockBrickStore>(test::MockBrickStore::Mode::kImmediate);
    store->setAdjacency(true);
    for (uint64_t i = 0; i < kKeys; i += 37) {
        store->failKey(brickKey(i), ioError("stress.hybon: " + toString(brickKey(i)) + ": bad"));
    }
    auto cache = std::make_shared<CachePool>(kBudget, 4);
    BrickLoaderOptions options;
    options.queueCapacity = 16;
    options.maxConcurrentReads = 2;
    options.maxBatch = 4;
    auto loader = std::make_unique<BrickLoader>(store, cache, pool, options);

    std::atomic<bool> stop{false};
    std::atomic<uint64_t> worstResident{0}, checked{0}, wrong{0}, unexpected{0};
    std::thread watcher([&] {
        while (!stop.load()) {
            const uint64_t r = cache->residentBytes();
            if (r > worstResident.load()) worstResident.store(r);
            std::this_thread::yield();
        }
    });

    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
    std::vector<std::thread> clients;
    for (int t = 0; t < 4; ++t) {
        clients.emplace_back([&, t] {
            std::mt19937_64 rng(1000 + t);
            std::vector<std::pair<BrickKey, Future<Result<Brick>>>> held;
            for (int iter = 0; iter < 200000 && std::chrono::steady_clock::now() < deadline;
                 ++iter) {
                const BrickKey key = brickKey(rng() % kKeys);
                auto f = loader->request(key, static_cast<int>(rng() % 8));
                const unsigned action = rng() % 16;
                if (action < 4) continue;  // dropped at once
                if (action < 6) f.cancel();
                if (action == 6) {
                    const uint64_t m = rng() % 5;
                    loader->cancelAll([m](const BrickKey& k) { return k.index % 5 == m; });
                }
                if (action == 7) loader->reprioritize(key, 100);
                held.emplace_back(key, std::move(f));
                if (action < 10 && held.size() < 8) continue;  // answered later, pins while held
                for (auto& [k, h] : held) {
                    const Result<Brick>& r = h.get();
                    checked.fetch_add(1);
                    const bool meantToFail = k.index % 37 == 0;
                    if (r.ok()) {
                        if (meantToFail || !(r->key == k) || !test::hasContentFor(*r)) {
                            wrong.fetch_add(1);
                        }
                    } else if (r.status().code() == StatusCode::kIoError) {
                        if (!meantToFail ||
                            r.status().message().find(toString(k)) == std::string::npos) {
                            wrong.fetch_add(1);
                        }
                    } else if (r.status().code() != StatusCode::kCancelled &&
                               r.status().code() != StatusCode::kResourceExhausted) {
                        unexpected.fetch_add(1);
                    }
                }
                held.clear();
            }
        });
    }
    for (auto& c : clients) c.join();
    const BrickLoaderStats loaderStats = loader->stats();
    loader.reset();
    stop = true;
    watcher.join();

    const CacheStats cs = cache->stats();
    std::printf("%s\n%s\n", cs.toString().c_str(), loaderStats.toString().c_str());
    EXPECT_EQ(wrong.load(), 0u);
    EXPECT_EQ(unexpected.load(), 0u);
    EXPECT_GT(checked.load(), 100u);
    EXPECT_LE(cs.peakBytes, kBudget + kMaxEntry) << cs.toString();
    EXPECT_LE(worstResident.load(), kBudget + kMaxEntry);
    EXPECT_GT(cs.evictions, 0u) << cs.toString();
    EXPECT_GT(cs.hits, 0u) << cs.toString();
    EXPECT_GT(loaderStats.read, 0u);
    EXPECT_GT(loaderStats.failed, 0u);
    EXPECT_GT(loaderStats.cacheHits, 0u);
}

}  // namespace
}  // namespace vs
