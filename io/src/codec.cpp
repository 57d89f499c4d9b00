// Payload codecs (zstd, lz4, blosc with byte shuffle, zfp fixed accuracy) and XXH3 checksums.
#include "volstream/io/codec.h"

#include <blosc.h>
#include <lz4.h>
#include <xxhash.h>
#include <zfp.h>
#include <zstd.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>

namespace vs::io {
namespace {

// blosc's clevel also sets its block size. 5 for lz4 is blosc's own default; zstd's 2 maps to zstd
// level 3, the level the plain zstd codec uses (docs/BENCHMARKS.md "Codecs").
constexpr int kBloscLz4Level = 5;
constexpr int kBloscZstdLevel = 2;

Status bloscEncode(const char* compressor, int clevel, const void* src, size_t n,
                   std::vector<uint8_t>& out, size_t typeSize) {
    if (n > static_cast<size_t>(BLOSC_MAX_BUFFERSIZE))
        return invalidArgument(std::string("blosc: payload of ") + std::to_string(n) +
                               " bytes is too large");
    const size_t base = out.size();
    out.resize(base + n + BLOSC_MAX_OVERHEAD);
    // Bricks are encoded on many worker threads at once: the context calls with one internal
    // thread each are thread-safe and keep the cores busy without oversubscribing them.
    const int r = blosc_compress_ctx(clevel, BLOSC_SHUFFLE, typeSize == 0 ? 1 : typeSize, n, src,
                                     out.data() + base, n + BLOSC_MAX_OVERHEAD, compressor, 0, 1);
    if (r <= 0) return internalError(std::string("blosc-") + compressor + ": compression failed");
    out.resize(base + static_cast<size_t>(r));
    return Status::Ok();
}

Status bloscDecode(const void* src, size_t n, void* dst, size_t dstSize) {
    if (n < BLOSC_MIN_HEADER_LENGTH)
        return corrupt("blosc: truncated payload (" + std::to_string(n) + " bytes)");
    size_t nbytes = 0;
    if (blosc_cbuffer_validate(src, n, &nbytes) != 0)
        return corrupt("blosc: corrupt payload header");
    if (nbytes != dstSize)
        return corrupt("blosc: payload holds " + std::to_string(nbytes) + " bytes, expected " +
                       std::to_string(dstSize));
    const int r = blosc_decompress_ctx(src, dst, dstSize, 1);
    if (r < 0 || static_cast<size_t>(r) != dstSize)
        return corrupt("blosc: corrupt payload (decoded " + std::to_string(r) + " of " +
                       std::to_string(dstSize) + " bytes)");
    return Status::Ok();
}

struct ZfpStream {
    zfp_stream* zfp = zfp_stream_open(nullptr);
    zfp_field* field = nullptr;
    bitstream* bits = nullptr;
    ~ZfpStream() {
        if (bits) stream_close(bits);
        if (field) zfp_field_free(field);
        if (zfp) zfp_stream_close(zfp);
    }
};

bool zfpShapeOk(const Dims3& s) {
    const int64_t kMax = int64_t(1) << 20;
    return s.x >= 1 && s.y >= 1 && s.z >= 1 && s.x <= kMax && s.y <= kMax && s.z <= kMax;
}

}  // namespace

const char* codecName(Codec c) {
    switch (c) {
        case Codec::kNone:
            return "none";
        case Codec::kZstd:
            return "zstd";
        case Codec::kLz4:
            return "lz4";
        case Codec::kBloscLz4:
            return "blosc-lz4";
        case Codec::kBloscZstd:
            return "blosc-zstd";
        case Codec::kZfp:
            return "zfp";
    }
    return "?";
}

Result<Codec> parseCodec(const std::string& name) {
    for (uint8_t v = 0; v <= kMaxCodec; ++v)
        if (name == codecName(static_cast<Codec>(v))) return static_cast<Codec>(v);
    return invalidArgument("unknown codec '" + name +
                           "' (expected none, zstd, lz4, blosc-lz4, blosc-zstd or zfp)");
}

bool codecIsLossy(Codec c) { return c == Codec::kZfp; }

Codec defaultLosslessCodec() { return Codec::kBloscZstd; }

Status encodePayload(Codec codec, const void* src, size_t n, std::vector<uint8_t>& out,
                     size_t typeSize) {
    const size_t base = out.size();
    switch (codec) {
        case Codec::kNone:
            out.resize(base + n);
            if (n) std::memcpy(out.data() + base, src, n);
            return Status::Ok();
        case Codec::kZstd: {
            out.resize(base + ZSTD_compressBound(n));
            // Level 3, zstd's default: higher levels cost more time than they save bytes on bricks.
            const size_t r = ZSTD_compress(out.data() + base, out.size() - base, src, n, 3);
            if (ZSTD_isError(r)) return internalError(std::string("zstd: ") + ZSTD_getErrorName(r));
            out.resize(base + r);
            return Status::Ok();
        }
        case Codec::kLz4: {
            if (n > static_cast<size_t>(LZ4_MAX_INPUT_SIZE))
                return invalidArgument("lz4: payload of " + std::to_string(n) +
                                       " bytes is too large");
            out.resize(base + static_cast<size_t>(LZ4_compressBound(static_cast<int>(n))));
            const int r = LZ4_compress_default(
                static_cast<const char*>(src), reinterpret_cast<char*>(out.data() + base),
                static_cast<int>(n), static_cast<int>(out.size() - base));
            if (r <= 0) return internalError("lz4: compression failed");
            out.resize(base + static_cast<size_t>(r));
            return Status::Ok();
        }
        case Codec::kBloscLz4:
            return bloscEncode(BLOSC_LZ4_COMPNAME, kBloscLz4Level, src, n, out, typeSize);
        case Codec::kBloscZstd:
            return bloscEncode(BLOSC_ZSTD_COMPNAME, kBloscZstdLevel, src, n, out, typeSize);
        case Codec::kZfp:
            return invalidArgument("zfp codes float fields of a known shape, not byte payloads");
    }
    return invalidArgument("unknown codec " + std::to_string(static_cast<int>(codec)));
}

Status decodePayload(Codec codec, const void* src, size_t n, void* dst, size_t dstSize) {
    switch (codec) {
        case Codec::kNone:
            if (n != dstSize)
                return corrupt("stored size " + std::to_string(n) + " != expected " +
                               std::to_string(dstSize));
            if (n) std::memcpy(dst, src, n);
            return Status::Ok();
        case Codec::kZstd: {
            const size_t r = ZSTD_decompress(dst, dstSize, src, n);
            if (ZSTD_isError(r)) return corrupt(std::string("zstd: ") + ZSTD_getErrorName(r));
            if (r != dstSize)
                return corrupt("zstd: decoded " + std::to_string(r) + " bytes, expected " +
                               std::to_string(dstSize));
            return Status::Ok();
        }
        case Codec::kLz4: {
            if (n > static_cast<size_t>(std::numeric_limits<int>::max()) ||
                dstSize > static_cast<size_t>(std::numeric_limits<int>::max()))
                return corrupt("lz4: payload too large");
            const int r =
                LZ4_decompress_safe(static_cast<const char*>(src), static_cast<char*>(dst),
                                    static_cast<int>(n), static_cast<int>(dstSize));
            if (r < 0 || static_cast<size_t>(r) != dstSize)
                return corrupt("lz4: corrupt payload (decoded " + std::to_string(r) + " of " +
                               std::to_string(dstSize) + " bytes)");
            return Status::Ok();
        }
        case Codec::kBloscLz4:
        case Codec::kBloscZstd:
            return bloscDecode(src, n, dst, dstSize);
        case Codec::kZfp:
            return corrupt("a zfp payload needs its field shape to be decoded");
    }
    return corrupt("unknown codec " + std::to_string(static_cast<int>(codec)));
}

Status encodeZfpField(const float* field, const Dims3& shape, double tolerance,
                      std::vector<uint8_t>& out) {
    if (!zfpShapeOk(shape)) return invalidArgument("zfp: bad field shape " + toString(shape));
    if (!(tolerance > 0) || !std::isfinite(tolerance))
        return invalidArgument("zfp: the tolerance must be a positive number");
    ZfpStream z;
    if (!z.zfp) return internalError("zfp: cannot open a stream");
    z.field = zfp_field_3d(const_cast<float*>(field), zfp_type_float, size_t(shape.x),
                           size_t(shape.y), size_t(shape.z));
    if (!z.field) return internalError("zfp: cannot describe the field");
    zfp_stream_set_accuracy(z.zfp, tolerance);
    const size_t maxBytes = zfp_stream_maximum_size(z.zfp, z.field);
    const size_t base = out.size();
    out.resize(base + maxBytes);
    z.bits = stream_open(out.data() + base, maxBytes);
    if (!z.bits) return internalError("zfp: cannot open a bit stream");
    zfp_stream_set_bit_stream(z.zfp, z.bits);
    zfp_stream_rewind(z.zfp);
    const size_t bytes = zfp_compress(z.zfp, z.field);
    if (bytes == 0 || bytes > maxBytes) return internalError("zfp: compression failed");
    out.resize(base + bytes);
    return Status::Ok();
}

Status decodeZfpField(const void* src, size_t n, const Dims3& shape, double tolerance, float* out) {
    if (!zfpShapeOk(shape)) return corrupt("zfp: bad field shape " + toString(shape));
    if (!(tolerance > 0) || !std::isfinite(tolerance))
        return corrupt("zfp: the store's tolerance is not a positive number");
    ZfpStream z;
    if (!z.zfp) return internalError("zfp: cannot open a stream");
    z.field = zfp_field_3d(out, zfp_type_float, size_t(shape.x), size_t(shape.y), size_t(shape.z));
    if (!z.field) return internalError("zfp: cannot describe the field");
    zfp_stream_set_accuracy(z.zfp, tolerance);
    // zfp's bit reader does not check the end of its buffer. Every block reads at most its
    // maximum bits, so a zero-padded copy of the largest possible stream bounds what it can read;
    // a stream that used padding (truncated) or stopped short (trailing bytes) is corrupt.
    const size_t maxBytes = zfp_stream_maximum_size(z.zfp, z.field);
    if (n > maxBytes)
        return corrupt("zfp: payload of " + std::to_string(n) + " bytes exceeds the " +
                       std::to_string(maxBytes) + " a " + toString(shape) + " field can take");
    std::vector<uint8_t> padded(maxBytes + 64, 0);
    if (n) std::memcpy(padded.data(), src, n);
    z.bits = stream_open(padded.data(), padded.size());
    if (!z.bits) return internalError("zfp: cannot open a bit stream");
    zfp_stream_set_bit_stream(z.zfp, z.bits);
    zfp_stream_rewind(z.zfp);
    const size_t used = zfp_decompress(z.zfp, z.field);
    if (used != n)
        return corrupt("zfp: corrupt payload (the stream takes " + std::to_string(used) +
                       " bytes, " + std::to_string(n) + " stored)");
    const size_t count = static_cast<size_t>(shape.count());
    for (size_t i = 0; i < count; ++i)
        if (!std::isfinite(out[i])) return corrupt("zfp: corrupt payload (non-finite value)");
    return Status::Ok();
}

uint64_t checksum64(const void* data, size_t n) { return XXH3_64bits(data, n); }

}  // namespace vs::io
