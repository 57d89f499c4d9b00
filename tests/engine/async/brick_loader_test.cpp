// BrickLoader against MockBrickStore: ordering, queue bound, coalescing, cancellation, the cache
// path, errors, batching, residency, counters and destruction with reads in flight.
#include "volstream/async/brick_loader.h"

#include <gtest/gtest.h>

#include <thread>

#include "mock_brick_store.h"

namespace vs {
namespace {

using test::brickKey;
using test::hasContentFor;
using test::MockBrickStore;

using BrickFuture = Future<Result<Brick>>;

std::vector<uint64_t> indices(const std::vector<BrickKey>& keys) {
    std::vector<uint64_t> out;
    for (const auto& k : keys) out.push_back(k.index);
    return out;
}

/// A loader on a ManualExecutor with an immediate mock: fully deterministic.
struct ManualRig {
    explicit ManualRig(BrickLoaderOptions o = oneReader(), uint64_t budget = 1 << 20)
        : store(std::make_shared<MockBrickStore>(MockBrickStore::Mode::kImmediate)),
          cache(std::make_shared<CachePool>(budget)),
          loader(store, cache, executor, o) {}
    static BrickLoaderOptions oneReader() {
        BrickLoaderOptions o;
        o.maxConcurrentReads = 1;
        return o;
    }
    ManualExecutor executor;
    std::shared_ptr<MockBrickStore> store;
    std::shared_ptr<CachePool> cache;
    BrickLoader loader;
};

/// A loader on worker threads with a blocking mock: the test answers each read.
struct ThreadedRig {
    explicit ThreadedRig(size_t threads, BrickLoaderOptions o)
        : pool(threads),
          store(std::make_shared<MockBrickStore>(MockBrickStore::Mode::kBlocking)),
          cache(std::make_shared<CachePool>(1 << 20)),
          loader(std::make_unique<BrickLoader>(store, cache, pool, o)) {}
    ~ThreadedRig() {
        loader.reset();
        store->failAllPending();  // never leave a worker blocked in the mock
    }
    ThreadPoolExecutor pool;
    std::shared_ptr<MockBrickStore> store;
    std::shared_ptr<CachePool> cache;
    std::unique_ptr<BrickLoader> loader;
};

TEST(BrickLoader, ReadsHigherPriorityFirst) {
    ManualRig rig;
    std::vector<BrickFuture> futures;
    const int priorities[] = {1, 5, 3, 9, 0, -2};
    for (uint64_t i = 0; i < 6; ++i)
        futures.push_back(rig.loader.request(brickKey(i), priorities[i]));
    EXPECT_TRUE(rig.store->log().empty());  // nothing runs before the executor does
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{3, 1, 2, 0, 4, 5}));
    for (auto& f : futures) {
        ASSERT_TRUE(f.ready());
        ASSERT_TRUE(f.get().ok()) << f.get().status().toString();
        EXPECT_TRUE(hasContentFor(*f.get()));
    }
}

TEST(BrickLoader, FifoWithinOnePriority) {
    ManualRig rig;
    std::vector<BrickFuture> futures;
    const uint64_t order[] = {40, 10, 30, 20, 50};
    for (uint64_t i : order) futures.push_back(rig.loader.request(brickKey(i), 2));
    futures.push_back(rig.loader.request(brickKey(5), 3));
    futures.push_back(rig.loader.request(brickKey(6), 1));
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{5, 40, 10, 30, 20, 50, 6}));
}

TEST(BrickLoader, PriorityOrderOnWorkerThreads) {
    BrickLoaderOptions o;
    o.maxConcurrentReads = 1;
    ThreadedRig rig(2, o);
    BrickFuture a = rig.loader->request(brickKey(0), 0);
    auto readA = rig.store->nextRead();
    ASSERT_NE(readA, nullptr);
    EXPECT_EQ(indices(readA->keys), (std::vector<uint64_t>{0}));
    // Queued while the only reader is busy with 0.
    BrickFuture b = rig.loader->request(brickKey(1), 1);
    BrickFuture c = rig.loader->request(brickKey(2), 5);
    BrickFuture d = rig.loader->request(brickKey(3), 3);
    EXPECT_FALSE(a.ready());
    readA->respondWithContent();
    std::vector<uint64_t> order;
    for (int i = 0; i < 3; ++i) {
        auto r = rig.store->nextRead();
        ASSERT_NE(r, nullptr);
        order.push_back(r->keys[0].index);
        r->respondWithContent();
    }
    EXPECT_EQ(order, (std::vector<uint64_t>{2, 3, 1}));
    for (BrickFuture* f : {&a, &b, &c, &d}) {
        ASSERT_TRUE(f->get().ok());
        EXPECT_TRUE(hasContentFor(*f->get()));
    }
}

