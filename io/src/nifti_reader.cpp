// NIfTI-1 reader: .nii, .nii.gz and .hdr/.img pairs, 3D and 4D, either byte order, sform / qform
// orientation and scl_slope scaling. Samples stream through PayloadSource.
#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>

#include "file_util.h"
#include "gzip_stream.h"
#include "payload_source.h"
#include "readers.h"

namespace vs::io {

namespace {

constexpr size_t kHeaderBytes = 348;

// Field access into the 348 header bytes, swapping when the file's byte order is not ours.
class HeaderBytes {
  public:
    HeaderBytes(const unsigned char* bytes, bool swap) : m_bytes(bytes), m_swap(swap) {}

    template <typename T>
    T get(size_t offset) const {
        T v;
        unsigned char tmp[sizeof(T)];
        std::memcpy(tmp, m_bytes + offset, sizeof(T));
        if (m_swap) std::reverse(tmp, tmp + sizeof(T));
        std::memcpy(&v, tmp, sizeof(T));
        return v;
    }
    int16_t i16(size_t offset) const { return get<int16_t>(offset); }
    float f32(size_t offset) const { return get<float>(offset); }

  private:
    const unsigned char* m_bytes;
    bool m_swap;
};

std::optional<ScalarType> niftiType(int16_t datatype) {
    switch (datatype) {
        case 2:
            return ScalarType::kUInt8;
        case 4:
            return ScalarType::kInt16;
        case 8:
            return ScalarType::kInt32;
        case 16:
            return ScalarType::kFloat32;
        case 64:
            return ScalarType::kFloat64;
        case 256:
            return ScalarType::kInt8;
        case 512:
            return ScalarType::kUInt16;
        case 768:
            return ScalarType::kUInt32;
        case 1024:
            return ScalarType::kInt64;
        case 1280:
            return ScalarType::kUInt64;
        default:
            return std::nullopt;
    }
}

std::string niftiTypeName(int16_t datatype) {
    switch (datatype) {
        case 1:
            return "binary (1)";
        case 32:
            return "complex64 (32)";
        case 128:
            return "rgb24 (128)";
        case 1536:
            return "float128 (1536)";
        case 1792:
            return "complex128 (1792)";
        case 2048:
            return "complex256 (2048)";
        case 2304:
            return "rgba32 (2304)";
        default:
            return std::to_string(datatype);
    }
}

bool isGzipFile(const RandomAccessFile& f) {
    unsigned char magic[2] = {0, 0};
    auto got = f.readSomeAt(0, magic, 2);
    return got.ok() && *got == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
}

bool endsWithNoCase(const std::string& s, const std::string& suffix) {
    if (s.size() < suffix.size()) return false;
    for (size_t i = 0; i < suffix.size(); ++i)
        if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i])
            return false;
    return true;
}

// foo.hdr -> foo.img, foo.hdr.gz -> foo.img.gz (and back), keeping the case of the extension.
std::string swapPairExtension(const std::string& path, bool toImage) {
    const std::string from = toImage ? "hdr" : "img";
    const std::string gz = endsWithNoCase(path, ".gz") ? path.substr(path.size() - 3) : "";
    const std::string stem = path.substr(0, path.size() - gz.size());
    if (!endsWithNoCase(stem, "." + from)) return "";
    const bool upper = std::isupper(static_cast<unsigned char>(stem.back()));
    std::string ext = toImage ? "img" : "hdr";
    if (upper)
        for (char& c : ext) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    return stem.substr(0, stem.size() - 3) + ext + gz;
}

