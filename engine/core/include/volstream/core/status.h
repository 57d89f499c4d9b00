// Status and Result<T>: the one way expected failures (files, parsing, OpenCL, builds) travel.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <variant>

#include "volstream/core/check.h"

namespace vs {

/// What kind of failure a Status carries; callers branch on the code, people read the message.
enum class StatusCode : uint8_t {
    kOk = 0,
    kInvalidArgument,    ///< the caller asked for something malformed (bad flag, bad dims)
    kNotFound,           ///< a file or named item does not exist
    kIoError,            ///< the OS refused a read or write (includes disk full)
    kCorrupt,            ///< a file's bytes contradict its own header or checksum
    kUnsupported,        ///< valid input that we do not handle (yet)
    kOutOfRange,         ///< an index or size past what exists
    kResourceExhausted,  ///< a size we refuse to allocate, a full queue, a budget exceeded
    kCancelled,          ///< nobody wanted the result any more
    kOpenCL,             ///< an OpenCL call or program build failed
    kInternal,           ///< a bug; should not happen
};

const char* statusCodeName(StatusCode code);

/// An error code plus a human-readable message; `ok()` when there is no error.
class [[nodiscard]] Status {
  public:
    Status() = default;
    Status(StatusCode code, std::string message) : m_code(code), m_message(std::move(message)) {}

    static Status Ok() { return Status(); }

    bool ok() const { return m_code == StatusCode::kOk; }
    StatusCode code() const { return m_code; }
    const std::string& message() const { return m_message; }

    /// "NotFound: cannot open foo.nrrd" — the form main() prints.
    std::string toString() const;

    /// Returns a copy whose message is "context: message" (for adding a file name or brick id).
    Status withContext(const std::string& context) const;

    friend bool operator==(const Status& a, const Status& b) {
        return a.m_code == b.m_code && a.m_message == b.m_message;
    }

  private:
    StatusCode m_code = StatusCode::kOk;
    std::string m_message;
};

inline Status invalidArgument(std::string m) {
    return {StatusCode::kInvalidArgument, std::move(m)};
}
inline Status notFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status ioError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status corrupt(std::string m) { return {StatusCode::kCorrupt, std::move(m)}; }
inline Status unsupported(std::string m) { return {StatusCode::kUnsupported, std::move(m)}; }
inline Status outOfRange(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
inline Status resourceExhausted(std::string m) {
    return {StatusCode::kResourceExhausted, std::move(m)};
}
inline Status cancelled(std::string m) { return {StatusCode::kCancelled, std::move(m)}; }
inline Status internalError(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

/// Either a value or a non-ok Status (TensorStore's Result).
template <typename T>
class [[nodiscard]] Result {
  public:
    Result(T value)
        : m_v(std::in_place_index<0>, std::move(value)) {}  // NOLINT: implicit on purpose
    Result(Status status) : m_v(std::in_place_index<1>, std::move(status)) {  // NOLINT
        VS_CHECK(!std::get<1>(m_v).ok());
    }

    bool ok() const { return m_v.index() == 0; }
    explicit operator bool() const { return ok(); }

    /// The error; Status::Ok() when a value is held.
    Status status() const { return ok() ? Status() : std::get<1>(m_v); }

    T& value() & {
        VS_CHECK(ok());
        return std::get<0>(m_v);
    }
    const T& value() const& {
        VS_CHECK(ok());
        return std::get<0>(m_v);
    }
    T&& value() && {
        VS_CHECK(ok());
        return std::get<0>(std::move(m_v));
    }
    T& operator*() & { return value(); }
    const T& operator*() const& { return value(); }
    T&& operator*() && { return std::move(*this).value(); }
    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }

  private:
    std::variant<T, Status> m_v;
};

namespace detail {
inline Status toStatus(const Status& s) { return s; }
template <typename T>
Status toStatus(const Result<T>& r) {
    return r.status();
}
}  // namespace detail

}  // namespace vs

#define VS_STATUS_CONCAT_INNER(a, b) a##b
#define VS_STATUS_CONCAT(a, b) VS_STATUS_CONCAT_INNER(a, b)

/// Returns the Status of `expr` from the enclosing function if it is not ok.
#define VS_RETURN_IF_ERROR(expr)                                \
    do {                                                        \
        ::vs::Status vs_status_ = ::vs::detail::toStatus(expr); \
        if (!vs_status_.ok()) return vs_status_;                \
    } while (0)

#define VS_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
    auto tmp = (expr);                           \
    if (!tmp.ok()) return tmp.status();          \
    lhs = std::move(tmp).value()

/// `VS_ASSIGN_OR_RETURN(auto x, f());` — declares x from a Result or returns its error.
#define VS_ASSIGN_OR_RETURN(lhs, expr) \
    VS_ASSIGN_OR_RETURN_IMPL(VS_STATUS_CONCAT(vs_result_, __LINE__), lhs, expr)
