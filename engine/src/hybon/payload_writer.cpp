// PayloadBatch and PayloadWriter (payload_writer.h).
#include "payload_writer.h"

#include <utility>

namespace vs::hybon::detail {

void PayloadBatch::clear() {
    m_at.assign(1, 0);
    m_shapes.clear();
    m_data = nullptr;
}

size_t PayloadBatch::add(size_t bytes, const PayloadShape& shape) {
    VS_DCHECK(m_data == nullptr);
    m_at.push_back(m_at.back() + bytes);
    m_shapes.push_back(shape);
    return count() - 1;
}

void PayloadWriter::start(PayloadBatch& b) {
    const size_t n = b.count(), bytes = b.totalBytes();
    if (m_codec == io::Codec::kNone) {
        // A recycled buffer of the writer thread: its pages are already faulted in.
        b.m_queued = m_file.queueBuffer(bytes);
        b.m_queued.resize(bytes);
        b.m_data = b.m_queued.data();
    } else {
        b.m_raw.resize(bytes);
        b.m_data = b.m_raw.data();
        b.m_encoded.resize(n);
        if (io::codecIsLossy(m_codec)) b.m_scratch.resize(n), b.m_packed.resize(n);
        b.m_sections.resize(n);
    }
    b.m_status.assign(n, Status::Ok());
    b.m_sealed.assign(n, 0);
    b.m_refs.assign(n, PayloadRef{});
}

uint64_t PayloadWriter::payloadBytes(const Dims3& shape, uint32_t level) const {
    return takesPacked() ? m_coding.packing.bytes(shape, level)
                         : io::hybonPayloadBytes(Box3{{0, 0, 0}, {shape.x, shape.y, shape.z}},
                                                 level, m_coding.normals);
}

void PayloadWriter::seal(PayloadBatch& b, size_t j) {
    const uint8_t* raw = b.payload(j);
    const size_t rawBytes = b.bytes(j);
    PayloadRef& ref = b.m_refs[j];
    b.m_sealed[j] = 1;
    if (m_codec == io::Codec::kNone) {
        ref.stored = rawBytes;
        ref.checksum = io::checksum64(raw, rawBytes);
        return;
    }
    std::vector<uint8_t>& enc = b.m_encoded[j];
    enc.clear();
    bool coded = false;
    // What a lossless codec (or none) stores: the packed payload.
    const PayloadShape& shape = b.m_shapes[j];
    const io::HybonPacking& packing = m_coding.packing;
    const uint8_t* exact = raw;
    size_t exactBytes = rawBytes;
    if (io::codecIsLossy(m_codec)) {
        std::vector<uint8_t>& packed = b.m_packed[j];
        packed.resize(size_t(m_coding.packing.bytes(shape.dims, shape.level)));
        b.m_status[j] = m_coding.packing.pack(raw, shape.dims, shape.level, packed.data());
        if (!b.m_status[j].ok()) return;
        exact = packed.data();
        exactBytes = packed.size();
    }
    // The codec is given the packed payload in sections (HybonPacking::sectionsForCodec).
    const uint8_t* forCodec = exact;
    const size_t element = packing.codecElementSize(shape.level);
    if (packing.sectionsForCodec()) {
        std::vector<uint8_t>& sections = b.m_sections[j];
        sections.resize(exactBytes);
        packing.toSections(exact, shape.dims, shape.level, sections.data());
        forCodec = sections.data();
    }
    if (io::codecIsLossy(m_codec)) {
        Result<bool> lossy = io::encodeHybonZfpPayload(raw, shape.dims, shape.level,
                                                       m_coding.normals, m_coding.tolerance, enc);
        if (!lossy.ok()) {
            b.m_status[j] = lossy.status();
            return;
        }
        coded = *lossy;
        // The tolerance could not be kept (or background is in the brick): store it exactly.
        ref.lossless = !coded;
        if (coded) {
            // Flat bricks (zeros around a scan) code smaller losslessly than zfp's bit planes:
            // keep whichever is smaller, the exact one on a tie.
            std::vector<uint8_t>& alt = b.m_scratch[j];
            alt.clear();
            b.m_status[j] =
                io::encodePayload(m_coding.losslessCodec, forCodec, exactBytes, alt, element);
            if (!b.m_status[j].ok()) return;
            if (alt.size() <= enc.size()) {
                enc.swap(alt);
                ref.lossless = true;
            }
        }
    }
    if (!coded) {
        const io::Codec codec = ref.lossless ? m_coding.losslessCodec : m_codec;
        b.m_status[j] = io::encodePayload(codec, forCodec, exactBytes, enc, element);
        if (!b.m_status[j].ok()) return;
    }
    if (enc.size() >= exactBytes) {
        enc.assign(exact, exact + exactBytes);
        ref.raw = true;
        ref.lossless = false;
    }
    ref.stored = enc.size();
    ref.checksum = io::checksum64(enc.data(), enc.size());
}

Status PayloadWriter::commit(PayloadBatch& b) {
    const size_t n = b.count();
    for (size_t j = 0; j < n; ++j) VS_RETURN_IF_ERROR(b.m_status[j]);
    if (m_codec == io::Codec::kNone) {
        // One write for the whole batch; unsealed payloads stay in it as dead bytes, which the
        // store's compaction drops (the builder seals every payload it gathers).
        VS_ASSIGN_OR_RETURN(const uint64_t base, m_file.appendQueued(std::move(b.m_queued)));
        for (size_t j = 0; j < n; ++j)
            if (b.m_sealed[j]) b.m_refs[j].offset = base + b.m_at[j];
    } else {
        for (size_t j = 0; j < n; ++j)
            if (b.m_sealed[j]) {
                VS_ASSIGN_OR_RETURN(b.m_refs[j].offset,
                                    m_file.appendQueued(std::move(b.m_encoded[j])));
            }
    }
    b.m_data = nullptr;
    return Status::Ok();
}

uint64_t PayloadWriter::openStream(uint64_t bytes) {
    VS_CHECK(m_codec == io::Codec::kNone);
    return m_file.reserve(bytes);
}

Status PayloadWriter::writeStream(uint64_t stream, const void* data, size_t n) {
    return m_file.writeNext(stream, data, n);
}

Result<PayloadRef> PayloadWriter::closeStream(uint64_t stream, uint64_t bytes) {
    VS_ASSIGN_OR_RETURN(auto oc, m_file.finishSlot(stream));
    PayloadRef ref;
    ref.offset = oc.first;
    ref.checksum = oc.second;
    ref.stored = bytes;
    return ref;
}

Status PayloadWriter::finish(const io::HybonHeader& header, std::vector<io::HybonRecord> records) {
    return m_file.finish(header, std::move(records));
}

}  // namespace vs::hybon::detail