TEST(BrickLoader, FullQueueRejectsTheLowestPriority) {
    BrickLoaderOptions o = ManualRig::oneReader();
    o.queueCapacity = 3;
    ManualRig rig(o);
    BrickFuture p1 = rig.loader.request(brickKey(1), 1);
    BrickFuture p2 = rig.loader.request(brickKey(2), 2);
    BrickFuture p3 = rig.loader.request(brickKey(3), 3);
    // Not above the lowest waiting (1): refused at once.
    BrickFuture p0 = rig.loader.request(brickKey(0), 1);
    ASSERT_TRUE(p0.ready());
    EXPECT_EQ(p0.get().status().code(), StatusCode::kResourceExhausted);
    EXPECT_NE(p0.get().status().message().find("load queue full"), std::string::npos);
    // Above it: the priority-1 request is evicted instead.
    BrickFuture p5 = rig.loader.request(brickKey(5), 5);
    ASSERT_TRUE(p1.ready());
    EXPECT_EQ(p1.get().status().code(), StatusCode::kResourceExhausted);
    EXPECT_FALSE(p5.ready());
    // Joining a queued request takes no new slot.
    BrickFuture p2again = rig.loader.request(brickKey(2), 0);
    EXPECT_FALSE(p2again.ready());
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{5, 3, 2}));
    EXPECT_TRUE(p2again.get().ok());
    const BrickLoaderStats s = rig.loader.stats();
    EXPECT_EQ(s.rejected, 2u);
    EXPECT_EQ(s.read, 3u);
}

TEST(BrickLoader, FullQueuePurgesAbandonedRequestsFirst) {
    BrickLoaderOptions o = ManualRig::oneReader();
    o.queueCapacity = 2;
    ManualRig rig(o);
    rig.loader.request(brickKey(1), 9);  // future dropped at once
    BrickFuture b = rig.loader.request(brickKey(2), 9);
    BrickFuture c = rig.loader.request(brickKey(3), 0);  // would be refused if 1 still counted
    EXPECT_FALSE(c.ready());
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{2, 3}));
    EXPECT_TRUE(c.get().ok());
    EXPECT_EQ(rig.loader.stats().cancelled, 1u);
    EXPECT_EQ(rig.loader.stats().rejected, 0u);
}

TEST(BrickLoader, CoalescesDuplicateRequests) {
    ManualRig rig;
    BrickFuture a = rig.loader.request(brickKey(7), 0);
    BrickFuture b = rig.loader.request(brickKey(7), 4);  // raises the shared read's priority
    BrickFuture other = rig.loader.request(brickKey(8), 2);
    BrickFuture c = rig.loader.request(brickKey(7), 1);
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{7, 8}));
    ASSERT_TRUE(a.get().ok() && b.get().ok() && c.get().ok());
    EXPECT_EQ(a.get()->payload.get(), b.get()->payload.get());  // one read, one payload
    EXPECT_EQ(a.get()->payload.get(), c.get()->payload.get());
    EXPECT_TRUE(hasContentFor(*c.get()));
    EXPECT_EQ(rig.loader.stats().coalesced, 2u);
    EXPECT_EQ(rig.loader.stats().read, 2u);
}

