// Legacy VTK reader ("# vtk DataFile Version x.y"): DATASET STRUCTURED_POINTS, BINARY (big-endian,
// streamed through PayloadSource) or ASCII (decoded at open). One scalar point-data array is read:
// a SCALARS attribute or a one-component FIELD array, chosen by OpenOptions::arrayName.
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "payload_source.h"
#include "readers.h"
#include "text_scan.h"

namespace vs::io {

namespace {

constexpr char kMagic[] = "# vtk DataFile Version";
constexpr int64_t kMaxArrays = 4096;

/// One data array of the file, as its section header describes it.
struct LegacyArray {
    std::string name;
    std::string typeName;
    std::optional<ScalarType> type;
    int64_t components = 1;
    int64_t tuples = 0;
    bool scalars = false;    // a SCALARS or COLOR_SCALARS attribute (else a FIELD array)
    bool color = false;      // COLOR_SCALARS: uint8 in binary, value / 255 in ASCII
    bool pointData = false;  // in POINT_DATA (else CELL_DATA or dataset FIELD)
    uint64_t offset = 0;     // first data byte (binary) or the scanner offset of the first value
};

struct LegacyHeader {
    bool binary = false;
    std::optional<Dims3> dims;
    std::array<double, 3> spacing{1, 1, 1};
    std::array<double, 3> origin{0, 0, 0};
    std::vector<LegacyArray> arrays;
};

std::optional<ScalarType> legacyType(const std::string& t) {
    static const std::pair<const char*, ScalarType> kTypes[] = {
        {"unsigned_char", ScalarType::kUInt8},
        {"char", ScalarType::kInt8},
        {"signed_char", ScalarType::kInt8},
        {"unsigned_short", ScalarType::kUInt16},
        {"short", ScalarType::kInt16},
        {"unsigned_int", ScalarType::kUInt32},
        {"int", ScalarType::kInt32},
        {"unsigned_long", ScalarType::kUInt64},
        {"long", ScalarType::kInt64},
        {"vtktypeuint64", ScalarType::kUInt64},
        {"vtktypeint64", ScalarType::kInt64},
        {"vtkidtype", ScalarType::kInt64},
        {"unsigned_long_long", ScalarType::kUInt64},
        {"long_long", ScalarType::kInt64},
        {"float", ScalarType::kFloat32},
        {"double", ScalarType::kFloat64}};
    const std::string l = lowerCopy(t);
    for (const auto& [name, type] : kTypes)
        if (l == name) return type;
    return std::nullopt;
}

class LegacyParser {
  public:
    LegacyParser(const std::string& path, const RandomAccessFile& file)
        : m_path(path), m_file(file), m_scan(file) {}

