// Private: a buffered forward scanner over a file for the text-headed formats (MetaImage, legacy
// VTK, SLC, BOV): lines, whitespace-separated tokens and raw bytes, with the file offset known.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "file_util.h"
#include "volstream/core/status.h"

namespace vs::io {

/// Reads a file front to back in buffered chunks. Lines and tokens are capped in length, so a
/// binary file given to a text parser fails with a clear error instead of growing a string.
class TextScanner {
  public:
    static constexpr size_t kMaxLine = size_t(1) << 16;

    TextScanner(const RandomAccessFile& file, uint64_t offset = 0)
        : m_file(file), m_bufStart(offset) {}

    /// The next line without "\n" / "\r\n"; false at the end of the file.
    Result<bool> line(std::string& out);
    /// The next whitespace-separated token; false at the end of the file.
    Result<bool> token(std::string& out);
    /// Skips spaces, tabs and line ends; false at the end of the file.
    Result<bool> skipSpace();
    /// The next byte without consuming it; nullopt at the end of the file.
    Result<std::optional<char>> peek();
    /// Skips whitespace, then consumes `c` if it is next (SLC's 'X' sits right before binary
    /// data, so it cannot be read as a token); false if something else is next.
    Result<bool> consume(char c);
    /// Skips exactly one line end ("\n" or "\r\n") if one is next.
    Status skipLineEnd();
    /// File offset of the next byte not yet consumed.
    uint64_t offset() const { return m_bufStart + m_pos; }
    /// Skips `n` bytes (within the buffer when it can, so small skips cost no read).
    void skip(uint64_t n);
    /// Moves to an absolute file offset.
    void seek(uint64_t offset);
    const std::string& path() const { return m_file.path(); }

  private:
    Result<bool> fill();

    const RandomAccessFile& m_file;
    uint64_t m_bufStart;
    std::string m_buf;
    size_t m_pos = 0;
};

std::string trimCopy(const std::string& s);
std::string lowerCopy(std::string s);
std::string upperCopy(std::string s);
std::vector<std::string> splitWords(const std::string& s);
/// Whole-string integer / floating-point parses (no trailing garbage).
std::optional<int64_t> parseInt64(const std::string& s);
std::optional<double> parseFloat64(const std::string& s);
/// Parses every word of `s` as a number; nullopt if any word is not one.
std::optional<std::vector<double>> parseNumbers(const std::string& s);
/// True if `n` bytes look like a text header: no NUL and few control characters.
bool looksLikeText(const unsigned char* p, size_t n);

}  // namespace vs::io
