// launch(), the profiler report and ClBuffer transfers, on small test kernels.
#include "volstream/cl/launch.h"

#include <gtest/gtest.h>

#include <numeric>

#include "cl_test_env.h"
#include "volstream/cl/buffer.h"

namespace vs {
namespace {

// One program for all launch tests: one build per test binary.
const char* kLaunchProgram = R"CL(
__kernel void vs_test_ids(__global uint* out, uint tag) {
    size_t x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
    size_t i = x + get_global_size(0) * (y + get_global_size(1) * z);
    out[i] = (uint)(x | (y << 8) | (z << 16)) ^ tag;
}
__kernel void vs_test_group(__global uint* out, __local uint* scratch) {
    scratch[get_local_id(0)] = (uint)get_local_id(0);
    barrier(CLK_LOCAL_MEM_FENCE);
    out[get_global_id(0)] = (uint)get_group_id(0) * 1000u + scratch[get_local_size(0) - 1u];
}
__kernel void vs_test_saxpy(__global float* y, __global const float* x, float a, uint n) {
    size_t i = get_global_id(0);
    if (i < n) y[i] = a * x[i] + y[i];
}
)CL";

ClKernel* testKernel(ClContext& ctx, const char* name) {
    auto k = ctx.programs().kernelFromSource("launch_test", kLaunchProgram, name);
    EXPECT_TRUE(k.ok()) << k.status().toString();
    return k.ok() ? *k : nullptr;
}

TEST(LaunchTest, OneTwoAndThreeDimensionalRanges) {
    VS_REQUIRE_CL(ctx);
    ClKernel* k = testKernel(ctx, "vs_test_ids");
    ASSERT_NE(k, nullptr);
    const size_t X = 16, Y = 6, Z = 5;
    auto out = ClBuffer::create(ctx, X * Y * Z * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    out->allocateHost();
    const uint32_t tag = 0xA5A50000u;

    ASSERT_TRUE(launch(ctx, *k, NDRange(X * Y * Z), NDRange(), *out, tag).ok());
    ASSERT_TRUE(out->toHost().ok());
    auto h = out->hostAs<uint32_t>();
    for (size_t i = 0; i < X * Y * Z; ++i) ASSERT_EQ(h[i], uint32_t(i) ^ tag) << i;

    ASSERT_TRUE(launch(ctx, *k, NDRange(X, Y * Z), NDRange(8, 2), *out, tag).ok());
    ASSERT_TRUE(out->toHost().ok());
    for (size_t y = 0; y < Y * Z; ++y)
        for (size_t x = 0; x < X; ++x)
            ASSERT_EQ(h[x + X * y], uint32_t(x | (y << 8)) ^ tag) << x << "," << y;

    Status s = launch(ctx, *k, NDRange(X, Y, Z), NDRange(4, 3, 5), *out, tag);
    ASSERT_TRUE(s.ok()) << s.toString();
    ASSERT_TRUE(out->toHost().ok());
    for (size_t z = 0; z < Z; ++z)
        for (size_t y = 0; y < Y; ++y)
            for (size_t x = 0; x < X; ++x)
                ASSERT_EQ(h[x + X * (y + Y * z)], uint32_t(x | (y << 8) | (z << 16)) ^ tag);
}

TEST(LaunchTest, LocalMemoryAndLocalSize) {
    VS_REQUIRE_CL(ctx);
    ClKernel* k = testKernel(ctx, "vs_test_group");
    ASSERT_NE(k, nullptr);
    const size_t L = 32, groups = 7;
    auto out = ClBuffer::create(ctx, L * groups * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    ASSERT_TRUE(
        launch(ctx, *k, NDRange(L * groups), NDRange(L), *out, LocalMemory{L * sizeof(uint32_t)})
            .ok());
    std::vector<uint32_t> h(L * groups);
    ASSERT_TRUE(out->download(h.data(), h.size() * 4).ok());
    for (size_t i = 0; i < h.size(); ++i) ASSERT_EQ(h[i], uint32_t(i / L) * 1000u + (L - 1)) << i;
}

TEST(LaunchTest, LaunchByNameAndProfilerRecordsEveryLaunch) {
    VS_REQUIRE_CL(ctx);
    ClKernel* k = testKernel(ctx, "vs_test_saxpy");
    ASSERT_NE(k, nullptr);
    const uint32_t n = 1u << 20;
    std::vector<float> x = test::randomFloats(n, -2, 2, 11), y = test::randomFloats(n, -2, 2, 12);
    auto xb = ClBuffer::fromVector(ctx, x, BufferAccess::kReadOnly);
    auto yb = ClBuffer::fromVector(ctx, y);
    ASSERT_TRUE(xb.ok() && yb.ok());
    auto before = ctx.profiler().timing("vs_test_saxpy");
    ASSERT_TRUE(before.ok());
    constexpr int kLaunches = 3;
    for (int i = 0; i < kLaunches; ++i)
        ASSERT_TRUE(launch(ctx, *k, NDRange(n), NDRange(64), *yb, *xb, 0.5f, n).ok());
    ASSERT_TRUE(ctx.finish().ok());
    EXPECT_EQ(ctx.profiler().pendingCount(), 0u);
    auto after = ctx.profiler().timing("vs_test_saxpy");
    ASSERT_TRUE(after.ok());
    EXPECT_EQ(after->launches, before->launches + kLaunches);
    EXPECT_GT(after->deviceMs, before->deviceMs);  // START < END on every event
    EXPECT_LE(after->maxMs, after->deviceMs);

    std::vector<float> got(n);
    ASSERT_TRUE(yb->download(got.data(), n * sizeof(float)).ok());
    for (uint32_t i = 0; i < n; i += 997) {
        float want = y[i];
        for (int r = 0; r < kLaunches; ++r) want = 0.5f * x[i] + want;
        ASSERT_NEAR(got[i], want, 1e-5f * (1 + std::abs(want))) << i;
    }

    // By name, through the cache: the layout program is a file program.
    auto out = ClBuffer::create(ctx, 64 * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    Status s =
        launch(ctx, KernelName{"layout_check", "vs_layout_check"}, NDRange(1), NDRange(), *out);
    ASSERT_TRUE(s.ok()) << s.toString();

    auto all = ctx.profiler().timings();
    ASSERT_TRUE(all.ok());
    std::string report = formatTimingReport(*all);
    EXPECT_NE(report.find("vs_test_saxpy"), std::string::npos) << report;
    EXPECT_NE(report.find("vs_layout_check"), std::string::npos) << report;
    EXPECT_NE(report.find("[upload]"), std::string::npos) << report;
    EXPECT_NE(report.find("launches"), std::string::npos);
    for (size_t i = 1; i < all->size(); ++i)
        EXPECT_GE((*all)[i - 1].deviceMs, (*all)[i].deviceMs);  // sorted, largest first
}

TEST(LaunchTest, ProfilerCountsManyLaunches) {
    VS_REQUIRE_CL(ctx);
    ClKernel* k = testKernel(ctx, "vs_test_ids");
    ASSERT_NE(k, nullptr);
    auto out = ClBuffer::create(ctx, 64 * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    auto before = ctx.profiler().timing("vs_test_ids");
    for (int i = 0; i < 600; ++i)
        ASSERT_TRUE(launch(ctx, *k, NDRange(64), NDRange(), *out, 0u).ok());
    ASSERT_TRUE(ctx.finish().ok());
    auto after = ctx.profiler().timing("vs_test_ids");
    EXPECT_EQ(after->launches, before->launches + 600);
}

TEST(BufferTest, RoundTripsOffsetsFillAndHostCopy) {
    VS_REQUIRE_CL(ctx);
    std::vector<float> data = test::randomFloats(1000, -5, 5, 3);
    auto b = ClBuffer::fromVector(ctx, data);
    ASSERT_TRUE(b.ok()) << b.status().toString();
    EXPECT_EQ(b->size(), 4000u);
    std::vector<float> back(1000);
    ASSERT_TRUE(b->download(back.data(), 4000).ok());
    EXPECT_EQ(back, data);

    float patch[3] = {1.5f, -2.5f, 3.25f};
    ASSERT_TRUE(b->upload(patch, sizeof(patch), 10 * sizeof(float)).ok());
    float part[5];
    ASSERT_TRUE(b->download(part, sizeof(part), 9 * sizeof(float)).ok());
    EXPECT_EQ(part[0], data[9]);
    EXPECT_EQ(part[1], 1.5f);
    EXPECT_EQ(part[3], 3.25f);
    EXPECT_EQ(part[4], data[13]);

    // The host copy is the same object's other side.
    EXPECT_FALSE(b->hasHost());
    ASSERT_TRUE(b->toHost().ok());
    ASSERT_TRUE(b->hasHost());
    EXPECT_EQ(b->hostAs<float>()[11], -2.5f);
    b->hostAs<float>()[0] = 42.0f;
    ASSERT_TRUE(b->toDevice().ok());
    float first = 0;
    ASSERT_TRUE(b->download(&first, 4).ok());
    EXPECT_EQ(first, 42.0f);

    ASSERT_TRUE(b->fill(0x7f).ok());
    ASSERT_TRUE(b->toHost().ok());
    for (std::byte v : b->host()) ASSERT_EQ(v, std::byte{0x7f});
    b->releaseHost();
    EXPECT_FALSE(b->hasHost());

    ClBuffer moved = std::move(*b);
    EXPECT_TRUE(moved.valid());
    EXPECT_FALSE(b->valid());
}

}  // namespace
}  // namespace vs
