// Helpers shared by the test suites: scratch directories, the real-data location, file writers.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace vs::test {

/// A fresh directory under the system temp dir, removed with everything in it on destruction.
class TempDir {
  public:
    TempDir();
    ~TempDir();
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    const std::filesystem::path& path() const { return m_path; }
    std::string file(const std::string& name) const { return (m_path / name).string(); }

  private:
    std::filesystem::path m_path;
};

/// ../shared/data (or $VOLSTREAM_DATA_DIR) if it exists.
std::optional<std::filesystem::path> sharedDataDir();
/// The repository root ($VOLSTREAM_SOURCE_DIR, set by ctest).
std::filesystem::path sourceDir();

void writeFile(const std::string& path, const std::string& bytes);
void writeFile(const std::string& path, const void* data, size_t size);
std::string readFile(const std::string& path);
/// gzip-compresses bytes (a .gz member, as NRRD gzip and .nii.gz use).
std::string gzipBytes(const std::string& bytes);
/// zlib-compresses bytes (RFC 1950, as VTK's vtkZLibDataCompressor uses).
std::string zlibBytes(const std::string& bytes);

}  // namespace vs::test

/// Skips the current test, visibly, when ../shared/data is not there (a user's fresh machine).
#define VS_REQUIRE_SHARED_DATA(var)                                                      \
    auto var##_opt = ::vs::test::sharedDataDir();                                        \
    if (!var##_opt) GTEST_SKIP() << "../shared/data not found (set VOLSTREAM_DATA_DIR)"; \
    const std::filesystem::path var = *var##_opt
