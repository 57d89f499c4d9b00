// NRRD reader: attached (.nrrd) and detached (.nhdr) headers, single / printf-style / LIST data
// files, raw and gzip encodings, 2D-4D (the 4th axis is time). Samples stream through
// PayloadSource.
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "file_util.h"
#include "payload_source.h"
#include "readers.h"

namespace vs::io {

namespace {

constexpr size_t kMaxLine = size_t(1) << 20;
constexpr int kMaxDimension = 4;
constexpr int64_t kMaxDataFiles = int64_t(1) << 20;

// Reads a file line by line from an offset, remembering where the next line starts.
class LineReader {
  public:
    LineReader(const RandomAccessFile& file, uint64_t offset) : m_file(file), m_bufStart(offset) {}

    /// Next line without its "\n" / "\r\n"; false at the end of the file.
    Result<bool> next(std::string& line) {
        line.clear();
        while (true) {
            if (m_pos == m_buf.size()) {
                m_buf.resize(64 << 10);
                VS_ASSIGN_OR_RETURN(
                    const size_t got,
                    m_file.readSomeAt(m_bufStart + m_pos, m_buf.data(), m_buf.size()));
                m_bufStart += m_pos;
                m_buf.resize(got);
                m_pos = 0;
                if (got == 0) {
                    if (line.empty()) return false;
                    break;  // last line without a newline
                }
            }
            const size_t nl = m_buf.find('\n', m_pos);
            const size_t end = nl == std::string::npos ? m_buf.size() : nl;
            line.append(m_buf, m_pos, end - m_pos);
            m_pos = nl == std::string::npos ? m_buf.size() : nl + 1;
            if (line.size() > kMaxLine)
                return corrupt(m_file.path() + ": header line longer than " +
                               std::to_string(kMaxLine) + " bytes");
            if (nl != std::string::npos) break;
        }
        if (!line.empty() && line.back() == '\r') line.pop_back();
        ++m_lineNumber;
        return true;
    }

    /// File offset of the first byte not yet returned.
    uint64_t offset() const { return m_bufStart + m_pos; }
    int lineNumber() const { return m_lineNumber; }

