// Helpers for the tests of the text-headed readers (MetaImage, legacy VTK, SLC, BOV): opening with
// an array name, whole-volume statistics, and the check that an error names the file.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "io/reader_test_util.h"
#include "volstream/io/volume_source.h"

namespace vs::test {

inline Result<std::unique_ptr<io::VolumeSource>> openNamed(const std::string& path,
                                                           const std::string& array = "") {
    io::OpenOptions o;
    o.arrayName = array;
    return io::openVolume(path, o);
}

struct VolumeStats {
    double min = std::numeric_limits<double>::infinity();
    double max = -std::numeric_limits<double>::infinity();
    double mean = 0;
};

/// Min, max and mean over the whole volume, read as double.
inline VolumeStats volumeStats(io::VolumeSource& src) {
    const Dims3 d = src.info().dims;
    std::vector<double> v(static_cast<size_t>(d.count()));
    VolumeStats s;
    EXPECT_TRUE(src.readSlab(0, d.z, v.data()).ok());
    double sum = 0;
    for (double x : v) {
        s.min = std::min(s.min, x);
        s.max = std::max(s.max, x);
        sum += x;
    }
    s.mean = v.empty() ? 0 : sum / static_cast<double>(v.size());
    return s;
}

/// Expects `r` to fail with `code`, one line that names `path` and contains `what`.
template <typename R>
void expectError(const R& r, StatusCode code, const std::string& path, const std::string& what) {
    ASSERT_FALSE(r.ok()) << path << " opened, expected an error about " << what;
    const std::string m = r.status().message();
    EXPECT_EQ(r.status().code(), code) << m;
    EXPECT_TRUE(contains(m, path)) << "message does not name the file: " << m;
    EXPECT_TRUE(contains(m, what)) << "message lacks '" << what << "': " << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << "message is not one line: " << m;
}

}  // namespace vs::test
