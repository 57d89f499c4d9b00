// Private: a forward-streaming zlib/gzip decoder over a file range, with skip-forward and
// restart-from-start for backwards seeks (NRRD gzip payloads, .nii.gz, VTI zlib blocks).
#pragma once

#include <zlib.h>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "file_util.h"
#include "volstream/core/status.h"

namespace vs::io {

/// Which deflate wrapper the compressed bytes use.
enum class DeflateFormat : uint8_t {
    kAuto,  ///< gzip or zlib, detected from the first bytes
    kGzip,  ///< RFC 1952 (.gz); concatenated members are decoded as one stream
    kZlib,  ///< RFC 1950 (VTK's vtkZLibDataCompressor)
    kRaw,   ///< bare RFC 1951 deflate
};

/// Decodes a compressed byte range of a file front to back. Reads go straight into the caller's
/// buffer; compressed input is read with pread in large chunks. Seeking forward decodes and drops
/// bytes; seeking backwards restarts from the beginning of the range (deflate has no index).
/// Not thread-safe (one stream per thread), but streams over one shared file are independent.
class GzipStream {
  public:
    struct Options {
        uint64_t start = 0;  ///< byte offset in the file where the compressed data begins
        /// Compressed bytes available from `start` (clipped to the file's end).
        uint64_t length = std::numeric_limits<uint64_t>::max();
        DeflateFormat format = DeflateFormat::kAuto;
        size_t bufferBytes = size_t(1) << 20;  ///< compressed input buffer
    };

    /// Opens PATH and prepares to decode from options.start.
    static Result<std::unique_ptr<GzipStream>> open(const std::string& path,
                                                    const Options& options);
    static Result<std::unique_ptr<GzipStream>> open(const std::string& path) {
        return open(path, Options{});
    }
    /// Decodes from an already-open file (shared, so several streams may read one file).
    static Result<std::unique_ptr<GzipStream>> open(std::shared_ptr<const RandomAccessFile> file,
                                                    const Options& options);

    ~GzipStream();
    GzipStream(const GzipStream&) = delete;
    GzipStream& operator=(const GzipStream&) = delete;

    const std::string& path() const { return m_file->path(); }
    /// Decompressed offset of the next byte read() returns.
    uint64_t position() const { return m_position; }
    /// True once the compressed data has ended (after the last member).
    bool atEnd() const { return m_finished; }
    /// Bytes decoded since opening, restarts and skipped bytes included: the work a reader did.
    uint64_t decodedBytes() const { return m_decoded; }

    /// Decodes up to `n` bytes into `out`; fewer only at the end of the stream (0 once there).
    /// Corrupt or truncated compressed data is an error that names the file and position.
    Result<size_t> readSome(void* out, size_t n);
    /// Decodes exactly `n` bytes; a stream that ends first is a Corrupt error.
    Status read(void* out, size_t n);
    /// Decodes and discards `n` bytes; a stream that ends first is a Corrupt error.
    Status skip(uint64_t n);
    /// Moves to decompressed offset `pos`: forward by skipping, backwards by restarting.
    Status seek(uint64_t pos);
    /// Goes back to decompressed offset 0.
    Status restart();

  private:
    GzipStream(std::shared_ptr<const RandomAccessFile> file, const Options& options);
    Status init();
    Status fillInput();
    /// True if the bytes after a finished gzip member start another member.
    Result<bool> nextMemberFollows();
    Status zlibError(int rc) const;

    std::shared_ptr<const RandomAccessFile> m_file;
    Options m_options;
    uint64_t m_end = 0;       ///< one past the last compressed byte
    uint64_t m_inPos = 0;     ///< file offset of the next compressed byte to read
    uint64_t m_position = 0;  ///< decompressed bytes delivered so far
    uint64_t m_decoded = 0;   ///< decompressed bytes ever produced (see decodedBytes)
    bool m_initialised = false;
    bool m_finished = false;
    z_stream m_zs{};
    std::vector<unsigned char> m_in;
    std::vector<unsigned char> m_scratch;  ///< sink for skip()
};

/// Inflates a whole in-memory buffer into exactly `outSize` bytes (one VTI block, one tile).
/// `what` names the data in messages ("file.vti: block 3"). Too little or too much output is
/// Corrupt.
Status inflateBuffer(const void* in, size_t inSize, void* out, size_t outSize, DeflateFormat format,
                     const std::string& what);

}  // namespace vs::io
