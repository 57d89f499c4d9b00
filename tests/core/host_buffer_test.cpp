// HostBuffer: contents kept across growth, clear keeps capacity, big allocations 2 MiB-aligned.
#include "volstream/core/host_buffer.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <numeric>

namespace vs {
namespace {

TEST(HostBuffer, StartsEmpty) {
    HostBuffer<float> b;
    EXPECT_TRUE(b.empty());
    EXPECT_EQ(b.size(), 0u);
    EXPECT_EQ(b.capacity(), 0u);
    EXPECT_EQ(b.begin(), b.end());
}

TEST(HostBuffer, ResizeKeepsContentsAcrossGrowth) {
    HostBuffer<uint32_t> b;
    b.resize(1000);
    for (size_t i = 0; i < b.size(); ++i) b[i] = uint32_t(i * 7);
    const uint32_t* before = b.data();
    b.resize(3'000'000);  // past 2 MiB: a new, aligned allocation
    EXPECT_NE(b.data(), before);
    for (size_t i = 0; i < 1000; ++i) ASSERT_EQ(b[i], uint32_t(i * 7));
    // Shrinking keeps the memory; growing back within capacity keeps the bytes too.
    const uint32_t* big = b.data();
    b.resize(10);
    b.resize(1000);
    EXPECT_EQ(b.data(), big);
    for (size_t i = 0; i < 1000; ++i) ASSERT_EQ(b[i], uint32_t(i * 7));
}

TEST(HostBuffer, PushBackGrowsGeometricallyAndKeepsValues) {
    HostBuffer<int64_t> b;
    size_t reallocations = 0;
    const int64_t* p = nullptr;
    for (int64_t i = 0; i < 100000; ++i) {
        b.push_back(i * i);
        if (b.data() != p) ++reallocations, p = b.data();
    }
    EXPECT_LT(reallocations, 20u);
    ASSERT_EQ(b.size(), 100000u);
    for (int64_t i = 0; i < 100000; ++i) ASSERT_EQ(b[size_t(i)], i * i);
    int64_t sum = 0;
    for (int64_t v : b) sum += v;
    EXPECT_EQ(sum, std::accumulate(b.begin(), b.end(), int64_t(0)));
    // An element of the buffer itself pushed at a reallocation.
    HostBuffer<int> c;
    c.push_back(42);
    while (c.size() < c.capacity()) c.push_back(1);
    c.push_back(c[0]);
    EXPECT_EQ(c[c.size() - 1], 42);
}

TEST(HostBuffer, ClearKeepsCapacity) {
    HostBuffer<float> b(5000);
    const size_t cap = b.capacity();
    const float* p = b.data();
    EXPECT_GE(cap, 5000u);
    b.clear();
    EXPECT_TRUE(b.empty());
    EXPECT_EQ(b.capacity(), cap);
    b.resize(5000);
    EXPECT_EQ(b.data(), p);
}

TEST(HostBuffer, BigAllocationsAre2MiBAligned) {
    HostBuffer<float> big(HostBuffer<float>::kHugeBytes / sizeof(float));
    EXPECT_EQ(reinterpret_cast<uintptr_t>(big.data()) % HostBuffer<float>::kHugeBytes, 0u);
    EXPECT_EQ(big.capacity() * sizeof(float) % HostBuffer<float>::kHugeBytes, 0u);
    HostBuffer<uint8_t> odd;
    odd.reserve(5 * 1024 * 1024 + 3);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(odd.data()) % HostBuffer<uint8_t>::kHugeBytes, 0u);
    EXPECT_GE(odd.capacity(), 5u * 1024 * 1024 + 3);
    HostBuffer<double> small(10);  // small ones are cache-line aligned
    EXPECT_EQ(reinterpret_cast<uintptr_t>(small.data()) % 64, 0u);
}

TEST(HostBuffer, CopiesAndMoves) {
    HostBuffer<int> a;
    for (int i = 0; i < 100; ++i) a.push_back(i);
    HostBuffer<int> b(a);
    ASSERT_EQ(b.size(), 100u);
    EXPECT_NE(b.data(), a.data());
    for (int i = 0; i < 100; ++i) EXPECT_EQ(b[size_t(i)], i);
    const int* p = a.data();
    HostBuffer<int> c(std::move(a));
    EXPECT_EQ(c.data(), p);
    EXPECT_EQ(c.size(), 100u);
    EXPECT_TRUE(a.empty());
    b = c;
    EXPECT_EQ(b.size(), 100u);
    c = std::move(b);
    EXPECT_EQ(c[99], 99);
}

}  // namespace
}  // namespace vs