TEST(BrickLoader, CoalescesOntoAReadAlreadyInTheStore) {
    BrickLoaderOptions o;
    ThreadedRig rig(2, o);
    BrickFuture a = rig.loader->request(brickKey(3), 0);
    auto read = rig.store->nextRead();
    ASSERT_NE(read, nullptr);
    EXPECT_EQ(rig.loader->residency(brickKey(3)), Residency::kLoading);
    BrickFuture b = rig.loader->request(brickKey(3), 0);
    read->respondWithContent();
    ASSERT_TRUE(a.get().ok());
    ASSERT_TRUE(b.get().ok());
    EXPECT_EQ(a.get()->payload.get(), b.get()->payload.get());
    EXPECT_EQ(rig.store->log().size(), 1u);
    EXPECT_EQ(rig.loader->stats().coalesced, 1u);
}

TEST(BrickLoader, DroppedFuturesCancelTheReadBeforeItStarts) {
    ManualRig rig;
    { BrickFuture gone = rig.loader.request(brickKey(1), 5); }
    BrickFuture kept = rig.loader.request(brickKey(2), 1);
    // Coalesced: the read is needed while any one of the futures lives.
    BrickFuture x1 = rig.loader.request(brickKey(3), 0);
    BrickFuture x2 = rig.loader.request(brickKey(3), 0);
    x1.reset();
    BrickFuture y1 = rig.loader.request(brickKey(4), 0);
    BrickFuture y2 = y1;
    y1.reset();
    y2.reset();
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{2, 3}));
    EXPECT_TRUE(kept.get().ok());
    EXPECT_TRUE(x2.get().ok());
    EXPECT_EQ(rig.loader.stats().cancelled, 2u);
    EXPECT_EQ(rig.loader.residency(brickKey(1)), Residency::kOnDisk);
}

TEST(BrickLoader, DroppingAChainedFutureCancelsToo) {
    ManualRig rig;
    Future<Result<size_t>> size =
        rig.loader.request(brickKey(1)).then([](const Result<Brick>& b) -> Result<size_t> {
            if (!b.ok()) return b.status();
            return b->size();
        });
    Future<Result<size_t>> dropped =
        rig.loader.request(brickKey(2)).then([](const Result<Brick>& b) -> Result<size_t> {
            if (!b.ok()) return b.status();
            return b->size();
        });
    dropped.reset();
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{1}));
    ASSERT_TRUE(size.get().ok());
    EXPECT_EQ(*size.get(), test::contentSize(brickKey(1)));
}

TEST(BrickLoader, ExplicitCancelAffectsOnlyThatRequest) {
    ManualRig rig;
    BrickFuture a = rig.loader.request(brickKey(1));
    BrickFuture observer = a;
    EXPECT_TRUE(a.cancel());
    ASSERT_TRUE(observer.ready());
    EXPECT_EQ(observer.get().status().code(), StatusCode::kCancelled);
    BrickFuture b1 = rig.loader.request(brickKey(2));
    BrickFuture b2 = rig.loader.request(brickKey(2));
    b1.cancel();
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{2}));  // 1 never read
    EXPECT_EQ(b1.get().status().code(), StatusCode::kCancelled);
    ASSERT_TRUE(b2.get().ok());
    EXPECT_TRUE(hasContentFor(*b2.get()));
}

TEST(BrickLoader, CacheHitNeedsNoRead) {
    ManualRig rig;
    BrickFuture first = rig.loader.request(brickKey(4));
    rig.executor.runAll();
    ASSERT_TRUE(first.get().ok());
    EXPECT_EQ(rig.loader.residency(brickKey(4)), Residency::kHost);
    BrickFuture again = rig.loader.request(brickKey(4));
    ASSERT_TRUE(again.ready());  // answered inside request(), no task ran
    EXPECT_EQ(rig.executor.pending(), 0u);
    EXPECT_EQ(again.get()->payload.get(), first.get()->payload.get());
    EXPECT_EQ(rig.store->log().size(), 1u);
    EXPECT_EQ(rig.loader.stats().cacheHits, 1u);
    EXPECT_EQ(rig.cache->stats().hits, 1u);
}

