// libFuzzer target: .dtht stores — open, read and decode every set, then run the active-set
// queries (abrupt load, gradual steps, range change) on top. Each input runs twice: as given,
// and with every checksum recomputed (header, set table, directories, leaves; docs/FORMATS.md)
// so that mutated sizes, masks and leaf payloads reach the validation behind the checksums.
#include "fuzz_util.h"
#include "volstream/dtht/active_set.h"
#include "volstream/io/dtht_format.h"

namespace {

// docs/FORMATS.md ".dtht store".
constexpr size_t kTableOffsetAt = 160, kEntriesAt = 168, kTableChecksumAt = 176;
constexpr size_t kHeaderChecksumAt = 248;

void exercise(const std::string& path) {
    auto opened = vs::io::DthtReader::open(path);
    if (!opened.ok()) return;
    std::shared_ptr<const vs::io::DthtReader> reader = *opened;
    const vs::io::DthtHeader& h = reader->header();
    for (int k = 0; k < vs::io::kDthtSetKinds; ++k) {
        const auto kind = static_cast<vs::io::DthtSetKind>(k);
        for (int64_t t = 0; t < h.steps; ++t) {
            for (int bin = 0; bin < h.bins; ++bin) {
                if (!reader->validSet(kind, t, bin)) continue;
                auto bytes = reader->readSet(kind, t, bin);
                if (!bytes.ok()) continue;
                (void)reader->decodeSet(kind, t, bin, *bytes, [](const vs::io::DthtLeaf& leaf) {
                    if (leaf.index.size() != leaf.value.size()) __builtin_trap();
                });
            }
        }
    }
    vs::dtht::ActiveSet set(reader);
    if (!set.reset(0, h.rangeMin, h.rangeMax).ok()) return;
    for (int64_t t = 1; t < std::min<int64_t>(h.steps, 4); ++t)
        if (!set.setTime(t).ok()) return;
    (void)set.setRange(0.5 * (h.rangeMin + h.rangeMax), h.rangeMax);
    (void)set.setTime(h.steps - 1);
    (void)set.reload(0);
}

bool fixChecksums(std::vector<uint8_t>& b) {
    using vs::fuzz::load;
    using vs::fuzz::store;
    using vs::fuzz::within;
    if (b.size() < vs::io::kDthtHeaderBytes || load<uint64_t>(b.data()) != vs::io::kDthtMagic)
        return false;
    const uint64_t tableAt = load<uint64_t>(&b[kTableOffsetAt]);
    const uint64_t entries = load<uint64_t>(&b[kEntriesAt]);
    if (entries <= b.size() / vs::io::kDthtSetEntryBytes &&
        within(tableAt, entries * vs::io::kDthtSetEntryBytes, b.size()) &&
        tableAt >= vs::io::kDthtHeaderBytes) {
        for (uint64_t i = 0; i < entries; ++i) {
            uint8_t* e = &b[tableAt + i * vs::io::kDthtSetEntryBytes];
            const uint64_t off = load<uint64_t>(e), bytes = load<uint64_t>(e + 8);
            const uint32_t dirBytes = load<uint32_t>(e + 28);
            // Only sets inside the payload region (between header and table) can be fixed.
            if (bytes == 0 || off < vs::io::kDthtHeaderBytes || !within(off, bytes, tableAt) ||
                dirBytes < 8 || dirBytes > bytes)
                continue;
            uint8_t* set = &b[off];
            uint8_t* dir = set + (bytes - dirBytes);
            const uint64_t maskBytes = load<uint32_t>(dir), leaves = load<uint32_t>(dir + 4);
            if (load<uint32_t>(&b[8]) < 3 &&
                8 + maskBytes + leaves * vs::io::kDthtLeafRecordBytes == dirBytes) {
                // Versions 1 and 2: a checksum per leaf record.
                uint8_t* rec = dir + 8 + maskBytes;
                for (uint64_t j = 0; j < leaves; ++j, rec += vs::io::kDthtLeafRecordBytes) {
                    const uint64_t rel = load<uint64_t>(rec);
                    const uint32_t stored = load<uint32_t>(rec + 8);
                    if (within(rel, stored, bytes - dirBytes))
                        store<uint64_t>(rec + 24, vs::io::checksum64(set + rel, stored));
                }
            } else if (dirBytes >= 16) {
                // Version 3: a checksum per frame; frames lie one after another from the start.
                const uint64_t frames = load<uint32_t>(dir + 8);
                if (16 + maskBytes + frames * vs::io::kDthtFrameRecordBytes <= dirBytes) {
                    uint8_t* fr = dir + 16 + maskBytes;
                    uint64_t at = 0;
                    for (uint64_t j = 0; j < frames; ++j, fr += vs::io::kDthtFrameRecordBytes) {
                        const uint32_t stored = load<uint32_t>(fr + 4);
                        if (!within(at, stored, bytes - dirBytes)) break;
                        store<uint64_t>(fr + 16, vs::io::checksum64(set + at, stored));
                        at += stored;
                    }
                }
            }
            store<uint64_t>(e + 32, vs::io::checksum64(dir, dirBytes));
        }
        store<uint64_t>(&b[kTableChecksumAt],
                        vs::io::checksum64(&b[tableAt], entries * vs::io::kDthtSetEntryBytes));
    }
    store<uint64_t>(&b[kHeaderChecksumAt], vs::io::checksum64(b.data(), kHeaderChecksumAt));
    return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    exercise(vs::fuzz::writeInput(data, size, ".dtht"));
    std::vector<uint8_t> fixed(data, data + size);
    if (fixChecksums(fixed) && !std::equal(fixed.begin(), fixed.end(), data))
        exercise(vs::fuzz::writeInput(fixed.data(), fixed.size(), ".dtht"));
    return 0;
}
