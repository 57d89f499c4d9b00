// Base64 (RFC 4648) decoding for VTK XML binary arrays, with random access by 4-character groups.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>

namespace vs::io {

/// Bytes that `chars` base64 characters (a multiple of 4, possibly ending in '=' padding) decode
/// to at most; the exact count depends on the padding.
inline constexpr size_t base64MaxDecodedSize(size_t chars) { return chars / 4 * 3; }

/// Characters that encode `bytes` bytes (padded to whole 4-character groups).
inline constexpr uint64_t base64EncodedSize(uint64_t bytes) { return (bytes + 2) / 3 * 4; }

/// Decodes `n` characters (n a multiple of 4; '=' padding only in the final group) into `out`,
/// which holds base64MaxDecodedSize(n) bytes. Returns the number of bytes written, or nullopt on
/// a character outside the alphabet, misplaced padding, or n not a multiple of 4. Whitespace is
/// not skipped: VTK writes none inside a chunk, and skipping it would break offset arithmetic.
std::optional<size_t> base64Decode(const char* in, size_t n, unsigned char* out);

}  // namespace vs::io
