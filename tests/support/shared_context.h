// The one OpenCL context a test binary's engine tests share (created on first use), so that
// PoCL's kernel builds are paid once per binary and not once per test file.
#pragma once

#include <gtest/gtest.h>

#include <memory>

#include "volstream/cl/context.h"
#include "volstream/core/check.h"

namespace vs::test {

/// Aborts the test binary (after reporting why) when no OpenCL device can be opened.
inline ClContext& sharedContext() {
    static std::unique_ptr<ClContext> ctx = [] {
        auto r = ClContext::create();
        if (!r.ok()) {
            ADD_FAILURE() << r.status().toString();
            return std::unique_ptr<ClContext>();
        }
        return std::move(r).value();
    }();
    VS_CHECK(ctx != nullptr);
    return *ctx;
}

}  // namespace vs::test
