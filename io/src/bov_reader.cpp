// BOV ("brick of values", VisIt) reader: a small text header (.bov) naming one raw data file beside
// it, with its size, sample format, byte order, offset and brick placement.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "payload_source.h"
#include "readers.h"
#include "text_scan.h"

namespace vs::io {

namespace {

constexpr int kMaxHeaderLines = 1024;

std::optional<ScalarType> bovType(const std::string& t) {
    static const std::pair<const char*, ScalarType> kTypes[] = {
        {"BYTE", ScalarType::kUInt8},     {"CHAR", ScalarType::kUInt8},
        {"SHORT", ScalarType::kInt16},    {"INT", ScalarType::kInt32},
        {"INTEGER", ScalarType::kInt32},  {"FLOAT", ScalarType::kFloat32},
        {"DOUBLE", ScalarType::kFloat64}, {"LONG", ScalarType::kInt64}};
    for (const auto& [name, type] : kTypes)
        if (t == name) return type;
    return std::nullopt;
}

Result<std::unique_ptr<VolumeSource>> openBov(const std::string& path, const OpenOptions& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    {
        unsigned char head[kSniffBytes];
        const size_t n = static_cast<size_t>(std::min<uint64_t>(sizeof head, file.size()));
        VS_RETURN_IF_ERROR(file.readAt(0, head, n));
        if (!looksLikeText(head, n))
            return corrupt(path +
                           ": not a BOV header (binary data; a headerless raw file opens with "
                           "--dims and --type)");
    }
    std::string dataFile, format, endian = "LITTLE", centering = "ZONAL", variable;
    std::optional<std::vector<int64_t>> size, bricklets;
    std::optional<std::vector<double>> origin, brickSize;
    int64_t byteOffset = 0, components = 1;
    TextScanner scan(file);
    std::string line;
    for (int lineNo = 1;; ++lineNo) {
        VS_ASSIGN_OR_RETURN(const bool got, scan.line(line));
        if (!got) break;
        if (lineNo > kMaxHeaderLines)
            return corrupt(path + ": BOV header longer than " + std::to_string(kMaxHeaderLines) +
                           " lines");
        auto bad = [&](const std::string& what) {
            return corrupt(path + ": line " + std::to_string(lineNo) + ": " + what);
        };
        const size_t hash = line.find('#');
        const std::string t = trimCopy(hash == std::string::npos ? line : line.substr(0, hash));
        if (t.empty()) continue;
        const size_t colon = t.find(':');
        if (colon == std::string::npos || colon == 0)
            return bad("cannot parse '" + t.substr(0, 80) + "' (expected 'KEY: value')");
        const std::string key = upperCopy(trimCopy(t.substr(0, colon)));
        const std::string value = trimCopy(t.substr(colon + 1));
        auto ints = [&](std::optional<std::vector<int64_t>>& out) -> Status {
            std::vector<int64_t> v;
            for (const std::string& w : splitWords(value)) {
                auto i = parseInt64(w);
                if (!i) return bad("bad integer '" + w.substr(0, 40) + "' in " + key);
                v.push_back(*i);
            }
            if (v.size() != 3) return bad(key + " needs 3 values");
            out = v;
            return Status::Ok();
        };
        auto reals = [&](std::optional<std::vector<double>>& out) -> Status {
            auto v = parseNumbers(value);
            if (!v || v->size() != 3) return bad(key + " needs 3 numbers");
            out = *v;
            return Status::Ok();
        };
        if (key == "DATA_FILE") {
            dataFile = value;
        } else if (key == "DATA_SIZE") {
            VS_RETURN_IF_ERROR(ints(size));
        } else if (key == "DATA_FORMAT") {
            format = upperCopy(value);
        } else if (key == "DATA_ENDIAN") {
            endian = upperCopy(value);
            if (endian != "LITTLE" && endian != "BIG")
                return bad("bad DATA_ENDIAN '" + value.substr(0, 40) + "' (LITTLE or BIG)");
        } else if (key == "CENTERING") {
            centering = upperCopy(value);
            if (centering != "ZONAL" && centering != "NODAL")
                return bad("bad CENTERING '" + value.substr(0, 40) + "' (zonal or nodal)");
        } else if (key == "BRICK_ORIGIN") {
            VS_RETURN_IF_ERROR(reals(origin));
        } else if (key == "BRICK_SIZE") {
            VS_RETURN_IF_ERROR(reals(brickSize));
        } else if (key == "BYTE_OFFSET") {
            auto v = parseInt64(value);
            if (!v || *v < 0) return bad("bad BYTE_OFFSET '" + value.substr(0, 40) + "'");
            byteOffset = *v;
        } else if (key == "DATA_COMPONENTS") {
            const std::string v = upperCopy(value);
            auto c = parseInt64(value);
            if (v == "COMPLEX")
                components = 2;
            else if (!c || *c < 1)
                return bad("bad DATA_COMPONENTS '" + value.substr(0, 40) + "'");
            else
                components = *c;
        } else if (key == "DATA_BRICKLETS") {
            VS_RETURN_IF_ERROR(ints(bricklets));
        } else if (key == "VARIABLE") {
            variable = value;
        }
        // TIME, DIVIDE_BRICK and anything else do not change how samples are read.
    }
    if (dataFile.empty()) return corrupt(path + ": BOV header has no DATA_FILE");
    if (!size) return corrupt(path + ": BOV header has no DATA_SIZE");
    if (format.empty()) return corrupt(path + ": BOV header has no DATA_FORMAT");
    const std::optional<ScalarType> type = bovType(format);
    if (!type)
        return unsupported(path + ": BOV DATA_FORMAT " + format.substr(0, 40) +
                           " is not supported (BYTE, SHORT, INT, FLOAT, DOUBLE)");
    if (components != 1)
        return unsupported(path + ": BOV DATA_COMPONENTS " + std::to_string(components) +
                           " is not supported (one scalar per voxel)");
    const Dims3 dims{(*size)[0], (*size)[1], (*size)[2]};
    VS_RETURN_IF_ERROR(checkDims(path, dims, options));
    if (bricklets &&
        ((*bricklets)[0] != dims.x || (*bricklets)[1] != dims.y || (*bricklets)[2] != dims.z))
        return unsupported(path + ": BOV DATA_BRICKLETS smaller than DATA_SIZE are not supported");
    if (dataFile.find('%') != std::string::npos)
        return unsupported(path + ": BOV DATA_FILE pattern " + dataFile +
                           " (a time series) is not supported; open one data file per header");
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a BOV file holds one volume");

    VolumeInfo info;
    info.dims = dims;
    info.type = *type;
    info.format = "bov";
    info.arrayName = variable;
    // Zonal: DATA_SIZE cells fill BRICK_SIZE and samples sit at cell centres; nodal: the samples
    // are the corners, so the brick spans DATA_SIZE - 1 steps.
    const bool nodal = centering == "NODAL";
    for (int i = 0; i < 3; ++i) {
        const int64_t steps = nodal ? dims[i] - 1 : dims[i];
        if (brickSize && steps > 0) {
            const double s = std::fabs((*brickSize)[i]) / static_cast<double>(steps);
            if (std::isfinite(s) && s > 0) info.spacing[i] = s;
        }
        const double o = origin ? (*origin)[i] : 0.0;
        info.origin[i] = nodal ? o : o + 0.5 * info.spacing[i];
        if (!std::isfinite(info.origin[i])) info.origin[i] = 0;
    }
    const std::filesystem::path p(dataFile);
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    const std::string dataPath =
        (p.is_absolute() || dir.empty() ? p : dir / p).lexically_normal().string();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(dataPath, ec))
        return notFound(path + ": DATA_FILE " + dataPath + " does not exist");
    PayloadLayout layout;
    layout.endian = endian == "BIG" ? Endian::kBig : Endian::kLittle;
    layout.rowsPerFile = dims.y * dims.z;
    layout.headerPath = path;
    layout.files.push_back(PayloadFile{dataPath, 0, byteOffset});
    return openPayload(path, std::move(info), 1, std::move(layout));
}

bool sniffBov(const unsigned char* head, size_t n) {
    if (!looksLikeText(head, n)) return false;
    const std::string_view text(reinterpret_cast<const char*>(head), n);
    return text.find("DATA_FILE") != std::string_view::npos &&
           text.find("DATA_SIZE") != std::string_view::npos;
}

}  // namespace

const FormatReader& bovFormat() {
    static const FormatReader kFormat{"BOV", {".bov"}, sniffBov, openBov};
    return kFormat;
}

}  // namespace vs::io