TEST(BrickLoader, StoreErrorsReachEveryWaiter) {
    ManualRig rig;
    rig.store->failKey(brickKey(3), corrupt("vol.hybon: store 1 level 0 brick #3: bad checksum"));
    BrickFuture a = rig.loader.request(brickKey(3));
    BrickFuture b = rig.loader.request(brickKey(3));
    BrickFuture ok = rig.loader.request(brickKey(4));
    rig.executor.runAll();
    for (BrickFuture* f : {&a, &b}) {
        ASSERT_FALSE(f->get().ok());
        EXPECT_EQ(f->get().status().code(), StatusCode::kCorrupt);
        EXPECT_EQ(f->get().status().message(), "vol.hybon: store 1 level 0 brick #3: bad checksum");
    }
    EXPECT_TRUE(ok.get().ok());
    EXPECT_EQ(rig.loader.residency(brickKey(3)), Residency::kFailed);
    EXPECT_FALSE(rig.cache->contains(brickKey(3)));
    EXPECT_EQ(rig.loader.stats().failed, 1u);
    // Failures are not cached: asking again reads again.
    BrickFuture retry = rig.loader.request(brickKey(3));
    EXPECT_EQ(rig.loader.residency(brickKey(3)), Residency::kLoading);
    rig.executor.runAll();
    EXPECT_EQ(rig.store->log().size(), 3u);
}

TEST(BrickLoader, WorkerSideErrorsCrossThreads) {
    BrickLoaderOptions o;
    ThreadedRig rig(2, o);
    BrickFuture a = rig.loader->request(brickKey(1));
    auto read = rig.store->nextRead();
    ASSERT_NE(read, nullptr);
    read->fail(ioError("vol.hybon: pread at offset 4096: Input/output error"));
    ASSERT_FALSE(a.get().ok());
    EXPECT_EQ(a.get().status().code(), StatusCode::kIoError);
    EXPECT_EQ(rig.loader->residency(brickKey(1)), Residency::kFailed);
}

TEST(BrickLoader, MalformedStoreAnswersBecomeInternalErrors) {
    ManualRig rig;
    class WrongKeyStore final : public BrickStore {
      public:
        Result<Brick> read(const BrickKey& key) override {
            BrickKey other = key;
            other.index += 1;
            return Brick::make(other, test::contentFor(other));
        }
    };
    BrickLoader loader(std::make_shared<WrongKeyStore>(), rig.cache, rig.executor);
    BrickFuture f = loader.request(brickKey(1));
    rig.executor.runAll();
    EXPECT_EQ(f.get().status().code(), StatusCode::kInternal);
    EXPECT_FALSE(rig.cache->contains(brickKey(2)));
}

TEST(BrickLoader, ReprioritizeMovesAQueuedRead) {
    ManualRig rig;
    BrickFuture a = rig.loader.request(brickKey(1), 1);
    BrickFuture b = rig.loader.request(brickKey(2), 2);
    BrickFuture c = rig.loader.request(brickKey(3), 3);
    EXPECT_TRUE(rig.loader.reprioritize(brickKey(1), 10));
    EXPECT_TRUE(rig.loader.reprioritize(brickKey(3), -1));
    EXPECT_FALSE(rig.loader.reprioritize(brickKey(99), 10));
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{1, 2, 3}));
    EXPECT_FALSE(rig.loader.reprioritize(brickKey(1), 3));  // done: nothing to move
}

TEST(BrickLoader, CancelAllByPredicate) {
    ManualRig rig;
    std::vector<BrickFuture> f;
    for (uint64_t i = 0; i < 6; ++i) f.push_back(rig.loader.request(brickKey(i), 0));
    EXPECT_EQ(rig.loader.cancelAll([](const BrickKey& k) { return k.index % 2 == 0; }), 3u);
    for (uint64_t i = 0; i < 6; i += 2) {
        ASSERT_TRUE(f[i].ready());
        EXPECT_EQ(f[i].get().status().code(), StatusCode::kCancelled);
    }
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{1, 3, 5}));
    EXPECT_EQ(rig.loader.stats().cancelled, 3u);
}