    Result<LegacyHeader> parse() {
        std::string line;
        VS_ASSIGN_OR_RETURN(bool got, m_scan.line(line));
        if (!got || line.rfind(kMagic, 0) != 0)
            return corrupt(m_path + ": not a legacy VTK file (no '# vtk DataFile Version' line)");
        VS_ASSIGN_OR_RETURN(got, m_scan.line(line));  // the title: anything
        if (!got) return corrupt(m_path + ": legacy VTK file ends after its first line");
        VS_ASSIGN_OR_RETURN(std::string encoding, word("ASCII or BINARY"));
        encoding = upperCopy(encoding);
        if (encoding == "BINARY")
            m_h.binary = true;
        else if (encoding != "ASCII")
            return corrupt(m_path + ": expected ASCII or BINARY on line 3, found '" +
                           encoding.substr(0, 40) + "'");
        VS_ASSIGN_OR_RETURN(std::string key, word("DATASET"));
        if (upperCopy(key) != "DATASET")
            return corrupt(m_path + ": expected DATASET, found '" + key.substr(0, 40) + "'");
        VS_ASSIGN_OR_RETURN(const std::string kind, word("a dataset type"));
        if (upperCopy(kind) != "STRUCTURED_POINTS")
            return unsupported(m_path + ": legacy VTK DATASET " + kind.substr(0, 40) +
                               " is not supported (only STRUCTURED_POINTS)");
        // Geometry and attribute sections in any order, until the end of the file or a section
        // this reader does not skip (METADATA, ...): arrays found before it stay usable.
        bool pointData = false;
        while (true) {
            VS_ASSIGN_OR_RETURN(got, m_scan.token(key));
            if (!got) break;
            key = upperCopy(key);
            if (key == "DIMENSIONS") {
                VS_ASSIGN_OR_RETURN(auto d, ints(3, "DIMENSIONS"));
                m_h.dims = Dims3{d[0], d[1], d[2]};
            } else if (key == "SPACING" || key == "ASPECT_RATIO") {
                VS_ASSIGN_OR_RETURN(auto s, doubles(3, key));
                for (int i = 0; i < 3; ++i)
                    if (std::isfinite(s[i]) && std::fabs(s[i]) > 0)
                        m_h.spacing[i] = std::fabs(s[i]);
            } else if (key == "ORIGIN") {
                VS_ASSIGN_OR_RETURN(auto o, doubles(3, key));
                for (int i = 0; i < 3; ++i)
                    if (std::isfinite(o[i])) m_h.origin[i] = o[i];
            } else if (key == "POINT_DATA" || key == "CELL_DATA") {
                VS_ASSIGN_OR_RETURN(auto n, ints(1, key));
                pointData = key == "POINT_DATA";
                m_tuples = n[0];
            } else if (key == "SCALARS") {
                LegacyArray a;
                VS_ASSIGN_OR_RETURN(a.name, word("a SCALARS name"));
                VS_ASSIGN_OR_RETURN(a.typeName, word("a SCALARS type"));
                VS_ASSIGN_OR_RETURN(std::string next, word("LOOKUP_TABLE"));
                if (upperCopy(next) != "LOOKUP_TABLE") {
                    auto c = parseInt64(next);
                    if (!c || *c < 1 || *c > 4)
                        return corrupt(m_path + ": SCALARS " + a.name + ": bad component count '" +
                                       next.substr(0, 40) + "'");
                    a.components = *c;
                    VS_ASSIGN_OR_RETURN(next, word("LOOKUP_TABLE"));
                }
                if (upperCopy(next) != "LOOKUP_TABLE")
                    return corrupt(m_path + ": SCALARS " + a.name + " has no LOOKUP_TABLE line");
                VS_ASSIGN_OR_RETURN(std::string table, word("a lookup table name"));
                (void)table;
                a.scalars = true;
                VS_RETURN_IF_ERROR(addArray(std::move(a), pointData));
            } else if (key == "COLOR_SCALARS") {
                // VTK's writer stores unsigned char scalars this way.
                LegacyArray a;
                VS_ASSIGN_OR_RETURN(a.name, word("a COLOR_SCALARS name"));
                VS_ASSIGN_OR_RETURN(auto c, ints(1, "COLOR_SCALARS " + a.name));
                if (c[0] < 1 || c[0] > 4)
                    return corrupt(m_path + ": COLOR_SCALARS " + a.name + ": bad component count");
                a.components = c[0];
                a.typeName = "unsigned_char";
                a.scalars = true;
                a.color = true;
                VS_RETURN_IF_ERROR(addArray(std::move(a), pointData));
            } else if (key == "FIELD") {
                VS_ASSIGN_OR_RETURN(std::string name, word("a FIELD name"));
                VS_ASSIGN_OR_RETURN(auto n, ints(1, "FIELD " + name));
                if (n[0] < 0 || n[0] > kMaxArrays)
                    return corrupt(m_path + ": FIELD " + name + " claims " + std::to_string(n[0]) +
                                   " arrays");
                for (int64_t i = 0; i < n[0]; ++i) {
                    LegacyArray a;
                    VS_ASSIGN_OR_RETURN(a.name, word("a FIELD array name"));
                    if (upperCopy(a.name) == "NULL_ARRAY") continue;
                    VS_ASSIGN_OR_RETURN(auto ct, ints(2, "FIELD array " + a.name));
                    VS_ASSIGN_OR_RETURN(a.typeName, word("a FIELD array type"));
                    if (ct[0] < 1 || ct[1] < 0)
                        return corrupt(m_path + ": FIELD array " + a.name +
                                       ": bad components/tuples");
                    a.components = ct[0];
                    VS_RETURN_IF_ERROR(addArray(std::move(a), pointData, ct[1]));
                }
            } else if (key == "VECTORS" || key == "NORMALS" || key == "TENSORS" ||
                       key == "TENSORS6") {
                LegacyArray a;
                VS_ASSIGN_OR_RETURN(a.name, word(key + " name"));
                VS_ASSIGN_OR_RETURN(a.typeName, word(key + " type"));
                a.components = key == "TENSORS" ? 9 : key == "TENSORS6" ? 6 : 3;
                VS_RETURN_IF_ERROR(addArray(std::move(a), pointData));
            } else if (key == "TEXTURE_COORDINATES") {
                LegacyArray a;
                VS_ASSIGN_OR_RETURN(a.name, word("TEXTURE_COORDINATES name"));
                VS_ASSIGN_OR_RETURN(auto c, ints(1, "TEXTURE_COORDINATES"));
                VS_ASSIGN_OR_RETURN(a.typeName, word("TEXTURE_COORDINATES type"));
                if (c[0] < 1 || c[0] > 3)
                    return corrupt(m_path + ": bad TEXTURE_COORDINATES dimension");
                a.components = c[0];
                VS_RETURN_IF_ERROR(addArray(std::move(a), pointData));
            } else if (key == "METADATA") {
                // VTK 5.1 writes component names and information keys after an array, ended
                // by a blank line.
                std::string rest;
                VS_ASSIGN_OR_RETURN(got, m_scan.line(rest));
                while (got) {
                    VS_ASSIGN_OR_RETURN(got, m_scan.line(rest));
                    if (trimCopy(rest).empty()) break;
                }
            } else {
                // LOOKUP_TABLE data and newer sections: stop here, keeping the arrays found.
                break;
            }
        }
        return std::move(m_h);
    }

