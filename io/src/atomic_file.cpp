// Temporary-name-then-rename file writer.
#include "volstream/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace vs::io {

Result<std::unique_ptr<AtomicFileWriter>> AtomicFileWriter::create(const std::string& path) {
    static std::atomic<int> counter{0};
    const std::filesystem::path p(path);
    if (p.filename().empty()) return invalidArgument(path + ": not a file name");
    const std::string tmp =
        (p.parent_path() / ("." + p.filename().string() + ".tmp-" + std::to_string(::getpid()) +
                            "-" + std::to_string(counter++)))
            .string();
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) return ioError(path + ": cannot create: " + std::strerror(errno));
    return std::unique_ptr<AtomicFileWriter>(new AtomicFileWriter(path, tmp, fd));
}

AtomicFileWriter::~AtomicFileWriter() {
    if (m_fd >= 0) ::close(m_fd);
    if (!m_committed) ::unlink(m_tmp.c_str());
}

Status AtomicFileWriter::errnoStatus(const char* what, int err) const {
    if (err == ENOSPC || err == EFBIG || err == EDQUOT)
        return ioError(m_path + ": " + what + " failed: disk full (" + std::strerror(err) + ")");
    return ioError(m_path + ": " + what + " failed: " + std::strerror(err));
}

Status AtomicFileWriter::writeAt(uint64_t offset, const void* data, size_t n) {
    if (m_fd < 0) return internalError(m_path + ": write after commit or failure");
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
        const ssize_t w =
            ::pwrite(m_fd, p, std::min<size_t>(n, size_t(1) << 30), static_cast<off_t>(offset));
        if (w < 0) {
            if (errno == EINTR) continue;
            return errnoStatus("write", errno);
        }
        if (w == 0) return errnoStatus("write", ENOSPC);
        p += w;
        n -= static_cast<size_t>(w);
        offset += static_cast<uint64_t>(w);
    }
    return Status::Ok();
}

Status AtomicFileWriter::append(const void* data, size_t n) {
    VS_RETURN_IF_ERROR(writeAt(m_size, data, n));
    m_size += n;
    // Start writeback of what is appended as it grows: otherwise the page cache holds the whole
    // file dirty and commit()'s fsync writes all of it at the end, after the compute, instead of
    // beside it. SYNC_FILE_RANGE_WRITE only queues the pages (no wait for completion); commit()
    // still fsyncs. Failure here is harmless (fsync reports any real error).
    if (m_size - m_writebackFrom >= kWritebackBytes) {
        (void)::sync_file_range(m_fd, static_cast<off_t>(m_writebackFrom),
                                static_cast<off_t>(m_size - m_writebackFrom),
                                SYNC_FILE_RANGE_WRITE);
        m_writebackFrom = m_size;
    }
    return Status::Ok();
}

Status AtomicFileWriter::commit() {
    if (m_fd < 0) return internalError(m_path + ": commit twice");
    Status s;
    if (::fsync(m_fd) != 0) s = errnoStatus("fsync", errno);
    if (::close(m_fd) != 0 && s.ok()) s = errnoStatus("close", errno);
    m_fd = -1;
    if (s.ok() && std::rename(m_tmp.c_str(), m_path.c_str()) != 0)
        s = ioError(m_path + ": cannot rename into place: " + std::strerror(errno));
    if (!s.ok()) {
        ::unlink(m_tmp.c_str());
        return s;
    }
    m_committed = true;
    return Status::Ok();
}

Status writeTextFile(const std::string& path, const std::string& text) {
    VS_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFileWriter> f, AtomicFileWriter::create(path));
    VS_RETURN_IF_ERROR(f->append(text.data(), text.size()));
    return f->commit();
}

}  // namespace vs::io