TEST(BrickLoader, CancelAllDuringTheReadStillCachesTheBrick) {
    BrickLoaderOptions o;
    ThreadedRig rig(2, o);
    BrickFuture a = rig.loader->request(brickKey(5));
    auto read = rig.store->nextRead();
    ASSERT_NE(read, nullptr);
    EXPECT_EQ(rig.loader->cancelAll([](const BrickKey&) { return true; }), 1u);
    ASSERT_TRUE(a.ready());
    EXPECT_EQ(a.get().status().code(), StatusCode::kCancelled);
    BrickFuture late = rig.loader->request(brickKey(5));  // joins the read still in the store
    read->respondWithContent();
    ASSERT_TRUE(late.get().ok());
    EXPECT_TRUE(hasContentFor(*late.get()));
    EXPECT_EQ(rig.store->log().size(), 1u);
    EXPECT_TRUE(rig.cache->contains(brickKey(5)));
}

TEST(BrickLoader, ReadsAdjacentBricksTogether) {
    BrickLoaderOptions o = ManualRig::oneReader();
    o.maxBatch = 3;
    ManualRig rig(o);
    rig.store->setAdjacency(true);
    std::vector<BrickFuture> f;
    for (uint64_t i : {1, 2, 3, 4, 9, 10}) f.push_back(rig.loader.request(brickKey(i), 0));
    f.push_back(rig.loader.request(brickKey(2, /*level=*/1), 0));  // other level: not adjacent
    rig.executor.runAll();
    const auto calls = rig.store->calls();
    ASSERT_EQ(calls.size(), 4u);
    EXPECT_EQ(indices(calls[0]), (std::vector<uint64_t>{1, 2, 3}));
    EXPECT_EQ(indices(calls[1]), (std::vector<uint64_t>{4}));
    EXPECT_EQ(indices(calls[2]), (std::vector<uint64_t>{9, 10}));
    EXPECT_EQ(calls[3][0].level, 1);
    for (auto& x : f) {
        ASSERT_TRUE(x.get().ok());
        EXPECT_TRUE(hasContentFor(*x.get()));
    }
    EXPECT_EQ(rig.loader.stats().readCalls, 4u);
    EXPECT_EQ(rig.loader.stats().read, 7u);
}

TEST(BrickLoader, BytesInFlightBoundHoldsBackTheNextRead) {
    BrickLoaderOptions o;
    o.maxConcurrentReads = 4;
    o.maxBytesInFlight = test::contentSize(brickKey(1));  // room for one brick at a time
    ManualExecutor executor;
    auto store = std::make_shared<MockBrickStore>(MockBrickStore::Mode::kBlocking);
    auto cache = std::make_shared<CachePool>(1 << 20);
    BrickLoader loader(store, cache, executor, o);
    BrickFuture a = loader.request(brickKey(1));
    std::thread t1([&] { executor.runOne(); });  // blocks inside the store on brick 1
    auto readA = store->nextRead();
    ASSERT_NE(readA, nullptr);
    BrickFuture b = loader.request(brickKey(2));
    EXPECT_EQ(executor.pending(), 0u);  // no task for 2 while 1 fills the byte bound
    EXPECT_EQ(loader.stats().queued, 1u);
    EXPECT_EQ(loader.stats().inFlight, 1u);
    readA->respondWithContent();
    t1.join();
    EXPECT_EQ(executor.pending(), 1u);  // 1's completion started 2
    std::thread t2([&] { executor.runOne(); });
    auto readB = store->nextRead();
    ASSERT_NE(readB, nullptr);
    EXPECT_EQ(readB->keys[0].index, 2u);
    readB->respondWithContent();
    t2.join();
    EXPECT_TRUE(a.get().ok());
    EXPECT_TRUE(b.get().ok());
}

TEST(BrickLoader, ResidencyStates) {
    ManualRig rig;
    const BrickKey k = brickKey(8);
    EXPECT_EQ(rig.loader.residency(k), Residency::kOnDisk);
    BrickFuture f = rig.loader.request(k);
    EXPECT_EQ(rig.loader.residency(k), Residency::kLoading);
    rig.executor.runAll();
    EXPECT_EQ(rig.loader.residency(k), Residency::kHost);
    rig.loader.markOnDevice(k, true);
    EXPECT_EQ(rig.loader.residency(k), Residency::kDevice);
    rig.loader.markOnDevice(k, false);
    EXPECT_EQ(rig.loader.residency(k), Residency::kHost);
    rig.cache->clear();
    EXPECT_EQ(rig.loader.residency(k), Residency::kOnDisk);
    EXPECT_STREQ(residencyName(Residency::kFailed), "Failed");
}