  private:
    Result<std::string> word(const std::string& what) {
        std::string w;
        VS_ASSIGN_OR_RETURN(const bool got, m_scan.token(w));
        if (!got) return corrupt(m_path + ": file ends where " + what + " was expected");
        return w;
    }
    Result<std::vector<int64_t>> ints(int n, const std::string& what) {
        std::vector<int64_t> out;
        for (int i = 0; i < n; ++i) {
            VS_ASSIGN_OR_RETURN(const std::string w, word(what + " values"));
            auto v = parseInt64(w);
            if (!v)
                return corrupt(m_path + ": " + what + ": bad integer '" + w.substr(0, 40) + "'");
            out.push_back(*v);
        }
        return out;
    }
    Result<std::vector<double>> doubles(int n, const std::string& what) {
        std::vector<double> out;
        for (int i = 0; i < n; ++i) {
            VS_ASSIGN_OR_RETURN(const std::string w, word(what + " values"));
            auto v = parseFloat64(w);
            if (!v) return corrupt(m_path + ": " + what + ": bad number '" + w.substr(0, 40) + "'");
            out.push_back(*v);
        }
        return out;
    }

    // Records an array whose data starts after its header line and skips past the data.
    Status addArray(LegacyArray a, bool pointData, int64_t tuples = -1) {
        if (m_h.arrays.size() >= static_cast<size_t>(kMaxArrays))
            return corrupt(m_path + ": more than " + std::to_string(kMaxArrays) + " arrays");
        a.pointData = pointData;
        a.tuples = tuples >= 0 ? tuples : m_tuples;
        a.type = legacyType(a.typeName);
        if (a.tuples < 0) return corrupt(m_path + ": array " + a.name + " before POINT_DATA");
        const std::string t = lowerCopy(a.typeName);
        if (!a.type && t != "bit")
            return unsupported(m_path + ": array " + a.name + " has type " +
                               a.typeName.substr(0, 40) + ", which this reader does not know");
        uint64_t values = 0;
        if (!checkedMul(static_cast<uint64_t>(a.tuples), static_cast<uint64_t>(a.components),
                        &values))
            return corrupt(m_path + ": array " + a.name + " size overflows");
        if (m_h.binary) {
            // The samples start after the end of the header line.
            std::string rest;
            VS_ASSIGN_OR_RETURN(const bool got, m_scan.line(rest));
            (void)got;
            a.offset = m_scan.offset();
            uint64_t bytes = 0;
            if (!a.type)
                bytes = (values + 7) / 8;
            else if (!checkedMul(values, scalarSize(*a.type), &bytes))
                return corrupt(m_path + ": array " + a.name + " size overflows");
            if (bytes > m_file.size() || a.offset > m_file.size() - bytes)
                return corrupt(m_path + ": truncated data: array " + a.name + " needs " +
                               std::to_string(bytes) + " bytes from byte " +
                               std::to_string(a.offset) + ", file has " +
                               std::to_string(m_file.size()) + " bytes");
            m_scan.skip(bytes);
        } else {
            VS_ASSIGN_OR_RETURN(const bool more, m_scan.skipSpace());
            (void)more;
            a.offset = m_scan.offset();
            // Every ASCII value takes at least two bytes with its separator.
            if (values > m_file.size() / 2 + 1)
                return corrupt(m_path + ": truncated data: array " + a.name + " needs " +
                               std::to_string(values) + " values, the file has " +
                               std::to_string(m_file.size()) + " bytes");
            std::string w;
            for (uint64_t i = 0; i < values; ++i) {
                VS_ASSIGN_OR_RETURN(const bool got, m_scan.token(w));
                if (!got)
                    return corrupt(m_path + ": truncated data: array " + a.name + " ends after " +
                                   std::to_string(i) + " of " + std::to_string(values) + " values");
            }
        }
        m_h.arrays.push_back(std::move(a));
        return Status::Ok();
    }

