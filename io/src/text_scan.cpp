// The buffered text scanner and word/number helpers shared by the text-headed readers.
#include "text_scan.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace vs::io {

namespace {
bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f'; }
}  // namespace

Result<bool> TextScanner::fill() {
    if (m_pos < m_buf.size()) return true;
    m_bufStart += m_buf.size();
    m_pos = 0;
    m_buf.resize(64 << 10);
    VS_ASSIGN_OR_RETURN(const size_t got,
                        m_file.readSomeAt(m_bufStart, m_buf.data(), m_buf.size()));
    m_buf.resize(got);
    return got > 0;
}

void TextScanner::seek(uint64_t offset) {
    m_bufStart = offset;
    m_buf.clear();
    m_pos = 0;
}

void TextScanner::skip(uint64_t n) {
    if (n <= m_buf.size() - m_pos) {
        m_pos += static_cast<size_t>(n);
        return;
    }
    seek(offset() + n);
}

Result<bool> TextScanner::line(std::string& out) {
    out.clear();
    bool any = false;
    while (true) {
        VS_ASSIGN_OR_RETURN(const bool more, fill());
        if (!more) break;
        any = true;
        const size_t nl = m_buf.find('\n', m_pos);
        const size_t end = nl == std::string::npos ? m_buf.size() : nl;
        out.append(m_buf, m_pos, end - m_pos);
        m_pos = nl == std::string::npos ? m_buf.size() : nl + 1;
        if (out.size() > kMaxLine)
            return corrupt(path() + ": header line longer than " + std::to_string(kMaxLine) +
                           " bytes (not a text header?)");
        if (nl != std::string::npos) break;
    }
    if (!out.empty() && out.back() == '\r') out.pop_back();
    return any;
}

Result<bool> TextScanner::skipSpace() {
    while (true) {
        VS_ASSIGN_OR_RETURN(const bool more, fill());
        if (!more) return false;
        while (m_pos < m_buf.size() && isSpace(m_buf[m_pos])) ++m_pos;
        if (m_pos < m_buf.size()) return true;
    }
}

Result<bool> TextScanner::token(std::string& out) {
    out.clear();
    VS_ASSIGN_OR_RETURN(const bool more, skipSpace());
    if (!more) return false;
    while (true) {
        while (m_pos < m_buf.size() && !isSpace(m_buf[m_pos])) out.push_back(m_buf[m_pos++]);
        if (out.size() > kMaxLine)
            return corrupt(path() + ": token longer than " + std::to_string(kMaxLine) + " bytes");
        if (m_pos < m_buf.size()) return true;
        VS_ASSIGN_OR_RETURN(const bool again, fill());
        if (!again) return true;
    }
}

Result<std::optional<char>> TextScanner::peek() {
    VS_ASSIGN_OR_RETURN(const bool more, fill());
    if (!more) return std::optional<char>();
    return std::optional<char>(m_buf[m_pos]);
}

Result<bool> TextScanner::consume(char c) {
    VS_ASSIGN_OR_RETURN(const bool more, skipSpace());
    if (!more || m_buf[m_pos] != c) return false;
    ++m_pos;
    return true;
}

Status TextScanner::skipLineEnd() {
    VS_ASSIGN_OR_RETURN(std::optional<char> c, peek());
    if (c == '\r') {
        ++m_pos;
        VS_ASSIGN_OR_RETURN(c, peek());
    }
    if (c == '\n') ++m_pos;
    return Status::Ok();
}

std::string trimCopy(const std::string& s) {
    size_t a = 0, b = s.size();
    while (a < b && isSpace(s[a])) ++a;
    while (b > a && isSpace(s[b - 1])) --b;
    return s.substr(a, b - a);
}

std::string lowerCopy(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::string upperCopy(std::string s) {
    for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    return s;
}

std::vector<std::string> splitWords(const std::string& s) {
    std::vector<std::string> out;
    size_t i = 0;
    while (i < s.size()) {
        while (i < s.size() && isSpace(s[i])) ++i;
        size_t j = i;
        while (j < s.size() && !isSpace(s[j])) ++j;
        if (j > i) out.push_back(s.substr(i, j - i));
        i = j;
    }
    return out;
}

std::optional<int64_t> parseInt64(const std::string& s) {
    const std::string t = trimCopy(s);
    if (t.empty()) return std::nullopt;
    errno = 0;
    char* end = nullptr;
    const long long v = std::strtoll(t.c_str(), &end, 10);
    if (errno != 0 || end != t.c_str() + t.size()) return std::nullopt;
    return static_cast<int64_t>(v);
}

std::optional<double> parseFloat64(const std::string& s) {
    const std::string t = trimCopy(s);
    if (t.empty()) return std::nullopt;
    char* end = nullptr;
    const double v = std::strtod(t.c_str(), &end);
    if (end != t.c_str() + t.size()) return std::nullopt;
    return v;
}

std::optional<std::vector<double>> parseNumbers(const std::string& s) {
    std::vector<double> out;
    for (const std::string& w : splitWords(s)) {
        auto v = parseFloat64(w);
        if (!v) return std::nullopt;
        out.push_back(*v);
    }
    return out;
}

bool looksLikeText(const unsigned char* p, size_t n) {
    size_t control = 0;
    for (size_t i = 0; i < n; ++i) {
        if (p[i] == 0) return false;
        if (p[i] < 0x20 && !isSpace(static_cast<char>(p[i]))) ++control;
    }
    return control * 16 <= n;
}

}  // namespace vs::io
