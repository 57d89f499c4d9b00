// The builder's one way to store brick payloads: raw or encoded (falling back to raw where the
// codec does not shrink a brick), checksummed, appended to the store in brick order.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "volstream/core/host_buffer.h"
#include "volstream/core/status.h"
#include "volstream/io/codec.h"
#include "volstream/io/hybon_format.h"

namespace vs::hybon::detail {

/// Where one payload went: what its index record needs.
struct PayloadRef {
    uint64_t offset = 0, stored = 0, checksum = 0;
    bool raw = false;       ///< kept uncompressed although the store has a codec
    bool lossless = false;  ///< a lossy store's brick kept with its lossless codec
};

/// What a lossy codec needs to know of a payload: its brick's extent and level.
struct PayloadShape {
    Dims3 dims;
    uint32_t level = 0;
};

/// Payloads laid back to back in one buffer: the caller gathers them, PayloadWriter seals them
/// (in parallel) and appends them in order. Reused across batches: clear() keeps the memory.
class PayloadBatch {
  public:
    void clear();
    /// Adds a payload of `bytes` (before PayloadWriter::start) of a brick of `shape`; returns
    /// its index.
    size_t add(size_t bytes, const PayloadShape& shape);
    size_t count() const { return m_at.size() - 1; }
    size_t totalBytes() const { return m_at.back(); }
    size_t bytes(size_t j) const { return m_at[j + 1] - m_at[j]; }
    /// Payload j's bytes, once started.
    uint8_t* payload(size_t j) { return m_data + m_at[j]; }
    /// Where payload j went, once committed (default for a payload that was not sealed).
    const PayloadRef& ref(size_t j) const { return m_refs[j]; }

  private:
    friend class PayloadWriter;
    std::vector<size_t> m_at{0};  // payload j is [m_at[j], m_at[j + 1])
    std::vector<PayloadShape> m_shapes;
    uint8_t* m_data = nullptr;      // m_queued's or m_raw's bytes
    std::vector<uint8_t> m_queued;  // codec none: handed to the writer thread whole
    HostBuffer<uint8_t> m_raw;      // a codec: the raw payloads, encoded into m_encoded
    std::vector<std::vector<uint8_t>> m_encoded;
    std::vector<std::vector<uint8_t>> m_scratch;   // a lossy codec: the lossless alternative
    std::vector<std::vector<uint8_t>> m_packed;    // a lossy codec: the packed payload
    std::vector<std::vector<uint8_t>> m_sections;  // what the codec is given (version 3)
    std::vector<Status> m_status;
    std::vector<uint8_t> m_sealed;  // not vector<bool>: seal() writes entries from many threads
    std::vector<PayloadRef> m_refs;
};

/// How payloads are coded: the store's codec and, for a lossy one, its tolerance and the
/// lossless codec of the bricks it cannot bound.
struct PayloadCoding {
    io::Codec codec = io::Codec::kNone;
    double tolerance = 0.0;
    io::Codec losslessCodec = io::Codec::kNone;
    bool normals = false;
    io::HybonPacking packing;  ///< the store's payload layout before its codec
};

/// Stores payloads through an io::HybonWriter with one codec.
class PayloadWriter {
  public:
    PayloadWriter(io::HybonWriter& file, const PayloadCoding& coding)
        : m_file(file), m_coding(coding), m_codec(coding.codec) {}

    io::Codec codec() const { return m_codec; }
    const io::HybonPacking& packing() const { return m_coding.packing; }
    /// Whether batches and streams are given packed payloads (packing().bytes of a brick): every
    /// store but a lossy one, whose codec works on the float layout and packs only the bricks it
    /// keeps losslessly.
    bool takesPacked() const { return !io::codecIsLossy(m_codec); }
    /// The bytes a brick of `shape` at `level` takes in a batch or stream.
    uint64_t payloadBytes(const Dims3& shape, uint32_t level) const;
    /// Gives `batch` its buffer for the payloads added so far (contents uninitialised).
    void start(PayloadBatch& batch);
    /// Payload j of a started batch is complete: checksum it, or encode it, keep the raw bytes
    /// where the codec does not shrink them and checksum what will be stored. Safe to call for
    /// distinct j at once. Payloads never sealed are not written (background bricks).
    void seal(PayloadBatch& batch, size_t j);
    /// Appends the sealed payloads in order through the writer thread; then batch.ref(j) says
    /// where each went. The first error of seal() or of the write, if any.
    Status commit(PayloadBatch& batch);

    /// Codec none only: a payload of `bytes` that arrives piece by piece in file order, written
    /// as it comes (no staging; the checksum grows with it). Returns the stream.
    uint64_t openStream(uint64_t bytes);
    Status writeStream(uint64_t stream, const void* data, size_t n);
    /// Closes a stream whose `bytes` have all been written.
    Result<PayloadRef> closeStream(uint64_t stream, uint64_t bytes);

    /// Payload bytes written so far, including any no record refers to.
    uint64_t payloadBytes() const { return m_file.payloadBytes(); }
    /// Writes the index and header and renames the store into place (io::HybonWriter::finish).
    Status finish(const io::HybonHeader& header, std::vector<io::HybonRecord> records);

  private:
    io::HybonWriter& m_file;
    const PayloadCoding m_coding;
    const io::Codec m_codec;
};

}  // namespace vs::hybon::detail
