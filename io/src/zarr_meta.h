// Private: Zarr v2 array metadata (.zarray) parsed and written, and one chunk decoded or encoded,
// shared by the Zarr reader and the OME-Zarr export.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::io {

/// Largest .zarray / .zattrs / .zgroup the reader parses: metadata, never data.
inline constexpr size_t kMaxZarrMetaBytes = size_t(16) << 20;
/// Largest decoded chunk the reader accepts (a hostile .zarray may claim any chunk shape).
inline constexpr uint64_t kMaxZarrChunkBytes = uint64_t(1) << 31;

/// The chunk compressors the reader decodes (numcodecs ids).
enum class ZarrCompressor : uint8_t { kNone, kBlosc, kZlib, kGzip, kZstd, kLz4 };

/// What a .zarray says, checked: shape and chunks of equal rank (slowest axis first), a supported
/// dtype, compressor, C order and no filters.
struct ZarrArrayMeta {
    std::vector<int64_t> shape, chunks;
    ScalarType type = ScalarType::kFloat32;
    bool bigEndian = false;
    /// Stored as float16 ("<f2"): chunks decode to float32 (`type`), which holds every half
    /// exactly.
    bool half = false;
    ZarrCompressor compressor = ZarrCompressor::kNone;
    std::string compressorName;  ///< "blosc-lz4", "zlib", "none", ... for VolumeInfo::encoding
    char separator = '.';
    /// fill_value as a double (NaN, ±inf for floats), and as host-endian bytes of `type`.
    double fill = 0.0;
    std::vector<unsigned char> fillBytes;

    /// Bytes of one decoded chunk (product of chunks × item size of `type`); checked at parse.
    uint64_t chunkBytes() const;
    /// Bytes of one chunk as its compressor decodes it (half floats: half of chunkBytes()).
    uint64_t storedChunkBytes() const { return half ? chunkBytes() / 2 : chunkBytes(); }
};

/// Parses the text of a .zarray (`what` names it in messages). Every failure is one line naming
/// `what` and the field: missing or mistyped fields, zarr_format other than 2, shape/chunks
/// ranks that differ, non-positive or overflowing sizes, chunks over kMaxZarrChunkBytes,
/// unsupported dtype, compressor, filters or order "F".
Result<ZarrArrayMeta> parseZarray(const std::string& what, const std::string& text);

/// Decodes one stored chunk into exactly meta.chunkBytes() bytes of host-endian samples.
/// A chunk that does not decode to that size is a kCorrupt error naming `what`.
Status decodeZarrChunk(const ZarrArrayMeta& meta, const std::string& what,
                       const unsigned char* data, size_t n, unsigned char* out);

/// The .zarray text of a little-endian array of `type` (float32 or an 8/16-bit integer), blosc
/// lz4 + byte shuffle, `/` separator, fill_value NaN for float32 and `integerFill` otherwise
/// (what the OME-Zarr export writes).
std::string zarrayText(const std::vector<int64_t>& shape, const std::vector<int64_t>& chunks,
                       ScalarType type, int64_t integerFill = 0);
inline std::string float32ZarrayText(const std::vector<int64_t>& shape,
                                     const std::vector<int64_t>& chunks) {
    return zarrayText(shape, chunks, ScalarType::kFloat32);
}

/// The blosc lz4 + shuffle encoding of one full chunk of `count` samples of `elementSize` bytes,
/// as zarrayText declares.
Status encodeChunk(const void* samples, size_t count, size_t elementSize,
                   std::vector<uint8_t>& out);
inline Status encodeFloat32Chunk(const float* samples, size_t count, std::vector<uint8_t>& out) {
    return encodeChunk(samples, count, sizeof(float), out);
}

}  // namespace vs::io
