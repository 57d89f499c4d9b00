// Forward-streaming zlib/gzip decoder over a file range (see gzip_stream.h).
#include "gzip_stream.h"

#include <algorithm>
#include <cstring>

namespace vs::io {

namespace {

int windowBits(DeflateFormat format) {
    switch (format) {
        case DeflateFormat::kAuto:
            return 15 + 32;
        case DeflateFormat::kGzip:
            return 15 + 16;
        case DeflateFormat::kZlib:
            return 15;
        case DeflateFormat::kRaw:
            return -15;
    }
    return 15 + 32;
}

// zlib counts in uInt; feed it at most 1 GiB per call so 64-bit sizes never truncate.
constexpr size_t kMaxChunk = size_t(1) << 30;

}  // namespace

GzipStream::GzipStream(std::shared_ptr<const RandomAccessFile> file, const Options& options)
    : m_file(std::move(file)), m_options(options) {
    const uint64_t size = m_file->size();
    const uint64_t start = std::min(options.start, size);
    m_end = options.length > size - start ? size : start + options.length;
    m_inPos = options.start;
    m_options.bufferBytes = std::clamp<size_t>(options.bufferBytes, 4096, kMaxChunk);
}

GzipStream::~GzipStream() {
    if (m_initialised) inflateEnd(&m_zs);
}

Result<std::unique_ptr<GzipStream>> GzipStream::open(const std::string& path,
                                                     const Options& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile f, RandomAccessFile::open(path));
    return open(std::make_shared<const RandomAccessFile>(std::move(f)), options);
}

Result<std::unique_ptr<GzipStream>> GzipStream::open(std::shared_ptr<const RandomAccessFile> file,
                                                     const Options& options) {
    if (!file || !file->isOpen()) return invalidArgument("GzipStream: no open file");
    std::unique_ptr<GzipStream> s(new GzipStream(std::move(file), options));
    VS_RETURN_IF_ERROR(s->init());
    return s;
}

Status GzipStream::init() {
    m_zs = z_stream{};
    const int rc = inflateInit2(&m_zs, windowBits(m_options.format));
    if (rc != Z_OK) return zlibError(rc);
    m_initialised = true;
    return Status::Ok();
}

Status GzipStream::zlibError(int rc) const {
    const std::string where = " at decompressed byte " + std::to_string(m_position);
    const std::string detail = m_zs.msg ? std::string(": ") + m_zs.msg : std::string();
    switch (rc) {
        case Z_MEM_ERROR:
            return resourceExhausted(path() + ": out of memory in zlib");
        case Z_DATA_ERROR:
        case Z_NEED_DICT:
            return corrupt(path() + ": corrupt compressed data" + where + detail);
        default:
            return ioError(path() + ": zlib error " + std::to_string(rc) + where + detail);
    }
}

Status GzipStream::fillInput() {
    if (m_inPos >= m_end) return Status::Ok();
    if (m_in.empty()) m_in.resize(m_options.bufferBytes);
    const size_t want = static_cast<size_t>(std::min<uint64_t>(m_in.size(), m_end - m_inPos));
    VS_ASSIGN_OR_RETURN(const size_t got, m_file->readSomeAt(m_inPos, m_in.data(), want));
    if (got == 0) m_end = m_inPos;  // the file shrank under us: treat as its end
    m_inPos += got;
    m_zs.next_in = m_in.data();
    m_zs.avail_in = static_cast<uInt>(got);
    return Status::Ok();
}

Result<bool> GzipStream::nextMemberFollows() {
    if (m_options.format != DeflateFormat::kGzip && m_options.format != DeflateFormat::kAuto)
        return false;
    // Offset in the file of the first byte zlib has not consumed.
    const uint64_t next = m_inPos - m_zs.avail_in;
    if (next + 2 > m_end) return false;
    unsigned char magic[2];
    VS_RETURN_IF_ERROR(m_file->readAt(next, magic, 2));
    // pigz/bgzip write several members; anything else after a member (padding) is ignored.
    return magic[0] == 0x1f && magic[1] == 0x8b;
}

