// The shared VolumeSource of raw, NRRD and NIfTI: pread for raw samples, streaming gzip otherwise.
#include "payload_source.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "file_util.h"
#include "gzip_stream.h"

namespace vs::io {

namespace {

// Raw data sets split into many files (one per slice) would exhaust descriptors if all stayed
// open; a few stay open, most recently used first.
constexpr size_t kMaxOpenFiles = 8;

class PayloadSource final : public VolumeSource {
  public:
    PayloadSource(std::string path, VolumeInfo info, int64_t fileTimeSteps, PayloadLayout layout,
                  std::vector<uint64_t> dataOffsets)
        : VolumeSource(std::move(path), std::move(info), fileTimeSteps),
          m_layout(std::move(layout)),
          m_dataOffsets(std::move(dataOffsets)),
          m_rowBytes(static_cast<uint64_t>(m_info.dims.x) * scalarSize(m_info.type)) {}

    uint64_t decodedBytes() const override {
        return m_decodedBefore + (m_gzip ? m_gzip->decodedBytes() : 0);
    }

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        if (!m_layout.gzip) return decodeSlices(z0, nz, static_cast<unsigned char*>(out));
        return readGzipSlab(z0, nz, static_cast<unsigned char*>(out));
    }

    Status readBoxNative(const Box3& box, void* out) override {
        if (!box.within(m_info.dims))
            return fail(StatusCode::kOutOfRange, "box outside the volume");
        if (box.empty()) return Status::Ok();
        if (m_layout.gzip) return readGzipBox(box, static_cast<unsigned char*>(out));
        const Dims3 bs = box.size();
        const Dims3 d = m_info.dims;
        auto* dst = static_cast<unsigned char*>(out);
        if (bs.x == d.x && bs.y == d.y) return readSlabNative(box.lo.z, bs.z, out);
        const size_t es = scalarSize(m_info.type);
        const uint64_t outRowBytes = static_cast<uint64_t>(bs.x) * es;
        const uint64_t xOffset = static_cast<uint64_t>(box.lo.x) * es;
        // Reading the bytes between the box's rows is cheaper than a syscall per row while the gap
        // is small (page-cache copies run at GB/s, a pread costs a few microseconds).
        const bool span = m_rowBytes - outRowBytes <= kMaxGapBytes;
        for (int64_t z = box.lo.z; z < box.hi.z; ++z) {
            int64_t row = m_layout.firstRow + z * d.y + box.lo.y;
            int64_t left = bs.y;
            while (left > 0) {
                // The run of box rows that lie in one file.
                const size_t fi = static_cast<size_t>(row / m_layout.rowsPerFile);
                const int64_t local = row % m_layout.rowsPerFile;
                const int64_t n = std::min(left, m_layout.rowsPerFile - local);
                VS_ASSIGN_OR_RETURN(const RandomAccessFile* f, rawFile(fi));
                const uint64_t at = m_dataOffsets[fi] + static_cast<uint64_t>(local) * m_rowBytes;
                if (bs.x == d.x) {
                    VS_RETURN_IF_ERROR(f->readAt(at, dst, static_cast<size_t>(n * m_rowBytes)));
                    dst += n * m_rowBytes;
                } else if (span) {
                    const size_t bytes = static_cast<size_t>((n - 1) * m_rowBytes + outRowBytes);
                    m_scratch.resize(bytes);
                    VS_RETURN_IF_ERROR(f->readAt(at + xOffset, m_scratch.data(), bytes));
                    for (int64_t r = 0; r < n; ++r, dst += outRowBytes)
                        std::memcpy(dst, m_scratch.data() + r * m_rowBytes, outRowBytes);
                } else {
                    for (int64_t r = 0; r < n; ++r, dst += outRowBytes)
                        VS_RETURN_IF_ERROR(
                            f->readAt(at + r * m_rowBytes + xOffset, dst, outRowBytes));
                }
                row += n;
                left -= n;
            }
        }
        swapIfNeeded(out, box.count());
        return Status::Ok();
    }

  private:
    static constexpr uint64_t kMaxGapBytes = 16 << 10;
    /// Decoded slices a gzip source keeps, so that overlapping slabs (halos) and bricks that share
    /// a z-range do not restart the stream.
    static constexpr uint64_t kCacheBytes = uint64_t(64) << 20;
    static constexpr int64_t kTailSlices = 8;

    uint64_t sliceBytes() const { return m_rowBytes * static_cast<uint64_t>(m_info.dims.y); }
    int64_t cacheCapacity() const {
        return std::max<int64_t>(1, static_cast<int64_t>(kCacheBytes / sliceBytes()));
    }

