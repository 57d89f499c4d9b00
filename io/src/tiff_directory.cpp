// The TIFF directory walk of the TIFF stack reader and its direct strip decoder (see
// tiff_directory.h): reading strips with pread lets pages decode in parallel, where libtiff
// under OpenImageIO finds page n by walking n directories from the start of the file.
#include "tiff_directory.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <limits>

namespace vs::io::tiff {

namespace {

uint64_t readUnsigned(const unsigned char* p, int n, bool big) {
    uint64_t v = 0;
    for (int k = 0; k < n; ++k) v |= uint64_t(p[big ? n - 1 - k : k]) << (8 * k);
    return v;
}

// Bytes per value of the TIFF integer types a shape or strip tag may use; 0 for others.
int integerSize(uint64_t type) {
    switch (type) {
        case 1:  // BYTE
            return 1;
        case 3:  // SHORT
            return 2;
        case 4:   // LONG
        case 13:  // IFD
            return 4;
        case 16:  // LONG8
        case 18:  // IFD8
            return 8;
        default:
            return 0;
    }
}

bool decodable(const PageShape& s) {
    const uint64_t b = s.bitsPerSample;
    const bool intType =
        (s.sampleFormat == 1 || s.sampleFormat == 2) && (b == 8 || b == 16 || b == 32 || b == 64);
    const bool floatType = s.sampleFormat == 3 && (b == 32 || b == 64);
    // MinIsWhite, other fill orders and the float predictor are left to libtiff, which
    // converts them.
    return !s.tiled && !s.oddTag && s.samplesPerPixel == 1 && s.depth == 1 && s.photometric == 1 &&
           s.fillOrder == 1 && (intType || floatType) &&
           (s.compression == 1 || s.compression == 5 || s.compression == 8 ||
            s.compression == 32946) &&
           (s.predictor == 1 || (s.predictor == 2 && intType)) && s.width > 0 && s.height > 0 &&
           s.width <= uint64_t(std::numeric_limits<int32_t>::max()) &&
           s.height <= uint64_t(std::numeric_limits<int32_t>::max()) && s.rowsPerStrip > 0;
}

void byteSwap(unsigned char* p, size_t bytes, size_t es) {
    for (size_t i = 0; i + es <= bytes; i += es) std::reverse(p + i, p + i + es);
}

template <typename T>
void undoHorizontalDifference(unsigned char* p, uint64_t rows, uint64_t width) {
    for (uint64_t r = 0; r < rows; ++r) {
        unsigned char* row = p + r * width * sizeof(T);
        T prev;
        std::memcpy(&prev, row, sizeof(T));
        for (uint64_t x = 1; x < width; ++x) {
            T v;
            std::memcpy(&v, row + x * sizeof(T), sizeof(T));
            prev = static_cast<T>(prev + v);  // wraps, as the encoder's difference did
            std::memcpy(row + x * sizeof(T), &prev, sizeof(T));
        }
    }
}

// Inflates a zlib stream into exactly `outBytes`; false when it holds fewer or is malformed.
bool inflateExact(const unsigned char* in, size_t inBytes, unsigned char* out, size_t outBytes) {
    z_stream zs{};
    if (inflateInit(&zs) != Z_OK) return false;
    size_t produced = 0;
    int rc = Z_OK;
    // zlib counts in uInt: feed it at most 1 GiB at a time.
    constexpr size_t kStep = size_t(1) << 30;
    while (rc == Z_OK && produced < outBytes) {
        if (zs.avail_in == 0 && inBytes > 0) {
            const size_t n = std::min(inBytes, kStep);
            zs.next_in = const_cast<unsigned char*>(in);
            zs.avail_in = static_cast<uInt>(n);
            in += n;
            inBytes -= n;
        }
        const size_t room = std::min(outBytes - produced, kStep);
        zs.next_out = out + produced;
        zs.avail_out = static_cast<uInt>(room);
        rc = inflate(&zs, Z_NO_FLUSH);
        produced += room - zs.avail_out;
        if (rc == Z_BUF_ERROR && zs.avail_in == 0 && inBytes == 0) break;
    }
    inflateEnd(&zs);
    return produced == outBytes;
}

// Decodes TIFF LZW (MSB-first codes of 9 to 12 bits, the code width growing one code early, as
// libtiff writes it) into exactly `outBytes`; false when the data holds fewer or is malformed.
bool lzwDecode(const unsigned char* in, size_t inBytes, unsigned char* out, size_t outBytes) {
    constexpr int kClear = 256, kEnd = 257, kFirst = 258, kTable = 4096;
    std::vector<uint16_t> prefix(kTable), length(kTable);
    std::vector<unsigned char> suffix(kTable), first(kTable);
    for (int i = 0; i < 256; ++i) {
        length[i] = 1;
        suffix[i] = first[i] = static_cast<unsigned char>(i);
    }
    // The old-style (LSB-first) variant starts with these bits; walk() leaves it to libtiff.
    if (inBytes >= 2 && in[0] == 0 && (in[1] & 1)) return false;
    uint64_t acc = 0;
    int bits = 0, width = 9, next = kFirst, prev = -1;
    size_t pos = 0, o = 0;
    // Writes the string of `code` at o, as much of it as fits.
    auto emit = [&](int code) {
        const size_t n = length[code];
        for (size_t k = n; k-- > 0; code = prefix[code])
            if (o + k < outBytes) out[o + k] = suffix[code];
        o += n;
    };
    while (o < outBytes) {
        while (bits < width && pos < inBytes) {
            acc = (acc << 8) | in[pos++];
            bits += 8;
        }
        if (bits < width) break;
        const int code = static_cast<int>((acc >> (bits - width)) & ((1u << width) - 1));
        bits -= width;
        if (code == kEnd) break;
        if (code == kClear) {
            width = 9;
            next = kFirst;
            prev = -1;
            continue;
        }
        if (prev < 0) {
            if (code > 255) return false;
            emit(code);
            prev = code;
            continue;
        }
        if (code > next || (code == next && next >= kTable)) return false;
        if (next < kTable) {
            // code == next is the string being defined: prev's string plus its own first byte.
            prefix[next] = static_cast<uint16_t>(prev);
            suffix[next] = first[code == next ? prev : code];
            first[next] = first[prev];
            length[next] = static_cast<uint16_t>(length[prev] + 1);
            ++next;
        }
        emit(code);
        prev = code;
        if (next >= (1 << width) - 1 && width < 12) ++width;
    }
    return o >= outBytes;
}

}  // namespace

Result<Layout> walk(const std::string& path) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile in, RandomAccessFile::open(path));
    const uint64_t size = in.size();
    auto readAt = [&](uint64_t at, void* out, uint64_t n) {
        return at <= size && n <= size - at && in.readAt(at, out, static_cast<size_t>(n)).ok();
    };
    unsigned char h[16] = {};
    if (!readAt(0, h, 8)) return corrupt(path + ": truncated TIFF header");
    const bool big = h[0] == 'M';
    if (!((h[0] == 'I' && h[1] == 'I') || (h[0] == 'M' && h[1] == 'M')))
        return corrupt(path + ": not a TIFF file (no II or MM byte-order mark)");
    const uint64_t version = readUnsigned(h + 2, 2, big);
    const bool bigTiff = version == 43;
    if (version != 42 && !bigTiff)
        return corrupt(path + ": not a TIFF file (version " + std::to_string(version) + ")");
    if (bigTiff && !readAt(0, h, 16)) return corrupt(path + ": truncated BigTIFF header");
    const int countBytes = bigTiff ? 8 : 2, entryBytes = bigTiff ? 20 : 12,
              valueBytes = bigTiff ? 8 : 4;
    uint64_t ifd = bigTiff ? readUnsigned(h + 8, 8, big) : readUnsigned(h + 4, 4, big);
    Layout out;
    out.bigEndian = big;
    out.direct = true;
    out.stripBegin.push_back(0);
    std::vector<unsigned char> entries, values;
    std::vector<uint64_t> arrays[2];
    while (ifd != 0) {
        const std::string page = "page " + std::to_string(out.pages);
        if (ifd < 8 || ifd >= size)
            return corrupt(path + ": truncated TIFF: the directory of " + page + " at byte " +
                           std::to_string(ifd) + " is past the end of the file (" +
                           std::to_string(size) + " bytes)");
        unsigned char c[8] = {};
        if (!readAt(ifd, c, countBytes)) return corrupt(path + ": truncated TIFF in " + page);
        const uint64_t count = readUnsigned(c, countBytes, big);
        if (count == 0 || count > 4096)
            return corrupt(path + ": TIFF directory of " + page + " has " + std::to_string(count) +
                           " entries");
        entries.resize(static_cast<size_t>(count) * entryBytes + valueBytes);
        if (!readAt(ifd + countBytes, entries.data(), entries.size()))
            return corrupt(path + ": truncated TIFF: the directory of " + page +
                           " runs past the end of the file");
        PageShape shape;
        // Offsets and byte counts of the strips or tiles, each either inline or an array.
        arrays[0].clear();
        arrays[1].clear();
        for (uint64_t k = 0; k < count; ++k) {
            const unsigned char* e = entries.data() + k * entryBytes;
            const uint64_t tag = readUnsigned(e, 2, big), type = readUnsigned(e + 2, 2, big);
            const uint64_t n = readUnsigned(e + 4, bigTiff ? 8 : 4, big);
            const unsigned char* v = e + (bigTiff ? 12 : 8);
            const int es = integerSize(type);
            const int which = tag == 273 || tag == 324 ? 0 : tag == 279 || tag == 325 ? 1 : -1;
            if (which >= 0) {
                shape.tiled |= tag == 324 || tag == 325;
                if ((type != 3 && type != 4 && type != 16) || n == 0 || n > size)
                    return corrupt(path + ": bad strip table in " + page);
                const unsigned char* src = v;
                if (n * es > static_cast<uint64_t>(valueBytes)) {
                    values.resize(static_cast<size_t>(n * es));
                    if (!readAt(readUnsigned(v, valueBytes, big), values.data(), values.size()))
                        return corrupt(path + ": truncated TIFF: the strip table of " + page +
                                       " is past the end of the file");
                    src = values.data();
                }
                for (uint64_t i = 0; i < n; ++i)
                    arrays[which].push_back(readUnsigned(src + i * es, es, big));
                continue;
            }
            uint64_t* field = nullptr;
            switch (tag) {
                case 256:
                    field = &shape.width;
                    break;
                case 257:
                    field = &shape.height;
                    break;
                case 258:
                    field = &shape.bitsPerSample;
                    break;
                case 259:
                    field = &shape.compression;
                    break;
                case 262:
                    field = &shape.photometric;
                    break;
                case 266:
                    field = &shape.fillOrder;
                    break;
                case 277:
                    field = &shape.samplesPerPixel;
                    break;
                case 278:
                    field = &shape.rowsPerStrip;
                    break;
                case 317:
                    field = &shape.predictor;
                    break;
                case 339:
                    field = &shape.sampleFormat;
                    break;
                case 32997:
                    field = &shape.depth;
                    break;
                case 322:
                case 323:
                    shape.tiled = true;
                    break;
                default:
                    break;
            }
            if (!field) continue;
            // Per-sample tags (bits, format) hold one value only on a one-sample page; a page
            // with more goes to libtiff.
            if (es && n == 1)
                *field = readUnsigned(v, es, big);
            else
                shape.oddTag = true;
        }
        if (out.pages == 0) {
            out.first = shape;
            out.depth = static_cast<int64_t>(shape.depth);
        }
        if (arrays[0].size() != arrays[1].size())
            return corrupt(path + ": TIFF " + page + " has " + std::to_string(arrays[0].size()) +
                           " strip offsets but " + std::to_string(arrays[1].size()) +
                           " byte counts");
        for (size_t i = 0; i < arrays[0].size(); ++i)
            if (arrays[0][i] > size || arrays[1][i] > size - arrays[0][i])
                return corrupt(path + ": truncated TIFF: strip " + std::to_string(i) + " of " +
                               page + " needs bytes up to " +
                               std::to_string(arrays[0][i] + arrays[1][i]) + ", file has " +
                               std::to_string(size));
        // Old-style LZW (LSB-first, before TIFF 6) is told by its first bytes; libtiff reads it.
        if (out.direct && shape.compression == 5 && !arrays[0].empty() && arrays[1][0] >= 2) {
            unsigned char lzw[2] = {};
            if (readAt(arrays[0][0], lzw, 2) && lzw[0] == 0 && (lzw[1] & 1)) shape.compression = 0;
        }
        if (out.direct) {
            const uint64_t rps = std::min(shape.rowsPerStrip, std::max<uint64_t>(shape.height, 1));
            const bool fits = decodable(shape) && shape.sameAs(out.first) &&
                              shape.compression == out.first.compression &&
                              shape.predictor == out.first.predictor &&
                              std::min(shape.rowsPerStrip, shape.height) ==
                                  std::min(out.first.rowsPerStrip, out.first.height) &&
                              arrays[0].size() == (shape.height + rps - 1) / rps;
            // Tables that share bytes (possible only in a hostile file) could make these
            // arrays larger than the file; such a file goes to libtiff, which reads one page.
            if (!fits || out.offsets.size() + arrays[0].size() > size / 2 + 2 * (out.pages + 1)) {
                out.direct = false;
                out.stripBegin.clear();
                out.offsets.clear();
                out.byteCounts.clear();
            } else {
                out.offsets.insert(out.offsets.end(), arrays[0].begin(), arrays[0].end());
                out.byteCounts.insert(out.byteCounts.end(), arrays[1].begin(), arrays[1].end());
                out.stripBegin.push_back(out.offsets.size());
            }
        }
        ++out.pages;
        const uint64_t next = readUnsigned(entries.data() + count * entryBytes, valueBytes, big);
        // Every writer we know puts directories in increasing order; a pointer backwards is
        // taken as a loop.
        if (next != 0 && next <= ifd)
            return corrupt(path + ": TIFF directory of page " + std::to_string(out.pages) +
                           " points backwards (a loop)");
        ifd = next;
    }
    if (out.pages == 0) out.direct = false;
    return out;
}

