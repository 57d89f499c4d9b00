// The one OpenCL context of the cl_tests binary, so PoCL's kernel compiles are paid once.
#pragma once

#include <gtest/gtest.h>

#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "volstream/cl/context.h"

namespace vs::test {

/// Owns the shared context; torn down by gtest before static destructors (and PoCL's) run.
class ClTestEnvironment : public ::testing::Environment {
  public:
    static std::unique_ptr<ClContext>& slot() {
        static std::unique_ptr<ClContext> ctx;
        return ctx;
    }
    static Status& error() {
        static Status s;
        return s;
    }
    void TearDown() override { slot().reset(); }
};

inline const bool kClEnvironmentRegistered =
    (::testing::AddGlobalTestEnvironment(new ClTestEnvironment), true);

/// The shared context (created on first use, honouring $VOLSTREAM_CL_DEVICE), or null with
/// ClTestEnvironment::error() saying why.
inline ClContext* sharedClContext() {
    auto& slot = ClTestEnvironment::slot();
    if (!slot && ClTestEnvironment::error().ok()) {
        auto r = ClContext::create();
        if (r.ok()) {
            slot = std::move(r).value();
            std::fprintf(stderr, "[cl_tests] device: %s\n", slot->info().describe().c_str());
        } else {
            ClTestEnvironment::error() = r.status();
        }
    }
    return slot.get();
}

/// Random floats in [lo, hi), never all zeros; fixed seed.
inline std::vector<float> randomFloats(size_t n, float lo, float hi, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> dist(lo, hi);
    std::vector<float> v(n);
    for (float& f : v) f = dist(rng);
    return v;
}

}  // namespace vs::test

/// Declares `ClContext& ctx` for the test, failing it (not skipping: OpenCL is a dependency)
/// when no device can be opened.
#define VS_REQUIRE_CL(ctx)                                                              \
    ::vs::ClContext* ctx##_ptr = ::vs::test::sharedClContext();                         \
    ASSERT_NE(ctx##_ptr, nullptr) << ::vs::test::ClTestEnvironment::error().toString(); \
    ::vs::ClContext& ctx = *ctx##_ptr
