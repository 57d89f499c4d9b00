// CachePool: hits and misses, clock-sweep order, the budget invariant, pinning, counters.
#include "volstream/async/cache_pool.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace vs {
namespace {

BrickKey key(uint64_t i, BrickKind kind = BrickKind::kBrick) { return BrickKey{1, 0, kind, i}; }

std::shared_ptr<const BrickBytes> bytesOf(size_t n, uint8_t fill) {
    return std::make_shared<const BrickBytes>(n, std::byte{fill});
}

TEST(CachePool, FindsWhatWasInsertedAndCounts) {
    CachePool pool(1000);
    EXPECT_EQ(pool.find<BrickBytes>(key(1)), nullptr);
    ASSERT_TRUE(pool.insert(key(1), bytesOf(100, 0x11), 100));
    auto v = pool.find<BrickBytes>(key(1));
    ASSERT_NE(v, nullptr);
    EXPECT_EQ((*v)[0], std::byte{0x11});
    v.reset();
    EXPECT_NE(pool.find<BrickBytes>(key(1)), nullptr);  // the per-thread shortcut path
    EXPECT_TRUE(pool.contains(key(1)));
    EXPECT_FALSE(pool.contains(key(2)));
    CacheStats s = pool.stats();
    EXPECT_EQ(s.hits, 2u);
    EXPECT_EQ(s.misses, 1u);
    EXPECT_EQ(s.insertions, 1u);
    EXPECT_EQ(s.entries, 1u);
    EXPECT_EQ(s.residentBytes, 100u);
    EXPECT_EQ(s.peakBytes, 100u);
    EXPECT_EQ(s.budgetBytes, 1000u);
    const std::string line = s.toString();
    EXPECT_NE(line.find("hits=2 misses=1"), std::string::npos) << line;
    EXPECT_NE(line.find("entries=1"), std::string::npos) << line;
    EXPECT_EQ(line.find('\n'), std::string::npos);
}

TEST(CachePool, KindsAreDistinctKeysWithTheirOwnTypes) {
    struct Tile {
        int w, h;
    };
    CachePool pool(1 << 20);
    ASSERT_TRUE(pool.insert(key(5), bytesOf(10, 1), 10));
    ASSERT_TRUE(pool.insert(key(5, BrickKind::kImageTile), std::make_shared<const Tile>(Tile{4, 8}),
                            4 * 8 * 16));
    auto tile = pool.find<Tile>(key(5, BrickKind::kImageTile));
    ASSERT_NE(tile, nullptr);
    EXPECT_EQ(tile->h, 8);
    EXPECT_EQ(pool.find<BrickBytes>(key(5))->size(), 10u);
    EXPECT_EQ(pool.residentBytes(), 10u + 512u);
    EXPECT_DEATH(pool.find<Tile>(key(5)), "CHECK failed");
}

TEST(CachePool, ReplaceEraseClear) {
    CachePool pool(1000);
    ASSERT_TRUE(pool.insert(key(1), bytesOf(100, 1), 100));
    ASSERT_TRUE(pool.insert(key(1), bytesOf(300, 2), 300));  // replaces, not adds
    EXPECT_EQ(pool.residentBytes(), 300u);
    EXPECT_EQ(pool.stats().entries, 1u);
    EXPECT_EQ((*pool.find<BrickBytes>(key(1)))[0], std::byte{2});
    EXPECT_TRUE(pool.erase(key(1)));
    EXPECT_FALSE(pool.erase(key(1)));
    EXPECT_EQ(pool.find<BrickBytes>(key(1)), nullptr);  // the shortcut must not resurrect it
    EXPECT_EQ(pool.residentBytes(), 0u);
    for (uint64_t i = 0; i < 5; ++i) ASSERT_TRUE(pool.insert(key(i), bytesOf(10, 3), 10));
    auto held = pool.find<BrickBytes>(key(2));
    pool.clear();
    EXPECT_EQ(pool.residentBytes(), 0u);
    EXPECT_EQ(pool.stats().entries, 0u);
    EXPECT_FALSE(pool.contains(key(2)));
    EXPECT_EQ(held->size(), 10u);  // holders keep their values
    EXPECT_EQ(pool.stats().evictions, 0u);
}

TEST(CachePool, ClockSweepGivesReferencedEntriesASecondChance) {
    // Four 100-byte entries fill the budget; the values are not held, so nothing is pinned.
    CachePool pool(400);
    for (uint64_t i = 0; i < 4; ++i) ASSERT_TRUE(pool.insert(key(i), bytesOf(100, 1), 100));
    auto resident = [&] {
        std::vector<uint64_t> out;
        for (uint64_t i = 0; i < 10; ++i) {
            if (pool.contains(key(i))) out.push_back(i);
        }
        return out;
    };
    // Every entry starts referenced: the hand clears 0..3, comes round and evicts 0.
    ASSERT_TRUE(pool.insert(key(4), bytesOf(100, 1), 100));
    EXPECT_EQ(resident(), (std::vector<uint64_t>{1, 2, 3, 4}));
    // Touch 1: it survives the next sweep, which takes 2 instead.
    EXPECT_NE(pool.find<BrickBytes>(key(1)), nullptr);
    ASSERT_TRUE(pool.insert(key(5), bytesOf(100, 1), 100));
    EXPECT_EQ(resident(), (std::vector<uint64_t>{1, 3, 4, 5}));
    // Next in the ring: 3 (unreferenced since the first turn).
    ASSERT_TRUE(pool.insert(key(6), bytesOf(100, 1), 100));
    EXPECT_EQ(resident(), (std::vector<uint64_t>{1, 4, 5, 6}));
    // Then 4 and 5 are referenced (new) and get cleared, 1 lost its bit on the last pass: 1 goes.
    ASSERT_TRUE(pool.insert(key(7), bytesOf(100, 1), 100));
    EXPECT_EQ(resident(), (std::vector<uint64_t>{4, 5, 6, 7}));
    EXPECT_EQ(pool.stats().evictions, 4u);
    EXPECT_EQ(pool.stats().peakBytes, 400u);  // made room first: never over budget
}

TEST(CachePool, SweepOrderDoesNotDependOnShardCount) {
    for (uint32_t shards : {1u, 3u, 16u}) {
        CachePool pool(300, shards);
        std::vector<uint64_t> kept;
        for (uint64_t i = 0; i < 12; ++i) {
            ASSERT_TRUE(pool.insert(key(i * 7919), bytesOf(100, 1), 100));
            if (i % 3 == 0) pool.find<BrickBytes>(key(i * 7919));
        }
        for (uint64_t i = 0; i < 12; ++i) {
            if (pool.contains(key(i * 7919))) kept.push_back(i);
        }
        EXPECT_EQ(kept, (std::vector<uint64_t>{9, 10, 11})) << shards << " shards";
    }
}

TEST(CachePool, BudgetIsNeverExceededWhenNothingIsPinned) {
    std::mt19937 rng(7);
    CachePool pool(10000, 4);
    for (int i = 0; i < 2000; ++i) {
        const size_t n = 1 + rng() % 3000;
        ASSERT_TRUE(pool.insert(key(rng() % 500), bytesOf(n, 9), n));
        ASSERT_LE(pool.residentBytes(), 10000u);
        if (rng() % 4 == 0) pool.find<BrickBytes>(key(rng() % 500));
    }
    EXPECT_LE(pool.stats().peakBytes, 10000u);
    EXPECT_GT(pool.stats().evictions, 0u);
}

TEST(CachePool, PinnedEntriesAreNotEvictedAndTheBudgetBendsByOneEntryAtMost) {
    CachePool pool(300);
    std::vector<std::shared_ptr<const BrickBytes>> held;
    for (uint64_t i = 0; i < 3; ++i) {
        held.push_back(bytesOf(100, 1));
        ASSERT_TRUE(pool.insert(key(i), held.back(), 100));
    }
    // Full of pinned entries: the new one still goes in, 100 over; nobody holds it, so the sweep
    // that follows takes it right back out.
    ASSERT_TRUE(pool.insert(key(10), bytesOf(100, 2), 100));
    EXPECT_EQ(pool.residentBytes(), 300u);
    EXPECT_FALSE(pool.contains(key(10)));
    EXPECT_EQ(pool.stats().peakBytes, 400u);
    for (uint64_t i = 0; i < 3; ++i) EXPECT_TRUE(pool.contains(key(i)));

    // This one is held: the pool stays over budget by exactly that entry.
    auto d = bytesOf(100, 3);
    ASSERT_TRUE(pool.insert(key(11), d, 100));
    EXPECT_EQ(pool.residentBytes(), 400u);
    // Already over and all pinned: refused rather than going further over.
    EXPECT_FALSE(pool.insert(key(12), bytesOf(50, 4), 50));
    EXPECT_FALSE(pool.contains(key(12)));
    EXPECT_EQ(pool.stats().rejected, 1u);
    EXPECT_EQ(pool.stats().peakBytes, 400u);

    // Unpin one: the next insert can evict it and get back under.
    held[0].reset();
    auto e = bytesOf(50, 5);
    ASSERT_TRUE(pool.insert(key(13), e, 50));
    EXPECT_FALSE(pool.contains(key(0)));
    EXPECT_TRUE(pool.contains(key(13)));
    EXPECT_EQ(pool.residentBytes(), 350u);
    EXPECT_LE(pool.stats().peakBytes, 300u + 100u);

    // Lowering the budget sweeps what it can.
    d.reset();
    e.reset();
    pool.setBudget(200);
    EXPECT_EQ(pool.residentBytes(), 200u);
    EXPECT_TRUE(pool.contains(key(1)));
    EXPECT_TRUE(pool.contains(key(2)));
}

TEST(CachePool, AnEntryLargerThanTheBudgetGoesInOnlyWhileHeld) {
    CachePool pool(100);
    ASSERT_TRUE(pool.insert(key(1), bytesOf(40, 1), 40));
    auto big = bytesOf(250, 2);
    ASSERT_TRUE(pool.insert(key(2), big, 250));
    EXPECT_FALSE(pool.contains(key(1)));  // evicted to make room
    EXPECT_TRUE(pool.contains(key(2)));
    EXPECT_EQ(pool.stats().peakBytes, 250u);  // budget + that one entry, never more
    big.reset();
    ASSERT_TRUE(pool.insert(key(3), bytesOf(10, 3), 10));
    EXPECT_FALSE(pool.contains(key(2)));
    EXPECT_EQ(pool.residentBytes(), 10u);
}

TEST(CachePool, ConcurrentLookupsAndInsertsKeepTheInvariant) {
    constexpr uint64_t kBudget = 4000;
    constexpr size_t kMaxEntry = 200;
    CachePool pool(kBudget);
    std::atomic<bool> stop{false};
    std::atomic<uint64_t> worst{0};
    std::thread watcher([&] {
        while (!stop.load()) {
            uint64_t r = pool.residentBytes();
            uint64_t w = worst.load();
            if (r > w) worst.store(r);
            std::this_thread::yield();
        }
    });
    std::vector<std::thread> threads;
    for (int t = 0; t < 3; ++t) {
        threads.emplace_back([&, t] {
            std::mt19937 rng(100 + t);
            for (int i = 0; i < 20000; ++i) {
                const uint64_t k = rng() % 300;
                if (auto v = pool.find<BrickBytes>(key(k))) {
                    // Content is a pure function of the key: a mixed-up entry shows here.
                    ASSERT_EQ(v->size(), 1 + k % kMaxEntry);
                    ASSERT_EQ((*v)[0], std::byte(k & 0xff));
                } else {
                    pool.insert(key(k), bytesOf(1 + k % kMaxEntry, k & 0xff), 1 + k % kMaxEntry);
                }
            }
        });
    }
    for (auto& t : threads) t.join();
    stop = true;
    watcher.join();
    const CacheStats s = pool.stats();
    EXPECT_LE(s.peakBytes, kBudget + kMaxEntry);
    EXPECT_LE(worst.load(), kBudget + kMaxEntry);
    EXPECT_GT(s.hits, 0u);
    EXPECT_GT(s.evictions, 0u);
}

}  // namespace
}  // namespace vs
