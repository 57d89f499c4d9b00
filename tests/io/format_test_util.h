// Helpers for the reader tests: opening with an array name, whole-volume statistics, the check
// that an error names the file, and fixtures that independent Python writers make at test time.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "io/reader_test_util.h"
#include "support/test_support.h"
#include "volstream/io/volume_source.h"

namespace vs::test {

/// Files an independent library wrote at test time into `dir`.
struct PythonFixtures {
    std::unique_ptr<TempDir> dir;
    std::string skipReason;  ///< non-empty: the writer is not installed here
    std::string error;       ///< non-empty: the writer failed
};

/// Runs tests/io/`script` with Debian's python3 as `script DIR ARGS...` into a fresh directory.
/// The script exits 3 when a module it writes with is missing: a visible skip naming `modules`.
inline PythonFixtures writePythonFixtures(const std::string& script, const std::string& args,
                                          const std::string& modules) {
    constexpr const char* kPython = "/usr/bin/python3";
    PythonFixtures out;
    if (!std::filesystem::exists(kPython)) {
        out.skipReason = std::string(kPython) + " not found";
        return out;
    }
    out.dir = std::make_unique<TempDir>();
    const std::string cmd =
        std::string(kPython) + " '" + (sourceDir() / "tests" / "io" / script).string() + "' '" +
        out.dir->path().string() + "' " + args + " > '" + out.dir->file("log.txt") + "' 2>&1";
    const int rc = std::system(cmd.c_str());
    const int status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    if (status == 3)
        out.skipReason = modules + " not importable by " + kPython;
    else if (status != 0)
        out.error =
            cmd + " failed (" + std::to_string(status) + "): " + readFile(out.dir->file("log.txt"));
    return out;
}

/// Binds `f` to `fixtures` (a PythonFixtures), skipping visibly without the writer.
#define VS_REQUIRE_PYTHON_FIXTURES(f, fixtures)              \
    const auto& f = (fixtures);                              \
    if (!f.skipReason.empty()) GTEST_SKIP() << f.skipReason; \
    ASSERT_TRUE(f.error.empty()) << f.error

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
