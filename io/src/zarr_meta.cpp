// Zarr v2 .zarray parsing and writing, and chunk decoding (blosc, zlib, gzip, zstd, lz4, none).
#include "zarr_meta.h"

#include <zlib.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "volstream/core/check.h"
#include "volstream/io/codec.h"
#include "volstream/io/volume_source.h"

namespace vs::io {

namespace {

using nlohmann::json;

Status bad(const std::string& what, const std::string& msg) { return corrupt(what + ": " + msg); }

Result<std::vector<int64_t>> sizeList(const std::string& what, const json& j, const char* key) {
    if (!j.contains(key)) return bad(what, std::string("missing field \"") + key + "\"");
    const json& v = j[key];
    if (!v.is_array() || v.empty())
        return bad(what, std::string("field \"") + key + "\" is not a non-empty list of integers");
    if (v.size() > 32) return bad(what, std::string("field \"") + key + "\" has over 32 axes");
    std::vector<int64_t> out;
    for (const json& e : v) {
        if (!e.is_number_integer())
            return bad(what, std::string("field \"") + key + "\" holds a non-integer");
        // Unsigned values past int64 land here as huge numbers: compared as unsigned first.
        if (e.is_number_unsigned() && e.get<uint64_t>() > uint64_t(INT64_MAX))
            return bad(what, std::string("field \"") + key + "\" holds a size that overflows");
        out.push_back(e.get<int64_t>());
    }
    return out;
}

// IEEE binary16 to binary32, exactly (subnormals, infinities and NaN included).
float halfToFloat(uint16_t h) {
    const uint32_t sign = uint32_t(h & 0x8000) << 16;
    uint32_t exp = (h >> 10) & 0x1f, man = h & 0x3ff, bits;
    if (exp == 0x1f) {
        bits = sign | 0x7f800000u | (man << 13);
    } else if (exp != 0) {
        bits = sign | ((exp + 112) << 23) | (man << 13);
    } else if (man == 0) {
        bits = sign;
    } else {  // subnormal: normalise
        exp = 113;
        while (!(man & 0x400)) {
            man <<= 1;
            --exp;
        }
        bits = sign | (exp << 23) | ((man & 0x3ff) << 13);
    }
    float f;
    std::memcpy(&f, &bits, 4);
    return f;
}

struct Dtype {
    ScalarType type;
    bool bigEndian, half;
};

Result<Dtype> parseDtype(const std::string& what, const json& j) {
    if (!j.contains("dtype")) return bad(what, "missing field \"dtype\"");
    if (!j["dtype"].is_string())
        return unsupported(what + ": structured dtype " + j["dtype"].dump().substr(0, 80) +
                           " is not supported");
    const std::string d = j["dtype"].get<std::string>();
    auto refuse = [&] {
        return unsupported(what + ": dtype \"" + d.substr(0, 40) +
                           "\" is not supported (integers i1..u8, floats f2, f4 and f8)");
    };
    if (d.size() != 3 || (d[0] != '<' && d[0] != '>' && d[0] != '|')) return refuse();
    static const struct {
        const char* code;
        ScalarType type;
    } kTypes[] = {{"i1", ScalarType::kInt8},    {"u1", ScalarType::kUInt8},
                  {"i2", ScalarType::kInt16},   {"u2", ScalarType::kUInt16},
                  {"i4", ScalarType::kInt32},   {"u4", ScalarType::kUInt32},
                  {"i8", ScalarType::kInt64},   {"u8", ScalarType::kUInt64},
                  {"f4", ScalarType::kFloat32}, {"f8", ScalarType::kFloat64}};
    if (d.compare(1, 2, "f2") == 0 && d[0] != '|')
        return Dtype{ScalarType::kFloat32, d[0] == '>', true};
    for (const auto& t : kTypes)
        if (d.compare(1, 2, t.code) == 0) {
            if (d[0] == '|' && scalarSize(t.type) != 1) return refuse();
            return Dtype{t.type, d[0] == '>' && scalarSize(t.type) > 1, false};
        }
    return refuse();
}

template <typename T>
void putFill(std::vector<unsigned char>& out, T v) {
    out.resize(sizeof(T));
    std::memcpy(out.data(), &v, sizeof(T));
}

template <typename T>
Status integerFill(const std::string& what, const json& f, ZarrArrayMeta& m) {
    if (!f.is_number_integer()) {
        if (f.is_number_float() && std::floor(f.get<double>()) == f.get<double>()) {
            const double d = f.get<double>();
            if (d < double(std::numeric_limits<T>::lowest()) ||
                d > double(std::numeric_limits<T>::max()))
                return bad(what, "fill_value " + f.dump() + " is outside the dtype's range");
            m.fill = d;
            putFill<T>(m.fillBytes, static_cast<T>(d));
            return Status::Ok();
        }
        return bad(what, "fill_value " + f.dump().substr(0, 40) + " is not an integer");
    }
    if (f.is_number_unsigned()) {
        const uint64_t u = f.get<uint64_t>();
        if (u > uint64_t(std::numeric_limits<T>::max()))
            return bad(what, "fill_value " + f.dump() + " is outside the dtype's range");
        m.fill = double(u);
        putFill<T>(m.fillBytes, static_cast<T>(u));
        return Status::Ok();
    }
    const int64_t s = f.get<int64_t>();
    if constexpr (std::is_signed_v<T>) {
        if (s < int64_t(std::numeric_limits<T>::lowest()) ||
            s > int64_t(std::numeric_limits<T>::max()))
            return bad(what, "fill_value " + f.dump() + " is outside the dtype's range");
    } else {
        if (s < 0 || uint64_t(s) > uint64_t(std::numeric_limits<T>::max()))
            return bad(what, "fill_value " + f.dump() + " is outside the dtype's range");
    }
    m.fill = double(s);
    putFill<T>(m.fillBytes, static_cast<T>(s));
    return Status::Ok();
}

Status parseFill(const std::string& what, const json& j, ZarrArrayMeta& m) {
    // null: chunks that were never written have no defined value; zero is what zarr-python reads.
    const json f = j.contains("fill_value") ? j["fill_value"] : json(nullptr);
    if (isFloatingPoint(m.type)) {
        double v = 0.0;
        if (f.is_null()) {
            v = 0.0;
        } else if (f.is_number()) {
            v = f.get<double>();
        } else if (f.is_string()) {
            const std::string s = f.get<std::string>();
            if (s == "NaN")
                v = std::numeric_limits<double>::quiet_NaN();
            else if (s == "Infinity")
                v = std::numeric_limits<double>::infinity();
            else if (s == "-Infinity")
                v = -std::numeric_limits<double>::infinity();
            else
                return bad(what, "fill_value \"" + s.substr(0, 40) +
                                     "\" is not a number (NaN, Infinity, -Infinity or a number)");
        } else {
            return bad(what, "fill_value " + f.dump().substr(0, 40) + " is not a number");
        }
        m.fill = v;
        if (m.type == ScalarType::kFloat32)
            putFill<float>(m.fillBytes, static_cast<float>(v));
        else
            putFill<double>(m.fillBytes, v);
        return Status::Ok();
    }
    const json g = f.is_null() ? json(0) : f;
    switch (m.type) {
        case ScalarType::kInt8:
            return integerFill<int8_t>(what, g, m);
        case ScalarType::kUInt8:
            return integerFill<uint8_t>(what, g, m);
        case ScalarType::kInt16:
            return integerFill<int16_t>(what, g, m);
        case ScalarType::kUInt16:
            return integerFill<uint16_t>(what, g, m);
        case ScalarType::kInt32:
            return integerFill<int32_t>(what, g, m);
        case ScalarType::kUInt32:
            return integerFill<uint32_t>(what, g, m);
        case ScalarType::kInt64:
            return integerFill<int64_t>(what, g, m);
        case ScalarType::kUInt64:
            return integerFill<uint64_t>(what, g, m);
        default:
            return internalError(what + ": unexpected fill type");
    }
}

Status parseCompressor(const std::string& what, const json& j, ZarrArrayMeta& m) {
    if (!j.contains("compressor")) return bad(what, "missing field \"compressor\"");
    const json& c = j["compressor"];
    if (c.is_null()) {
        m.compressor = ZarrCompressor::kNone;
        m.compressorName = "none";
        return Status::Ok();
    }
    if (!c.is_object() || !c.contains("id") || !c["id"].is_string())
        return bad(what, "field \"compressor\" is neither null nor an object with an \"id\"");
    const std::string id = c["id"].get<std::string>();
    m.compressorName = id;
    if (id == "blosc") {
        m.compressor = ZarrCompressor::kBlosc;
        if (c.contains("cname") && c["cname"].is_string())
            m.compressorName = "blosc-" + c["cname"].get<std::string>();
    } else if (id == "zlib") {
        m.compressor = ZarrCompressor::kZlib;
    } else if (id == "gzip") {
        m.compressor = ZarrCompressor::kGzip;
    } else if (id == "zstd") {
        m.compressor = ZarrCompressor::kZstd;
    } else if (id == "lz4") {
        m.compressor = ZarrCompressor::kLz4;
    } else {
        return unsupported(what + ": compressor \"" + id.substr(0, 40) +
                           "\" is not supported (blosc, zlib, gzip, zstd, lz4 or none)");
    }
    return Status::Ok();
}

Status inflateChunk(const std::string& what, const unsigned char* data, size_t n,
                    unsigned char* out, size_t want) {
    if (n > std::numeric_limits<uInt>::max() || want > std::numeric_limits<uInt>::max())
        return corrupt(what + ": chunk too large for one deflate call");
    z_stream z{};
    // 15 + 32: zlib or gzip header, detected (numcodecs' Zlib and GZip codecs).
    if (inflateInit2(&z, 15 + 32) != Z_OK) return internalError(what + ": zlib init failed");
    z.next_in = const_cast<Bytef*>(data);
    z.avail_in = static_cast<uInt>(n);
    z.next_out = out;
    z.avail_out = static_cast<uInt>(want);
    const int r = inflate(&z, Z_FINISH);
    const size_t got = want - z.avail_out;
    const std::string msg = z.msg ? z.msg : std::to_string(r);
    inflateEnd(&z);
    if (r != Z_STREAM_END) {
        if (r == Z_BUF_ERROR && got == want)
            return corrupt(what + ": chunk decodes to more than the expected " +
                           std::to_string(want) + " bytes");
        return corrupt(what + ": corrupt or truncated deflate data (zlib: " + msg + ")");
    }
    if (got != want)
        return corrupt(what + ": chunk decodes to " + std::to_string(got) + " bytes, expected " +
                       std::to_string(want));
    return Status::Ok();
}

}  // namespace

uint64_t ZarrArrayMeta::chunkBytes() const {
    uint64_t b = scalarSize(type);
    for (int64_t c : chunks) b *= static_cast<uint64_t>(c);
    return b;
}

Result<ZarrArrayMeta> parseZarray(const std::string& what, const std::string& text) {
    json j;
    try {
        j = json::parse(text);
    } catch (const json::exception& e) {
        return bad(what, std::string("not valid JSON (") + e.what() + ")");
    }
    if (!j.is_object()) return bad(what, "not a JSON object");
    if (!j.contains("zarr_format") || !j["zarr_format"].is_number_integer())
        return bad(what, "missing field \"zarr_format\"");
    if (j["zarr_format"].get<int64_t>() != 2)
        return unsupported(what + ": zarr_format " + j["zarr_format"].dump() +
                           " is not supported (Zarr v2)");
    ZarrArrayMeta m;
    VS_ASSIGN_OR_RETURN(m.shape, sizeList(what, j, "shape"));
    VS_ASSIGN_OR_RETURN(m.chunks, sizeList(what, j, "chunks"));
    if (m.shape.size() != m.chunks.size())
        return bad(what, "shape has " + std::to_string(m.shape.size()) + " axes but chunks " +
                             std::to_string(m.chunks.size()));
    for (int64_t s : m.shape)
        if (s < 0) return bad(what, "shape holds a negative size");
    for (int64_t c : m.chunks)
        if (c <= 0) return bad(what, "chunks holds a size that is not positive");
    VS_ASSIGN_OR_RETURN(auto dtype, parseDtype(what, j));
    m.type = dtype.type;
    m.bigEndian = dtype.bigEndian;
    m.half = dtype.half;
    uint64_t bytes = scalarSize(m.type);
    for (int64_t c : m.chunks) {
        if (static_cast<uint64_t>(c) > kMaxZarrChunkBytes / bytes)
            return resourceExhausted(what + ": chunk shape overflows or exceeds " +
                                     std::to_string(kMaxZarrChunkBytes) + " bytes");
        bytes *= static_cast<uint64_t>(c);
    }
    if (!j.contains("order") || !j["order"].is_string())
        return bad(what, "missing field \"order\"");
    if (j["order"].get<std::string>() != "C")
        return unsupported(what + ": order \"" + j["order"].get<std::string>().substr(0, 8) +
                           "\" is not supported (only C order)");
    if (j.contains("filters") && !j["filters"].is_null()) {
        const json& f = j["filters"];
        if (!f.is_array()) return bad(what, "field \"filters\" is neither null nor a list");
        if (!f.empty()) {
            std::string names;
            for (const json& e : f)
                names += (names.empty() ? "" : ", ") +
                         std::string(e.is_object() && e.contains("id") && e["id"].is_string()
                                         ? e["id"].get<std::string>()
                                         : e.dump().substr(0, 40));
            return unsupported(what + ": filters " + names + " are not supported");
        }
    }
    VS_RETURN_IF_ERROR(parseCompressor(what, j, m));
    if (j.contains("dimension_separator") && !j["dimension_separator"].is_null()) {
        const json& s = j["dimension_separator"];
        if (!s.is_string() || (s.get<std::string>() != "." && s.get<std::string>() != "/"))
            return bad(what, "dimension_separator " + s.dump().substr(0, 20) +
                                 " is neither \".\" nor \"/\"");
        m.separator = s.get<std::string>()[0];
    }
    VS_RETURN_IF_ERROR(parseFill(what, j, m));
    return m;
}

Status decodeZarrChunk(const ZarrArrayMeta& meta, const std::string& what,
                       const unsigned char* data, size_t n, unsigned char* out) {
    if (meta.half) {
        // Decompressed and byte-swapped as 16-bit words, then widened into `out`.
        const size_t count = static_cast<size_t>(meta.chunkBytes() / 4);
        std::vector<unsigned char> halves(count * 2);
        ZarrArrayMeta m16 = meta;
        m16.half = false;
        m16.type = ScalarType::kUInt16;  // same size: decode and byte-swap as 16-bit words
        VS_RETURN_IF_ERROR(decodeZarrChunk(m16, what, data, n, halves.data()));
        for (size_t i = 0; i < count; ++i) {
            uint16_t h;
            std::memcpy(&h, halves.data() + 2 * i, 2);
            const float f = halfToFloat(h);
            std::memcpy(out + 4 * i, &f, 4);
        }
        return Status::Ok();
    }
    const size_t want = static_cast<size_t>(meta.chunkBytes());
    Status s;
    switch (meta.compressor) {
        case ZarrCompressor::kNone:
            s = decodePayload(Codec::kNone, data, n, out, want);
            break;
        case ZarrCompressor::kBlosc:
            // blosc's frame names its inner compressor; any blosc codec id decodes any frame.
            s = decodePayload(Codec::kBloscLz4, data, n, out, want);
            break;
        case ZarrCompressor::kZlib:
        case ZarrCompressor::kGzip:
            VS_RETURN_IF_ERROR(inflateChunk(what, data, n, out, want));
            break;
        case ZarrCompressor::kZstd:
            s = decodePayload(Codec::kZstd, data, n, out, want);
            break;
        case ZarrCompressor::kLz4: {
            // numcodecs' LZ4 frames the block with its decoded size, 4 bytes little-endian.
            if (n < 4)
                return corrupt(what + ": truncated lz4 chunk (" + std::to_string(n) + " bytes)");
            const uint32_t size = uint32_t(data[0]) | uint32_t(data[1]) << 8 |
                                  uint32_t(data[2]) << 16 | uint32_t(data[3]) << 24;
            if (size != want)
                return corrupt(what + ": lz4 chunk declares " + std::to_string(size) +
                               " bytes, expected " + std::to_string(want));
            s = decodePayload(Codec::kLz4, data + 4, n - 4, out, want);
            break;
        }
    }
    if (!s.ok()) return corrupt(what + ": " + s.message());
    if (meta.bigEndian)
        byteSwap(out, scalarSize(meta.type), static_cast<int64_t>(want / scalarSize(meta.type)));
    return Status::Ok();
}

std::string zarrayText(const std::vector<int64_t>& shape, const std::vector<int64_t>& chunks,
                       ScalarType type, int64_t integerFill) {
    json j;
    j["zarr_format"] = 2;
    j["shape"] = shape;
    j["chunks"] = chunks;
    switch (type) {
        case ScalarType::kUInt8:
            j["dtype"] = "|u1";
            break;
        case ScalarType::kInt8:
            j["dtype"] = "|i1";
            break;
        case ScalarType::kUInt16:
            j["dtype"] = "<u2";
            break;
        case ScalarType::kInt16:
            j["dtype"] = "<i2";
            break;
        default:
            VS_CHECK(type == ScalarType::kFloat32);
            j["dtype"] = "<f4";
    }
    j["compressor"] = {
        {"id", "blosc"}, {"cname", "lz4"}, {"clevel", 5}, {"shuffle", 1}, {"blocksize", 0}};
    if (type == ScalarType::kFloat32)
        j["fill_value"] = "NaN";
    else
        j["fill_value"] = integerFill;
    j["order"] = "C";
    j["filters"] = nullptr;
    j["dimension_separator"] = "/";
    return j.dump(4) + "\n";
}

Status encodeChunk(const void* samples, size_t count, size_t elementSize,
                   std::vector<uint8_t>& out) {
    out.clear();
    return encodePayload(Codec::kBloscLz4, samples, count * elementSize, out, elementSize);
}

}  // namespace vs::io
