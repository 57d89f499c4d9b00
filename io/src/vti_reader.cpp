// VTK XML ImageData (.vti) reader: one piece, one scalar point-data array, appended (raw or base64)
// or inline binary, uncompressed or zlib blocks. Slabs decode only the blocks they overlap.
//
// Layout (VTK's vtkXMLWriter): every binary array starts with a header of header_type integers in
// the file's byte order. Uncompressed: [byteCount] then the bytes — in base64 the header and the
// data form one encoded chunk. Compressed: [nblocks, blockSize, lastBlockSize, compSize_0 ..
// compSize_{n-1}] then the zlib streams back to back — in base64 the header is its own chunk and
// the concatenated blocks a second one, so block i starts at decoded byte sum(compSize_<i) of the
// second chunk and can be reached without decoding what precedes it.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "base64.h"
#include "file_util.h"
#include "gzip_stream.h"
#include "readers.h"
#include "volstream/core/parallel_for.h"
#include "xml_lite.h"

namespace vs::io {

namespace {

/// deflate cannot expand data by more than ~1032:1; a header claiming more is lying.
constexpr uint64_t kMaxDeflateRatio = 1032;
/// Compressed bytes read with one pread when a slab spans many blocks.
constexpr uint64_t kReadGroupBytes = uint64_t(4) << 20;
/// Threads that inflate a run's blocks: zlib inflates at a few hundred MB/s per thread, so a few
/// threads keep up with a disk.
constexpr unsigned kMaxInflateThreads = 8;
/// Base64 characters decoded per step (a multiple of 4).
constexpr size_t kBase64StepChars = size_t(1) << 20;

bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

/// One <DataArray> of <PointData>, as the header describes it.
struct ArrayDesc {
    std::string name;
    std::string type;
    std::string format;  // "appended", "binary", "ascii"
    int64_t components = 1;
    std::optional<uint64_t> offset;  // appended: offset after the '_'
    std::optional<int64_t> tuples;   // NumberOfTuples, when written
    uint64_t contentBegin = 0;       // inline: bytes between the start and end tags
    uint64_t contentEnd = 0;
    bool contentComplete = false;  // inline: the closing tag was found
};

/// Everything the XML header says that the reader needs.
struct VtiHeader {
    Endian endian = Endian::kLittle;
    int headerBytes = 4;  // UInt32 or UInt64
    bool zlib = false;
    std::array<int64_t, 6> extent{};
    std::array<double, 3> origin{0, 0, 0};
    std::array<double, 3> spacing{1, 1, 1};
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
    std::optional<std::string> scalars;
    std::vector<ArrayDesc> arrays;
    int pieces = 0;
    std::optional<std::array<int64_t, 6>> pieceExtent;
    int cellArrays = 0;
    bool appended = false;
    bool appendedBase64 = false;
    uint64_t appendedStart = 0;  // file offset just past the '_'
};

uint64_t loadUInt(const unsigned char* p, int bytes, Endian endian) {
    uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) {
        const int shift = endian == Endian::kLittle ? 8 * i : 8 * (bytes - 1 - i);
        v |= static_cast<uint64_t>(p[i]) << shift;
    }
    return v;
}

/// Bytes of the base64 stream or file that hold an array, with random access to decoded bytes.
/// Raw: decoded byte k is file byte base + k. Base64: decoded byte k lives in the 4-character
/// group k / 3 of the chunk starting at base (in the file, or in `text` when the inline content
/// had to be stripped of whitespace).
class EncodedStream {
  public:
    EncodedStream() = default;
    EncodedStream(const RandomAccessFile* file, bool base64, uint64_t base, uint64_t limit,
                  const std::string* text)
        : m_file(file), m_base64(base64), m_base(base), m_limit(limit), m_text(text) {}

    /// Decoded bytes available before the limit (for base64, an upper bound up to padding).
    uint64_t capacity() const { return m_base64 ? (m_limit - m_base) / 4 * 3 : m_limit - m_base; }

    /// Reads decoded bytes [off, off + n) into out. Errors name `what`.
    Status read(uint64_t off, uint64_t n, unsigned char* out, const std::string& what) {
        if (n == 0) return Status::Ok();
        if (off + n > capacity())
            return corrupt(what + " is truncated: needs " + std::to_string(off + n) +
                           " bytes, only " + std::to_string(capacity()) + " are stored");
        if (!m_base64) return m_file->readAt(m_base + off, out, static_cast<size_t>(n));
        uint64_t group = off / 3;
        size_t skip = static_cast<size_t>(off % 3);
        const uint64_t endGroup = (off + n + 2) / 3;
        uint64_t done = 0;
        while (group < endGroup) {
            const uint64_t groups = std::min<uint64_t>(endGroup - group, kBase64StepChars / 4);
            const size_t chars = static_cast<size_t>(groups * 4);
            const char* src = nullptr;
            if (m_text) {
                src = m_text->data() + (m_base + group * 4);
            } else {
                m_chars.resize(chars);
                VS_RETURN_IF_ERROR(m_file->readAt(m_base + group * 4, m_chars.data(), chars));
                src = m_chars.data();
            }
            m_bytes.resize(base64MaxDecodedSize(chars));
            const std::optional<size_t> got = base64Decode(src, chars, m_bytes.data());
            if (!got)
                return corrupt(what + ": invalid base64 near character " +
                               std::to_string(group * 4) + " of its chunk");
            const uint64_t take = std::min<uint64_t>(n - done, *got > skip ? *got - skip : 0);
            if (take == 0 || (take < n - done && *got < m_bytes.size()))
                return corrupt(what + ": base64 data ends early (padding inside the data)");
            std::memcpy(out + done, m_bytes.data() + skip, static_cast<size_t>(take));
            done += take;
            skip = 0;
            group += groups;
        }
        return Status::Ok();
    }

