// Status formatting and the abort path of VS_CHECK.
#include "volstream/core/status.h"

#include <cstdio>
#include <cstdlib>

namespace vs {

const char* statusCodeName(StatusCode code) {
    switch (code) {
        case StatusCode::kOk:
            return "Ok";
        case StatusCode::kInvalidArgument:
            return "InvalidArgument";
        case StatusCode::kNotFound:
            return "NotFound";
        case StatusCode::kIoError:
            return "IoError";
        case StatusCode::kCorrupt:
            return "Corrupt";
        case StatusCode::kUnsupported:
            return "Unsupported";
        case StatusCode::kOutOfRange:
            return "OutOfRange";
        case StatusCode::kResourceExhausted:
            return "ResourceExhausted";
        case StatusCode::kCancelled:
            return "Cancelled";
        case StatusCode::kOpenCL:
            return "OpenCL";
        case StatusCode::kInternal:
            return "Internal";
    }
    return "Unknown";
}

std::string Status::toString() const {
    if (ok()) return "Ok";
    return std::string(statusCodeName(m_code)) + ": " + m_message;
}

Status Status::withContext(const std::string& context) const {
    if (ok()) return *this;
    return Status(m_code, context + ": " + m_message);
}

namespace detail {
void checkFailed(const char* file, int line, const std::string& what) {
    std::fprintf(stderr, "volstream: CHECK failed at %s:%d: %s\n", file, line, what.c_str());
    std::fflush(stderr);
    std::abort();
}
}  // namespace detail

}  // namespace vs