TEST(BrickLoader, CountersAddUp) {
    BrickLoaderOptions o = ManualRig::oneReader();
    o.queueCapacity = 4;
    ManualRig rig(o);
    rig.store->failKey(brickKey(2), ioError("x.hybon: brick 2 unreadable"));
    std::vector<BrickFuture> keep;
    keep.push_back(rig.loader.request(brickKey(1), 1));
    keep.push_back(rig.loader.request(brickKey(1), 1));  // coalesced
    keep.push_back(rig.loader.request(brickKey(2), 1));
    rig.loader.request(brickKey(3), 1);  // dropped: cancelled
    keep.push_back(rig.loader.request(brickKey(4), 1));
    // Full (1,2,3,4): the abandoned 3 is purged to make room for 5...
    keep.push_back(rig.loader.request(brickKey(5), 0));
    // ...but then 1,2,4,5 all wait and 6 is not above the lowest (5, priority 0): refused.
    keep.push_back(rig.loader.request(brickKey(6), 0));
    EXPECT_EQ(keep.back().get().status().code(), StatusCode::kResourceExhausted);
    rig.executor.runAll();
    keep.push_back(rig.loader.request(brickKey(1), 0));  // cache hit
    const BrickLoaderStats s = rig.loader.stats();
    EXPECT_EQ(s.requested, 8u);
    EXPECT_EQ(s.coalesced, 1u);
    EXPECT_EQ(s.rejected, 1u);
    EXPECT_EQ(s.cancelled, 1u);
    EXPECT_EQ(s.read, 3u);
    EXPECT_EQ(s.failed, 1u);
    EXPECT_EQ(s.readCalls, 4u);
    EXPECT_EQ(s.cacheHits, 1u);
    EXPECT_EQ(s.bytesRead, test::contentSize(brickKey(1)) + test::contentSize(brickKey(4)) +
                               test::contentSize(brickKey(5)));
    EXPECT_EQ(s.queued, 0u);
    EXPECT_EQ(s.inFlight, 0u);
    const std::string line = s.toString();
    EXPECT_NE(line.find("requested=8 hits=1 coalesced=1 rejected=1 cancelled=1"), std::string::npos)
        << line;
}

TEST(BrickLoader, DestructionWithReadsInFlightCancelsEveryFuture) {
    ThreadPoolExecutor pool(2);
    auto store = std::make_shared<MockBrickStore>(MockBrickStore::Mode::kBlocking);
    auto cache = std::make_shared<CachePool>(1 << 20);
    std::vector<BrickFuture> futures;
    std::shared_ptr<MockBrickStore::PendingRead> r1, r2;
    {
        BrickLoaderOptions o;
        o.maxConcurrentReads = 2;
        BrickLoader loader(store, cache, pool, o);
        for (uint64_t i = 0; i < 4; ++i) futures.push_back(loader.request(brickKey(i), 4 - int(i)));
        r1 = store->nextRead();
        r2 = store->nextRead();
        ASSERT_NE(r1, nullptr);
        ASSERT_NE(r2, nullptr);
    }  // two reads blocked in the store, two queued
    for (auto& f : futures) {
        ASSERT_TRUE(f.ready());  // at once, without waiting for the store
        EXPECT_EQ(f.get().status().code(), StatusCode::kCancelled);
    }
    // The blocked workers finish later; their results are dropped, not cached.
    r1->respondWithContent();
    r2->respondWithContent();
    EXPECT_EQ(store->nextRead(std::chrono::milliseconds(50)), nullptr);  // queued ones never read
    EXPECT_EQ(store->log().size(), 2u);
}

TEST(BrickLoader, DestructionWithTasksNeverRun) {
    ManualExecutor executor;
    auto store = std::make_shared<MockBrickStore>(MockBrickStore::Mode::kImmediate);
    BrickFuture f;
    {
        BrickLoader loader(store, std::make_shared<CachePool>(1000), executor);
        f = loader.request(brickKey(1));
    }
    ASSERT_TRUE(f.ready());
    EXPECT_EQ(f.get().status().code(), StatusCode::kCancelled);
    executor.runAll();  // the orphaned task finds nothing to do
    EXPECT_TRUE(store->log().empty());
}

