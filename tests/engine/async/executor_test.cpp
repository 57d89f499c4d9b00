// Executors: manual stepping order, inline execution, the thread pool's drain-then-join.
#include "volstream/async/executor.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

namespace vs {
namespace {

TEST(ManualExecutor, RunsTasksOneByOneInPostOrder) {
    ManualExecutor ex;
    std::vector<int> order;
    for (int i = 0; i < 3; ++i) ex.post([&order, i] { order.push_back(i); });
    EXPECT_EQ(ex.pending(), 3u);
    EXPECT_TRUE(ex.runOne());
    EXPECT_EQ(order, std::vector<int>({0}));
    EXPECT_EQ(ex.pending(), 2u);
    // A task that posts more work: runAll runs that too.
    ex.post([&] { ex.post([&order] { order.push_back(7); }); });
    EXPECT_EQ(ex.runAll(), 4u);
    EXPECT_EQ(order, std::vector<int>({0, 1, 2, 7}));
    EXPECT_FALSE(ex.runOne());
    EXPECT_EQ(ex.pending(), 0u);
}

TEST(ManualExecutor, DestroysPendingTasksWithoutRunningThem) {
    auto token = std::make_shared<int>(5);
    bool ran = false;
    {
        ManualExecutor ex;
        ex.post([token, &ran] { ran = true; });
        EXPECT_EQ(token.use_count(), 2);
    }
    EXPECT_FALSE(ran);
    EXPECT_EQ(token.use_count(), 1);
}

TEST(InlineExecutor, RunsOnThePostingThread) {
    InlineExecutor ex;
    std::thread::id where;
    ex.post([&] { where = std::this_thread::get_id(); });
    EXPECT_EQ(where, std::this_thread::get_id());
}

TEST(ThreadPoolExecutor, RunsEveryTaskOnWorkersAndDrainsOnDestruction) {
    std::atomic<int> count{0};
    std::mutex m;
    std::set<std::thread::id> threads;
    {
        ThreadPoolExecutor pool(3);
        EXPECT_EQ(pool.threadCount(), 3u);
        for (int i = 0; i < 200; ++i) {
            pool.post([&] {
                {
                    std::lock_guard<std::mutex> lock(m);
                    threads.insert(std::this_thread::get_id());
                }
                // Work posted from a task during the drain still runs.
                if (count.fetch_add(1) == 0) pool.post([&] { count.fetch_add(1000); });
            });
        }
    }
    EXPECT_EQ(count.load(), 1200);
    EXPECT_EQ(threads.count(std::this_thread::get_id()), 0u);
    EXPECT_GE(threads.size(), 1u);
    EXPECT_LE(threads.size(), 3u);
}

TEST(ThreadPoolExecutor, ZeroThreadsMeansOne) {
    ThreadPoolExecutor pool(0);
    EXPECT_EQ(pool.threadCount(), 1u);
}

}  // namespace
}  // namespace vs