    void swapIfNeeded(void* data, int64_t count) const {
        if (m_layout.endian != kHostEndian) byteSwap(data, scalarSize(m_info.type), count);
    }

    // Slices [z0, z0 + nz) from the files, in host byte order.
    Status decodeSlices(int64_t z0, int64_t nz, unsigned char* out) {
        const int64_t y = m_info.dims.y;
        VS_RETURN_IF_ERROR(readRows(m_layout.firstRow + z0 * y, nz * y, out));
        swapIfNeeded(out, nz * m_info.dims.sliceCount());
        return Status::Ok();
    }

    // Slices at the front of [z0, z0 + nz) come from the cache; the rest are decoded straight
    // into `out`, and the last few are kept for the next, possibly overlapping, read.
    Status readGzipSlab(int64_t z0, int64_t nz, unsigned char* out) {
        const uint64_t sb = sliceBytes();
        int64_t z = z0;
        if (z >= m_cacheZ0 && z < m_cacheZ0 + m_cacheNz) {
            const int64_t n = std::min(m_cacheZ0 + m_cacheNz, z0 + nz) - z;
            std::memcpy(out, m_cache.data() + (z - m_cacheZ0) * sb, n * sb);
            z += n;
        }
        if (z == z0 + nz) return Status::Ok();
        VS_RETURN_IF_ERROR(decodeSlices(z, z0 + nz - z, out + (z - z0) * sb));
        const int64_t keep = std::min({kTailSlices, cacheCapacity(), z0 + nz - z});
        m_cache.resize(keep * sb);
        std::memcpy(m_cache.data(), out + (z0 + nz - keep - z0) * sb, keep * sb);
        m_cacheZ0 = z0 + nz - keep;
        m_cacheNz = keep;
        return Status::Ok();
    }

    // Bricks are read x and y first within one z-range: decode the range once into the cache
    // (reusing the slices it already holds) and cut every box of that range from it.
    Status readGzipBox(const Box3& box, unsigned char* out) {
        const Dims3 bs = box.size();
        if (bs.z > cacheCapacity()) return VolumeSource::readBoxNative(box, out);
        const uint64_t sb = sliceBytes();
        const int64_t cacheEnd = m_cacheZ0 + m_cacheNz;
        if (box.lo.z < m_cacheZ0 || box.hi.z > cacheEnd) {
            int64_t reuse = 0;
            if (box.lo.z >= m_cacheZ0 && box.lo.z < cacheEnd) {
                reuse = cacheEnd - box.lo.z;
                std::memmove(m_cache.data(), m_cache.data() + (box.lo.z - m_cacheZ0) * sb,
                             reuse * sb);
            }
            m_cache.resize(bs.z * sb);
            m_cacheZ0 = box.lo.z;
            m_cacheNz = 0;  // invalid until the decode succeeds
            VS_RETURN_IF_ERROR(
                decodeSlices(box.lo.z + reuse, bs.z - reuse, m_cache.data() + reuse * sb));
            m_cacheNz = bs.z;
        }
        const size_t es = scalarSize(m_info.type);
        const size_t rowOut = static_cast<size_t>(bs.x) * es;
        for (int64_t z = box.lo.z; z < box.hi.z; ++z)
            for (int64_t y = box.lo.y; y < box.hi.y; ++y, out += rowOut)
                std::memcpy(out,
                            m_cache.data() + (z - m_cacheZ0) * sb + y * m_rowBytes + box.lo.x * es,
                            rowOut);
        return Status::Ok();
    }

    // Reads global rows [row, row + count) into out, one read per file touched.
    Status readRows(int64_t row, int64_t count, void* out) {
        auto* dst = static_cast<unsigned char*>(out);
        while (count > 0) {
            const size_t fi = static_cast<size_t>(row / m_layout.rowsPerFile);
            const int64_t local = row % m_layout.rowsPerFile;
            const int64_t n = std::min(count, m_layout.rowsPerFile - local);
            const size_t bytes = static_cast<size_t>(n * m_rowBytes);
            const uint64_t skip = static_cast<uint64_t>(local) * m_rowBytes;
            if (m_layout.gzip) {
                VS_ASSIGN_OR_RETURN(GzipStream * gz, gzipFile(fi));
                const uint64_t pos = static_cast<uint64_t>(m_layout.files[fi].byteSkip) + skip;
                if (Status st = gz->seek(pos); !st.ok())
                    return gz->atEnd() ? gzipShort(fi, gz->position()) : st;
                VS_ASSIGN_OR_RETURN(const size_t got, gz->readSome(dst, bytes));
                if (got != bytes) return gzipShort(fi, pos + got);
            } else {
                VS_ASSIGN_OR_RETURN(const RandomAccessFile* f, rawFile(fi));
                VS_RETURN_IF_ERROR(f->readAt(m_dataOffsets[fi] + skip, dst, bytes));
            }
            dst += bytes;
            row += n;
            count -= n;
        }
        return Status::Ok();
    }

