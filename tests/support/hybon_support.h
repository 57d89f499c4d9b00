// Building a HYBON store from an array in memory, for the engine tests that compare against one.
#pragma once

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "support/shared_context.h"
#include "volstream/hybon/builder.h"

namespace vs::test {

/// Builds a store of `v` (dims d, x fastest) at `path` on the shared context: the result.
inline Result<hybon::BuildSummary> tryBuildStore(const std::vector<float>& v, const Dims3& d,
                                                 const std::string& path,
                                                 const hybon::BuildOptions& o = {}) {
    SlabReader read = [&v, d](int64_t z0, int64_t nz, float* out) {
        std::memcpy(out, v.data() + size_t(z0 * d.sliceCount()),
                    size_t(nz * d.sliceCount()) * sizeof(float));
        return Status::Ok();
    };
    return hybon::buildHybon(sharedContext(), d, read, path, o);
}

/// The same, expecting success.
inline void buildStore(const std::vector<float>& v, const Dims3& d, const std::string& path,
                       const hybon::BuildOptions& o = {}) {
    auto r = tryBuildStore(v, d, path, o);
    ASSERT_TRUE(r.ok()) << r.status().toString();
}

}  // namespace vs::test
