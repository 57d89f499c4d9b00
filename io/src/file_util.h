// Private: a pread-based random-access file (thread-safe reads, clear errors), file-size
// helpers and the file-name tests the readers share.
#pragma once

#include <cctype>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "volstream/core/status.h"

namespace vs::io {

/// A read-only file read with pread at explicit offsets. Reads never move a shared file position,
/// so one instance may be read from several threads at once. Move-only; closes on destruction.
class RandomAccessFile {
  public:
    /// Opens PATH for reading; NotFound if it does not exist, IoError if the OS refuses.
    static Result<RandomAccessFile> open(const std::string& path);

    RandomAccessFile() = default;
    ~RandomAccessFile();
    RandomAccessFile(RandomAccessFile&& other) noexcept;
    RandomAccessFile& operator=(RandomAccessFile&& other) noexcept;
    RandomAccessFile(const RandomAccessFile&) = delete;
    RandomAccessFile& operator=(const RandomAccessFile&) = delete;

    bool isOpen() const { return m_fd >= 0; }
    const std::string& path() const { return m_path; }
    /// Size in bytes at open time.
    uint64_t size() const { return m_size; }

    /// Reads exactly `n` bytes at `offset` (looping over short reads and EINTR). Reading past the
    /// end is a Corrupt error that names the file, the range wanted and the file's size.
    Status readAt(uint64_t offset, void* out, size_t n) const;
    /// Reads up to `n` bytes at `offset`; fewer only at the end of the file (0 at or past it).
    Result<size_t> readSomeAt(uint64_t offset, void* out, size_t n) const;

  private:
    RandomAccessFile(int fd, std::string path, uint64_t size)
        : m_fd(fd), m_path(std::move(path)), m_size(size) {}
    void close();

    int m_fd = -1;
    std::string m_path;
    uint64_t m_size = 0;
};

/// Size of the regular file at PATH; NotFound if missing, InvalidArgument for a directory.
Result<uint64_t> fileSize(const std::string& path);

/// Reads at most `maxBytes` from the start of PATH (all of a smaller file).
Result<std::string> readFilePrefix(const std::string& path, size_t maxBytes);

namespace detail {

/// The file name of `p` (no directory) in lower case, for extension tests.
inline std::string lowerName(const std::filesystem::path& p) {
    std::string s = p.filename().string();
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

inline bool endsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// The file name of part `index` of the store at `indexPath`, relative to the index's folder:
/// "NAME.d/part-KKKK-ID" (ID the build's id in hex). DTHT and HYBON stores in parts use the same.
std::string partFileName(const std::string& indexPath, uint32_t index, uint64_t buildId);

/// Whether a part name read from an index stays below the index's folder: relative, no "..",
/// no NUL. An index is input like any other and must not name files elsewhere.
bool safePartName(const std::string& name);

}  // namespace detail

}  // namespace vs::io
