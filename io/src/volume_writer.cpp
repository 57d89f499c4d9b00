// NRRD writer: header + raw little-endian samples, written to PATH.tmp-XXXX then renamed.
#include "volstream/io/volume_writer.h"

#include <unistd.h>
#include <fcntl.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>

namespace vs::io {

namespace {

Status writeAll(int fd, const void* data, size_t n, const std::string& path) {
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
        const ssize_t w = ::write(fd, p, std::min<size_t>(n, size_t(1) << 30));
        if (w < 0) {
            if (errno == EINTR) continue;
            return ioError(path + ": write failed: " + std::strerror(errno));
        }
        p += w;
        n -= static_cast<size_t>(w);
    }
    return Status::Ok();
}

}  // namespace

Status writeNrrd(const std::string& path, const Dims3& dims, const float* data,
                 const NrrdWriteOptions& options) {
    if (dims.empty()) return invalidArgument(path + ": cannot write empty dims " + toString(dims));
    std::ostringstream h;
    h.precision(17);
    h << "NRRD0004\n";
    if (!options.comment.empty()) h << "# " << options.comment << "\n";
    h << "type: float\ndimension: 3\nsizes: " << dims.x << " " << dims.y << " " << dims.z << "\n";
    h << "space dimension: 3\nspace directions: (" << options.spacing[0] << ",0,0) (0,"
      << options.spacing[1] << ",0) (0,0," << options.spacing[2] << ")\n";
    h << "space origin: (" << options.origin[0] << "," << options.origin[1] << ","
      << options.origin[2] << ")\n";
    h << "endian: little\nencoding: raw\n\n";
    const std::string header = h.str();

    const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) return ioError(path + ": cannot create: " + std::strerror(errno));
    Status s = writeAll(fd, header.data(), header.size(), path);
    if (s.ok()) s = writeAll(fd, data, static_cast<size_t>(dims.count()) * sizeof(float), path);
    if (::close(fd) != 0 && s.ok()) s = ioError(path + ": close failed: " + std::strerror(errno));
    if (s.ok() && std::rename(tmp.c_str(), path.c_str()) != 0)
        s = ioError(path + ": cannot rename into place: " + std::strerror(errno));
    if (!s.ok()) std::remove(tmp.c_str());
    return s;
}

}  // namespace vs::io