  private:
    const RandomAccessFile* m_file = nullptr;
    bool m_base64 = false;
    uint64_t m_base = 0;
    uint64_t m_limit = 0;
    const std::string* m_text = nullptr;
    std::vector<char> m_chars;
    std::vector<unsigned char> m_bytes;
};

class VtiSource final : public VolumeSource {
  public:
    VtiSource(std::string path, VolumeInfo info, RandomAccessFile file, Endian endian)
        : VolumeSource(std::move(path), std::move(info)),
          m_file(std::move(file)),
          m_swap(endian != kHostEndian && scalarSize(m_info.type) > 1) {}

    /// Sets up reading from the array at `pos` (a file offset, or an offset into `text`), whose
    /// encoded bytes end at `limit`. Validates the binary header against what is stored.
    Status init(bool base64, bool zlib, int headerBytes, Endian endian, uint64_t pos,
                uint64_t limit, std::string text);
    /// ASCII arrays are parsed whole at open into native samples.
    Status initAscii(std::string text, const std::string& arrayName);

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override;
    Status readBoxNative(const Box3& box, void* out) override;

    const RandomAccessFile& file() const { return m_file; }

  private:
    /// Reads decoded sample bytes [off, off + n) of the array, without byte swapping.
    Status readBytes(uint64_t off, uint64_t n, unsigned char* out);
    Status readBlocks(uint64_t off, uint64_t n, unsigned char* out);
    /// Inflates blocks [first, last) of the compressed run that starts at block runStart, all
    /// inside the request [off, ...), into out (in parallel).
    Status inflateWhole(uint64_t first, uint64_t last, uint64_t runStart, uint64_t off,
                        unsigned char* out);
    /// Inflates block b (partly inside [off, end)) into the cache and copies its part out.
    Status inflatePartial(uint64_t b, uint64_t runStart, uint64_t off, uint64_t end,
                          unsigned char* out);
    uint64_t blockBytes(uint64_t b) const {
        return b + 1 == m_blockCount && m_lastBlockBytes != 0 ? m_lastBlockBytes : m_blockBytes;
    }
    std::string blockName(uint64_t b) const {
        return m_path + ": zlib block " + std::to_string(b) + " of " + std::to_string(m_blockCount);
    }

    RandomAccessFile m_file;
    bool m_swap = false;
    std::string m_text;  // inline base64 content with whitespace removed, when it had any
    EncodedStream m_stream;
    uint64_t m_dataOffset = 0;           // uncompressed: where samples start in the decoded stream
    std::vector<unsigned char> m_ascii;  // ascii arrays: all samples, host order

