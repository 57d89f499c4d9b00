// The tag scanner behind the VTI reader: buffered windows over a byte source, quote-aware tag
// parsing, and the handful of XML entities VTK writers emit.
#include "xml_lite.h"

#include <algorithm>
#include <charconv>
#include <cstring>

namespace vs::io {

namespace {

bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
bool isNameChar(char c) {
    return !isSpace(c) && c != '=' && c != '>' && c != '/' && c != '<' && c != '"' && c != '\'';
}

std::string decodeEntities(std::string_view v) {
    std::string out;
    out.reserve(v.size());
    for (size_t i = 0; i < v.size(); ++i) {
        if (v[i] != '&') {
            out += v[i];
            continue;
        }
        static const std::pair<std::string_view, char> kEntities[] = {
            {"&amp;", '&'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&quot;", '"'}, {"&apos;", '\''}};
        bool matched = false;
        for (const auto& [text, ch] : kEntities) {
            if (v.substr(i, text.size()) == text) {
                out += ch;
                i += text.size() - 1;
                matched = true;
                break;
            }
        }
        if (!matched) out += '&';  // tolerate a bare '&' rather than refuse the file
    }
    return out;
}

Status malformed(uint64_t at, const std::string& what) {
    return corrupt("malformed XML at byte " + std::to_string(at) + ": " + what);
}

}  // namespace

const std::string* XmlTag::attribute(std::string_view key) const {
    for (const auto& [k, v] : attributes)
        if (k == key) return &v;
    return nullptr;
}

Result<std::string_view> XmlTagScanner::window(uint64_t pos, size_t n) {
    if (pos >= m_size) return std::string_view();
    const uint64_t want = std::min<uint64_t>(n, m_size - pos);
    if (pos < m_bufStart || pos + want > m_bufStart + m_buf.size()) {
        // Read at least 256 KiB so scanning text for '<' costs few reads.
        const uint64_t len = std::min<uint64_t>(std::max<uint64_t>(want, 256 << 10), m_size - pos);
        m_buf.resize(static_cast<size_t>(len));
        VS_ASSIGN_OR_RETURN(size_t got, m_read(pos, m_buf.data(), m_buf.size()));
        m_buf.resize(got);
        m_bufStart = pos;
        if (got < want) m_size = pos + got;  // the source is shorter than it said
    }
    const size_t off = static_cast<size_t>(pos - m_bufStart);
    return std::string_view(m_buf).substr(off, std::min<size_t>(m_buf.size() - off, n));
}

Result<std::optional<XmlTag>> XmlTagScanner::next() {
    for (;;) {
        // Skip text up to the next '<'.
        for (;;) {
            VS_ASSIGN_OR_RETURN(std::string_view w, window(m_pos, 256 << 10));
            if (w.empty()) return std::optional<XmlTag>();
            const void* lt = std::memchr(w.data(), '<', w.size());
            if (lt) {
                m_pos += static_cast<uint64_t>(static_cast<const char*>(lt) - w.data());
                break;
            }
            m_pos += w.size();
        }
        const uint64_t begin = m_pos;
        VS_ASSIGN_OR_RETURN(std::string_view t, window(begin, kMaxTagBytes));
        const bool atEnd = begin + t.size() >= m_size;
        auto unterminated = [&](const char* what) {
            return atEnd ? malformed(begin, std::string("truncated ") + what)
                         : malformed(begin, std::string(what) + " longer than 1 MiB");
        };
        // Markup that is not a tag: skip it whole.
        struct Skip {
            std::string_view open, close;
            const char* what;
        };
        static const Skip kSkips[] = {{"<!--", "-->", "comment"},
                                      {"<![CDATA[", "]]>", "CDATA section"},
                                      {"<?", "?>", "processing instruction"},
                                      {"<!", ">", "declaration"}};
        bool skipped = false;
        for (const Skip& s : kSkips) {
            if (t.substr(0, s.open.size()) != s.open) continue;
            const size_t close = t.find(s.close, s.open.size());
            if (close == std::string_view::npos) return unterminated(s.what);
            m_pos = begin + close + s.close.size();
            skipped = true;
            break;
        }
        if (skipped) continue;

        XmlTag tag;
        tag.begin = begin;
        size_t i = 1;
        if (i < t.size() && t[i] == '/') {
            tag.closing = true;
            ++i;
        }
        const size_t nameBegin = i;
        while (i < t.size() && isNameChar(t[i])) ++i;
        if (i == nameBegin) {
            if (i >= t.size()) return unterminated("tag");
            return malformed(begin, "'<' not followed by a tag name");
        }
        tag.name = std::string(t.substr(nameBegin, i - nameBegin));
        for (;;) {
            while (i < t.size() && isSpace(t[i])) ++i;
            if (i >= t.size()) return unterminated("tag");
            if (t[i] == '>') {
                ++i;
                break;
            }
            if (t[i] == '/' && !tag.closing) {
                if (i + 1 >= t.size()) return unterminated("tag");
                if (t[i + 1] != '>') return malformed(begin, "'/' inside <" + tag.name + ">");
                tag.selfClosing = true;
                i += 2;
                break;
            }
            if (tag.closing) return malformed(begin, "attributes in </" + tag.name + ">");
            const size_t keyBegin = i;
            while (i < t.size() && isNameChar(t[i])) ++i;
            if (i == keyBegin) return malformed(begin, "bad attribute in <" + tag.name + ">");
            std::string key(t.substr(keyBegin, i - keyBegin));
            while (i < t.size() && isSpace(t[i])) ++i;
            if (i >= t.size()) return unterminated("tag");
            if (t[i] != '=')
                return malformed(begin, "attribute " + key + " of <" + tag.name + "> has no value");
            ++i;
            while (i < t.size() && isSpace(t[i])) ++i;
            if (i >= t.size()) return unterminated("tag");
            const char quote = t[i];
            if (quote != '"' && quote != '\'')
                return malformed(begin,
                                 "attribute " + key + " of <" + tag.name + "> is not quoted");
            const size_t close = t.find(quote, i + 1);
            if (close == std::string_view::npos) return unterminated("attribute value");
            tag.attributes.emplace_back(std::move(key),
                                        decodeEntities(t.substr(i + 1, close - i - 1)));
            i = close + 1;
        }
        tag.end = begin + i;
        m_pos = tag.end;
        return std::optional<XmlTag>(std::move(tag));
    }
}

std::optional<std::vector<double>> parseNumberList(std::string_view text, size_t count) {
    std::vector<double> values;
    size_t i = 0;
    for (;;) {
        while (i < text.size() && isSpace(text[i])) ++i;
        if (i >= text.size()) break;
        double v = 0;
        const char* first = text.data() + i;
        if (*first == '+') ++first;  // from_chars refuses a leading '+', VTK never writes one
        auto [ptr, ec] = std::from_chars(first, text.data() + text.size(), v);
        if (ec != std::errc() || (ptr < text.data() + text.size() && !isSpace(*ptr)))
            return std::nullopt;
        values.push_back(v);
        if (values.size() > count) return std::nullopt;
        i = static_cast<size_t>(ptr - text.data());
    }
    if (values.size() != count) return std::nullopt;
    return values;
}

}  // namespace vs::io