// Fills spacing/direction/origin: sform if set, else qform, else pixdim alone (NIfTI methods
// 3, 2, 1). Directions are in NIfTI's RAS+ world space.
void setGeometry(const HeaderBytes& h, VolumeInfo& info) {
    float pixdim[8];
    for (int i = 0; i < 8; ++i) pixdim[i] = h.f32(76 + 4 * i);
    auto pixSpacing = [&](int i) {
        const double s = std::fabs(static_cast<double>(pixdim[i + 1]));
        return std::isfinite(s) && s > 0 ? s : 1.0;
    };
    for (int i = 0; i < 3; ++i) info.spacing[i] = pixSpacing(i);
    const int16_t qformCode = h.i16(252), sformCode = h.i16(254);

    if (sformCode > 0) {
        double m[3][4];
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 4; ++c) m[r][c] = h.f32(280 + 16 * r + 4 * c);
        bool ok = true;
        std::array<double, 3> spacing{};
        for (int c = 0; c < 3; ++c) {
            spacing[c] = std::sqrt(m[0][c] * m[0][c] + m[1][c] * m[1][c] + m[2][c] * m[2][c]);
            ok = ok && std::isfinite(spacing[c]) && spacing[c] > 0 && std::isfinite(m[c][3]);
        }
        if (ok) {
            info.spacing = spacing;
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) info.direction[r * 3 + c] = m[r][c] / spacing[c];
            for (int r = 0; r < 3; ++r) info.origin[r] = m[r][3];
            return;
        }
    }
    if (qformCode > 0) {
        double b = h.f32(256), c = h.f32(260), d = h.f32(264);
        const double qx = h.f32(268), qy = h.f32(272), qz = h.f32(276);
        if (std::isfinite(b) && std::isfinite(c) && std::isfinite(d) && std::isfinite(qx) &&
            std::isfinite(qy) && std::isfinite(qz)) {
            double a = 1.0 - (b * b + c * c + d * d);
            if (a < 1e-7) {
                // A 180-degree rotation: (b, c, d) is a unit axis, a = 0 (nifti1_io's rule).
                const double n = std::sqrt(b * b + c * c + d * d);
                if (n > 0) b /= n, c /= n, d /= n;
                a = 0.0;
            } else {
                a = std::sqrt(a);
            }
            const double r[3][3] = {
                {a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)},
                {2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)},
                {2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b}};
            const double qfac = pixdim[0] < 0 ? -1.0 : 1.0;
            for (int row = 0; row < 3; ++row)
                for (int col = 0; col < 3; ++col)
                    info.direction[row * 3 + col] = r[row][col] * (col == 2 ? qfac : 1.0);
            info.origin = {qx, qy, qz};
            return;
        }
    }
    info.direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    info.origin = {0, 0, 0};
}

}  // namespace

