// A tolerant, streaming XML tag scanner: enough to walk VTK XML headers without an XML library.
// It yields start/end tags with their attributes and byte offsets, skips text, comments, <?...?>,
// <!DOCTYPE> and CDATA, and never reads past the tag it returns — so a caller can stop at
// <AppendedData> and treat the rest of the file as binary.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "volstream/core/status.h"

namespace vs::io {

/// One tag as written: `<Name a="1">`, `</Name>` or `<Name/>`.
struct XmlTag {
    std::string name;
    bool closing = false;                                         ///< `</Name>`
    bool selfClosing = false;                                     ///< `<Name/>`
    std::vector<std::pair<std::string, std::string>> attributes;  ///< values with entities decoded
    uint64_t begin = 0;                                           ///< offset of '<'
    uint64_t end = 0;                                             ///< offset just past '>'

    /// The value of attribute `key` (case-sensitive, as XML is), or nullptr.
    const std::string* attribute(std::string_view key) const;
};

/// Reads tags one by one from a random-access byte source (a file through pread, or memory).
class XmlTagScanner {
  public:
    /// Reads up to n bytes at offset into buf; returns the count (short only at the end of input).
    using ReadFn = std::function<Result<size_t>(uint64_t offset, char* buf, size_t n)>;

    /// Tags (and comments) longer than this are refused as corrupt rather than buffered.
    static constexpr size_t kMaxTagBytes = size_t(1) << 20;

    XmlTagScanner(ReadFn read, uint64_t size) : m_read(std::move(read)), m_size(size) {}

    /// The next tag at or after position(), or nullopt at the end of input. Errors (a truncated
    /// or malformed tag) carry the byte offset; the caller adds the file name.
    Result<std::optional<XmlTag>> next();

    uint64_t position() const { return m_pos; }
    void seek(uint64_t pos) { m_pos = pos; }

  private:
    /// Makes the buffer cover [pos, pos + n) (or up to the end of input); returns the bytes
    /// available from pos.
    Result<std::string_view> window(uint64_t pos, size_t n);

    ReadFn m_read;
    uint64_t m_size = 0;
    uint64_t m_pos = 0;
    std::string m_buf;
    uint64_t m_bufStart = 0;
};

/// Parses a whitespace-separated list of exactly `count` numbers; nullopt if malformed.
std::optional<std::vector<double>> parseNumberList(std::string_view text, size_t count);

}  // namespace vs::io