Status decodeStrip(const RandomAccessFile& file, const Layout& layout, int64_t page, uint64_t strip,
                   unsigned char* out, std::vector<unsigned char>& scratch) {
    const PageShape& s = layout.first;
    const uint64_t rps = layout.rowsPerStrip();
    const uint64_t rows = std::min(rps, s.height - strip * rps);
    const uint64_t want = rows * layout.rowBytes();
    const size_t k = static_cast<size_t>(layout.stripBegin[static_cast<size_t>(page)] + strip);
    const uint64_t at = layout.offsets[k], stored = layout.byteCounts[k];
    const std::string where = "strip " + std::to_string(strip) + " of page " + std::to_string(page);
    if (s.compression == 1) {
        if (stored < want)
            return corrupt(file.path() + ": TIFF " + where + " holds " + std::to_string(stored) +
                           " bytes, its rows need " + std::to_string(want));
        VS_RETURN_IF_ERROR(file.readAt(at, out, static_cast<size_t>(want)));
    } else {
        scratch.resize(static_cast<size_t>(stored));
        VS_RETURN_IF_ERROR(file.readAt(at, scratch.data(), scratch.size()));
        if (s.compression == 5) {
            if (!lzwDecode(scratch.data(), scratch.size(), out, static_cast<size_t>(want)))
                return corrupt(file.path() + ": TIFF " + where +
                               " does not decode to its rows (LZW data cut short or corrupt)");
        } else if (!inflateExact(scratch.data(), scratch.size(), out, static_cast<size_t>(want))) {
            return corrupt(file.path() + ": TIFF " + where +
                           " does not inflate to its rows (deflate data cut short or corrupt)");
        }
    }
    const size_t es = static_cast<size_t>(layout.bytesPerSample());
    if (layout.bigEndian && es > 1) byteSwap(out, static_cast<size_t>(want), es);
    if (s.predictor == 2) {
        switch (es) {
            case 1:
                undoHorizontalDifference<uint8_t>(out, rows, s.width);
                break;
            case 2:
                undoHorizontalDifference<uint16_t>(out, rows, s.width);
                break;
            case 4:
                undoHorizontalDifference<uint32_t>(out, rows, s.width);
                break;
            default:
                undoHorizontalDifference<uint64_t>(out, rows, s.width);
                break;
        }
    }
    return Status::Ok();
}

}  // namespace vs::io::tiff
