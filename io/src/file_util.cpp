// pread-based random-access file and file-size helpers for the readers.
#include "file_util.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

namespace vs::io {

namespace {

Status osError(const std::string& path, const std::string& what, int err) {
    if (err == ENOENT || err == ENOTDIR) return notFound(path + ": no such file");
    return ioError(path + ": " + what + ": " + std::strerror(err));
}

}  // namespace

Result<RandomAccessFile> RandomAccessFile::open(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return osError(path, "cannot open", errno);
    struct stat st {};
    if (::fstat(fd, &st) != 0) {
        const int err = errno;
        ::close(fd);
        return osError(path, "cannot stat", err);
    }
    if (S_ISDIR(st.st_mode)) {
        ::close(fd);
        return invalidArgument(path + ": is a directory, not a file");
    }
#ifdef POSIX_FADV_SEQUENTIAL
    // Volumes are mostly read front to back in big slabs; let the kernel read ahead generously.
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
#endif
    return RandomAccessFile(fd, path, static_cast<uint64_t>(st.st_size));
}

RandomAccessFile::~RandomAccessFile() { close(); }

RandomAccessFile::RandomAccessFile(RandomAccessFile&& other) noexcept
    : m_fd(other.m_fd), m_path(std::move(other.m_path)), m_size(other.m_size) {
    other.m_fd = -1;
}

RandomAccessFile& RandomAccessFile::operator=(RandomAccessFile&& other) noexcept {
    if (this != &other) {
        close();
        m_fd = other.m_fd;
        m_path = std::move(other.m_path);
        m_size = other.m_size;
        other.m_fd = -1;
    }
    return *this;
}

void RandomAccessFile::close() {
    if (m_fd >= 0) ::close(m_fd);
    m_fd = -1;
}

Result<size_t> RandomAccessFile::readSomeAt(uint64_t offset, void* out, size_t n) const {
    if (m_fd < 0) return internalError("read from a closed file");
    auto* dst = static_cast<unsigned char*>(out);
    size_t done = 0;
    // pread moves at most ~2 GiB per call on Linux; loop for bigger requests and short reads.
    while (done < n) {
        const size_t want = std::min<size_t>(n - done, size_t(1) << 30);
        const ssize_t got = ::pread(m_fd, dst + done, want, static_cast<off_t>(offset + done));
        if (got < 0) {
            if (errno == EINTR) continue;
            return ioError(m_path + ": read of " + std::to_string(want) + " bytes at offset " +
                           std::to_string(offset + done) + " failed: " + std::strerror(errno));
        }
        if (got == 0) break;
        done += static_cast<size_t>(got);
    }
    return done;
}

Status RandomAccessFile::readAt(uint64_t offset, void* out, size_t n) const {
    VS_ASSIGN_OR_RETURN(const size_t got, readSomeAt(offset, out, n));
    if (got != n)
        return corrupt(m_path + ": file is truncated: wanted bytes [" + std::to_string(offset) +
                       ", " + std::to_string(offset + n) + ") but the file has " +
                       std::to_string(offset + got) + " bytes");
    return Status::Ok();
}

Result<uint64_t> fileSize(const std::string& path) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) return osError(path, "cannot stat", errno);
    if (S_ISDIR(st.st_mode)) return invalidArgument(path + ": is a directory, not a file");
    return static_cast<uint64_t>(st.st_size);
}

Result<std::string> readFilePrefix(const std::string& path, size_t maxBytes) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile f, RandomAccessFile::open(path));
    std::string out(static_cast<size_t>(std::min<uint64_t>(maxBytes, f.size())), '\0');
    VS_ASSIGN_OR_RETURN(const size_t got, f.readSomeAt(0, out.data(), out.size()));
    out.resize(got);
    return out;
}

namespace detail {

std::string partFileName(const std::string& indexPath, uint32_t index, uint64_t buildId) {
    char id[40];
    std::snprintf(id, sizeof id, "part-%04u-%016llx", index,
                  static_cast<unsigned long long>(buildId));
    return std::filesystem::path(indexPath).filename().string() + ".d/" + id;
}

bool safePartName(const std::string& name) {
    const std::filesystem::path rel(name);
    bool safe = rel.is_relative() && name.find('\0') == std::string::npos;
    for (const auto& c : rel) safe = safe && c != "..";
    return safe;
}

}  // namespace detail

}  // namespace vs::io
