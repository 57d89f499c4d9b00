// Future/Promise: completion across threads, callbacks and chaining, result-needed tracking,
// explicit cancellation and abandoned promises.
#include "volstream/async/future.h"

#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>

namespace vs {
namespace {

using IntFuture = Future<Result<int>>;

TEST(Future, ReadyWaitGet) {
    auto [p, f] = makePromiseFuture<Result<int>>();
    EXPECT_TRUE(f.valid());
    EXPECT_FALSE(f.ready());
    EXPECT_FALSE(f.waitFor(std::chrono::milliseconds(1)));
    EXPECT_TRUE(p.set(41));
    EXPECT_FALSE(p.set(42));  // one-shot
    EXPECT_TRUE(f.ready());
    EXPECT_TRUE(f.waitFor(std::chrono::milliseconds(0)));
    f.wait();
    ASSERT_TRUE(f.get().ok());
    EXPECT_EQ(*f.get(), 41);
    EXPECT_FALSE(IntFuture().valid());
}

TEST(Future, ErrorsCrossThreadsInsideTheResult) {
    auto [p, f] = makePromiseFuture<Result<int>>();
    std::thread producer([p = std::move(p)] { p.set(ioError("bricks.hybon: short read")); });
    const Result<int>& r = f.get();  // blocks until the other thread completes it
    producer.join();
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kIoError);
    EXPECT_EQ(r.status().message(), "bricks.hybon: short read");
}

TEST(Future, OnReadyRunsLaterOrInline) {
    auto [p, f] = makePromiseFuture<Result<int>>();
    int seen = 0;
    f.onReady([&](const Result<int>& r) { seen = *r; });
    EXPECT_EQ(seen, 0);
    p.set(7);
    EXPECT_EQ(seen, 7);
    int again = 0;
    f.onReady([&](const Result<int>& r) { again = *r + 1; });  // already ready: inline
    EXPECT_EQ(again, 8);
}

TEST(Future, ThenChainsAndPassesErrorsThrough) {
    auto [p, f] = makePromiseFuture<Result<int>>();
    Future<Result<std::string>> g = f.then([](const Result<int>& r) -> Result<std::string> {
        if (!r.ok()) return r.status().withContext("decode");
        return std::to_string(*r * 2);
    });
    EXPECT_FALSE(g.ready());
    p.set(21);
    ASSERT_TRUE(g.ready());
    EXPECT_EQ(*g.get(), "42");

    auto [p2, f2] = makePromiseFuture<Result<int>>();
    auto g2 = f2.then([](const Result<int>& r) -> Result<int> {
        if (!r.ok()) return r.status().withContext("decode");
        return *r;
    });
    p2.set(corrupt("brick 9: checksum mismatch"));
    EXPECT_EQ(g2.get().status().code(), StatusCode::kCorrupt);
    EXPECT_EQ(g2.get().status().message(), "decode: brick 9: checksum mismatch");
}

TEST(Future, ResultNeededUntilEveryCopyIsGone) {
    Promise<Result<int>> p;
    EXPECT_FALSE(p.resultNeeded());  // no future yet
    IntFuture a = p.future();
    EXPECT_TRUE(p.resultNeeded());
    IntFuture b = a;  // copy
    IntFuture c;
    c = b;  // copy-assign
    a.reset();
    EXPECT_TRUE(p.resultNeeded());
    IntFuture d = std::move(b);  // move does not add a waiter
    EXPECT_TRUE(p.resultNeeded());
    d = IntFuture();
    EXPECT_TRUE(p.resultNeeded());  // c still there
    c.reset();
    EXPECT_FALSE(p.resultNeeded());
}

TEST(Future, ChainedFutureKeepsTheSourceNeeded) {
    Promise<Result<int>> p;
    Future<Result<int>> chained;
    {
        IntFuture f = p.future();
        chained = f.then([](const Result<int>& r) { return r; });
    }
    EXPECT_TRUE(p.resultNeeded());  // the source future is gone, but the chain wants the value
    chained.reset();
    EXPECT_FALSE(p.resultNeeded());

    Promise<Result<int>> q;
    {
        IntFuture f = q.future();
        f.onReady([](const Result<int>&) {});
    }
    EXPECT_TRUE(q.resultNeeded());  // a plain callback always wants it
}

TEST(Future, ExplicitCancelCompletesWithCancelled) {
    Promise<Result<int>> p;
    IntFuture f = p.future();
    IntFuture observer = f;
    EXPECT_TRUE(f.cancel());
    EXPECT_FALSE(p.resultNeeded());
    ASSERT_TRUE(observer.ready());
    EXPECT_EQ(observer.get().status().code(), StatusCode::kCancelled);
    EXPECT_FALSE(p.set(5));  // the producer learns it was too late
    EXPECT_FALSE(f.cancel());
    EXPECT_EQ(f.get().status().code(), StatusCode::kCancelled);
}

TEST(Future, AbandonedPromiseCompletesWithCancelled) {
    IntFuture f;
    {
        Promise<Result<int>> p;
        f = p.future();
    }
    ASSERT_TRUE(f.ready());
    EXPECT_EQ(f.get().status().code(), StatusCode::kCancelled);

    Future<Status> s;
    {
        auto [p, fut] = makePromiseFuture<Status>();
        s = fut;
        Promise<Status> moved = std::move(p);  // moving the promise does not abandon it
        EXPECT_FALSE(s.ready());
        moved.set(Status::Ok());
    }
    EXPECT_TRUE(s.get().ok());
}

TEST(Future, MakeReadyFuture) {
    IntFuture f = makeReadyFuture<Result<int>>(3);
    ASSERT_TRUE(f.ready());
    EXPECT_EQ(*f.get(), 3);
}

TEST(Future, ManyWaitersOnManyThreads) {
    auto [p, f] = makePromiseFuture<Result<int>>();
    std::vector<std::thread> waiters;
    std::atomic<int> sum{0};
    for (int i = 0; i < 4; ++i) {
        waiters.emplace_back([f = f, &sum] { sum += *f.get(); });
    }
    p.set(10);
    for (auto& t : waiters) t.join();
    EXPECT_EQ(sum.load(), 40);
}

}  // namespace
}  // namespace vs
