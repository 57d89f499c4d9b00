// Payload codecs for store bricks (none, zstd, lz4, blosc, zfp) and the per-brick checksum
// (XXH3-64).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::io {

/// Stored in store headers as one byte: values are part of the file formats (docs/FORMATS.md).
/// The blosc codecs byte-shuffle with the element size given to encodePayload before their inner
/// compressor; zfp is lossy (fixed accuracy) and codes float fields of a known shape only.
enum class Codec : uint8_t {
    kNone = 0,
    kZstd = 1,
    kLz4 = 2,
    kBloscLz4 = 3,
    kBloscZstd = 4,
    kZfp = 5,
};
/// The largest value a store may hold.
inline constexpr uint8_t kMaxCodec = 5;

/// The lossless codec `volstream hybon build` uses unless told otherwise, and the one a lossy
/// store keeps the bricks in that the lossy codec cannot bound: the one that won on size and
/// speed over the real data (docs/BENCHMARKS.md "Codecs (issue 16)").
Codec defaultLosslessCodec();

const char* codecName(Codec c);
/// "none", "zstd", "lz4", "blosc-lz4", "blosc-zstd", "zfp".
Result<Codec> parseCodec(const std::string& name);
/// Whether decoding returns other bytes than were encoded (zfp).
bool codecIsLossy(Codec c);

/// Appends the encoded form of [src, src + n) to `out`. kNone copies. `typeSize` is the element
/// size the blosc codecs shuffle by (4 for float32 payloads). kZfp is refused here: it needs a
/// field shape (encodeZfpField).
Status encodePayload(Codec codec, const void* src, size_t n, std::vector<uint8_t>& out,
                     size_t typeSize = 4);
/// Decodes exactly `dstSize` bytes into dst; any other outcome (corrupt input, wrong size) is a
/// kCorrupt error, so a damaged brick never yields data.
Status decodePayload(Codec codec, const void* src, size_t n, void* dst, size_t dstSize);

/// Appends the zfp fixed-accuracy stream of a float32 field of `shape` (x fastest, finite values)
/// coded with absolute tolerance `tolerance` > 0. The stream carries no header: the reader knows
/// the shape and tolerance from the store.
Status encodeZfpField(const float* field, const Dims3& shape, double tolerance,
                      std::vector<uint8_t>& out);
/// Decodes a stream of encodeZfpField into shape.count() floats. A stream of another length than
/// the field's coded length, or one that decodes to a non-finite value, is kCorrupt; the decoder
/// never reads past a bounded copy of the input.
Status decodeZfpField(const void* src, size_t n, const Dims3& shape, double tolerance, float* out);

/// XXH3 64-bit hash: the per-brick checksum of both stores.
uint64_t checksum64(const void* data, size_t n);

}  // namespace vs::io
