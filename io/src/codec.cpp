// zstd / lz4 payload codecs and XXH3 checksums.
#include "volstream/io/codec.h"

#include <lz4.h>
#include <xxhash.h>
#include <zstd.h>

#include <cstring>
#include <limits>

namespace vs::io {

const char* codecName(Codec c) {
    switch (c) {
        case Codec::kNone:
            return "none";
        case Codec::kZstd:
            return "zstd";
        case Codec::kLz4:
            return "lz4";
    }
    return "?";
}

Result<Codec> parseCodec(const std::string& name) {
    if (name == "none") return Codec::kNone;
    if (name == "zstd") return Codec::kZstd;
    if (name == "lz4") return Codec::kLz4;
    return invalidArgument("unknown codec '" + name + "' (expected none, zstd or lz4)");
}

Status encodePayload(Codec codec, const void* src, size_t n, std::vector<uint8_t>& out) {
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
    }
    return corrupt("unknown codec " + std::to_string(static_cast<int>(codec)));
}

uint64_t checksum64(const void* data, size_t n) { return XXH3_64bits(data, n); }

}  // namespace vs::io
