// WorkerPool and parallelFor: every index once, ranges contiguous, reuse, inline cases.
#include "volstream/core/parallel_for.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <set>
#include <thread>
#include <utility>
#include <vector>

namespace vs {
namespace {

TEST(WorkerPool, RunsEveryThreadIndexOnceWithZeroOnTheCaller) {
    for (unsigned threads : {0u, 1u, 2u, 5u}) {
        WorkerPool pool(threads);
        EXPECT_EQ(pool.size(), std::max(1u, threads));
        std::vector<std::atomic<int>> hits(pool.size());
        std::thread::id onZero;
        pool.run([&](unsigned t) {
            ASSERT_LT(t, pool.size());
            ++hits[t];
            if (t == 0) onZero = std::this_thread::get_id();
        });
        for (auto& h : hits) EXPECT_EQ(h.load(), 1);
        EXPECT_EQ(onZero, std::this_thread::get_id());
    }
}

TEST(WorkerPool, ReusedForManyRuns) {
    WorkerPool pool(3);
    std::atomic<uint64_t> sum{0};
    for (int r = 0; r < 2000; ++r) pool.run([&](unsigned t) { sum += t + 1; });
    EXPECT_EQ(sum.load(), 2000u * (1 + 2 + 3));
}

TEST(WorkerPool, CallersOnSeveralThreadsTakeTurns) {
    WorkerPool pool(2);
    std::atomic<uint64_t> sum{0};
    std::vector<std::thread> callers;
    for (int c = 0; c < 4; ++c)
        callers.emplace_back([&] {
            for (int r = 0; r < 200; ++r) pool.run([&](unsigned) { ++sum; });
        });
    for (auto& c : callers) c.join();
    EXPECT_EQ(sum.load(), 4u * 200u * 2u);
}

TEST(ParallelFor, VisitsEveryIndexExactlyOnceInContiguousRanges) {
    WorkerPool pool(4);
    for (size_t n :
         {size_t(0), size_t(1), size_t(2), size_t(7), size_t(16), size_t(1000), size_t(100003)}) {
        std::vector<std::atomic<int>> hits(n);
        std::mutex m;
        std::vector<std::pair<size_t, size_t>> ranges;
        parallelFor(pool, n, [&](size_t b, size_t e) {
            ASSERT_LT(b, e);
            ASSERT_LE(e, n);
            for (size_t i = b; i < e; ++i) ++hits[i];
            std::lock_guard<std::mutex> lock(m);
            ranges.emplace_back(b, e);
        });
        for (size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << "n " << n << " i " << i;
        // The ranges tile [0, n): sorted, each starts where the one before ended.
        std::sort(ranges.begin(), ranges.end());
        size_t at = 0;
        for (const auto& r : ranges) {
            EXPECT_EQ(r.first, at);
            at = r.second;
        }
        EXPECT_EQ(at, n);
    }
}

TEST(ParallelFor, MinPerRangeIsRespected) {
    WorkerPool pool(4);
    std::mutex m;
    std::vector<size_t> sizes;
    parallelFor(
        pool, 1000,
        [&](size_t b, size_t e) {
            std::lock_guard<std::mutex> lock(m);
            sizes.push_back(e - b);
        },
        300);
    size_t total = 0;
    for (size_t s : sizes) {
        EXPECT_GE(s, 300u);
        total += s;
    }
    EXPECT_EQ(total, 1000u);
    EXPECT_GT(sizes.size(), 1u);
}

TEST(ParallelFor, RunsInlineOnOneThreadOrFewItems) {
    const auto caller = std::this_thread::get_id();
    WorkerPool one(1);
    int calls = 0;
    parallelFor(one, 500, [&](size_t b, size_t e) {
        EXPECT_EQ(std::this_thread::get_id(), caller);
        EXPECT_EQ(b, 0u);
        EXPECT_EQ(e, 500u);
        ++calls;
    });
    EXPECT_EQ(calls, 1);
    WorkerPool four(4);
    calls = 0;
    parallelFor(
        four, 10,
        [&](size_t b, size_t e) {
            EXPECT_EQ(std::this_thread::get_id(), caller);
            EXPECT_EQ(b, 0u);
            EXPECT_EQ(e, 10u);
            ++calls;
        },
        8);
    EXPECT_EQ(calls, 1);
}

TEST(ParallelFor, ResultsMatchASerialLoopAcrossRepeatedUse) {
    WorkerPool pool(3);
    std::vector<double> out(4097), ref(4097);
    for (size_t i = 0; i < ref.size(); ++i) ref[i] = double(i) * 0.5 + 1.0;
    for (int r = 0; r < 100; ++r) {
        std::fill(out.begin(), out.end(), 0.0);
        parallelFor(pool, out.size(), [&](size_t b, size_t e) {
            for (size_t i = b; i < e; ++i) out[i] = double(i) * 0.5 + 1.0;
        });
        ASSERT_EQ(out, ref) << "run " << r;
    }
}

}  // namespace
}  // namespace vs