    bool m_zlib = false;
    uint64_t m_blockCount = 0, m_blockBytes = 0, m_lastBlockBytes = 0;
    std::vector<uint64_t> m_blockStart;  // prefix sums of compressed sizes, m_blockCount + 1
    int64_t m_cachedBlock = -1;          // the one block kept inflated between calls
    std::vector<unsigned char> m_cache;
    std::vector<unsigned char> m_compressed;
    std::unique_ptr<WorkerPool> m_pool;  // inflates whole blocks, started on first use
};

Status VtiSource::init(bool base64, bool zlib, int headerBytes, Endian endian, uint64_t pos,
                       uint64_t limit, std::string text) {
    m_zlib = zlib;
    m_text = std::move(text);
    const std::string* textPtr = m_text.empty() ? nullptr : &m_text;
    if (textPtr) limit = m_text.size();
    const std::string what = m_path + ": array " + m_info.arrayName;
    if (pos > limit)
        return fail(StatusCode::kCorrupt,
                    "array data offset " + std::to_string(pos) + " is past the end of the data");
    const uint64_t raw = m_info.rawBytes();
    const int hb = headerBytes;
    if (!zlib) {
        m_stream = EncodedStream(&m_file, base64, pos, limit, textPtr);
        unsigned char h[8];
        VS_RETURN_IF_ERROR(m_stream.read(0, hb, h, what + " header"));
        const uint64_t count = loadUInt(h, hb, endian);
        if (count != raw)
            return fail(StatusCode::kCorrupt,
                        "array " + m_info.arrayName + " header says " + std::to_string(count) +
                            " bytes, but " + toString(m_info.dims) + " " +
                            scalarTypeName(m_info.type) + " samples need " + std::to_string(raw));
        if (hb + raw > m_stream.capacity())
            return fail(StatusCode::kCorrupt,
                        "file is truncated: array " + m_info.arrayName + " needs " +
                            std::to_string(raw) + " bytes, only " +
                            std::to_string(m_stream.capacity() -
                                           std::min<uint64_t>(hb, m_stream.capacity())) +
                            " are stored");
        m_dataOffset = hb;
        m_info.storedBytes = base64 ? base64EncodedSize(hb + raw) : raw;
        m_info.encoding = base64 ? "base64" : "raw";
        return Status::Ok();
    }

    // Compressed: read the fixed part of the header, then the block sizes.
    EncodedStream headerStream(&m_file, base64, pos, limit, textPtr);
    unsigned char fixed[24];
    VS_RETURN_IF_ERROR(headerStream.read(0, 3 * hb, fixed, what + " compression header"));
    m_blockCount = loadUInt(fixed, hb, endian);
    m_blockBytes = loadUInt(fixed + hb, hb, endian);
    m_lastBlockBytes = loadUInt(fixed + 2 * hb, hb, endian);
    // The header must fit in what is stored before we allocate for it.
    if (m_blockCount > headerStream.capacity() / hb)
        return fail(StatusCode::kCorrupt, "array " + m_info.arrayName + " claims " +
                                              std::to_string(m_blockCount) +
                                              " zlib blocks, more than the file can hold");
    if (m_blockBytes == 0 || m_lastBlockBytes > m_blockBytes || m_blockCount == 0)
        return fail(StatusCode::kCorrupt, "array " + m_info.arrayName +
                                              " has an invalid compression header (" +
                                              std::to_string(m_blockCount) + " blocks of " +
                                              std::to_string(m_blockBytes) + " bytes, last " +
                                              std::to_string(m_lastBlockBytes) + ")");
    // Checked before multiplying so a lying header cannot overflow the product.
    const bool fits = m_blockCount - 1 <= raw / m_blockBytes;
    const uint64_t total = fits ? (m_blockCount - 1) * m_blockBytes +
                                      (m_lastBlockBytes ? m_lastBlockBytes : m_blockBytes)
                                : 0;
    if (!fits || total != raw)
        return fail(StatusCode::kCorrupt,
                    "array " + m_info.arrayName + ": " + std::to_string(m_blockCount) +
                        " zlib blocks of " + std::to_string(m_blockBytes) + " bytes (last " +
                        std::to_string(m_lastBlockBytes) + ") do not make the " +
                        std::to_string(raw) + " bytes that " + toString(m_info.dims) + " " +
                        scalarTypeName(m_info.type) + " samples need");
    const uint64_t headerTotal = (3 + m_blockCount) * hb;
    std::vector<unsigned char> header(static_cast<size_t>(headerTotal));
    VS_RETURN_IF_ERROR(
        headerStream.read(0, headerTotal, header.data(), what + " compression header"));
    m_blockStart.assign(m_blockCount + 1, 0);
    for (uint64_t b = 0; b < m_blockCount; ++b) {
        const uint64_t size = loadUInt(header.data() + (3 + b) * hb, hb, endian);
        if (size == 0 || blockBytes(b) / kMaxDeflateRatio > size)
            return fail(StatusCode::kCorrupt,
                        "zlib block " + std::to_string(b) + " of " + std::to_string(m_blockCount) +
                            " claims " + std::to_string(size) + " compressed bytes for " +
                            std::to_string(blockBytes(b)) + " (impossible for zlib)");
        if (size > limit)  // also keeps the prefix sum from overflowing
            return fail(StatusCode::kCorrupt, "zlib block " + std::to_string(b) + " claims " +
                                                  std::to_string(size) +
                                                  " compressed bytes, past the end of the file");
        m_blockStart[b + 1] = m_blockStart[b] + size;
    }
    // The blocks follow the header: directly in raw, as a fresh base64 chunk in base64.
    const uint64_t dataPos = pos + (base64 ? base64EncodedSize(headerTotal) : headerTotal);
    if (dataPos > limit)
        return fail(StatusCode::kCorrupt,
                    "file is truncated inside the compression header of " + m_info.arrayName);
    m_stream = EncodedStream(&m_file, base64, dataPos, limit, textPtr);
    const uint64_t compressed = m_blockStart.back();
    if (compressed > m_stream.capacity())
        return fail(StatusCode::kCorrupt,
                    "zlib block sizes of array " + m_info.arrayName + " add up to " +
                        std::to_string(compressed) + " bytes, past the end of the file (" +
                        std::to_string(m_stream.capacity()) + " bytes stored after the header)");
    m_info.storedBytes = base64 ? base64EncodedSize(compressed) : compressed;
    m_info.encoding = base64 ? "base64+zlib" : "zlib";
    return Status::Ok();
}

template <typename T>
bool parseAsciiValues(std::string_view text, int64_t count, unsigned char* out) {
    int64_t n = 0;
    size_t i = 0;
    T* dst = reinterpret_cast<T*>(out);
    while (true) {
        while (i < text.size() && isSpace(text[i])) ++i;
        if (i >= text.size()) break;
        if (n == count) return false;
        T v{};
        const char* first = text.data() + i;
        if (*first == '+') ++first;
        auto [ptr, ec] = std::from_chars(first, text.data() + text.size(), v);
        if (ec != std::errc() || (ptr < text.data() + text.size() && !isSpace(*ptr))) return false;
        std::memcpy(dst + n, &v, sizeof(T));
        ++n;
        i = static_cast<size_t>(ptr - text.data());
    }
    return n == count;
}

Status VtiSource::initAscii(std::string text, const std::string& arrayName) {
    const int64_t count = m_info.voxelCount();
    m_ascii.resize(static_cast<size_t>(m_info.rawBytes()));
    bool ok = false;
    switch (m_info.type) {
        case ScalarType::kUInt8:
            ok = parseAsciiValues<uint8_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kInt8:
            ok = parseAsciiValues<int8_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kUInt16:
            ok = parseAsciiValues<uint16_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kInt16:
            ok = parseAsciiValues<int16_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kUInt32:
            ok = parseAsciiValues<uint32_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kInt32:
            ok = parseAsciiValues<int32_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kUInt64:
            ok = parseAsciiValues<uint64_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kInt64:
            ok = parseAsciiValues<int64_t>(text, count, m_ascii.data());
            break;
        case ScalarType::kFloat32:
            ok = parseAsciiValues<float>(text, count, m_ascii.data());
            break;
        case ScalarType::kFloat64:
            ok = parseAsciiValues<double>(text, count, m_ascii.data());
            break;
    }
    if (!ok)
        return fail(StatusCode::kCorrupt, "ascii array " + arrayName + " does not hold " +
                                              std::to_string(count) + " valid " +
                                              scalarTypeName(m_info.type) + " values");
    m_swap = false;  // parsed values are already in host order
    m_info.encoding = "ascii";
    m_info.storedBytes = text.size();
    return Status::Ok();
}

Status VtiSource::readBytes(uint64_t off, uint64_t n, unsigned char* out) {
    if (!m_ascii.empty()) {
        std::memcpy(out, m_ascii.data() + off, static_cast<size_t>(n));
        return Status::Ok();
    }
    if (!m_zlib)
        return m_stream.read(m_dataOffset + off, n, out, m_path + ": array " + m_info.arrayName);
    return readBlocks(off, n, out);
}

Status VtiSource::readBlocks(uint64_t off, uint64_t n, unsigned char* out) {
    if (n == 0) return Status::Ok();
    const uint64_t end = off + n;
    const uint64_t last = (end - 1) / m_blockBytes;
    uint64_t b = off / m_blockBytes;
    while (b <= last) {
        if (static_cast<int64_t>(b) == m_cachedBlock) {
            const uint64_t blockBegin = b * m_blockBytes;
            const uint64_t lo = std::max(off, blockBegin);
            const uint64_t hi = std::min(end, blockBegin + blockBytes(b));
            std::memcpy(out + (lo - off), m_cache.data() + (lo - blockBegin),
                        static_cast<size_t>(hi - lo));
            ++b;
            continue;
        }
        // Read the compressed bytes of a run of blocks with one read (~4 MiB at most).
        const uint64_t runStart = b;
        uint64_t runEnd = b + 1;
        while (runEnd <= last && static_cast<int64_t>(runEnd) != m_cachedBlock &&
               m_blockStart[runEnd + 1] - m_blockStart[runStart] <= kReadGroupBytes)
            ++runEnd;
        const uint64_t runBytes = m_blockStart[runEnd] - m_blockStart[runStart];
        m_compressed.resize(static_cast<size_t>(runBytes));
        VS_RETURN_IF_ERROR(m_stream.read(m_blockStart[runStart], runBytes, m_compressed.data(),
                                         blockName(runStart)));
        // Only the request's first and last blocks can be partial; the whole ones between are
        // independent and inflate in parallel. In block order, so the first error is the same.
        auto whole = [&](uint64_t k) {
            return k * m_blockBytes >= off && k * m_blockBytes + blockBytes(k) <= end;
        };
        if (!whole(b)) {
            VS_RETURN_IF_ERROR(inflatePartial(b, runStart, off, end, out));
            ++b;
        }
        const uint64_t wholeEnd = runEnd > b && !whole(runEnd - 1) ? runEnd - 1 : runEnd;
        if (wholeEnd > b) VS_RETURN_IF_ERROR(inflateWhole(b, wholeEnd, runStart, off, out));
        b = wholeEnd;
        if (b < runEnd) {
            VS_RETURN_IF_ERROR(inflatePartial(b, runStart, off, end, out));
            ++b;
        }
    }
    return Status::Ok();
}

Status VtiSource::inflateWhole(uint64_t first, uint64_t last, uint64_t runStart, uint64_t off,
                               unsigned char* out) {
    const size_t count = static_cast<size_t>(last - first);
    std::vector<Status> status(count, Status::Ok());
    auto inflateRange = [&](size_t begin, size_t stop) {
        for (size_t i = begin; i < stop; ++i) {
            const uint64_t b = first + i;
            const unsigned char* comp =
                m_compressed.data() + (m_blockStart[b] - m_blockStart[runStart]);
            const size_t compSize = static_cast<size_t>(m_blockStart[b + 1] - m_blockStart[b]);
            // A whole block inflates straight into the caller's buffer.
            status[i] = inflateBuffer(comp, compSize, out + (b * m_blockBytes - off),
                                      static_cast<size_t>(blockBytes(b)), DeflateFormat::kZlib,
                                      blockName(b));
        }
    };
    if (count < 2) {
        inflateRange(0, count);
    } else {
        if (!m_pool)
            m_pool = std::make_unique<WorkerPool>(std::min(workerCount(0), kMaxInflateThreads));
        parallelFor(*m_pool, count, inflateRange);
    }
    for (const Status& st : status) VS_RETURN_IF_ERROR(st);
    return Status::Ok();
}

Status VtiSource::inflatePartial(uint64_t b, uint64_t runStart, uint64_t off, uint64_t end,
                                 unsigned char* out) {
    const uint64_t blockBegin = b * m_blockBytes;
    const uint64_t size = blockBytes(b);
    const uint64_t lo = std::max(off, blockBegin);
    const uint64_t hi = std::min(end, blockBegin + size);
    const unsigned char* comp = m_compressed.data() + (m_blockStart[b] - m_blockStart[runStart]);
    const size_t compSize = static_cast<size_t>(m_blockStart[b + 1] - m_blockStart[b]);
    // A partial block is kept: the next slab usually starts inside it.
    m_cachedBlock = -1;
    m_cache.resize(static_cast<size_t>(m_blockBytes));
    VS_RETURN_IF_ERROR(inflateBuffer(comp, compSize, m_cache.data(), static_cast<size_t>(size),
                                     DeflateFormat::kZlib, blockName(b)));
    m_cachedBlock = static_cast<int64_t>(b);
    std::memcpy(out + (lo - off), m_cache.data() + (lo - blockBegin), static_cast<size_t>(hi - lo));
    return Status::Ok();
}

Status VtiSource::readSlabNative(int64_t z0, int64_t nz, void* out) {
    VS_RETURN_IF_ERROR(checkSlab(z0, nz));
    const uint64_t slice =
        static_cast<uint64_t>(m_info.dims.sliceCount()) * scalarSize(m_info.type);
    auto* dst = static_cast<unsigned char*>(out);
    VS_RETURN_IF_ERROR(
        readBytes(static_cast<uint64_t>(z0) * slice, static_cast<uint64_t>(nz) * slice, dst));
    if (m_swap) byteSwap(dst, scalarSize(m_info.type), nz * m_info.dims.sliceCount());
    return Status::Ok();
}

Status VtiSource::readBoxNative(const Box3& box, void* out) {
    if (!box.within(m_info.dims)) return fail(StatusCode::kOutOfRange, "box outside the volume");
    if (box.empty()) return Status::Ok();
    const Dims3& d = m_info.dims;
    const Dims3 bs = box.size();
    const uint64_t es = scalarSize(m_info.type);
    const uint64_t rowBytes = static_cast<uint64_t>(bs.x) * es;
    auto* dst = static_cast<unsigned char*>(out);
    auto at = [&](int64_t x, int64_t y, int64_t z) {
        return (static_cast<uint64_t>((z * d.y + y) * d.x + x)) * es;
    };
    // Per z, the rows of the box are one byte span [first row start, last row end). Read spans
    // whole unless the rows are a small part of a big span; then read row by row.
    const uint64_t span = at(box.hi.x, box.hi.y - 1, 0) - at(box.lo.x, box.lo.y, 0);
    const bool rowByRow = span > (uint64_t(16) << 20) && span > 4 * rowBytes * bs.y;
    std::vector<unsigned char> tmp;
    for (int64_t z = box.lo.z; z < box.hi.z; ++z) {
        if (rowByRow) {
            for (int64_t y = box.lo.y; y < box.hi.y; ++y, dst += rowBytes)
                VS_RETURN_IF_ERROR(readBytes(at(box.lo.x, y, z), rowBytes, dst));
            continue;
        }
        if (bs.x == d.x) {  // full rows: the span is exactly the output
            VS_RETURN_IF_ERROR(readBytes(at(0, box.lo.y, z), span, dst));
            dst += span;
            continue;
        }
        tmp.resize(static_cast<size_t>(span));
        VS_RETURN_IF_ERROR(readBytes(at(box.lo.x, box.lo.y, z), span, tmp.data()));
        for (int64_t y = 0; y < bs.y; ++y, dst += rowBytes)
            std::memcpy(dst, tmp.data() + static_cast<uint64_t>(y * d.x) * es,
                        static_cast<size_t>(rowBytes));
    }
    if (m_swap) byteSwap(out, es, box.count());
    return Status::Ok();
}

// ---- Header parsing ------------------------------------------------------------------------

Result<std::array<int64_t, 6>> parseExtent(const std::string& path, const std::string& text,
                                           const char* what) {
    const auto v = parseNumberList(text, 6);
    std::array<int64_t, 6> e{};
    if (!v) return corrupt(path + ": " + what + " \"" + text + "\" is not six integers");
    for (int i = 0; i < 6; ++i) {
        const double x = (*v)[i];
        // Range first: converting a double outside int64 (or NaN) to int64 is undefined.
        if (!(std::abs(x) <= 1e15) || x != std::trunc(x))
            return corrupt(path + ": " + what + " \"" + text + "\" is not six integers");
        e[i] = static_cast<int64_t>(x);
    }
    return e;
}

template <size_t N>
Status parseDoubles(const std::string& path, const XmlTag& tag, const char* key,
                    std::array<double, N>& out) {
    const std::string* text = tag.attribute(key);
    if (!text) return Status::Ok();
    const auto v = parseNumberList(*text, N);
    if (!v)
        return corrupt(path + ": <" + tag.name + "> " + key + "=\"" + *text + "\" is not " +
                       std::to_string(N) + " numbers");
    std::copy(v->begin(), v->end(), out.begin());
    return Status::Ok();
}

Status parseVtkFileTag(const std::string& path, const XmlTag& tag, VtiHeader& h) {
    const std::string* type = tag.attribute("type");
    if (!type || *type != "ImageData")
        return unsupported(path + ": VTK XML file of type " + (type ? *type : "(none)") +
                           ", only ImageData (.vti) is supported");
    if (const std::string* bo = tag.attribute("byte_order")) {
        if (*bo == "LittleEndian")
            h.endian = Endian::kLittle;
        else if (*bo == "BigEndian")
            h.endian = Endian::kBig;
        else
            return corrupt(path + ": unknown byte_order \"" + *bo + "\"");
    }
    if (const std::string* ht = tag.attribute("header_type")) {
        if (*ht == "UInt32")
            h.headerBytes = 4;
        else if (*ht == "UInt64")
            h.headerBytes = 8;
        else
            return unsupported(path + ": header_type \"" + *ht + "\" (expected UInt32 or UInt64)");
    }
    if (const std::string* c = tag.attribute("compressor"); c && !c->empty()) {
        if (*c != "vtkZLibDataCompressor")
            return unsupported(path + ": compressor " + *c +
                               " is not supported (only vtkZLibDataCompressor)");
        h.zlib = true;
    }
    return Status::Ok();
}

Status parseDataArrayTag(const std::string& path, const XmlTag& tag, ArrayDesc& a) {
    if (const std::string* v = tag.attribute("Name")) a.name = *v;
    if (const std::string* v = tag.attribute("type")) a.type = *v;
    a.format = "ascii";  // VTK's default when format is omitted
    if (const std::string* v = tag.attribute("format")) a.format = *v;
    auto parseInt = [&](const char* key, int64_t& out) -> Status {
        const std::string* v = tag.attribute(key);
        if (!v) return Status::Ok();
        const char* first = v->data();
        const char* last = v->data() + v->size();
        while (first < last && isSpace(*first)) ++first;
        while (last > first && isSpace(last[-1])) --last;
        auto [p, ec] = std::from_chars(first, last, out);
        if (ec != std::errc() || p != last || out < 0)
            return corrupt(path + ": DataArray " + a.name + " has " + key + "=\"" + *v +
                           "\", not a non-negative integer");
        return Status::Ok();
    };
    VS_RETURN_IF_ERROR(parseInt("NumberOfComponents", a.components));
    int64_t value = -1;
    VS_RETURN_IF_ERROR(parseInt("NumberOfTuples", value));
    if (value >= 0) a.tuples = value;
    value = -1;
    VS_RETURN_IF_ERROR(parseInt("offset", value));
    if (value >= 0) a.offset = static_cast<uint64_t>(value);
    return Status::Ok();
}

/// Walks the XML up to <AppendedData> (or the end) and collects what the reader needs.
Result<VtiHeader> parseHeader(const RandomAccessFile& file) {
    const std::string& path = file.path();
    XmlTagScanner scanner(
        [&file](uint64_t off, char* buf, size_t n) { return file.readSomeAt(off, buf, n); },
        file.size());
    VtiHeader h;
    constexpr size_t kNone = std::numeric_limits<size_t>::max();
    bool sawVtkFile = false, sawImageData = false, inPointData = false, inPiece = false;
    size_t openArray = kNone;  // an inline point-data array whose closing tag is pending
    for (;;) {
        auto next = scanner.next();
        if (!next.ok()) return next.status().withContext(path);
        if (!next->has_value()) break;
        const XmlTag& tag = **next;
        if (!sawVtkFile) {
            if (tag.name != "VTKFile" || tag.closing)
                return corrupt(path + ": not a VTK XML file (first element is <" + tag.name +
                               ">, expected <VTKFile>)");
            VS_RETURN_IF_ERROR(parseVtkFileTag(path, tag, h));
            sawVtkFile = true;
            continue;
        }
        if (tag.closing) {
            if (tag.name == "VTKFile") break;
            if (tag.name == "PointData") inPointData = false;
            if (tag.name == "Piece") inPiece = false;
            if (tag.name == "DataArray" && openArray != kNone) {
                h.arrays[openArray].contentEnd = tag.begin;
                h.arrays[openArray].contentComplete = true;
                openArray = kNone;
            }
            continue;
        }
        if (tag.name == "ImageData") {
            sawImageData = true;
            const std::string* we = tag.attribute("WholeExtent");
            if (!we) return corrupt(path + ": <ImageData> has no WholeExtent");
            VS_ASSIGN_OR_RETURN(h.extent, parseExtent(path, *we, "WholeExtent"));
            VS_RETURN_IF_ERROR(parseDoubles(path, tag, "Origin", h.origin));
            VS_RETURN_IF_ERROR(parseDoubles(path, tag, "Spacing", h.spacing));
            VS_RETURN_IF_ERROR(parseDoubles(path, tag, "Direction", h.direction));
        } else if (tag.name == "Piece") {
            ++h.pieces;
            inPiece = !tag.selfClosing;
            if (const std::string* pe = tag.attribute("Extent")) {
                VS_ASSIGN_OR_RETURN(auto e, parseExtent(path, *pe, "Piece Extent"));
                if (h.pieces == 1) h.pieceExtent = e;
            }
        } else if (tag.name == "PointData" && inPiece) {
            inPointData = !tag.selfClosing;
            if (const std::string* s = tag.attribute("Scalars")) h.scalars = *s;
        } else if (tag.name == "DataArray") {
            if (!inPointData) {
                if (inPiece) ++h.cellArrays;  // CellData: counted only to explain a refusal
                continue;
            }
            if (h.pieces > 1) continue;
            ArrayDesc a;
            VS_RETURN_IF_ERROR(parseDataArrayTag(path, tag, a));
            a.contentBegin = tag.end;
            h.arrays.push_back(std::move(a));
            if (h.arrays.back().format != "appended") {
                if (tag.selfClosing) {
                    h.arrays.back().contentEnd = tag.end;  // <DataArray .../>: no content
                    h.arrays.back().contentComplete = true;
                } else {
                    openArray = h.arrays.size() - 1;
                }
            }
        } else if (tag.name == "AppendedData") {
            const std::string* enc = tag.attribute("encoding");
            if (!enc || (*enc != "raw" && *enc != "base64"))
                return unsupported(path + ": <AppendedData> encoding \"" +
                                   (enc ? *enc : std::string()) + "\" (expected raw or base64)");
            h.appendedBase64 = *enc == "base64";
            // The data starts after the first '_' following the tag (whitespace may precede it).
            char buf[256];
            VS_ASSIGN_OR_RETURN(size_t got, file.readSomeAt(tag.end, buf, sizeof(buf)));
            size_t i = 0;
            while (i < got && isSpace(buf[i])) ++i;
            if (i >= got || buf[i] != '_')
                return corrupt(path + ": <AppendedData> is not followed by '_' (truncated?)");
            h.appended = true;
            h.appendedStart = tag.end + i + 1;
            break;  // binary from here on
        }
    }
    if (!sawVtkFile) return corrupt(path + ": not a VTK XML file (no <VTKFile> element)");
    if (!sawImageData) return corrupt(path + ": no <ImageData> element (truncated XML?)");
    if (h.pieces == 0) return corrupt(path + ": <ImageData> has no <Piece> (truncated XML?)");
    if (h.pieces > 1)
        return unsupported(path + ": " + std::to_string(h.pieces) +
                           " pieces; only single-piece ImageData is supported");
    return h;
}

std::string arrayNames(const VtiHeader& h) {
    std::string names;
    for (const ArrayDesc& a : h.arrays) names += (names.empty() ? "" : ", ") + a.name;
    return names.empty() ? "none" : names;
}

}  // namespace