    const std::string& m_path;
    const RandomAccessFile& m_file;
    TextScanner m_scan;
    LegacyHeader m_h;
    int64_t m_tuples = -1;
};

template <typename T>
bool parseValue(const std::string& w, unsigned char* out) {
    T v{};
    const char* end = w.data() + w.size();
    auto [p, ec] = std::from_chars(w.data(), end, v);
    if constexpr (std::is_integral_v<T>) {
        if (ec == std::errc::result_out_of_range) return false;
        if (ec != std::errc() || p != end) {
            // Some writers print integers of float-typed tools as "3.0".
            double d = 0;
            auto [q, e2] = std::from_chars(w.data(), end, d);
            if (e2 != std::errc() || q != end || d != std::floor(d) ||
                d < static_cast<double>(std::numeric_limits<T>::lowest()) ||
                d >= static_cast<double>(std::numeric_limits<T>::max()) + 1.0)
                return false;
            v = static_cast<T>(d);
        }
    } else if (ec != std::errc() || p != end) {
        const std::string l = lowerCopy(w);
        if (l == "nan")
            v = std::numeric_limits<T>::quiet_NaN();
        else if (l == "inf" || l == "infinity")
            v = std::numeric_limits<T>::infinity();
        else if (l == "-inf" || l == "-infinity")
            v = -std::numeric_limits<T>::infinity();
        else
            return false;
    }
    std::memcpy(out, &v, sizeof v);
    return true;
}

bool parseSample(ScalarType type, const std::string& w, unsigned char* out) {
    switch (type) {
        case ScalarType::kUInt8:
            return parseValue<uint8_t>(w, out);
        case ScalarType::kInt8:
            return parseValue<int8_t>(w, out);
        case ScalarType::kUInt16:
            return parseValue<uint16_t>(w, out);
        case ScalarType::kInt16:
            return parseValue<int16_t>(w, out);
        case ScalarType::kUInt32:
            return parseValue<uint32_t>(w, out);
        case ScalarType::kInt32:
            return parseValue<int32_t>(w, out);
        case ScalarType::kUInt64:
            return parseValue<uint64_t>(w, out);
        case ScalarType::kInt64:
            return parseValue<int64_t>(w, out);
        case ScalarType::kFloat32:
            return parseValue<float>(w, out);
        case ScalarType::kFloat64:
            return parseValue<double>(w, out);
    }
    return false;
}

Result<const LegacyArray*> chooseArray(const std::string& path, const LegacyHeader& h,
                                       const std::string& wanted) {
    std::vector<const LegacyArray*> scalars, fields;
    std::string names;
    for (const LegacyArray& a : h.arrays) {
        if (!a.pointData) continue;
        names += (names.empty() ? "" : ", ") + a.name;
        if (!wanted.empty() && a.name == wanted) {
            if (a.components != 1)
                return unsupported(path + ": array " + a.name + " has " +
                                   std::to_string(a.components) +
                                   " components (one scalar per voxel is read)");
            return &a;
        }
        if (a.components == 1) (a.scalars ? scalars : fields).push_back(&a);
    }
    if (!wanted.empty())
        return notFound(path + ": no point-data array named '" + wanted + "' (the file has " +
                        (names.empty() ? std::string("none") : names) + ")");
    // The SCALARS attribute is the file's active scalars; FIELD arrays count only without one.
    const std::vector<const LegacyArray*>& pool = scalars.empty() ? fields : scalars;
    if (pool.size() == 1) return pool[0];
    if (pool.empty())
        return invalidArgument(path + ": no one-component point-data array to read (the file has " +
                               (names.empty() ? std::string("none") : names) + ")");
    std::string list;
    for (const LegacyArray* a : pool) list += (list.empty() ? "" : ", ") + a->name;
    return invalidArgument(path + ": several point-data arrays (" + list +
                           "); choose one with --array NAME");
}

Result<std::unique_ptr<VolumeSource>> openLegacyVtk(const std::string& path,
                                                    const OpenOptions& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    LegacyParser parser(path, file);
    VS_ASSIGN_OR_RETURN(LegacyHeader h, parser.parse());
    if (!h.dims) return corrupt(path + ": legacy VTK file has no DIMENSIONS");
    VS_RETURN_IF_ERROR(checkDims(path, *h.dims, options));
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a legacy VTK file holds one volume");
    VS_ASSIGN_OR_RETURN(const LegacyArray* a, chooseArray(path, h, options.arrayName));
    if (!a->type)
        return unsupported(path + ": array " + a->name + " has type bit, which is not supported");
    if (a->tuples != h.dims->count())
        return corrupt(path + ": array " + a->name + " has " + std::to_string(a->tuples) +
                       " values, DIMENSIONS " + toString(*h.dims) + " need " +
                       std::to_string(h.dims->count()));

    VolumeInfo info;
    info.dims = *h.dims;
    info.type = *a->type;
    info.spacing = h.spacing;
    info.origin = h.origin;
    info.format = "legacy-vtk";
    info.arrayName = a->name;
    if (h.binary) {
        PayloadLayout layout;
        layout.endian = Endian::kBig;  // legacy VTK binary is big-endian on every platform
        layout.rowsPerFile = info.dims.y * info.dims.z;
        layout.files.push_back(PayloadFile{path, a->offset, 0});
        return openPayload(path, std::move(info), 1, std::move(layout));
    }
    // ASCII: the parser saw every value, so the file holds them; decode them now.
    const size_t es = scalarSize(info.type);
    std::vector<unsigned char> native(static_cast<size_t>(info.dims.count()) * es);
    TextScanner scan(file, a->offset);
    std::string w;
    for (int64_t i = 0; i < info.dims.count(); ++i) {
        VS_ASSIGN_OR_RETURN(const bool got, scan.token(w));
        bool ok = got;
        if (ok && a->color) {
            // ASCII colour scalars are written as value / 255.
            auto v = parseFloat64(w);
            ok = v && *v >= 0 && *v <= 1;
            if (ok) native[static_cast<size_t>(i)] = static_cast<unsigned char>(*v * 255.0 + 0.5);
        } else if (ok) {
            ok = parseSample(info.type, w, native.data() + static_cast<size_t>(i) * es);
        }
        if (!ok)
            return corrupt(path + ": array " + a->name + ": bad value '" + w.substr(0, 40) +
                           "' at index " + std::to_string(i));
    }
    info.encoding = "ascii";
    info.storedBytes = file.size();
    return makeMemorySource(path, std::move(info), std::move(native));
}

bool sniffLegacyVtk(const unsigned char* head, size_t n) {
    const size_t k = sizeof(kMagic) - 1;
    return n >= k && std::memcmp(head, kMagic, k) == 0;
}

}  // namespace

const FormatReader& legacyVtkFormat() {
    static const FormatReader kFormat{"legacy VTK", {".vtk"}, sniffLegacyVtk, openLegacyVtk};
    return kFormat;
}

}  // namespace vs::io
