// Base64 decoding: a 256-entry table, four characters to three bytes, padding only at the end.
#include "base64.h"

#include <array>

namespace vs::io {

namespace {

constexpr uint8_t kInvalid = 0xff;
constexpr uint8_t kPad = 0xfe;

constexpr std::array<uint8_t, 256> makeTable() {
    std::array<uint8_t, 256> t{};
    for (auto& v : t) v = kInvalid;
    const char* alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    for (int i = 0; i < 64; ++i)
        t[static_cast<unsigned char>(alphabet[i])] = static_cast<uint8_t>(i);
    t[static_cast<unsigned char>('=')] = kPad;
    return t;
}

constexpr std::array<uint8_t, 256> kTable = makeTable();

}  // namespace

std::optional<size_t> base64Decode(const char* in, size_t n, unsigned char* out) {
    if (n % 4 != 0) return std::nullopt;
    const auto* p = reinterpret_cast<const unsigned char*>(in);
    unsigned char* o = out;
    const size_t groups = n / 4;
    // All groups but the last cannot hold padding: decode them without per-byte branching.
    for (size_t g = 0; g + 1 < groups; ++g, p += 4, o += 3) {
        const uint32_t a = kTable[p[0]], b = kTable[p[1]], c = kTable[p[2]], d = kTable[p[3]];
        if ((a | b | c | d) & 0xc0) return std::nullopt;  // invalid or padding mid-stream
        const uint32_t v = (a << 18) | (b << 12) | (c << 6) | d;
        o[0] = static_cast<unsigned char>(v >> 16);
        o[1] = static_cast<unsigned char>(v >> 8);
        o[2] = static_cast<unsigned char>(v);
    }
    if (groups == 0) return size_t{0};
    const uint32_t a = kTable[p[0]], b = kTable[p[1]], c = kTable[p[2]], d = kTable[p[3]];
    if ((a | b) & 0xc0) return std::nullopt;
    if (c == kPad) {
        // "xx==": one byte.
        if (d != kPad) return std::nullopt;
        o[0] = static_cast<unsigned char>((a << 2) | (b >> 4));
        return static_cast<size_t>(o - out) + 1;
    }
    if (c & 0xc0) return std::nullopt;
    if (d == kPad) {
        // "xxx=": two bytes.
        const uint32_t v = (a << 18) | (b << 12) | (c << 6);
        o[0] = static_cast<unsigned char>(v >> 16);
        o[1] = static_cast<unsigned char>(v >> 8);
        return static_cast<size_t>(o - out) + 2;
    }
    if (d & 0xc0) return std::nullopt;
    const uint32_t v = (a << 18) | (b << 12) | (c << 6) | d;
    o[0] = static_cast<unsigned char>(v >> 16);
    o[1] = static_cast<unsigned char>(v >> 8);
    o[2] = static_cast<unsigned char>(v);
    return static_cast<size_t>(o - out) + 3;
}

}  // namespace vs::io