Result<std::unique_ptr<VolumeSource>> openVti(const std::string& path, const OpenOptions& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    VS_ASSIGN_OR_RETURN(VtiHeader h, parseHeader(file));

    // Choose the array: the one asked for, else Scalars=, else the first.
    const ArrayDesc* array = nullptr;
    if (!options.arrayName.empty()) {
        for (const ArrayDesc& a : h.arrays)
            if (a.name == options.arrayName) array = &a;
        if (!array)
            return notFound(path + ": no point-data array named \"" + options.arrayName +
                            "\" (arrays: " + arrayNames(h) + ")");
    } else {
        if (h.scalars)
            for (const ArrayDesc& a : h.arrays)
                if (a.name == *h.scalars) array = &a;
        if (!array && !h.arrays.empty()) array = &h.arrays.front();
        if (!array)
            return h.cellArrays > 0 ? unsupported(path +
                                                  ": only cell or field data arrays, no "
                                                  "point data")
                                    : notFound(path + ": no point-data arrays");
    }
    const std::string& name = array->name;
    if (array->components != 1)
        return unsupported(path + ": array " + name + " has " + std::to_string(array->components) +
                           " components; only scalar (1-component) arrays are supported");
    const std::optional<ScalarType> type = parseScalarType(array->type);
    if (!type)
        return unsupported(path + ": array " + name + " has type \"" + array->type +
                           "\" (expected Int8..UInt64, Float32 or Float64)");

    const auto& e = h.extent;
    const Dims3 dims{e[1] - e[0] + 1, e[3] - e[2] + 1, e[5] - e[4] + 1};
    VS_RETURN_IF_ERROR(checkDims(path, dims, options));
    if (h.pieceExtent && *h.pieceExtent != h.extent)
        return unsupported(path + ": the piece covers only part of WholeExtent (a partial piece)");
    if (array->tuples && *array->tuples != dims.count())
        return corrupt(path + ": array " + name +
                       " has NumberOfTuples=" + std::to_string(*array->tuples) +
                       " but the extent holds " + std::to_string(dims.count()) + " points");

    VolumeInfo info;
    info.dims = dims;
    info.type = *type;
    info.spacing = h.spacing;
    info.direction = h.direction;
    // VTK places index (i, j, k) at Origin + Direction * (ijk * Spacing); our voxel 0 is the
    // extent's first index, which need not be 0.
    for (int r = 0; r < 3; ++r) {
        info.origin[r] = h.origin[r];
        for (int c = 0; c < 3; ++c)
            info.origin[r] += h.direction[r * 3 + c] * static_cast<double>(e[2 * c]) * h.spacing[c];
    }
    info.format = "vti";
    info.arrayName = name;
    auto src = std::make_unique<VtiSource>(path, info, std::move(file), h.endian);

    if (array->format == "appended") {
        if (!array->offset) return corrupt(path + ": appended array " + name + " has no offset");
        if (!h.appended)
            return corrupt(path + ": array " + name +
                           " is appended but the file has no <AppendedData> (truncated?)");
        VS_RETURN_IF_ERROR(src->init(h.appendedBase64, h.zlib, h.headerBytes, h.endian,
                                     h.appendedStart + *array->offset, src->file().size(), {}));
        return std::unique_ptr<VolumeSource>(std::move(src));
    }
    if (array->format != "binary" && array->format != "ascii")
        return unsupported(path + ": array " + name + " has format \"" + array->format +
                           "\" (expected appended, binary or ascii)");
    if (!array->contentComplete)
        return corrupt(path + ": file ends inside array " + name + " (no </DataArray>)");
    const RandomAccessFile& f = src->file();
    const uint64_t begin = array->contentBegin, end = array->contentEnd;
    if (array->format == "ascii") {
        if (end - begin > uint64_t(64) * static_cast<uint64_t>(dims.count()) + 4096)
            return corrupt(path + ": ascii array " + name + " is implausibly long");
        std::string text(static_cast<size_t>(end - begin), '\0');
        VS_RETURN_IF_ERROR(f.readAt(begin, text.data(), text.size()));
        VS_RETURN_IF_ERROR(src->initAscii(std::move(text), name));
        return std::unique_ptr<VolumeSource>(std::move(src));
    }
    // Inline base64: trim the surrounding whitespace and read straight from the file, unless the
    // content itself holds whitespace (line-wrapped base64): then decode from a compacted copy.
    uint64_t first = end, last = begin;  // first and one-past-last non-space bytes
    bool inner = false;
    std::vector<char> buf(size_t(1) << 20);
    for (uint64_t pos = begin; pos < end;) {
        const size_t n = static_cast<size_t>(std::min<uint64_t>(buf.size(), end - pos));
        VS_RETURN_IF_ERROR(f.readAt(pos, buf.data(), n));
        for (size_t i = 0; i < n; ++i) {
            if (isSpace(buf[i])) continue;
            if (first == end)
                first = pos + i;
            else if (pos + i != last)
                inner = true;  // a gap between non-space bytes
            last = pos + i + 1;
        }
        pos += n;
    }
    if (first == end) return corrupt(path + ": inline array " + name + " is empty");
    if (!inner) {
        VS_RETURN_IF_ERROR(
            src->init(true, h.zlib, h.headerBytes, h.endian, first, last, std::string()));
    } else {
        std::string compact;
        compact.reserve(static_cast<size_t>(last - first));
        for (uint64_t pos = first; pos < last;) {
            const size_t n = static_cast<size_t>(std::min<uint64_t>(buf.size(), last - pos));
            VS_RETURN_IF_ERROR(f.readAt(pos, buf.data(), n));
            for (size_t i = 0; i < n; ++i)
                if (!isSpace(buf[i])) compact += buf[i];
            pos += n;
        }
        VS_RETURN_IF_ERROR(
            src->init(true, h.zlib, h.headerBytes, h.endian, 0, 0, std::move(compact)));
    }
    return std::unique_ptr<VolumeSource>(std::move(src));
}

const FormatReader& vtiFormat() {
    static const FormatReader kFormat{"VTK XML image",
                                      {".vti"},
                                      [](const unsigned char* head, size_t n) {
                                          // The root element sits in the first few hundred bytes
                                          // (after an XML declaration).
                                          const std::string_view text(
                                              reinterpret_cast<const char*>(head),
                                              std::min<size_t>(n, 352));
                                          return text.find("<VTKFile") != std::string_view::npos;
                                      },
                                      openVti};
    return kFormat;
}

}  // namespace vs::io
