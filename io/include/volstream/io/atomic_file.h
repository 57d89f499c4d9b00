// AtomicFileWriter: writes a file under a temporary name in the same directory and renames it to
// its final name only on commit(), so a crash, a kill or a full disk never leaves a partial file
// under the real name. Every store and every output volstream writes goes through it.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "volstream/core/status.h"

namespace vs::io {

class AtomicFileWriter {
  public:
    /// Creates "DIR/.NAME.tmp-PID-N" next to `path`.
    static Result<std::unique_ptr<AtomicFileWriter>> create(const std::string& path);
    /// Removes the temporary file unless commit() succeeded.
    ~AtomicFileWriter();
    AtomicFileWriter(const AtomicFileWriter&) = delete;
    AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

    /// Appends at the current end. ENOSPC / EFBIG become "disk full" errors naming the file.
    Status append(const void* data, size_t n);
    /// Overwrites bytes at `offset` (e.g. a header patched once the index is known).
    Status writeAt(uint64_t offset, const void* data, size_t n);
    /// Bytes appended so far (the offset of the next append).
    uint64_t size() const { return m_size; }
    /// fsyncs, closes and renames onto the final path. After a failure nothing is left behind.
    Status commit();

    const std::string& path() const { return m_path; }
    const std::string& tempPath() const { return m_tmp; }

  private:
    AtomicFileWriter(std::string path, std::string tmp, int fd)
        : m_path(std::move(path)), m_tmp(std::move(tmp)), m_fd(fd) {}
    Status errnoStatus(const char* what, int err) const;

    /// Appended bytes between writeback kicks (append()).
    static constexpr uint64_t kWritebackBytes = uint64_t(16) << 20;

    std::string m_path, m_tmp;
    int m_fd = -1;
    uint64_t m_size = 0;
    uint64_t m_writebackFrom = 0;  // appended bytes before this offset have had writeback started
    bool m_committed = false;
};

/// Writes all of `text` to `path` through an AtomicFileWriter (a stats file, a CSV, a table).
Status writeTextFile(const std::string& path, const std::string& text);

}  // namespace vs::io