Result<size_t> GzipStream::readSome(void* out, size_t n) {
    auto* dst = static_cast<Bytef*>(out);
    size_t produced = 0;
    while (produced < n && !m_finished) {
        if (m_zs.avail_in == 0) {
            VS_RETURN_IF_ERROR(fillInput());
            if (m_zs.avail_in == 0)
                return corrupt(path() + ": compressed data is truncated (it ends after " +
                               std::to_string(m_position) + " decompressed bytes)");
        }
        const size_t want = std::min(n - produced, kMaxChunk);
        m_zs.next_out = dst + produced;
        m_zs.avail_out = static_cast<uInt>(want);
        const int rc = inflate(&m_zs, Z_NO_FLUSH);
        const size_t got = want - m_zs.avail_out;
        produced += got;
        m_position += got;
        m_decoded += got;
        if (rc == Z_STREAM_END) {
            VS_ASSIGN_OR_RETURN(const bool more, nextMemberFollows());
            if (more) {
                if (inflateReset(&m_zs) != Z_OK) return zlibError(Z_STREAM_ERROR);
            } else {
                m_finished = true;
            }
        } else if (rc == Z_BUF_ERROR) {
            // No progress without more input; anything else means zlib is stuck.
            if (m_zs.avail_in != 0 && got == 0) return zlibError(rc);
        } else if (rc != Z_OK) {
            return zlibError(rc);
        }
    }
    return produced;
}

Status GzipStream::read(void* out, size_t n) {
    VS_ASSIGN_OR_RETURN(const size_t got, readSome(out, n));
    if (got != n)
        return corrupt(path() + ": compressed data ends after " + std::to_string(m_position) +
                       " decompressed bytes, " + std::to_string(n - got) +
                       " bytes short of what was wanted");
    return Status::Ok();
}

Status GzipStream::skip(uint64_t n) {
    if (n == 0) return Status::Ok();
    if (m_scratch.empty()) m_scratch.resize(size_t(1) << 20);
    while (n > 0) {
        const size_t chunk = static_cast<size_t>(std::min<uint64_t>(n, m_scratch.size()));
        VS_RETURN_IF_ERROR(read(m_scratch.data(), chunk));
        n -= chunk;
    }
    return Status::Ok();
}

Status GzipStream::restart() {
    if (inflateReset(&m_zs) != Z_OK) return zlibError(Z_STREAM_ERROR);
    m_inPos = m_options.start;
    m_zs.next_in = nullptr;
    m_zs.avail_in = 0;
    m_position = 0;
    m_finished = false;
    return Status::Ok();
}

Status GzipStream::seek(uint64_t pos) {
    if (pos < m_position) VS_RETURN_IF_ERROR(restart());
    return skip(pos - m_position);
}

Status inflateBuffer(const void* in, size_t inSize, void* out, size_t outSize, DeflateFormat format,
                     const std::string& what) {
    z_stream zs{};
    if (inflateInit2(&zs, windowBits(format)) != Z_OK)
        return resourceExhausted(what + ": cannot initialise zlib");
    const auto* src = static_cast<const Bytef*>(in);
    auto* dst = static_cast<Bytef*>(out);
    size_t inDone = 0, outDone = 0;
    int rc = Z_OK;
    unsigned char extra = 0;  // a one-byte sink that detects output beyond outSize
    bool overflow = false;
    while (true) {
        if (zs.avail_in == 0 && inDone < inSize) {
            const size_t chunk = std::min(inSize - inDone, kMaxChunk);
            zs.next_in = const_cast<Bytef*>(src + inDone);
            zs.avail_in = static_cast<uInt>(chunk);
            inDone += chunk;
        }
        const bool sink = outDone == outSize;
        const size_t want = sink ? 1 : std::min(outSize - outDone, kMaxChunk);
        zs.next_out = sink ? &extra : dst + outDone;
        zs.avail_out = static_cast<uInt>(want);
        rc = inflate(&zs, Z_NO_FLUSH);
        const size_t got = want - zs.avail_out;
        if (sink && got > 0) {
            overflow = true;
            break;
        }
        outDone += got;
        if (rc == Z_STREAM_END) break;
        if (rc == Z_BUF_ERROR) {
            if (zs.avail_in == 0 && inDone == inSize) break;  // the input ran out
            if (zs.avail_in != 0 && got == 0) break;          // zlib is stuck
        }
        if (rc != Z_OK && rc != Z_BUF_ERROR) break;
    }
    const std::string msg = zs.msg ? std::string(": ") + zs.msg : std::string();
    inflateEnd(&zs);
    if (overflow)
        return corrupt(what + ": compressed data decodes to more than the expected " +
                       std::to_string(outSize) + " bytes");
    if (rc == Z_STREAM_END) {
        if (outDone != outSize)
            return corrupt(what + ": compressed data decodes to " + std::to_string(outDone) +
                           " bytes, expected " + std::to_string(outSize));
        return Status::Ok();
    }
    if (rc == Z_BUF_ERROR || rc == Z_OK)
        return corrupt(what + ": compressed data is truncated (decoded " + std::to_string(outDone) +
                       " of " + std::to_string(outSize) + " bytes)");
    if (rc == Z_MEM_ERROR) return resourceExhausted(what + ": out of memory in zlib");
    return corrupt(what + ": corrupt compressed data after " + std::to_string(outDone) +
                   " decoded bytes" + msg);
}

}  // namespace vs::io