  private:
    const RandomAccessFile& m_file;
    uint64_t m_bufStart;
    std::string m_buf;
    size_t m_pos = 0;
    int m_lineNumber = 0;
};

std::string trim(const std::string& s) {
    size_t a = 0, b = s.size();
    while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
    return s.substr(a, b - a);
}

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::vector<std::string> splitWords(const std::string& s) {
    std::vector<std::string> out;
    size_t i = 0;
    while (i < s.size()) {
        while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
        size_t j = i;
        while (j < s.size() && !std::isspace(static_cast<unsigned char>(s[j]))) ++j;
        if (j > i) out.push_back(s.substr(i, j - i));
        i = j;
    }
    return out;
}

std::optional<int64_t> parseInt(const std::string& s) {
    if (s.empty()) return std::nullopt;
    errno = 0;
    char* end = nullptr;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (errno != 0 || end != s.c_str() + s.size()) return std::nullopt;
    return static_cast<int64_t>(v);
}

std::optional<double> parseDouble(const std::string& s) {
    const std::string t = trim(s);
    if (t.empty()) return std::nullopt;
    char* end = nullptr;
    const double v = std::strtod(t.c_str(), &end);
    if (end != t.c_str() + t.size()) return std::nullopt;
    return v;
}

// "(1,0,0) none (0,0,2.5)": one entry per axis; "none" gives an empty vector.
std::optional<std::vector<std::vector<double>>> parseVectors(const std::string& s) {
    std::vector<std::vector<double>> out;
    size_t i = 0;
    while (true) {
        while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
        if (i == s.size()) break;
        if (s.compare(i, 4, "none") == 0) {
            out.emplace_back();
            i += 4;
            continue;
        }
        if (s[i] != '(') return std::nullopt;
        const size_t close = s.find(')', i);
        if (close == std::string::npos) return std::nullopt;
        std::vector<double> v;
        const std::string inner = s.substr(i + 1, close - i - 1);
        size_t a = 0;
        while (a <= inner.size()) {
            size_t comma = inner.find(',', a);
            if (comma == std::string::npos) comma = inner.size();
            auto d = parseDouble(inner.substr(a, comma - a));
            if (!d) return std::nullopt;
            v.push_back(*d);
            a = comma + 1;
        }
        out.push_back(std::move(v));
        i = close + 1;
    }
    return out;
}

// A data-file name pattern must hold exactly one integer conversion: anything else handed to
// snprintf (a %s, a %n) would be a hole, so the pattern is checked first.
bool validIntFormat(const std::string& f) {
    int conversions = 0;
    for (size_t i = 0; i < f.size(); ++i) {
        if (f[i] != '%') continue;
        if (i + 1 < f.size() && f[i + 1] == '%') {
            ++i;
            continue;
        }
        ++i;
        while (i < f.size() && std::strchr("-+ #0", f[i])) ++i;
        size_t digits = 0;
        while (i < f.size() && std::isdigit(static_cast<unsigned char>(f[i]))) ++i, ++digits;
        if (i < f.size() && f[i] == '.') {
            ++i;
            while (i < f.size() && std::isdigit(static_cast<unsigned char>(f[i]))) ++i, ++digits;
        }
        if (digits > 3 || i >= f.size() || !std::strchr("diuxXo", f[i])) return false;
        ++conversions;
    }
    return conversions == 1;
}

bool isComponentKind(const std::string& kind) {
    static const char* kSpatial[] = {"domain", "space", "time", "none", "???", "scalar", "stub"};
    for (const char* k : kSpatial)
        if (kind == k) return false;
    return true;
}

struct Header {
    int dimension = 0;
    std::vector<int64_t> sizes;
    std::optional<ScalarType> type;
    std::string typeName;
    std::string encoding = "raw";
    std::optional<Endian> endian;
    std::vector<double> spacings;
    std::optional<std::vector<std::vector<double>>> spaceDirections;
    std::vector<double> spaceOrigin;
    std::vector<std::string> kinds;
    int64_t byteSkip = 0;
    int64_t lineSkip = 0;
    // data file
    enum class Data { kAttached, kSingle, kPattern, kList } data = Data::kAttached;
    bool detached() const { return data != Data::kAttached; }
    std::vector<std::string> dataFiles;  // kSingle, kList: names as written (resolved later)
    std::string pattern;                 // kPattern: printf-style name, MIN, STEP, file count
    int64_t patternMin = 0, patternStep = 1, patternCount = 0;
    int subdim = -1;         // kPattern, kList: axes held per file; -1 = dimension - 1
    uint64_t headerEnd = 0;  // attached: offset of the first data byte
};

Status parseField(const std::string& path, int lineNo, const std::string& key,
                  const std::string& value, Header& h, bool& listFollows) {
    auto bad = [&](const std::string& what) {
        return corrupt(path + ": line " + std::to_string(lineNo) + ": " + what);
    };
    if (key == "dimension") {
        auto d = parseInt(value);
        if (!d) return bad("bad dimension '" + value + "'");
        if (*d < 2 || *d > kMaxDimension)
            return unsupported(path + ": dimension " + value +
                               " is not supported (2, 3 or 4 where the 4th axis is time)");
        h.dimension = static_cast<int>(*d);
    } else if (key == "type") {
        h.typeName = value;
        if (lower(value) == "block")
            return unsupported(path + ": NRRD type 'block' is not supported");
        h.type = parseScalarType(value);
        if (!h.type) return unsupported(path + ": unknown sample type '" + value + "'");
    } else if (key == "sizes") {
        h.sizes.clear();
        for (const std::string& w : splitWords(value)) {
            auto v = parseInt(w);
            if (!v) return bad("bad size '" + w + "' in 'sizes: " + value + "'");
            h.sizes.push_back(*v);
        }
    } else if (key == "encoding") {
        h.encoding = lower(value);
    } else if (key == "endian") {
        const std::string v = lower(value);
        if (v == "little")
            h.endian = Endian::kLittle;
        else if (v == "big")
            h.endian = Endian::kBig;
        else
            return bad("bad endian '" + value + "' (little or big)");
    } else if (key == "spacings") {
        h.spacings.clear();
        for (const std::string& w : splitWords(value)) {
            auto v = parseDouble(w);
            if (!v) return bad("bad spacing '" + w + "'");
            h.spacings.push_back(*v);
        }
    } else if (key == "spacedirections") {
        h.spaceDirections = parseVectors(value);
        if (!h.spaceDirections) return bad("cannot parse 'space directions: " + value + "'");
    } else if (key == "spaceorigin") {
        auto v = parseVectors(value);
        if (!v || v->size() != 1 || v->front().empty())
            return bad("cannot parse 'space origin: " + value + "'");
        h.spaceOrigin = v->front();
    } else if (key == "kinds") {
        h.kinds = splitWords(lower(value));
    } else if (key == "byteskip") {
        auto v = parseInt(value);
        if (!v || *v < -1) return bad("bad byte skip '" + value + "'");
        h.byteSkip = *v;
    } else if (key == "lineskip") {
        auto v = parseInt(value);
        if (!v || *v < 0) return bad("bad line skip '" + value + "'");
        h.lineSkip = *v;
    } else if (key == "datafile") {
        const std::vector<std::string> words = splitWords(value);
        if (words.empty()) return bad("empty data file");
        auto parseSubdim = [&](const std::string& w) -> Status {
            auto v = parseInt(w);
            if (!v || *v < 1 || *v > kMaxDimension)
                return bad("bad data file subdimension '" + w + "'");
            h.subdim = static_cast<int>(*v);
            return Status::Ok();
        };
        if (words[0] == "LIST") {
            if (words.size() > 2) return bad("expected 'data file: LIST [SUBDIM]'");
            if (words.size() == 2) VS_RETURN_IF_ERROR(parseSubdim(words[1]));
            h.data = Header::Data::kList;
            listFollows = true;
        } else if (words.size() >= 4 && words[0].find('%') != std::string::npos) {
            if (words.size() > 5) return bad("expected 'data file: FORMAT MIN MAX STEP [SUBDIM]'");
            if (!validIntFormat(words[0]))
                return bad("data file pattern '" + words[0] +
                           "' must hold exactly one integer conversion like %d or %03d");
            auto lo = parseInt(words[1]), hi = parseInt(words[2]), step = parseInt(words[3]);
            constexpr int64_t kLimit = int64_t(1) << 30;  // names are made from an int
            if (!lo || !hi || !step || *step == 0 || (*step > 0 && *lo > *hi) ||
                (*step < 0 && *lo < *hi) || std::llabs(*lo) > kLimit || std::llabs(*hi) > kLimit)
                return bad("bad data file range '" + value + "'");
            if (words.size() == 5) VS_RETURN_IF_ERROR(parseSubdim(words[4]));
            h.data = Header::Data::kPattern;
            h.pattern = words[0];
            h.patternMin = *lo;
            h.patternStep = *step;
            h.patternCount = (*hi - *lo) / *step + 1;
        } else {
            h.data = Header::Data::kSingle;
            h.dataFiles = {value};
        }
    }
    // Everything else (content, units, labels, min, max, centers, measurement frame, ...) does not
    // change how samples are read.
    return Status::Ok();
}

Result<Header> readHeader(const std::string& path, const RandomAccessFile& file) {
    Header h;
    LineReader reader(file, 0);
    std::string line;
    VS_ASSIGN_OR_RETURN(bool got, reader.next(line));
    if (!got || line.size() < 8 || line.compare(0, 7, "NRRD000") != 0 ||
        !std::isdigit(static_cast<unsigned char>(line[7])))
        return corrupt(path + ": not a NRRD file (no NRRD000x magic on the first line)");
    bool listFollows = false;
    bool ended = false;
    while (true) {
        VS_ASSIGN_OR_RETURN(got, reader.next(line));
        if (!got) break;
        const int lineNo = reader.lineNumber();
        if (line.empty()) {
            ended = true;
            break;
        }
        for (unsigned char c : line)
            if (c < 0x20 && c != '\t')
                return corrupt(path + ": line " + std::to_string(lineNo) +
                               " of the header is not text (garbage or binary data)");
        if (listFollows) {
            h.dataFiles.push_back(trim(line));
            continue;
        }
        if (line[0] == '#') continue;
        if (line.find(":=") != std::string::npos) continue;  // key/value pairs: not ours
        const size_t colon = line.find(": ");
        if (colon == std::string::npos || colon == 0)
            return corrupt(path + ": line " + std::to_string(lineNo) + ": cannot parse '" +
                           line.substr(0, 80) + "' (expected 'field: value')");
        std::string key = lower(line.substr(0, colon));
        key.erase(std::remove(key.begin(), key.end(), ' '), key.end());
        VS_RETURN_IF_ERROR(
            parseField(path, lineNo, key, trim(line.substr(colon + 2)), h, listFollows));
    }
    if (!ended && !h.detached())
        return corrupt(path + ": header has no blank line before the data and names no data file");
    h.headerEnd = reader.offset();
    return h;
}

// Byte offset just past `lines` lines from `start` (NRRD `line skip`).
Result<uint64_t> skipLines(const std::string& path, uint64_t start, int64_t lines) {
    if (lines == 0) return start;
    VS_ASSIGN_OR_RETURN(RandomAccessFile f, RandomAccessFile::open(path));
    LineReader reader(f, start);
    std::string line;
    for (int64_t i = 0; i < lines; ++i) {
        VS_ASSIGN_OR_RETURN(const bool got, reader.next(line));
        if (!got)
            return corrupt(path + ": line skip " + std::to_string(lines) +
                           " runs past the end of the file");
    }
    return reader.offset();
}

}  // namespace

Result<std::unique_ptr<VolumeSource>> openNrrd(const std::string& path,
                                               const OpenOptions& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    VS_ASSIGN_OR_RETURN(Header h, readHeader(path, file));

    if (h.dimension == 0) return corrupt(path + ": missing 'dimension' field");
    if (static_cast<int>(h.sizes.size()) != h.dimension)
        return corrupt(path + ": 'sizes' has " + std::to_string(h.sizes.size()) +
                       " entries, dimension is " + std::to_string(h.dimension));
    if (!h.type) return corrupt(path + ": missing 'type' field");
    const bool gzip = h.encoding == "gzip" || h.encoding == "gz";
    if (!gzip && h.encoding != "raw")
        return unsupported(path + ": encoding '" + h.encoding +
                           "' is not supported (raw and gzip are)");
    const size_t es = scalarSize(*h.type);
    if (es > 1 && !h.endian) return corrupt(path + ": missing 'endian' field");
    if (!h.kinds.empty() && static_cast<int>(h.kinds.size()) != h.dimension)
        return corrupt(path + ": 'kinds' has " + std::to_string(h.kinds.size()) + " entries");
    if (!h.kinds.empty() && isComponentKind(h.kinds[0]) && h.sizes[0] > 1)
        return unsupported(path + ": axis 0 is of kind '" + h.kinds[0] + "' (size " +
                           std::to_string(h.sizes[0]) +
                           "): multi-component samples are not supported");

    const int spatial = std::min(h.dimension, 3);
    Dims3 dims{h.sizes[0], h.sizes[1], h.dimension >= 3 ? h.sizes[2] : 1};
    for (int64_t s : h.sizes)
        if (s <= 0) return corrupt(path + ": sizes must be positive");
    VS_RETURN_IF_ERROR(checkDims(path, dims, options));
    const int64_t steps = h.dimension == 4 ? h.sizes[3] : 1;
    // The whole 4D array must be addressable in 64 bits, or offsets of late steps wrap.
    if (steps > std::numeric_limits<int64_t>::max() / dims.count() / static_cast<int64_t>(es))
        return resourceExhausted(path + ": " + std::to_string(steps) + " time steps of " +
                                 toString(dims) + " overflow 64-bit offsets");
    if (options.timeStep < 0 || options.timeStep >= steps)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, the file has " + std::to_string(steps));

    VolumeInfo info;
    info.dims = dims;
    info.type = *h.type;
    info.format = "nrrd";
    if (h.spaceDirections) {
        if (static_cast<int>(h.spaceDirections->size()) != h.dimension)
            return corrupt(path + ": 'space directions' has " +
                           std::to_string(h.spaceDirections->size()) + " entries, dimension is " +
                           std::to_string(h.dimension));
        for (int i = 0; i < spatial; ++i) {
            const std::vector<double>& v = (*h.spaceDirections)[i];
            if (v.empty()) continue;  // "none": not a spatial axis; keep spacing 1
            double d[3] = {0, 0, 0};
            for (size_t k = 0; k < std::min<size_t>(3, v.size()); ++k) d[k] = v[k];
            const double norm = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            if (!(norm > 0) || !std::isfinite(norm)) continue;
            info.spacing[i] = norm;
            for (int k = 0; k < 3; ++k) info.direction[k * 3 + i] = d[k] / norm;
        }
        if (spatial == 2) {
            // A slice: the normal of its plane is the third axis.
            const double* m = info.direction.data();
            const double c[3] = {m[3] * m[7] - m[6] * m[4], m[6] * m[1] - m[0] * m[7],
                                 m[0] * m[4] - m[3] * m[1]};
            const double n = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            if (n > 0)
                for (int k = 0; k < 3; ++k) info.direction[k * 3 + 2] = c[k] / n;
        }
    } else if (!h.spacings.empty()) {
        if (static_cast<int>(h.spacings.size()) != h.dimension)
            return corrupt(path + ": 'spacings' has " + std::to_string(h.spacings.size()) +
                           " entries, dimension is " + std::to_string(h.dimension));
        for (int i = 0; i < spatial; ++i) {
            const double s = std::fabs(h.spacings[i]);
            if (std::isfinite(s) && s > 0) info.spacing[i] = s;
        }
    }
    for (size_t k = 0; k < std::min<size_t>(3, h.spaceOrigin.size()); ++k)
        if (std::isfinite(h.spaceOrigin[k])) info.origin[k] = h.spaceOrigin[k];

    // Which files hold which rows.
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    auto resolve = [&](const std::string& name) {
        const std::filesystem::path p(name);
        return (p.is_absolute() || dir.empty() ? p : dir / p).lexically_normal().string();
    };
    PayloadLayout layout;
    layout.gzip = gzip;
    layout.endian = h.endian.value_or(Endian::kLittle);
    const int64_t totalRows = dims.y * dims.z * steps;
    if (!h.detached()) {
        VS_ASSIGN_OR_RETURN(const uint64_t start, skipLines(path, h.headerEnd, h.lineSkip));
        layout.files.push_back(PayloadFile{path, start, h.byteSkip});
        layout.rowsPerFile = totalRows;
    } else {
        layout.headerPath = path;
        // One named file holds everything; patterns and lists split the slowest axes.
        const int subdim = h.data == Header::Data::kSingle ? h.dimension
                           : h.subdim < 0                  ? h.dimension - 1
                                                           : h.subdim;
        if (subdim > h.dimension)
            return corrupt(path + ": data file subdimension " + std::to_string(subdim) +
                           " exceeds the dimension " + std::to_string(h.dimension));
        int64_t filesNeeded = 1, rowsPerFile = 1;
        for (int i = subdim; i < h.dimension; ++i) filesNeeded *= h.sizes[i];
        for (int i = 1; i < subdim; ++i) rowsPerFile *= h.sizes[i];
        // Each data file is stat'ed at open: refuse a hostile count before making its names.
        if (filesNeeded > kMaxDataFiles)
            return resourceExhausted(path + ": the sizes need " + std::to_string(filesNeeded) +
                                     " data files, more than the limit of " +
                                     std::to_string(kMaxDataFiles));
        std::vector<std::string> names;
        if (h.data == Header::Data::kPattern) {
            if (h.patternCount != filesNeeded)
                return corrupt(path + ": data file pattern gives " +
                               std::to_string(h.patternCount) + " files, but the sizes need " +
                               std::to_string(filesNeeded));
            for (int64_t i = 0; i < h.patternCount; ++i) {
                char buf[4096];
                // The pattern was checked to hold one integer conversion (validIntFormat).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
                std::snprintf(buf, sizeof(buf), h.pattern.c_str(),
                              static_cast<int>(h.patternMin + i * h.patternStep));
#pragma GCC diagnostic pop
                names.push_back(buf);
            }
        } else {
            names = h.dataFiles;
            if (static_cast<int64_t>(names.size()) != filesNeeded)
                return corrupt(
                    path + ": data file " +
                    std::string(h.data == Header::Data::kList ? "LIST names " : "names ") +
                    std::to_string(names.size()) + " files, but the sizes need " +
                    std::to_string(filesNeeded));
        }
        for (const std::string& name : names) {
            if (name.empty()) return corrupt(path + ": empty data file name");
            const std::string p = resolve(name);
            uint64_t start = 0;
            if (h.lineSkip > 0) {
                VS_ASSIGN_OR_RETURN(start, skipLines(p, 0, h.lineSkip));
            }
            layout.files.push_back(PayloadFile{p, start, h.byteSkip});
        }
        layout.rowsPerFile = rowsPerFile;
    }
    layout.firstRow = options.timeStep * dims.y * dims.z;
    return openPayload(path, std::move(info), steps, std::move(layout));
}

const FormatReader& nrrdFormat() {
    static const FormatReader kFormat{"NRRD",
                                      {".nrrd", ".nhdr"},
                                      [](const unsigned char* head, size_t n) {
                                          return n >= 4 && std::memcmp(head, "NRRD", 4) == 0;
                                      },
                                      openNrrd};
    return kFormat;
}

}  // namespace vs::io
