// ProgramCache: one build per key, hits counted, kernels cached, concurrent requests share a build.
#include "volstream/cl/program_cache.h"

#include <gtest/gtest.h>

#include <thread>
#include <vector>

#include "cl_test_env.h"

namespace vs {
namespace {

// A unique body per test keeps the counts independent of other tests' programs.
std::string tinyProgram(const char* tag) {
    return std::string("__kernel void vs_test_") + tag +
           "(__global uint* out) { out[get_global_id(0)] = get_global_id(0) + 1u; }\n";
}

TEST(ProgramCacheTest, SameKeyTwiceBuildsOnce) {
    VS_REQUIRE_CL(ctx);
    ProgramCache& cache = ctx.programs();
    const std::string src = tinyProgram("cache_once");
    auto s0 = cache.stats();
    auto a = cache.programFromSource("cache_once", src);
    ASSERT_TRUE(a.ok()) << a.status().toString();
    auto s1 = cache.stats();
    EXPECT_EQ(s1.builds, s0.builds + 1);
    EXPECT_EQ(s1.hits, s0.hits);
    auto b = cache.programFromSource("cache_once", src);
    ASSERT_TRUE(b.ok());
    auto s2 = cache.stats();
    EXPECT_EQ(*a, *b);
    EXPECT_EQ(s2.builds, s1.builds);
    EXPECT_EQ(s2.hits, s1.hits + 1);

    // Other options are another key; so is other text under the same name.
    auto c = cache.programFromSource("cache_once", src, "-DVS_TEST_OPTION=1");
    ASSERT_TRUE(c.ok());
    EXPECT_NE(*c, *a);
    auto d = cache.programFromSource("cache_once", tinyProgram("cache_once_v2"));
    ASSERT_TRUE(d.ok());
    EXPECT_NE(*d, *a);
    EXPECT_EQ(cache.stats().builds, s2.builds + 2);
}

TEST(ProgramCacheTest, FileProgramsByEitherNameShareOneBuild) {
    VS_REQUIRE_CL(ctx);
    ProgramCache& cache = ctx.programs();
    auto a = cache.program("layout_check");
    ASSERT_TRUE(a.ok()) << a.status().toString();
    auto s = cache.stats();
    auto b = cache.program("layout_check.cl");
    ASSERT_TRUE(b.ok());
    EXPECT_EQ(*a, *b);
    EXPECT_EQ(cache.stats().builds, s.builds);
    EXPECT_EQ(cache.stats().hits, s.hits + 1);
}

TEST(ProgramCacheTest, KernelsAreCreatedOncePerName) {
    VS_REQUIRE_CL(ctx);
    ProgramCache& cache = ctx.programs();
    const std::string src = tinyProgram("kernel_once");
    auto k1 = cache.kernelFromSource("kernel_once", src, "vs_test_kernel_once");
    ASSERT_TRUE(k1.ok()) << k1.status().toString();
    auto s = cache.stats();
    auto k2 = cache.kernelFromSource("kernel_once", src, "vs_test_kernel_once");
    ASSERT_TRUE(k2.ok());
    EXPECT_EQ(*k1, *k2);
    EXPECT_EQ(cache.stats().kernelsCreated, s.kernelsCreated);
    EXPECT_EQ((*k1)->name(), "vs_test_kernel_once");
    EXPECT_GT((*k1)->workGroupSize(), 0u);
    EXPECT_GE((*k1)->preferredMultiple(), 1u);
}

TEST(ProgramCacheTest, ConcurrentRequestsShareOneBuild) {
    VS_REQUIRE_CL(ctx);
    ProgramCache& cache = ctx.programs();
    const std::string src = tinyProgram("concurrent");
    auto s0 = cache.stats();
    constexpr int kThreads = 8;
    std::vector<ClKernel*> got(kThreads, nullptr);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t)
        threads.emplace_back([&, t] {
            auto k = cache.kernelFromSource("concurrent", src, "vs_test_concurrent");
            if (k.ok()) got[t] = *k;
        });
    for (auto& th : threads) th.join();
    for (int t = 0; t < kThreads; ++t) {
        ASSERT_NE(got[t], nullptr) << t;
        EXPECT_EQ(got[t], got[0]);
    }
    auto s1 = cache.stats();
    EXPECT_EQ(s1.builds, s0.builds + 1);
    EXPECT_EQ(s1.hits, s0.hits + kThreads - 1);
    EXPECT_EQ(s1.kernelsCreated, s0.kernelsCreated + 1);
}

TEST(ProgramCacheTest, KeyIncludesDeviceAndDriver) {
    VS_REQUIRE_CL(ctx);
    ProgramKey a{"p", "-cl-std=CL1.2", 1, "3.1", 0};
    ProgramKey b = a;
    EXPECT_FALSE(a < b || b < a);
    b.driverVersion = "3.2";
    EXPECT_TRUE(a < b || b < a);
    b = a;
    b.device = 2;
    EXPECT_TRUE(a < b || b < a);
    EXPECT_EQ(programBaseName("brick_stats.cl"), "brick_stats");
    EXPECT_EQ(programBaseName("brick_stats"), "brick_stats");
    EXPECT_EQ(ctx.programs().baseOptions(), "-cl-std=CL1.2");
}

}  // namespace
}  // namespace vs
