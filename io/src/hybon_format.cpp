// The .hybon byte layout: header encoding, geometry, histogram codes and the pread-based reader.
#include "volstream/io/hybon_format.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "volstream/io/atomic_file.h"

namespace vs::io {
namespace {

template <typename T>
void put(std::vector<uint8_t>& b, size_t at, T v) {
    std::memcpy(b.data() + at, &v, sizeof(T));
}
template <typename T>
T get(const uint8_t* b, size_t at) {
    T v;
    std::memcpy(&v, b + at, sizeof(T));
    return v;
}

// Header field offsets (docs/FORMATS.md).
enum : size_t {
    kOffMagic = 0,
    kOffVersion = 8,
    kOffHeaderBytes = 12,
    kOffDims = 16,  // 3 x u64
    kOffLevels = 40,
    kOffBrick = 44,
    kOffFilter = 48,
    kOffCodec = 49,
    kOffLosslessCodec = 50,  // version 2
    kOffFlags = 52,
    kOffMin = 56,
    kOffMax = 64,
    kOffBackground = 72,
    kOffEpsilon = 80,
    kOffCodeSigmas = 88,
    kOffRecordBytes = 92,
    kOffRecordCount = 96,
    kOffIndexOffset = 104,
    kOffIndexChecksum = 112,
    kOffNonFinite = 120,
    kOffBackgroundCount = 128,
    kOffSpacing = 136,       // 3 x f64
    kOffOrigin = 160,        // 3 x f64
    kOffTolerance = 184,     // f64, version 2
    kOffLevel0Type = 192,    // u8 ScalarType, version 3
    kOffSigmaForm = 193,     // u8 HybonSigmaForm, version 3
    kOffLevel0Scale = 200,   // f64, version 3
    kOffLevel0Offset = 208,  // f64, version 3
    kOffParts = 216,         // u32, version 5: part files (0: a single file)
    kOffPartTableBytes = 220,
    kOffPartTableChecksum = 224,
    kOffBuildId = 232,
    kOffChecksum = kHybonHeaderBytes - 8,
};

int64_t ceilDiv(int64_t a, int64_t b) { return (a + b - 1) / b; }

}  // namespace

const char* hybonFilterName(HybonFilter f) {
    switch (f) {
        case HybonFilter::kBox:
            return "box";
        case HybonFilter::kTent:
            return "tent";
        case HybonFilter::kCubic:
            return "cubic";
    }
    return "unknown";
}

Result<HybonFilter> parseHybonFilter(const std::string& name) {
    if (name == "box") return HybonFilter::kBox;
    if (name == "tent") return HybonFilter::kTent;
    if (name == "cubic") return HybonFilter::kCubic;
    return invalidArgument("unknown filter '" + name + "' (expected box, tent or cubic)");
}

Dims3 hybonHalf(const Dims3& d) { return {(d.x + 1) / 2, (d.y + 1) / 2, (d.z + 1) / 2}; }

uint32_t hybonLevelCount(const Dims3& dims) {
    uint32_t levels = 1;
    for (Dims3 d = dims; d.x > 1 || d.y > 1 || d.z > 1; d = hybonHalf(d)) ++levels;
    return levels;
}

Dims3 hybonLevelDims(const Dims3& dims, uint32_t level) {
    Dims3 d = dims;
    for (uint32_t i = 0; i < level; ++i) d = hybonHalf(d);
    return d;
}

Dims3 hybonBrickGrid(const Dims3& dims, uint32_t level, uint32_t brickSize) {
    const Dims3 d = hybonLevelDims(dims, level);
    const int64_t B = brickSize;
    return {ceilDiv(d.x, B), ceilDiv(d.y, B), ceilDiv(d.z, B)};
}

uint32_t hybonRootLevel(const Dims3& dims, uint32_t brickSize) {
    uint32_t level = 0;
    while (hybonBrickGrid(dims, level, brickSize).count() > 1) ++level;
    return level;
}

Box3 hybonBrickBox(const Dims3& d, int64_t bx, int64_t by, int64_t bz, uint32_t brickSize) {
    const int64_t B = brickSize;
    Box3 b;
    b.lo = {bx * B, by * B, bz * B};
    b.hi = {std::min(d.x, (bx + 1) * B + 1), std::min(d.y, (by + 1) * B + 1),
            std::min(d.z, (bz + 1) * B + 1)};
    return b;
}

uint64_t hybonNodeIndex(uint32_t level, uint32_t rootLevel, int64_t bx, int64_t by, int64_t bz) {
    if (level >= rootLevel) return 1;
    const uint32_t depth = rootLevel - level;
    uint64_t index = 1;
    for (int bit = static_cast<int>(depth) - 1; bit >= 0; --bit) {
        const uint64_t c = ((static_cast<uint64_t>(bx) >> bit) & 1) |
                           (((static_cast<uint64_t>(by) >> bit) & 1) << 1) |
                           (((static_cast<uint64_t>(bz) >> bit) & 1) << 2);
        index = index * 8 + c;
    }
    return index;
}

bool hybonNodeCoords(uint64_t index, uint32_t level, uint32_t rootLevel, int64_t* bx, int64_t* by,
                     int64_t* bz) {
    *bx = *by = *bz = 0;
    const uint32_t depth = level >= rootLevel ? 0 : rootLevel - level;
    if (depth > 20) return false;  // 1 + 3 * depth bits must fit 64
    if ((index >> (3 * depth)) != 1) return false;
    for (uint32_t bit = 0; bit < depth; ++bit) {
        const uint64_t c = (index >> (3 * bit)) & 7;
        *bx |= static_cast<int64_t>(c & 1) << bit;
        *by |= static_cast<int64_t>((c >> 1) & 1) << bit;
        *bz |= static_cast<int64_t>((c >> 2) & 1) << bit;
    }
    return true;
}

uint32_t hybonHistogramCode(double lo, double hi, double rangeMin, double rangeMax) {
    if (!(lo <= hi)) return 0;
    const double width = rangeMax - rangeMin;
    auto bin = [&](double v) {
        if (!(width > 0)) return 0;
        const double t = std::floor((v - rangeMin) / width * 32.0);
        return static_cast<int>(std::clamp(t, 0.0, 31.0));
    };
    const int a = bin(lo), b = bin(hi);
    uint32_t code = 0;
    for (int k = a; k <= b; ++k) code |= 1u << k;
    return code;
}

std::vector<uint8_t> encodeHybonHeader(const HybonHeader& h) {
    std::vector<uint8_t> b(kHybonHeaderBytes, 0);
    put<uint64_t>(b, kOffMagic, kHybonMagic);
    put<uint32_t>(b, kOffVersion, h.version);
    put<uint32_t>(b, kOffHeaderBytes, kHybonHeaderBytes);
    put<int64_t>(b, kOffDims, h.dims.x);
    put<int64_t>(b, kOffDims + 8, h.dims.y);
    put<int64_t>(b, kOffDims + 16, h.dims.z);
    put<uint32_t>(b, kOffLevels, h.levels);
    put<uint32_t>(b, kOffBrick, h.brickSize);
    put<uint8_t>(b, kOffFilter, static_cast<uint8_t>(h.filter));
    put<uint8_t>(b, kOffCodec, static_cast<uint8_t>(h.codec));
    put<uint8_t>(b, kOffLosslessCodec, static_cast<uint8_t>(h.losslessCodec));
    put<double>(b, kOffTolerance, h.tolerance);
    put<uint8_t>(b, kOffLevel0Type, static_cast<uint8_t>(h.level0Type));
    put<uint8_t>(b, kOffSigmaForm, static_cast<uint8_t>(h.sigmaForm));
    put<double>(b, kOffLevel0Scale, h.level0Scale);
    put<double>(b, kOffLevel0Offset, h.level0Offset);
    put<uint32_t>(b, kOffParts, h.parts);
    put<uint32_t>(b, kOffPartTableBytes, h.partTableBytes);
    put<uint64_t>(b, kOffPartTableChecksum, h.partTableChecksum);
    put<uint64_t>(b, kOffBuildId, h.buildId);
    put<uint32_t>(b, kOffFlags, h.flags);
    put<double>(b, kOffMin, h.valueMin);
    put<double>(b, kOffMax, h.valueMax);
    put<double>(b, kOffBackground, h.background);
    put<double>(b, kOffEpsilon, h.epsilon);
    put<float>(b, kOffCodeSigmas, h.codeSigmas);
    put<uint32_t>(b, kOffRecordBytes, kHybonRecordBytes);
    put<uint64_t>(b, kOffRecordCount, h.recordCount);
    put<uint64_t>(b, kOffIndexOffset, h.indexOffset);
    put<uint64_t>(b, kOffIndexChecksum, h.indexChecksum);
    put<uint64_t>(b, kOffNonFinite, h.nonFiniteSamples);
    put<uint64_t>(b, kOffBackgroundCount, h.backgroundSamples);
    for (int i = 0; i < 3; ++i) {
        put<double>(b, kOffSpacing + 8 * i, h.spacing[i]);
        put<double>(b, kOffOrigin + 8 * i, h.origin[i]);
    }
    put<uint64_t>(b, kOffChecksum, checksum64(b.data(), kOffChecksum));
    return b;
}

Result<HybonHeader> decodeHybonHeader(const uint8_t* b, size_t n, const std::string& what) {
    if (n < kHybonHeaderBytes)
        return corrupt(what + ": truncated HYBON header (" + std::to_string(n) + " bytes)");
    if (get<uint64_t>(b, kOffMagic) != kHybonMagic)
        return corrupt(what + ": not a HYBON store (bad magic)");
    HybonHeader h;
    h.version = get<uint32_t>(b, kOffVersion);
    if (h.version < kHybonOldestReadVersion || h.version > kHybonVersion)
        return unsupported(
            what + ": HYBON store version " + std::to_string(h.version) +
            ", this build reads versions " + std::to_string(kHybonOldestReadVersion) + " to " +
            std::to_string(kHybonVersion) + " (rebuild it with volstream hybon build)");
    if (get<uint64_t>(b, kOffChecksum) != checksum64(b, kOffChecksum))
        return corrupt(what + ": HYBON header checksum mismatch");
    if (get<uint32_t>(b, kOffHeaderBytes) != kHybonHeaderBytes ||
        get<uint32_t>(b, kOffRecordBytes) != kHybonRecordBytes)
        return corrupt(what + ": unexpected HYBON header or record size");
    h.dims = {get<int64_t>(b, kOffDims), get<int64_t>(b, kOffDims + 8),
              get<int64_t>(b, kOffDims + 16)};
    h.levels = get<uint32_t>(b, kOffLevels);
    h.brickSize = get<uint32_t>(b, kOffBrick);
    const uint8_t filter = get<uint8_t>(b, kOffFilter), codec = get<uint8_t>(b, kOffCodec);
    const uint8_t lossless = h.version >= 2 ? get<uint8_t>(b, kOffLosslessCodec) : 0;
    h.tolerance = h.version >= 2 ? get<double>(b, kOffTolerance) : 0.0;
    const uint8_t level0Type = h.version >= 3 ? get<uint8_t>(b, kOffLevel0Type)
                                              : static_cast<uint8_t>(ScalarType::kFloat32);
    const uint8_t sigmaForm = h.version >= 3 ? get<uint8_t>(b, kOffSigmaForm) : 0;
    if (h.version >= 3) {
        h.level0Scale = get<double>(b, kOffLevel0Scale);
        h.level0Offset = get<double>(b, kOffLevel0Offset);
    }
    if (h.version >= 5) {
        h.parts = get<uint32_t>(b, kOffParts);
        h.partTableBytes = get<uint32_t>(b, kOffPartTableBytes);
        h.partTableChecksum = get<uint64_t>(b, kOffPartTableChecksum);
        h.buildId = get<uint64_t>(b, kOffBuildId);
    }
    if ((h.parts == 0) != (h.partTableBytes == 0) || h.parts > (1u << 20))
        return corrupt(what + ": bad part count " + std::to_string(h.parts) + " with a " +
                       std::to_string(h.partTableBytes) + "-byte part table");
    h.flags = get<uint32_t>(b, kOffFlags);
    h.valueMin = get<double>(b, kOffMin);
    h.valueMax = get<double>(b, kOffMax);
    h.background = get<double>(b, kOffBackground);
    h.epsilon = get<double>(b, kOffEpsilon);
    h.codeSigmas = get<float>(b, kOffCodeSigmas);
    h.recordCount = get<uint64_t>(b, kOffRecordCount);
    h.indexOffset = get<uint64_t>(b, kOffIndexOffset);
    h.indexChecksum = get<uint64_t>(b, kOffIndexChecksum);
    h.nonFiniteSamples = get<uint64_t>(b, kOffNonFinite);
    h.backgroundSamples = get<uint64_t>(b, kOffBackgroundCount);
    for (int i = 0; i < 3; ++i) {
        h.spacing[i] = get<double>(b, kOffSpacing + 8 * i);
        h.origin[i] = get<double>(b, kOffOrigin + 8 * i);
    }
    const int64_t kMaxAxis = int64_t(1) << 40;
    if (h.dims.x < 1 || h.dims.y < 1 || h.dims.z < 1 || h.dims.x > kMaxAxis ||
        h.dims.y > kMaxAxis || h.dims.z > kMaxAxis)
        return corrupt(what + ": bad dims " + toString(h.dims));
    if (h.brickSize < 8 || h.brickSize > 128 || (h.brickSize & (h.brickSize - 1)) != 0)
        return corrupt(what + ": bad brick size " + std::to_string(h.brickSize));
    if (h.levels != hybonLevelCount(h.dims))
        return corrupt(what + ": level count " + std::to_string(h.levels) +
                       " does not match dims " + toString(h.dims));
    if (filter > 2) return corrupt(what + ": unknown filter " + std::to_string(filter));
    if (codec > (h.version >= 2 ? kMaxCodec : 2))
        return corrupt(what + ": unknown codec " + std::to_string(codec));
    if (lossless > kMaxCodec || codecIsLossy(static_cast<Codec>(lossless)))
        return corrupt(what + ": bad lossless codec " + std::to_string(lossless));
    if (level0Type > static_cast<uint8_t>(ScalarType::kFloat64) ||
        !hybonStoresLevel0As(static_cast<ScalarType>(level0Type)) ||
        (h.version < 4 && hybonKeepsLevel0Native(static_cast<ScalarType>(level0Type))))
        return corrupt(what + ": bad level-0 sample type " + std::to_string(level0Type) +
                       " for a version-" + std::to_string(h.version) + " store");
    if (!std::isfinite(h.level0Scale) || h.level0Scale == 0.0 || !std::isfinite(h.level0Offset))
        return corrupt(what + ": bad level-0 scale " + std::to_string(h.level0Scale) +
                       " or offset " + std::to_string(h.level0Offset));
    if (sigmaForm > static_cast<uint8_t>(HybonSigmaForm::kU16PerPlane))
        return corrupt(what + ": unknown sigma form " + std::to_string(sigmaForm));
    h.level0Type = static_cast<ScalarType>(level0Type);
    h.sigmaForm = static_cast<HybonSigmaForm>(sigmaForm);
    h.filter = static_cast<HybonFilter>(filter);
    h.codec = static_cast<Codec>(codec);
    h.losslessCodec = static_cast<Codec>(lossless);
    if (codecIsLossy(h.codec) ? !(h.tolerance > 0) || !std::isfinite(h.tolerance)
                              : h.tolerance != 0.0)
        return corrupt(what + ": tolerance " + std::to_string(h.tolerance) +
                       " does not fit codec " + codecName(h.codec));
    return h;
}

uint64_t hybonPayloadBytes(const Box3& box, uint32_t level, bool normals) {
    const uint64_t n = static_cast<uint64_t>(box.count());
    return n * (level == 0 ? 4u : 8u) + (normals ? n * 2u : 0u);
}

namespace {

// The sections of a zfp payload: μ, σ above level 0, normals when the store has them.
void appendU32(std::vector<uint8_t>& out, uint32_t v) {
    const size_t at = out.size();
    out.resize(at + 4);
    std::memcpy(out.data() + at, &v, 4);
}

}  // namespace

Result<bool> encodeHybonZfpPayload(const uint8_t* raw, const Dims3& shape, uint32_t level,
                                   bool normals, double tolerance, std::vector<uint8_t>& out) {
    const size_t plane = static_cast<size_t>(shape.x * shape.y);
    const size_t n = static_cast<size_t>(shape.count());
    const int fields = level > 0 ? 2 : 1;
    // De-interleave the planes into whole fields (zfp codes 4^3 blocks across planes).
    std::vector<float> f(n * static_cast<size_t>(fields));
    std::vector<uint16_t> nrm(normals ? n : 0);
    const uint8_t* src = raw;
    for (int64_t z = 0; z < shape.z; ++z) {
        for (int k = 0; k < fields; ++k) {
            std::memcpy(f.data() + size_t(k) * n + size_t(z) * plane, src, plane * 4);
            src += plane * 4;
        }
        if (normals) {
            std::memcpy(nrm.data() + size_t(z) * plane, src, plane * 2);
            src += plane * 2;
        }
    }
    for (float v : f)
        if (!std::isfinite(v)) return false;
    const size_t base = out.size();
    std::vector<uint8_t> section;
    for (int k = 0; k < fields; ++k) {
        section.clear();
        VS_RETURN_IF_ERROR(encodeZfpField(f.data() + size_t(k) * n, shape, tolerance, section));
        appendU32(out, static_cast<uint32_t>(section.size()));
        out.insert(out.end(), section.begin(), section.end());
    }
    if (normals) {
        section.clear();
        VS_RETURN_IF_ERROR(encodePayload(Codec::kZstd, nrm.data(), n * 2, section, 2));
        appendU32(out, static_cast<uint32_t>(section.size()));
        out.insert(out.end(), section.begin(), section.end());
    }
    // The bound is checked on what a reader will get: the same decoder, voxel by voxel.
    const size_t rawBytes = static_cast<size_t>(
        hybonPayloadBytes(Box3{{0, 0, 0}, {shape.x, shape.y, shape.z}}, level, normals));
    std::vector<uint8_t> back(rawBytes);
    VS_RETURN_IF_ERROR(decodeHybonZfpPayload(out.data() + base, out.size() - base, shape, level,
                                             normals, tolerance, back.data(), back.size()));
    bool ok = true;
    const uint8_t* pa = raw;
    const uint8_t* pb = back.data();
    for (int64_t z = 0; z < shape.z; ++z) {
        for (int k = 0; k < fields; ++k, pa += plane * 4, pb += plane * 4)
            for (size_t i = 0; i < plane; ++i) {
                float va, vb;
                std::memcpy(&va, pa + 4 * i, 4);
                std::memcpy(&vb, pb + 4 * i, 4);
                if (!(std::fabs(double(vb) - double(va)) <= tolerance)) ok = false;
            }
        if (normals) {
            pa += plane * 2;
            pb += plane * 2;
        }
    }
    if (!ok) out.resize(base);
    return ok;
}

Status decodeHybonZfpPayload(const uint8_t* src, size_t n, const Dims3& shape, uint32_t level,
                             bool normals, double tolerance, uint8_t* out, size_t outBytes) {
    const size_t plane = static_cast<size_t>(shape.x * shape.y);
    const size_t count = static_cast<size_t>(shape.count());
    const int fields = level > 0 ? 2 : 1;
    if (outBytes != count * (size_t(fields) * 4 + (normals ? 2 : 0)))
        return corrupt("zfp payload: the brick's size disagrees with its shape");
    std::vector<float> f(count * static_cast<size_t>(fields));
    std::vector<uint16_t> nrm(normals ? count : 0);
    size_t at = 0;
    auto section = [&](const uint8_t** p, size_t* len) -> Status {
        uint32_t bytes = 0;
        if (n - at < 4) return corrupt("zfp payload: truncated");
        std::memcpy(&bytes, src + at, 4);
        at += 4;
        if (bytes > n - at) return corrupt("zfp payload: truncated section");
        *p = src + at;
        *len = bytes;
        at += bytes;
        return Status::Ok();
    };
    for (int k = 0; k < fields; ++k) {
        const uint8_t* p = nullptr;
        size_t len = 0;
        VS_RETURN_IF_ERROR(section(&p, &len));
        VS_RETURN_IF_ERROR(decodeZfpField(p, len, shape, tolerance, f.data() + size_t(k) * count));
    }
    if (normals) {
        const uint8_t* p = nullptr;
        size_t len = 0;
        VS_RETURN_IF_ERROR(section(&p, &len));
        VS_RETURN_IF_ERROR(decodePayload(Codec::kZstd, p, len, nrm.data(), count * 2));
    }
    if (at != n) return corrupt("zfp payload: trailing bytes");
    // σ is never negative; clamping moves a decoded σ towards the exact one.
    if (fields == 2)
        for (size_t i = count; i < 2 * count; ++i) f[i] = std::max(f[i], 0.0f);
    uint8_t* dst = out;
    for (int64_t z = 0; z < shape.z; ++z) {
        for (int k = 0; k < fields; ++k) {
            std::memcpy(dst, f.data() + size_t(k) * count + size_t(z) * plane, plane * 4);
            dst += plane * 4;
        }
        if (normals) {
            std::memcpy(dst, nrm.data() + size_t(z) * plane, plane * 2);
            dst += plane * 2;
        }
    }
    return Status::Ok();
}

uint16_t hybonEncodeNormal(double nx, double ny, double nz) {
    const double len = std::sqrt(nx * nx + ny * ny + nz * nz);
    if (!(len > 0) || !std::isfinite(len)) return kHybonNoNormal;
    const double theta = std::acos(std::clamp(nz / len, -1.0, 1.0));
    const double phi = std::atan2(ny, nx);
    const auto tq = static_cast<uint32_t>(std::lrint(theta / M_PI * 254.0));
    const auto pq = static_cast<uint32_t>(std::lrint((phi + M_PI) / (2.0 * M_PI) * 256.0)) & 255u;
    return static_cast<uint16_t>((std::min(tq, 254u) << 8) | pq);
}

bool hybonDecodeNormal(uint16_t code, double* nx, double* ny, double* nz) {
    if (code == kHybonNoNormal) return false;
    const double theta = double(code >> 8) / 254.0 * M_PI;
    const double phi = double(code & 255u) / 256.0 * 2.0 * M_PI - M_PI;
    *nx = std::sin(theta) * std::cos(phi);
    *ny = std::sin(theta) * std::sin(phi);
    *nz = std::cos(theta);
    return true;
}

std::string hybonBrickName(const HybonRecord& r, uint32_t rootLevel) {
    int64_t bx = 0, by = 0, bz = 0;
    hybonNodeCoords(r.nodeIndex, r.level, rootLevel, &bx, &by, &bz);
    return "level " + std::to_string(r.level) + " brick (" + std::to_string(bx) + "," +
           std::to_string(by) + "," + std::to_string(bz) + ") node " + std::to_string(r.nodeIndex);
}

Result<std::unique_ptr<HybonFile>> HybonFile::open(const std::string& path) {
    std::unique_ptr<HybonFile> f(new HybonFile());
    f->m_path = path;
    f->m_fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (f->m_fd < 0) {
        const int err = errno;
        const std::string why = std::strerror(err);
        return err == ENOENT ? notFound(path + ": " + why) : ioError(path + ": " + why);
    }
    struct stat st {};
    if (::fstat(f->m_fd, &st) != 0) return ioError(path + ": fstat failed");
    f->m_fileBytes = static_cast<uint64_t>(st.st_size);
    uint8_t hb[kHybonHeaderBytes];
    const ssize_t got = ::pread(f->m_fd, hb, sizeof hb, 0);
    if (got < 0) return ioError(path + ": cannot read header: " + std::strerror(errno));
    VS_ASSIGN_OR_RETURN(f->m_header, decodeHybonHeader(hb, static_cast<size_t>(got), path));
    const HybonHeader& h = f->m_header;
    Result<HybonPacking> packing = HybonPacking::fromHeader(h);
    if (!packing.ok()) return corrupt(path + ": " + packing.status().message());
    f->m_packing = std::move(packing).value();
    f->m_rootLevel = hybonRootLevel(h.dims, h.brickSize);
    if (h.recordCount > (f->m_fileBytes / kHybonRecordBytes) || h.indexOffset > f->m_fileBytes ||
        h.recordCount * kHybonRecordBytes > f->m_fileBytes - h.indexOffset)
        return corrupt(path + ": truncated store: the brick index (" +
                       std::to_string(h.recordCount) + " records at offset " +
                       std::to_string(h.indexOffset) + ") lies past the end of the " +
                       std::to_string(f->m_fileBytes) + "-byte file");
    f->m_records.resize(h.recordCount);
    const size_t bytes = h.recordCount * kHybonRecordBytes;
    size_t done = 0;
    auto* dst = reinterpret_cast<uint8_t*>(f->m_records.data());
    while (done < bytes) {
        const ssize_t r =
            ::pread(f->m_fd, dst + done, bytes - done, static_cast<off_t>(h.indexOffset + done));
        if (r <= 0) return ioError(path + ": cannot read the brick index");
        done += static_cast<size_t>(r);
    }
    if (checksum64(dst, bytes) != h.indexChecksum)
        return corrupt(path + ": brick index checksum mismatch");
    const uint64_t indexBytes = f->m_fileBytes;
    if (h.parts > 0) {
        VS_RETURN_IF_ERROR(f->openParts());
        for (const HybonPart& p : f->m_parts) f->m_fileBytes += p.fileBytes;
    }
    for (size_t i = 0; i < f->m_records.size(); ++i) {
        const HybonRecord& r = f->m_records[i];
        int64_t bx, by, bz;
        if (r.level >= h.levels ||
            !hybonNodeCoords(r.nodeIndex, r.level, f->m_rootLevel, &bx, &by, &bz))
            return corrupt(path + ": record " + std::to_string(i) +
                           " has a bad level or node index");
        const Dims3 g = hybonBrickGrid(h.dims, r.level, h.brickSize);
        if (bx >= g.x || by >= g.y || bz >= g.z)
            return corrupt(path + ": " + hybonBrickName(r, f->m_rootLevel) +
                           " lies outside the grid");
        if (i > 0) {
            const HybonRecord& p = f->m_records[i - 1];
            if (std::make_pair(p.level, p.nodeIndex) >= std::make_pair(r.level, r.nodeIndex))
                return corrupt(path + ": brick index is not sorted at record " + std::to_string(i));
        }
        if (r.reserved[1] != 0 || r.part() >= std::max<uint32_t>(1, h.parts))
            return corrupt(path + ": " + hybonBrickName(r, f->m_rootLevel) + " names part " +
                           std::to_string(r.part()) + " of a store in " +
                           std::to_string(std::max<uint32_t>(1, h.parts)));
        const uint64_t end = h.parts > 0 ? f->m_parts[r.part()].fileBytes : indexBytes;
        if (r.hasPayload() &&
            (r.offset < kHybonHeaderBytes || r.offset > end || r.storedBytes > end - r.offset))
            return corrupt(path + ": truncated store: " + hybonBrickName(r, f->m_rootLevel) +
                           " payload lies past the end of " +
                           (h.parts > 0 ? "part " + std::to_string(r.part()) : "the file"));
    }
    return f;
}

HybonFile::~HybonFile() {
    if (m_fd >= 0) ::close(m_fd);
    for (int fd : m_partFds) ::close(fd);
}

int64_t HybonFile::find(uint32_t level, uint64_t nodeIndex) const {
    auto it = std::lower_bound(m_records.begin(), m_records.end(), std::make_pair(level, nodeIndex),
                               [](const HybonRecord& r, const std::pair<uint32_t, uint64_t>& k) {
                                   return std::make_pair(uint32_t(r.level), r.nodeIndex) < k;
                               });
    if (it == m_records.end() || it->level != level || it->nodeIndex != nodeIndex) return -1;
    return it - m_records.begin();
}

Result<HybonFile::Stored> HybonFile::readStored(size_t i) const {
    VS_CHECK_LT(i, m_records.size());
    const HybonRecord& r = m_records[i];
    Stored out;
    out.name = m_path + ": " + hybonBrickName(r, m_rootLevel);
    out.level = r.level;
    const std::string& name = out.name;
    if (!r.hasPayload()) return invalidArgument(name + " has no payload");
    if (r.storedBytes > (uint64_t(1) << 34)) return corrupt(name + ": absurd payload size");
    std::vector<uint8_t>& stored = out.bytes;
    stored.resize(r.storedBytes);
    const int fd = m_partFds.empty() ? m_fd : m_partFds[r.part()];
    size_t done = 0;
    while (done < stored.size()) {
        const ssize_t got = ::pread(fd, stored.data() + done, stored.size() - done,
                                    static_cast<off_t>(r.offset + done));
        if (got < 0) return ioError(name + ": read failed: " + std::strerror(errno));
        if (got == 0) return corrupt(name + ": truncated payload");
        done += static_cast<size_t>(got);
    }
    if (checksum64(stored.data(), stored.size()) != r.checksum)
        return corrupt(name + ": checksum mismatch (the payload is damaged)");
    out.codec = (r.flags & kHybonRawPayload)        ? Codec::kNone
                : (r.flags & kHybonLosslessPayload) ? m_header.losslessCodec
                                                    : m_header.codec;
    int64_t bx = 0, by = 0, bz = 0;
    hybonNodeCoords(r.nodeIndex, r.level, m_rootLevel, &bx, &by, &bz);
    out.box = hybonBrickBox(hybonLevelDims(m_header.dims, r.level), bx, by, bz, m_header.brickSize);
    return out;
}

Status HybonFile::storedToPacked(std::vector<uint8_t>& stored, Codec codec, const Box3& box,
                                 uint32_t level, std::vector<uint8_t>& packed) const {
    const uint64_t packedBytes = m_packing.bytes(box.size(), level);
    if (codec == Codec::kNone) {
        if (stored.size() != packedBytes)
            return corrupt("stored " + std::to_string(stored.size()) + " bytes, expected " +
                           std::to_string(packedBytes));
        packed.swap(stored);
        return Status::Ok();
    }
    packed.resize(packedBytes);
    VS_RETURN_IF_ERROR(
        decodePayload(codec, stored.data(), stored.size(), packed.data(), packed.size()));
    if (m_packing.sectionsForCodec()) {
        std::vector<uint8_t> planes(packedBytes);
        m_packing.fromSections(packed.data(), box.size(), level, planes.data());
        packed.swap(planes);
    }
    return Status::Ok();
}

Status HybonFile::readPayload(size_t i, void* out, uint64_t outBytes) const {
    VS_ASSIGN_OR_RETURN(Stored p, readStored(i));
    const uint64_t want = hybonPayloadBytes(p.box, p.level, m_header.hasNormals());
    if (outBytes != want)
        return invalidArgument(p.name + ": asked for " + std::to_string(outBytes) +
                               " bytes of a payload of " + std::to_string(want));
    Status s;
    if (codecIsLossy(p.codec)) {
        // zfp codes the float layout itself.
        s = decodeHybonZfpPayload(p.bytes.data(), p.bytes.size(), p.box.size(), p.level,
                                  m_header.hasNormals(), m_header.tolerance,
                                  static_cast<uint8_t*>(out), outBytes);
    } else if (m_packing.identity()) {
        s = decodePayload(p.codec, p.bytes.data(), p.bytes.size(), out, outBytes);
    } else {
        std::vector<uint8_t> packed;
        s = storedToPacked(p.bytes, p.codec, p.box, p.level, packed);
        if (s.ok())
            s = m_packing.unpack(packed.data(), packed.size(), p.box.size(), p.level,
                                 static_cast<uint8_t*>(out), outBytes);
    }
    if (!s.ok()) return corrupt(p.name + ": " + s.message());
    return Status::Ok();
}

Status HybonFile::readPacked(size_t i, std::vector<uint8_t>& packed) const {
    VS_ASSIGN_OR_RETURN(Stored p, readStored(i));
    if (codecIsLossy(p.codec))
        return invalidArgument(p.name + " is coded by " + codecName(p.codec) +
                               ", which has no packed form");
    const Status s = storedToPacked(p.bytes, p.codec, p.box, p.level, packed);
    if (!s.ok()) return corrupt(p.name + ": " + s.message());
    return Status::Ok();
}

Status writeHistogramNrrd(const std::string& path, int bins, const Dims3& dims, const float* data) {
    VS_ASSIGN_OR_RETURN(auto w, AtomicFileWriter::create(path));
    std::string header =
        "NRRD0004\n# volstream HYBON full histograms (filter-weighted, 256 bins)\n"
        "type: float\ndimension: 4\nsizes: " +
        std::to_string(bins) + " " + std::to_string(dims.x) + " " + std::to_string(dims.y) + " " +
        std::to_string(dims.z) +
        "\nkinds: list domain domain domain\nendian: little\nencoding: raw\n\n";
    VS_RETURN_IF_ERROR(w->append(header.data(), header.size()));
    const uint64_t n = static_cast<uint64_t>(bins) * static_cast<uint64_t>(dims.count());
    const uint64_t chunk = uint64_t(1) << 22;
    for (uint64_t i = 0; i < n; i += chunk)
        VS_RETURN_IF_ERROR(w->append(data + i, std::min(chunk, n - i) * sizeof(float)));
    return w->commit();
}

}  // namespace vs::io