TEST(BrickLoader, InlineExecutorCompletesInsideRequest) {
    InlineExecutor executor;
    auto store = std::make_shared<MockBrickStore>(MockBrickStore::Mode::kImmediate);
    BrickLoader loader(store, std::make_shared<CachePool>(1 << 16), executor);
    BrickFuture f = loader.request(brickKey(6));
    ASSERT_TRUE(f.ready());
    ASSERT_TRUE(f.get().ok());
    EXPECT_TRUE(hasContentFor(*f.get()));
}

// prefetch(): read into the cache with nobody waiting (a dropped future would cancel a read);
// a later request finds the brick resident or joins the read; dropPrefetches discards the queued
// ones; a full queue refuses a prefetch without evicting anyone, and a frame's request (higher
// priority) evicts a queued prefetch.
TEST(BrickLoader, PrefetchReadsIntoTheCacheWithNobodyWaiting) {
    ManualRig rig;
    EXPECT_EQ(rig.loader.prefetch(brickKey(1)), PrefetchResult::kQueued);
    EXPECT_EQ(rig.loader.prefetch(brickKey(2)), PrefetchResult::kQueued);
    EXPECT_EQ(rig.loader.prefetch(brickKey(1)), PrefetchResult::kJoined);
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{1, 2}));
    EXPECT_EQ(rig.loader.residency(brickKey(1)), Residency::kHost);
    EXPECT_EQ(rig.loader.prefetch(brickKey(2)), PrefetchResult::kResident);
    BrickFuture f = rig.loader.request(brickKey(1));
    ASSERT_TRUE(f.ready());  // from the cache: no read
    ASSERT_TRUE(f.get().ok());
    EXPECT_TRUE(hasContentFor(*f.get()));
    EXPECT_EQ(rig.store->log().size(), 2u);

    // A request joins a queued prefetch (one read); dropped prefetches are never read.
    EXPECT_EQ(rig.loader.prefetch(brickKey(3)), PrefetchResult::kQueued);
    BrickFuture g = rig.loader.request(brickKey(3));
    EXPECT_EQ(rig.loader.prefetch(brickKey(4)), PrefetchResult::kQueued);
    EXPECT_EQ(rig.loader.prefetch(brickKey(5)), PrefetchResult::kQueued);
    EXPECT_EQ(rig.loader.dropPrefetches(), 3u);
    rig.executor.runAll();
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{1, 2, 3}));
    ASSERT_TRUE(g.ready());
    EXPECT_TRUE(g.get().ok());
    EXPECT_EQ(rig.loader.residency(brickKey(4)), Residency::kOnDisk);
}

TEST(BrickLoader, AFullQueueRefusesPrefetchesAndRequestsEvictThem) {
    BrickLoaderOptions o = ManualRig::oneReader();
    o.queueCapacity = 2;
    ManualRig rig(o);
    EXPECT_EQ(rig.loader.prefetch(brickKey(1)), PrefetchResult::kQueued);
    EXPECT_EQ(rig.loader.prefetch(brickKey(2)), PrefetchResult::kQueued);
    EXPECT_EQ(rig.loader.prefetch(brickKey(3)), PrefetchResult::kRefused);
    // A frame's request (priority 0) over the prefetches' -1: the newest prefetch loses.
    BrickFuture f = rig.loader.request(brickKey(9));
    rig.executor.runAll();
    ASSERT_TRUE(f.ready());
    EXPECT_TRUE(f.get().ok());
    EXPECT_EQ(indices(rig.store->log()), (std::vector<uint64_t>{9, 1}));
    // Prefetches still take a failing read quietly; the next request retries.
    rig.store->failKey(brickKey(7), ioError("bad sector"));
    EXPECT_EQ(rig.loader.prefetch(brickKey(7)), PrefetchResult::kQueued);
    rig.executor.runAll();
    EXPECT_EQ(rig.loader.residency(brickKey(7)), Residency::kFailed);
}

}  // namespace
}  // namespace vs
