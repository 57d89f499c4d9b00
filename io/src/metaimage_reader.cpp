// MetaImage reader (ITK/VTK MetaIO): .mha (header and samples in one file) and .mhd (header naming
// a separate data file), raw or zlib (CompressedData). Samples stream through PayloadSource.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "payload_source.h"
#include "readers.h"
#include "text_scan.h"

namespace vs::io {

namespace {

constexpr int kMaxHeaderLines = 4096;

struct MetaHeader {
    int ndims = 0;
    std::vector<int64_t> dimSize;
    std::string elementType;
    std::vector<double> spacing, elementSize, offset;
    std::vector<double> transform;
    std::optional<bool> msb;
    bool compressed = false;
    int64_t headerSize = 0;
    int64_t channels = 1;
    std::string dataFile;
    uint64_t dataStart = 0;  // LOCAL: the byte after the ElementDataFile line
};

std::optional<ScalarType> metaType(const std::string& t) {
    static const std::pair<const char*, ScalarType> kTypes[] = {
        {"MET_UCHAR", ScalarType::kUInt8},       {"MET_CHAR", ScalarType::kInt8},
        {"MET_USHORT", ScalarType::kUInt16},     {"MET_SHORT", ScalarType::kInt16},
        {"MET_UINT", ScalarType::kUInt32},       {"MET_INT", ScalarType::kInt32},
        {"MET_ULONG", ScalarType::kUInt32},      {"MET_LONG", ScalarType::kInt32},
        {"MET_ULONG_LONG", ScalarType::kUInt64}, {"MET_LONG_LONG", ScalarType::kInt64},
        {"MET_FLOAT", ScalarType::kFloat32},     {"MET_DOUBLE", ScalarType::kFloat64}};
    for (const auto& [name, type] : kTypes)
        if (t == name) return type;
    return std::nullopt;
}

std::optional<bool> parseBool(const std::string& v) {
    const std::string l = lowerCopy(v);
    if (l == "true" || l == "1") return true;
    if (l == "false" || l == "0") return false;
    return std::nullopt;
}

Result<MetaHeader> readMetaHeader(const std::string& path, const RandomAccessFile& file) {
    MetaHeader h;
    TextScanner scan(file);
    std::string line;
    auto bad = [&](int lineNo, const std::string& what) {
        return corrupt(path + ": line " + std::to_string(lineNo) + ": " + what);
    };
    for (int lineNo = 1;; ++lineNo) {
        VS_ASSIGN_OR_RETURN(const bool got, scan.line(line));
        if (!got) break;
        if (lineNo > kMaxHeaderLines)
            return corrupt(path + ": no ElementDataFile in the first " +
                           std::to_string(kMaxHeaderLines) + " header lines");
        for (unsigned char c : line)
            if (c < 0x20 && c != '\t')
                return bad(lineNo, "the header is not text (garbage or binary data)");
        const std::string t = trimCopy(line);
        if (t.empty()) continue;
        const size_t eq = t.find('=');
        if (eq == std::string::npos || eq == 0)
            return bad(lineNo, "cannot parse '" + t.substr(0, 80) + "' (expected 'Key = Value')");
        const std::string key = lowerCopy(trimCopy(t.substr(0, eq)));
        const std::string value = trimCopy(t.substr(eq + 1));
        auto numbers = [&](std::vector<double>& out) -> Status {
            auto v = parseNumbers(value);
            if (!v) return bad(lineNo, "bad numbers in '" + t.substr(0, 80) + "'");
            out = *v;
            return Status::Ok();
        };
        if (key == "objecttype") {
            if (lowerCopy(value) != "image")
                return unsupported(path + ": MetaImage ObjectType " + value +
                                   " is not supported (only Image)");
        } else if (key == "ndims") {
            auto v = parseInt64(value);
            if (!v) return bad(lineNo, "bad NDims '" + value + "'");
            if (*v < 2 || *v > 3)
                return unsupported(path + ": MetaImage NDims " + value +
                                   " is not supported (2 or 3)");
            h.ndims = static_cast<int>(*v);
        } else if (key == "dimsize") {
            h.dimSize.clear();
            for (const std::string& w : splitWords(value)) {
                auto v = parseInt64(w);
                if (!v) return bad(lineNo, "bad DimSize '" + value + "'");
                h.dimSize.push_back(*v);
            }
        } else if (key == "elementtype") {
            h.elementType = value;
        } else if (key == "elementspacing") {
            VS_RETURN_IF_ERROR(numbers(h.spacing));
        } else if (key == "elementsize") {
            VS_RETURN_IF_ERROR(numbers(h.elementSize));
        } else if (key == "offset" || key == "position" || key == "origin") {
            VS_RETURN_IF_ERROR(numbers(h.offset));
        } else if (key == "transformmatrix" || key == "rotation" || key == "orientation") {
            VS_RETURN_IF_ERROR(numbers(h.transform));
        } else if (key == "elementbyteordermsb" || key == "binarydatabyteordermsb") {
            h.msb = parseBool(value);
            if (!h.msb) return bad(lineNo, "bad byte order '" + value + "' (True or False)");
        } else if (key == "binarydata") {
            auto b = parseBool(value);
            if (!b) return bad(lineNo, "bad BinaryData '" + value + "' (True or False)");
            if (!*b)
                return unsupported(path +
                                   ": MetaImage BinaryData = False (samples as text) is not "
                                   "supported");
        } else if (key == "compresseddata") {
            auto b = parseBool(value);
            if (!b) return bad(lineNo, "bad CompressedData '" + value + "' (True or False)");
            h.compressed = *b;
        } else if (key == "headersize") {
            auto v = parseInt64(value);
            if (!v || *v < -1) return bad(lineNo, "bad HeaderSize '" + value + "'");
            h.headerSize = *v;
        } else if (key == "elementnumberofchannels") {
            auto v = parseInt64(value);
            if (!v || *v < 1) return bad(lineNo, "bad ElementNumberOfChannels '" + value + "'");
            h.channels = *v;
        } else if (key == "elementdatafile") {
            // MetaIO: the last field; for LOCAL the samples follow this line.
            h.dataFile = value;
            h.dataStart = scan.offset();
            return h;
        }
        // Everything else (Comment, AnatomicalOrientation, CenterOfRotation, ElementMin/Max,
        // CompressedDataSize, ...) does not change how samples are read.
    }
    return corrupt(path + ": MetaImage header has no ElementDataFile field");
}

Result<std::unique_ptr<VolumeSource>> openMetaImage(const std::string& path,
                                                    const OpenOptions& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    VS_ASSIGN_OR_RETURN(MetaHeader h, readMetaHeader(path, file));
    if (h.ndims == 0) return corrupt(path + ": MetaImage header has no NDims field");
    if (static_cast<int>(h.dimSize.size()) != h.ndims)
        return corrupt(path + ": DimSize has " + std::to_string(h.dimSize.size()) +
                       " values, NDims is " + std::to_string(h.ndims));
    if (h.elementType.empty()) return corrupt(path + ": MetaImage header has no ElementType");
    const std::optional<ScalarType> type = metaType(h.elementType);
    if (!type)
        return unsupported(path + ": MetaImage ElementType " + h.elementType +
                           " is not supported (MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, "
                           "MET_UINT, MET_INT, MET_ULONG, MET_LONG, MET_ULONG_LONG, "
                           "MET_LONG_LONG, MET_FLOAT, MET_DOUBLE)");
    if (h.channels != 1)
        return unsupported(path + ": ElementNumberOfChannels " + std::to_string(h.channels) +
                           " is not supported (one scalar per voxel)");
    const Dims3 dims{h.dimSize[0], h.dimSize[1], h.ndims == 3 ? h.dimSize[2] : 1};
    VS_RETURN_IF_ERROR(checkDims(path, dims, options));
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a MetaImage file holds one volume");

    VolumeInfo info;
    info.dims = dims;
    info.type = *type;
    info.format = "metaimage";
    const std::vector<double>& sp = !h.spacing.empty() ? h.spacing : h.elementSize;
    for (size_t i = 0; i < std::min<size_t>(3, sp.size()); ++i)
        if (std::isfinite(sp[i]) && std::fabs(sp[i]) > 0) info.spacing[i] = std::fabs(sp[i]);
    for (size_t i = 0; i < std::min<size_t>(3, h.offset.size()); ++i)
        if (std::isfinite(h.offset[i])) info.origin[i] = h.offset[i];
    // TransformMatrix lists the direction of axis i as its row i (ITK's MetaImageIO).
    const size_t n = static_cast<size_t>(h.ndims);
    if (h.transform.size() == n * n) {
        std::array<double, 9> dir{1, 0, 0, 0, 1, 0, 0, 0, 1};
        bool ok = true;
        for (size_t i = 0; i < n && ok; ++i) {
            double norm = 0;
            for (size_t k = 0; k < n; ++k) norm += h.transform[i * n + k] * h.transform[i * n + k];
            norm = std::sqrt(norm);
            if (!(norm > 0) || !std::isfinite(norm)) ok = false;
            for (size_t k = 0; k < n && ok; ++k) dir[k * 3 + i] = h.transform[i * n + k] / norm;
        }
        if (ok) info.direction = dir;
    }

    const std::string upper = upperCopy(h.dataFile);
    PayloadLayout layout;
    layout.endian = h.msb.value_or(false) ? Endian::kBig : Endian::kLittle;
    layout.gzip = h.compressed;
    layout.zlib = h.compressed;
    layout.rowsPerFile = dims.y * dims.z;
    if (h.dataFile.empty()) return corrupt(path + ": empty ElementDataFile");
    if (upper == "LOCAL") {
        layout.files.push_back(PayloadFile{path, h.dataStart, h.headerSize});
    } else if (upper.rfind("LIST", 0) == 0 || h.dataFile.find('%') != std::string::npos) {
        return unsupported(path + ": ElementDataFile " + h.dataFile +
                           " (one file per slice) is not supported; give one data file or LOCAL");
    } else {
        const std::filesystem::path p(h.dataFile);
        const std::filesystem::path dir = std::filesystem::path(path).parent_path();
        const std::string dataPath =
            (p.is_absolute() || dir.empty() ? p : dir / p).lexically_normal().string();
        std::error_code ec;
        if (!std::filesystem::is_regular_file(dataPath, ec))
            return notFound(path + ": ElementDataFile " + dataPath + " does not exist");
        layout.files.push_back(PayloadFile{dataPath, 0, h.headerSize});
        layout.headerPath = path;
    }
    if (h.compressed && h.headerSize < 0)
        return unsupported(path + ": HeaderSize -1 with CompressedData is not supported");
    return openPayload(path, std::move(info), 1, std::move(layout));
}

bool sniffMetaImage(const unsigned char* head, size_t n) {
    // MetaIO writers start with ObjectType or NDims; "Key = Value" follows.
    size_t i = 0;
    while (i < n && (head[i] == ' ' || head[i] == '\t' || head[i] == '\r' || head[i] == '\n')) ++i;
    for (const char* key : {"ObjectType", "NDims"}) {
        const size_t k = std::strlen(key);
        if (n - i < k || std::memcmp(head + i, key, k) != 0) continue;
        size_t j = i + k;
        while (j < n && (head[j] == ' ' || head[j] == '\t')) ++j;
        if (j < n && head[j] == '=') return true;
    }
    return false;
}

}  // namespace

const FormatReader& metaImageFormat() {
    static const FormatReader kFormat{"MetaImage", {".mha", ".mhd"}, sniffMetaImage, openMetaImage};
    return kFormat;
}

}  // namespace vs::io