Result<std::unique_ptr<VolumeSource>> openNifti(const std::string& path,
                                                const OpenOptions& options) {
    // A path to the .img of a pair: read the header from the .hdr beside it.
    std::string headerPath = path;
    if (const std::string hdr = swapPairExtension(path, false); !hdr.empty()) headerPath = hdr;

    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(headerPath));
    const bool headerGzip = isGzipFile(file);
    unsigned char bytes[kHeaderBytes];
    if (headerGzip) {
        auto shared = std::make_shared<const RandomAccessFile>(std::move(file));
        GzipStream::Options o;
        o.format = DeflateFormat::kGzip;
        o.bufferBytes = 64 << 10;
        VS_ASSIGN_OR_RETURN(auto gz, GzipStream::open(shared, o));
        VS_ASSIGN_OR_RETURN(const size_t got, gz->readSome(bytes, kHeaderBytes));
        if (got != kHeaderBytes)
            return corrupt(headerPath + ": only " + std::to_string(got) +
                           " bytes, too short for a NIfTI-1 header (348)");
    } else {
        VS_ASSIGN_OR_RETURN(const size_t got, file.readSomeAt(0, bytes, kHeaderBytes));
        if (got != kHeaderBytes)
            return corrupt(headerPath + ": only " + std::to_string(got) +
                           " bytes, too short for a NIfTI-1 header (348)");
    }

    // The byte order of the whole file is the one that makes sizeof_hdr read as 348.
    int32_t sizeofHdr;
    std::memcpy(&sizeofHdr, bytes, 4);
    bool swap = false;
    if (sizeofHdr != 348) {
        const int32_t swapped =
            static_cast<int32_t>(__builtin_bswap32(static_cast<uint32_t>(sizeofHdr)));
        if (swapped == 348) {
            swap = true;
        } else if (sizeofHdr == 540 || swapped == 540) {
            return unsupported(headerPath + ": NIfTI-2 is not supported (only NIfTI-1)");
        } else {
            return corrupt(headerPath + ": not a NIfTI-1 file (sizeof_hdr is " +
                           std::to_string(sizeofHdr) + ", expected 348)");
        }
    }
    const HeaderBytes h(bytes, swap);
    const bool single = std::memcmp(bytes + 344, "n+1\0", 4) == 0;
    const bool pair = std::memcmp(bytes + 344, "ni1\0", 4) == 0;
    if (!single && !pair)
        return unsupported(headerPath +
                           ": no NIfTI-1 magic 'n+1' or 'ni1' (ANALYZE 7.5 is not "
                           "supported)");

    int16_t dim[8];
    for (int i = 0; i < 8; ++i) dim[i] = h.i16(40 + 2 * i);
    if (dim[0] < 1 || dim[0] > 7)
        return corrupt(headerPath + ": dim[0] is " + std::to_string(dim[0]) + ", expected 1 to 7");
    int64_t n[8] = {0, 1, 1, 1, 1, 1, 1, 1};
    for (int i = 1; i <= dim[0]; ++i) {
        if (dim[i] < 1)
            return corrupt(headerPath + ": dim[" + std::to_string(i) + "] is " +
                           std::to_string(dim[i]));
        n[i] = dim[i];
    }
    for (int i = 5; i <= 7; ++i)
        if (n[i] != 1)
            return unsupported(headerPath + ": dim[" + std::to_string(i) + "] is " +
                               std::to_string(n[i]) +
                               ": NIfTI data beyond 4D (vectors, tensors) is not supported");

    const int16_t datatype = h.i16(70);
    const std::optional<ScalarType> type = niftiType(datatype);
    if (!type)
        return unsupported(headerPath + ": NIfTI datatype " + niftiTypeName(datatype) +
                           " is not supported");

    const Dims3 dims{n[1], n[2], n[3]};
    VS_RETURN_IF_ERROR(checkDims(headerPath, dims, options));
    const int64_t steps = n[4];
    const int64_t es = static_cast<int64_t>(scalarSize(*type));
    if (steps > std::numeric_limits<int64_t>::max() / 2 / dims.count() / es)
        return resourceExhausted(headerPath + ": " + std::to_string(steps) + " time steps of " +
                                 toString(dims) + " overflow 64-bit offsets");
    if (options.timeStep < 0 || options.timeStep >= steps)
        return outOfRange(headerPath + ": time step " + std::to_string(options.timeStep) +
                          " requested, the file has " + std::to_string(steps));

    const float voxOffset = h.f32(108);
    if (!std::isfinite(voxOffset) || voxOffset < 0 || voxOffset != std::floor(voxOffset) ||
        voxOffset > 1e12f || (single && voxOffset < static_cast<float>(kHeaderBytes)))
        return corrupt(headerPath + ": bad vox_offset " + std::to_string(voxOffset));

    VolumeInfo info;
    info.dims = dims;
    info.type = *type;
    info.format = "nifti";
    setGeometry(h, info);
    // The standard: scl_slope 0 (or not finite) means the samples are not scaled.
    const float slope = h.f32(112), inter = h.f32(116);
    if (std::isfinite(slope) && slope != 0.0f) {
        info.scale = slope;
        info.offset = std::isfinite(inter) ? inter : 0.0;
    }

    std::string dataPath = headerPath;
    if (pair) {
        dataPath = swapPairExtension(headerPath, true);
        if (dataPath.empty())
            return invalidArgument(headerPath + ": a NIfTI pair header ('ni1') must be named .hdr");
    }
    PayloadLayout layout;
    layout.endian =
        swap ? (kHostEndian == Endian::kLittle ? Endian::kBig : Endian::kLittle) : kHostEndian;
    if (dataPath != headerPath) layout.headerPath = headerPath;
    const uint64_t offset = static_cast<uint64_t>(voxOffset);
    bool dataGzip = headerGzip;
    if (dataPath != headerPath) {
        VS_ASSIGN_OR_RETURN(RandomAccessFile img, RandomAccessFile::open(dataPath));
        dataGzip = isGzipFile(img);
    }
    layout.gzip = dataGzip;
    if (dataGzip)
        layout.files.push_back(PayloadFile{dataPath, 0, static_cast<int64_t>(offset)});
    else
        layout.files.push_back(PayloadFile{dataPath, offset, 0});
    layout.rowsPerFile = dims.y * dims.z * steps;
    layout.firstRow = options.timeStep * dims.y * dims.z;
    return openPayload(headerPath, std::move(info), steps, std::move(layout));
}

const FormatReader& niftiFormat() {
    static const FormatReader kFormat{
        "NIfTI-1",
        {".nii", ".nii.gz"},
        [](const unsigned char* head, size_t n) {
            if (n >= 348 && (std::memcmp(head + 344, "n+1\0", 4) == 0 ||
                             std::memcmp(head + 344, "ni1\0", 4) == 0))
                return true;
            // gzip without .gz: NIfTI is the only gzip container here.
            return n >= 2 && head[0] == 0x1f && head[1] == 0x8b;
        },
        openNifti};
    return kFormat;
}

}  // namespace vs::io
