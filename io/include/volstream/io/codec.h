// Payload codecs for store bricks (none, zstd, lz4) and the per-brick checksum (XXH3-64).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "volstream/core/status.h"

namespace vs::io {

/// Stored in store headers as one byte: values are part of the file formats (docs/FORMATS.md).
enum class Codec : uint8_t { kNone = 0, kZstd = 1, kLz4 = 2 };

const char* codecName(Codec c);
/// "none", "zstd", "lz4".
Result<Codec> parseCodec(const std::string& name);

/// Appends the encoded form of [src, src + n) to `out`. kNone copies.
Status encodePayload(Codec codec, const void* src, size_t n, std::vector<uint8_t>& out);
/// Decodes exactly `dstSize` bytes into dst; any other outcome (corrupt input, wrong size) is a
/// kCorrupt error, so a damaged brick never yields data.
Status decodePayload(Codec codec, const void* src, size_t n, void* dst, size_t dstSize);

/// XXH3 64-bit hash: the per-brick checksum of both stores.
uint64_t checksum64(const void* data, size_t n);

}  // namespace vs::io