    Status gzipShort(size_t fi, uint64_t decoded) const {
        const PayloadFile& pf = m_layout.files[fi];
        const uint64_t need = static_cast<uint64_t>(pf.byteSkip) +
                              static_cast<uint64_t>(m_layout.rowsPerFile) * m_rowBytes;
        std::string msg = pf.path + ": compressed data decodes to only " + std::to_string(decoded) +
                          " bytes, but ";
        msg += m_layout.headerPath.empty() ? std::string("the header") : m_layout.headerPath;
        msg += " needs " + std::to_string(need) + " (truncated or lying header)";
        return corrupt(msg);
    }

    Result<const RandomAccessFile*> rawFile(size_t fi) {
        for (size_t i = 0; i < m_open.size(); ++i) {
            if (m_open[i].first == fi) {
                if (i != 0) std::rotate(m_open.begin(), m_open.begin() + i, m_open.begin() + i + 1);
                return &m_open[0].second;
            }
        }
        VS_ASSIGN_OR_RETURN(RandomAccessFile f, RandomAccessFile::open(m_layout.files[fi].path));
        if (m_open.size() >= kMaxOpenFiles) m_open.pop_back();
        m_open.insert(m_open.begin(), {fi, std::move(f)});
        return &m_open[0].second;
    }

    Result<GzipStream*> gzipFile(size_t fi) {
        if (!m_gzip || m_gzipIndex != fi) {
            if (m_gzip) m_decodedBefore += m_gzip->decodedBytes();
            m_gzip.reset();
            GzipStream::Options o;
            o.start = m_layout.files[fi].start;
            o.format = m_layout.zlib ? DeflateFormat::kZlib : DeflateFormat::kGzip;
            VS_ASSIGN_OR_RETURN(m_gzip, GzipStream::open(m_layout.files[fi].path, o));
            m_gzipIndex = fi;
        }
        return m_gzip.get();
    }

    PayloadLayout m_layout;
    std::vector<uint64_t> m_dataOffsets;  ///< raw: byte offset of each file's first sample
    uint64_t m_rowBytes;
    std::vector<std::pair<size_t, RandomAccessFile>> m_open;
    std::unique_ptr<GzipStream> m_gzip;
    uint64_t m_decodedBefore = 0;  ///< decodedBytes of the streams closed before m_gzip
    size_t m_gzipIndex = 0;
    std::vector<unsigned char> m_scratch;
    std::vector<unsigned char> m_cache;  ///< gzip: decoded slices [m_cacheZ0, +m_cacheNz)
    int64_t m_cacheZ0 = 0;
    int64_t m_cacheNz = 0;
};

}  // namespace

