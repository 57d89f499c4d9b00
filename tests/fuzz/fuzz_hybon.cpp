// libFuzzer target: .hybon stores — open, then decode every brick through the public store API.
// Each input runs twice: as given (checksums guard the parsers), and with every checksum
// recomputed (header, index, payloads; layout in docs/FORMATS.md) so that mutated sizes, node
// indices and payloads reach the validation behind the checksums.
#include "fuzz_util.h"
#include "volstream/hybon/store.h"
#include "volstream/io/hybon_format.h"

namespace {

// docs/FORMATS.md "HYBON store": header fields used by the fix-up.
constexpr size_t kRecordCountAt = 96, kIndexOffsetAt = 104, kIndexChecksumAt = 112;
constexpr size_t kHeaderChecksumAt = vs::io::kHybonHeaderBytes - 8;
// Record fields.
constexpr size_t kRecOffsetAt = 8, kRecStoredAt = 16, kRecChecksumAt = 24;

void exercise(const std::string& path) {
    auto store = vs::hybon::HybonStore::open(path);
    if (!store.ok()) return;
    const vs::hybon::HybonStore& s = **store;
    const auto& records = s.file().records();
    for (size_t i = 0; i < records.size(); ++i) {
        if (!records[i].hasPayload()) continue;
        auto brick = s.readBrick(i);
        if (brick.ok() && brick->mu.size() != static_cast<size_t>(brick->box.count()))
            __builtin_trap();  // a decoded brick must hold one μ per voxel of its box
    }
    for (uint32_t level = 0; level < s.header().levels; ++level) {
        (void)s.bricksMatching(level,
                               s.visualizationCode(s.header().valueMin, s.header().valueMax));
        (void)s.lookup(level, 0, 0, 0);
        const vs::Dims3 g = s.brickGrid(level);
        (void)s.lookup(level, g.x - 1, g.y - 1, g.z - 1);
    }
}

// Recomputes every checksum the reader verifies; false when the input is not laid out enough
// like a store for that to mean anything.
bool fixChecksums(std::vector<uint8_t>& b) {
    using vs::fuzz::load;
    using vs::fuzz::store;
    if (b.size() < vs::io::kHybonHeaderBytes || load<uint64_t>(b.data()) != vs::io::kHybonMagic)
        return false;
    const uint64_t count = load<uint64_t>(&b[kRecordCountAt]);
    const uint64_t at = load<uint64_t>(&b[kIndexOffsetAt]);
    if (count <= b.size() / vs::io::kHybonRecordBytes &&
        vs::fuzz::within(at, count * vs::io::kHybonRecordBytes, b.size())) {
        for (uint64_t i = 0; i < count; ++i) {
            uint8_t* r = &b[at + i * vs::io::kHybonRecordBytes];
            const uint64_t off = load<uint64_t>(r + kRecOffsetAt);
            const uint64_t n = load<uint64_t>(r + kRecStoredAt);
            // A record overlapping the index would change under its own checksum: leave it.
            if (vs::fuzz::within(off, n, b.size()) &&
                (off + n <= at || off >= at + count * vs::io::kHybonRecordBytes))
                store<uint64_t>(r + kRecChecksumAt, vs::io::checksum64(&b[off], n));
        }
        store<uint64_t>(&b[kIndexChecksumAt],
                        vs::io::checksum64(&b[at], count * vs::io::kHybonRecordBytes));
    }
    store<uint64_t>(&b[kHeaderChecksumAt], vs::io::checksum64(b.data(), kHeaderChecksumAt));
    return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    exercise(vs::fuzz::writeInput(data, size, ".hybon"));
    std::vector<uint8_t> fixed(data, data + size);
    if (fixChecksums(fixed) && !std::equal(fixed.begin(), fixed.end(), data))
        exercise(vs::fuzz::writeInput(fixed.data(), fixed.size(), ".hybon"));
    return 0;
}