Result<std::unique_ptr<VolumeSource>> openPayload(const std::string& path, VolumeInfo info,
                                                  int64_t fileTimeSteps, PayloadLayout layout) {
    const uint64_t es = scalarSize(info.type);
    const int64_t rowsNeeded = info.dims.y * info.dims.z;
    if (layout.rowsPerFile <= 0 || layout.files.empty())
        return internalError(path + ": empty payload layout");
    // Callers have checked dims and steps against maxVoxels, so these products fit in 64 bits;
    // the checks guard against a caller that forgot.
    uint64_t rowBytes = 0, fileBytes = 0, totalRows = 0;
    if (!checkedMul(static_cast<uint64_t>(info.dims.x), es, &rowBytes) ||
        !checkedMul(rowBytes, static_cast<uint64_t>(layout.rowsPerFile), &fileBytes) ||
        !checkedMul(static_cast<uint64_t>(layout.rowsPerFile), layout.files.size(), &totalRows))
        return resourceExhausted(path + ": sample data size overflows 64 bits");
    if (layout.firstRow < 0 ||
        static_cast<uint64_t>(layout.firstRow) + static_cast<uint64_t>(rowsNeeded) > totalRows)
        return internalError(path + ": payload layout does not cover the volume");

    const std::string what =
        layout.headerPath.empty() ? std::string("the header") : "header " + layout.headerPath;
    std::vector<uint64_t> offsets(layout.files.size(), 0);
    std::vector<uint64_t> compressed(layout.files.size(), 0);
    for (size_t i = 0; i < layout.files.size(); ++i) {
        const PayloadFile& pf = layout.files[i];
        Result<uint64_t> sizeOr = fileSize(pf.path);
        if (!sizeOr.ok()) {
            if (pf.path == path) return sizeOr.status();
            return sizeOr.status().withContext(path + ": data file " + std::to_string(i));
        }
        const uint64_t size = *sizeOr;
        if (layout.gzip) {
            if (pf.byteSkip < 0)
                return invalidArgument(path + ": byte skip -1 is only allowed for raw encoding");
            if (size <= pf.start)
                return corrupt(pf.path + ": no compressed data after byte " +
                               std::to_string(pf.start) + " (file has " + std::to_string(size) +
                               " bytes)");
            compressed[i] = size - pf.start;
            continue;
        }
        uint64_t begin = 0, end = 0;
        if (pf.byteSkip < 0) {
            // `byte skip: -1`: the samples are the last fileBytes of the file.
            if (size < pf.start + fileBytes)
                return corrupt(pf.path + ": truncated sample data: " + what + " needs " +
                               std::to_string(fileBytes) + " bytes of samples after byte " +
                               std::to_string(pf.start) + ", file has " + std::to_string(size) +
                               " bytes");
            begin = size - fileBytes;
        } else {
            if (!checkedAdd(pf.start, static_cast<uint64_t>(pf.byteSkip), &begin) ||
                !checkedAdd(begin, fileBytes, &end))
                return corrupt(pf.path + ": data offset overflows");
            if (size < end)
                return corrupt(pf.path + ": truncated sample data: " + what + " needs " +
                               std::to_string(end) + " bytes (" + std::to_string(fileBytes) +
                               " bytes of samples from byte " + std::to_string(begin) +
                               "), file has " + std::to_string(size) + " bytes");
        }
        offsets[i] = begin;
    }
    if (layout.gzip) {
        // Deflate codes at most 258 bytes in 2 bits (1032:1), so a header that claims more
        // samples than its compressed bytes can hold is refused here, before a reader sizes a
        // slice buffer from it.
        constexpr uint64_t kMaxDeflateRatio = 1032;
        const int64_t rpf = layout.rowsPerFile;
        for (int64_t row = layout.firstRow; row < layout.firstRow + rowsNeeded;) {
            const size_t fi = static_cast<size_t>(row / rpf);
            const int64_t last = std::min(rpf, layout.firstRow + rowsNeeded - int64_t(fi) * rpf);
            const PayloadFile& pf = layout.files[fi];
            uint64_t needed = 0, limit = 0;
            const bool fits = checkedMul(static_cast<uint64_t>(last), rowBytes, &needed) &&
                              checkedAdd(needed, static_cast<uint64_t>(pf.byteSkip), &needed);
            const bool bounded = checkedMul(compressed[fi], kMaxDeflateRatio, &limit);
            if (!fits || (bounded && needed > limit + 1024))
                return corrupt(pf.path + ": " + what + " needs " + std::to_string(needed) +
                               " decoded bytes, but " + std::to_string(compressed[fi]) +
                               " bytes of compressed data decode to at most " +
                               std::to_string(limit) +
                               " (deflate's 1032:1 limit): wrong dimensions or a truncated file");
            row = int64_t(fi + 1) * rpf;
        }
    }
    info.encoding = layout.gzip ? (layout.zlib ? "zlib" : "gzip") : "raw";
    info.storedBytes = info.rawBytes();
    if (layout.gzip) {
        // A compressed file shared by several steps (4D) is charged to each step in proportion to
        // the rows it holds, so storedBytes / rawBytes is the compression ratio.
        double bytes = 0;
        const int64_t rpf = layout.rowsPerFile;
        for (int64_t row = layout.firstRow; row < layout.firstRow + rowsNeeded;) {
            const size_t fi = static_cast<size_t>(row / rpf);
            const int64_t n = std::min(rpf - row % rpf, layout.firstRow + rowsNeeded - row);
            bytes += static_cast<double>(compressed[fi]) * static_cast<double>(n) /
                     static_cast<double>(rpf);
            row += n;
        }
        info.storedBytes = static_cast<uint64_t>(bytes + 0.5);
    }
    return std::unique_ptr<VolumeSource>(new PayloadSource(path, std::move(info), fileTimeSteps,
                                                           std::move(layout), std::move(offsets)));
}

}  // namespace vs::io
