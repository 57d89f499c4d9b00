// .dtht byte layout: header, set table, branch-on-need directories, list/bitmask/dense leaves.
#include "volstream/io/dtht_format.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>

#include "file_util.h"

namespace vs::io {

namespace {

template <typename T>
void put(uint8_t* p, T v) {
    std::memcpy(p, &v, sizeof v);
}
template <typename T>
T get(const uint8_t* p) {
    T v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
template <typename T>
void append(std::vector<uint8_t>& out, T v) {
    const size_t n = out.size();
    out.resize(n + sizeof v);
    std::memcpy(out.data() + n, &v, sizeof v);
}

/// LEB128: 7 bits a byte, low first; bit 7 says another byte follows.
void appendVarint(std::vector<uint8_t>& out, uint64_t v) {
    while (v >= 0x80) {
        out.push_back(static_cast<uint8_t>(v | 0x80));
        v >>= 7;
    }
    out.push_back(static_cast<uint8_t>(v));
}

/// Reads one LEB128 value of at most 32 bits from [p, end); false when it runs past the end or
/// does not fit.
bool readVarint32(const uint8_t*& p, const uint8_t* end, uint32_t& v) {
    uint64_t x = 0;
    for (int shift = 0; shift < 35; shift += 7) {
        if (p == end) return false;
        const uint8_t b = *p++;
        x |= uint64_t(b & 0x7f) << shift;
        if (!(b & 0x80)) {
            if (x > UINT32_MAX) return false;
            v = static_cast<uint32_t>(x);
            return true;
        }
    }
    return false;
}

int64_t largestPow2Below(int64_t n) {
    int64_t p = 1;
    while (p * 2 < n) p *= 2;
    return p;
}

struct Node {
    std::array<int64_t, 3> lo, hi;
    bool leaf() const { return hi[0] - lo[0] == 1 && hi[1] - lo[1] == 1 && hi[2] - lo[2] == 1; }
};

/// The up-to-8 children of a branch-on-need node, by child bit (x + 2y + 4z); absent ones empty.
std::array<std::optional<Node>, 8> children(const Node& n) {
    std::array<int64_t, 3> mid;
    std::array<bool, 3> split;
    for (int a = 0; a < 3; ++a) {
        const int64_t size = n.hi[a] - n.lo[a];
        split[a] = size > 1;
        mid[a] = split[a] ? n.lo[a] + largestPow2Below(size) : n.hi[a];
    }
    std::array<std::optional<Node>, 8> out;
    for (int c = 0; c < 8; ++c) {
        Node ch = n;
        bool ok = true;
        for (int a = 0; a < 3; ++a) {
            const bool upper = (c >> a) & 1;
            if (upper && !split[a]) ok = false;
            if (upper) {
                ch.lo[a] = mid[a];
            } else {
                ch.hi[a] = mid[a];
            }
        }
        if (ok) out[static_cast<size_t>(c)] = ch;
    }
    return out;
}

int64_t linearBrick(const Dims3& g, const Node& n) {
    return n.lo[0] + g.x * (n.lo[1] + g.y * n.lo[2]);
}

void orderRec(const Dims3& g, const Node& n, std::vector<int64_t>& out) {
    if (n.leaf()) {
        out.push_back(linearBrick(g, n));
        return;
    }
    for (const auto& c : children(n))
        if (c) orderRec(g, *c, out);
}

Node rootOf(const Dims3& g) { return Node{{0, 0, 0}, {g.x, g.y, g.z}}; }

/// Summed-area table of presence so "is this subtree empty" is O(1).
class PresenceSums {
  public:
    PresenceSums(const Dims3& g, const std::vector<bool>& present) : m_g(g) {
        m_s.assign(static_cast<size_t>((g.x + 1) * (g.y + 1) * (g.z + 1)), 0);
        for (int64_t z = 1; z <= g.z; ++z)
            for (int64_t y = 1; y <= g.y; ++y)
                for (int64_t x = 1; x <= g.x; ++x) {
                    const int64_t v =
                        present[static_cast<size_t>((x - 1) + g.x * ((y - 1) + g.y * (z - 1)))];
                    at(x, y, z) = v + at(x - 1, y, z) + at(x, y - 1, z) + at(x, y, z - 1) -
                                  at(x - 1, y - 1, z) - at(x - 1, y, z - 1) - at(x, y - 1, z - 1) +
                                  at(x - 1, y - 1, z - 1);
                }
    }
    int64_t count(const Node& n) const {
        const auto& l = n.lo;
        const auto& h = n.hi;
        return at(h[0], h[1], h[2]) - at(l[0], h[1], h[2]) - at(h[0], l[1], h[2]) -
               at(h[0], h[1], l[2]) + at(l[0], l[1], h[2]) + at(l[0], h[1], l[2]) +
               at(h[0], l[1], l[2]) - at(l[0], l[1], l[2]);
    }

  private:
    int64_t& at(int64_t x, int64_t y, int64_t z) {
        return m_s[static_cast<size_t>(x + (m_g.x + 1) * (y + (m_g.y + 1) * z))];
    }
    int64_t at(int64_t x, int64_t y, int64_t z) const {
        return m_s[static_cast<size_t>(x + (m_g.x + 1) * (y + (m_g.y + 1) * z))];
    }
    Dims3 m_g;
    std::vector<int64_t> m_s;
};

void encodeRec(const Dims3& g, const Node& n, const PresenceSums& sums, std::vector<uint8_t>& out) {
    const auto ch = children(n);
    uint8_t mask = 0;
    for (int c = 0; c < 8; ++c)
        if (ch[static_cast<size_t>(c)] && sums.count(*ch[static_cast<size_t>(c)]) > 0)
            mask = static_cast<uint8_t>(mask | (1u << c));
    out.push_back(mask);
    for (int c = 0; c < 8; ++c)
        if ((mask >> c) & 1) {
            const Node& child = *ch[static_cast<size_t>(c)];
            if (!child.leaf()) encodeRec(g, child, sums, out);
        }
}

Status decodeRec(const Dims3& g, const Node& n, std::span<const uint8_t> masks, size_t& pos,
                 std::vector<int64_t>& out, int depth) {
    if (depth > 64) return corrupt("octree deeper than any grid allows");
    if (pos >= masks.size()) return corrupt("octree masks end early");
    const uint8_t mask = masks[pos++];
    if (mask == 0) return corrupt("octree node without children");
    const auto ch = children(n);
    for (int c = 0; c < 8; ++c) {
        if (!((mask >> c) & 1)) continue;
        if (!ch[static_cast<size_t>(c)]) return corrupt("octree mask names a child the grid lacks");
        const Node& child = *ch[static_cast<size_t>(c)];
        if (child.leaf()) {
            out.push_back(linearBrick(g, child));
        } else {
            VS_RETURN_IF_ERROR(decodeRec(g, child, masks, pos, out, depth + 1));
        }
    }
    return Status::Ok();
}

uint32_t indexBytes(uint64_t brickVoxels) { return brickVoxels <= 65536 ? 2 : 4; }

}  // namespace

const char* dthtSetKindName(DthtSetKind kind) {
    switch (kind) {
        case DthtSetKind::kActive:
            return "active set";
        case DthtSetKind::kForward:
            return "forward arrow";
        case DthtSetKind::kReverse:
            return "reverse arrow";
    }
    return "?";
}

Dims3 DthtHeader::brickGrid() const {
    const int64_t b = brick;
    return {(dims.x + b - 1) / b, (dims.y + b - 1) / b, (dims.z + b - 1) / b};
}

bool DthtHeader::isKeyframe(int64_t t) const {
    if (t == 0) return true;
    if (keyframeInterval > 0 && t % keyframeInterval == 0) return true;
    return !parts.empty() && parts[partOf(t)].firstStep == t;
}

int64_t DthtHeader::keyframeAtOrBefore(int64_t t) const {
    const int64_t byInterval =
        keyframeInterval <= 0 ? 0 : (t / keyframeInterval) * keyframeInterval;
    return parts.empty() ? byInterval : std::max(byInterval, parts[partOf(t)].firstStep);
}

size_t DthtHeader::partOf(int64_t t) const {
    if (parts.empty()) return 0;
    // Parts are in step order and cover every step: the last one starting at or before t.
    auto it = std::upper_bound(parts.begin(), parts.end(), t,
                               [](int64_t v, const DthtPart& p) { return v < p.firstStep; });
    return it == parts.begin() ? 0 : static_cast<size_t>(it - parts.begin() - 1);
}

Box3 DthtHeader::brickBox(int64_t index) const {
    const Dims3 g = brickGrid();
    const int64_t bx = index % g.x, by = (index / g.x) % g.y, bz = index / (g.x * g.y);
    const int64_t b = brick;
    Box3 box;
    box.lo = {bx * b, by * b, bz * b};
    box.hi = {std::min(dims.x, (bx + 1) * b), std::min(dims.y, (by + 1) * b),
              std::min(dims.z, (bz + 1) * b)};
    return box;
}

uint64_t dthtLeafRawBytes(DthtLeafEncoding enc, uint64_t count, uint64_t brickVoxels,
                          uint32_t valueBytes) {
    switch (enc) {
        case DthtLeafEncoding::kList:
            return count * (indexBytes(brickVoxels) + valueBytes);
        case DthtLeafEncoding::kBitmask:
            return (brickVoxels + 7) / 8 + count * valueBytes;
        case DthtLeafEncoding::kDense:
            return brickVoxels * valueBytes;
    }
    return 0;
}

// ---------------------------------------------------------------------------------- quantizer

Result<DthtQuantizer> DthtQuantizer::make(double rangeMin, double rangeMax, int bins,
                                          double tolerance) {
    if (!(std::isfinite(tolerance) && tolerance > 0.0))
        return invalidArgument("quantizer tolerance must be a finite number > 0");
    if (!(std::isfinite(rangeMin) && std::isfinite(rangeMax) && rangeMax >= rangeMin) || bins < 1)
        return invalidArgument("quantizer needs a finite value range and bins >= 1");
    DthtQuantizer q;
    // The bins' own convention (analysis::EqualBins, numpy): [x, x] becomes [x − 0.5, x + 0.5].
    double lo = rangeMin, hi = rangeMax;
    if (lo == hi) {
        lo -= 0.5;
        hi += 0.5;
    }
    q.m_lo = lo;
    q.m_binWidth = (hi - lo) / static_cast<double>(bins);
    const double cells = std::ceil(q.m_binWidth / (2.0 * tolerance));
    if (!(cells <= double(1u << 30)))
        return invalidArgument("tolerance " + std::to_string(tolerance) +
                               " needs more than 2^30 cells in a bin of width " +
                               std::to_string(q.m_binWidth) + ": use a lossless codec");
    q.m_cells = static_cast<uint32_t>(std::max(1.0, cells));
    q.m_cellWidth = q.m_binWidth / static_cast<double>(q.m_cells);
    q.m_codeBytes = q.m_cells < 256 ? 1 : q.m_cells < 65536 ? 2 : 4;
    return q;
}

uint32_t DthtQuantizer::cellOf(float v, int bin) const {
    const double e = m_lo + bin * m_binWidth;
    const double x = std::floor((static_cast<double>(v) - e) / m_cellWidth);
    if (!(x >= 0.0)) return 0;
    if (x >= static_cast<double>(m_cells - 1)) return m_cells - 1;
    return static_cast<uint32_t>(x);
}

float DthtQuantizer::centre(uint32_t code, int bin) const {
    return static_cast<float>(m_lo + bin * m_binWidth + (code + 0.5) * m_cellWidth);
}

std::vector<int64_t> bonBrickOrder(const Dims3& g) {
    std::vector<int64_t> out;
    if (g.empty()) return out;
    out.reserve(static_cast<size_t>(g.count()));
    orderRec(g, rootOf(g), out);
    return out;
}

std::vector<uint8_t> bonEncodeMasks(const Dims3& g, const std::vector<bool>& present) {
    std::vector<uint8_t> out;
    const Node root = rootOf(g);
    if (root.leaf()) return out;
    PresenceSums sums(g, present);
    if (sums.count(root) == 0) return out;
    encodeRec(g, root, sums, out);
    return out;
}

Result<std::vector<int64_t>> bonDecodeMasks(const Dims3& g, std::span<const uint8_t> masks) {
    std::vector<int64_t> out;
    const Node root = rootOf(g);
    if (root.leaf()) {
        if (!masks.empty()) return corrupt("octree masks for a one-brick grid");
        out.push_back(0);
        return out;
    }
    size_t pos = 0;
    VS_RETURN_IF_ERROR(decodeRec(g, root, masks, pos, out, 0));
    if (pos != masks.size()) return corrupt("octree masks have trailing bytes");
    return out;
}

// ---------------------------------------------------------------------------------- header

namespace {

/// The part table that ends a multi-file index: per part i64 first step, i64 steps, u64 file
/// bytes, u64 build id, u32 name bytes, u32 0, the name padded with zeros to 8 bytes.
std::vector<uint8_t> encodePartTable(const std::vector<DthtPart>& parts) {
    std::vector<uint8_t> out;
    for (const DthtPart& part : parts) {
        append<int64_t>(out, part.firstStep);
        append<int64_t>(out, part.steps);
        append<uint64_t>(out, part.fileBytes);
        append<uint64_t>(out, part.buildId);
        append<uint32_t>(out, static_cast<uint32_t>(part.name.size()));
        append<uint32_t>(out, 0);
        out.insert(out.end(), part.name.begin(), part.name.end());
        out.resize((out.size() + 7) / 8 * 8, 0);
    }
    return out;
}

}  // namespace

std::vector<uint8_t> encodeSetTable(const std::vector<DthtSetEntry>& entries) {
    std::vector<uint8_t> out(entries.size() * kDthtSetEntryBytes);
    for (size_t i = 0; i < entries.size(); ++i) {
        uint8_t* p = out.data() + i * kDthtSetEntryBytes;
        const DthtSetEntry& e = entries[i];
        put<uint64_t>(p, e.offset);
        put<uint64_t>(p + 8, e.bytes);
        put<uint64_t>(p + 16, e.voxels);
        put<uint32_t>(p + 24, e.leaves);
        put<uint32_t>(p + 28, e.dirBytes);
        put<uint64_t>(p + 32, e.dirChecksum);
    }
    return out;
}

std::vector<DthtSetEntry> decodeSetTable(std::span<const uint8_t> bytes) {
    std::vector<DthtSetEntry> entries(bytes.size() / kDthtSetEntryBytes);
    for (size_t i = 0; i < entries.size(); ++i) {
        const uint8_t* q = bytes.data() + i * kDthtSetEntryBytes;
        DthtSetEntry& e = entries[i];
        e.offset = get<uint64_t>(q);
        e.bytes = get<uint64_t>(q + 8);
        e.voxels = get<uint64_t>(q + 16);
        e.leaves = get<uint32_t>(q + 24);
        e.dirBytes = get<uint32_t>(q + 28);
        e.dirChecksum = get<uint64_t>(q + 32);
    }
    return entries;
}

void dthtEncodeHeader(const DthtHeader& h, uint64_t tableOffset, uint8_t* p) {
    std::memset(p, 0, kDthtHeaderBytes);
    put<uint64_t>(p + 0, kDthtMagic);
    put<uint32_t>(p + 8, kDthtVersion);
    put<uint32_t>(p + 12, static_cast<uint32_t>(kDthtHeaderBytes));
    put<int64_t>(p + 16, h.dims.x);
    put<int64_t>(p + 24, h.dims.y);
    put<int64_t>(p + 32, h.dims.z);
    put<int32_t>(p + 40, h.brick);
    put<int32_t>(p + 44, h.bins);
    put<int64_t>(p + 48, h.steps);
    put<double>(p + 56, h.lambda);
    put<double>(p + 64, h.rangeMin);
    put<double>(p + 72, h.rangeMax);
    p[80] = static_cast<uint8_t>(h.codec);
    put<int64_t>(p + 88, h.keyframeInterval);
    put<double>(p + 96, h.listThreshold);
    for (int i = 0; i < 3; ++i) put<double>(p + 104 + 8 * i, h.spacing[static_cast<size_t>(i)]);
    for (int i = 0; i < 3; ++i) put<double>(p + 128 + 8 * i, h.origin[static_cast<size_t>(i)]);
    put<int64_t>(p + 152, h.nonFinite);
    p[81] = static_cast<uint8_t>(h.valueCoding);
    put<double>(p + 184, h.tolerance);
    put<uint64_t>(p + 160, tableOffset);
    const uint64_t entries = static_cast<uint64_t>(kDthtSetKinds) * static_cast<uint64_t>(h.steps) *
                             static_cast<uint64_t>(h.bins);
    put<uint64_t>(p + 168, entries);
    if (!h.parts.empty()) {
        const std::vector<uint8_t> partTable = encodePartTable(h.parts);
        put<uint32_t>(p + 192, static_cast<uint32_t>(h.parts.size()));
        put<uint32_t>(p + 196, static_cast<uint32_t>(partTable.size()));
        put<uint64_t>(p + 200, checksum64(partTable.data(), partTable.size()));
    }
    put<uint64_t>(p + 248, checksum64(p, 248));
}

namespace {

Status validateHeader(const DthtHeader& h) {
    if (h.dims.empty() || h.dims.x > (int64_t(1) << 40) || h.dims.y > (int64_t(1) << 40) ||
        h.dims.z > (int64_t(1) << 40))
        return corrupt("header: bad dimensions " + toString(h.dims));
    if (h.brick < 8 || h.brick > 128 || (h.brick & (h.brick - 1)) != 0)
        return corrupt("header: brick size " + std::to_string(h.brick) +
                       " is not a power of two in [8, 128]");
    // Readers keep per-brick state (ActiveSet), so a header is refused by its brick count before
    // anything is sized by it: 2^22 bricks is 2^37 voxels at B = 32.
    const Dims3 g = h.brickGrid();
    if (g.x > (int64_t(1) << 22) || g.y > (int64_t(1) << 22) / g.x ||
        g.z > (int64_t(1) << 22) / (g.x * g.y))
        return corrupt("header: " + toString(h.dims) + " voxels in bricks of " +
                       std::to_string(h.brick) + " exceed the 2^22-brick limit");
    if (h.bins < 1 || h.bins > 65535)
        return corrupt("header: bad bin count " + std::to_string(h.bins));
    if (h.steps < 1 || h.steps > (int64_t(1) << 24)) return corrupt("header: bad step count");
    if (!(h.lambda >= 0.0 && h.lambda <= 1.0)) return corrupt("header: bad lambda");
    if (!std::isfinite(h.rangeMin) || !std::isfinite(h.rangeMax) || h.rangeMax < h.rangeMin)
        return corrupt("header: bad value range");
    // Leaf payloads take lossless codecs only: the error-bounded part is the value coding, whose
    // decoded value does not depend on the set it is read from (zfp's would: DthtQuantizer).
    if (static_cast<uint8_t>(h.codec) > kMaxCodec) return corrupt("header: unknown codec");
    if (codecIsLossy(h.codec))
        return corrupt(std::string("header: codec ") + codecName(h.codec) +
                       " is not supported by DTHT stores (lossless codecs only)");
    if (static_cast<uint8_t>(h.valueCoding) > 1) return corrupt("header: unknown value coding");
    if (h.valueCoding == DthtValueCoding::kFloat32 && h.tolerance != 0.0)
        return corrupt("header: a tolerance without quantized values");
    if (h.valueCoding == DthtValueCoding::kQuantized) {
        auto q = DthtQuantizer::fromHeader(h);
        if (!q.ok()) return corrupt("header: " + q.status().message());
    }
    if (h.keyframeInterval < 0) return corrupt("header: bad keyframe interval");
    return Status::Ok();
}

}  // namespace

// ---------------------------------------------------------------------------------- writer

Result<std::unique_ptr<DthtWriter>> DthtWriter::create(const std::string& path,
                                                       const DthtHeader& header) {
    Status v = validateHeader(header);
    if (!v.ok()) return invalidArgument(path + ": " + v.message());
    VS_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFileWriter> file, AtomicFileWriter::create(path));
    std::unique_ptr<DthtWriter> w(new DthtWriter(std::move(file), header));
    // The header is rewritten at commit; reserve its bytes now.
    std::vector<uint8_t> zeros(kDthtHeaderBytes, 0);
    VS_RETURN_IF_ERROR(w->m_file->append(zeros.data(), zeros.size()));
    return w;
}

Result<std::unique_ptr<DthtWriter>> DthtWriter::createPart(const std::string& path,
                                                           const DthtHeader& header,
                                                           uint32_t partIndex,
                                                           const DthtPart& part) {
    DthtHeader whole = header;
    whole.parts.clear();
    Status v = validateHeader(whole);
    if (!v.ok()) return invalidArgument(path + ": " + v.message());
    if (part.firstStep < 0 || part.steps < 1 || part.firstStep + part.steps > header.steps)
        return invalidArgument(path + ": part steps outside the store's");
    VS_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFileWriter> file, AtomicFileWriter::create(path));
    std::unique_ptr<DthtWriter> w(new DthtWriter(std::move(file), whole));
    w->m_part = part;
    w->m_partIndex = partIndex;
    std::vector<uint8_t> zeros(kDthtPartHeaderBytes, 0);
    VS_RETURN_IF_ERROR(w->m_file->append(zeros.data(), zeros.size()));
    return w;
}

DthtWriter::DthtWriter(std::unique_ptr<AtomicFileWriter> file, const DthtHeader& header)
    : m_file(std::move(file)), m_header(header), m_grid(header.brickGrid()) {
    m_header.version = kDthtVersion;
    if (header.valueCoding == DthtValueCoding::kQuantized)
        m_quant = *DthtQuantizer::fromHeader(header);  // validated by create()
    m_table.resize(static_cast<size_t>(kDthtSetKinds) * static_cast<size_t>(header.steps) *
                   static_cast<size_t>(header.bins));
    const std::vector<int64_t> order = bonBrickOrder(m_grid);
    m_order.assign(order.size(), 0);
    for (size_t i = 0; i < order.size(); ++i)
        m_order[static_cast<size_t>(order[i])] = static_cast<int64_t>(i);
}

size_t DthtWriter::entryIndex(DthtSetKind kind, int64_t t, int bin) const {
    return (static_cast<size_t>(kind) * static_cast<size_t>(m_header.steps) +
            static_cast<size_t>(t)) *
               static_cast<size_t>(m_header.bins) +
           static_cast<size_t>(bin);
}

Status DthtWriter::addLeaf(DthtSetKind kind, int64_t t, int bin, int64_t brick,
                           std::span<const uint32_t> index, std::span<const float> value) {
    VS_CHECK(t >= 0 && t < m_header.steps && bin >= 0 && bin < m_header.bins);
    VS_CHECK(kind == DthtSetKind::kActive || t + 1 < m_header.steps);
    VS_CHECK(brick >= 0 && brick < m_grid.count());
    VS_CHECK(!m_part || (t >= m_part->firstStep && t < m_part->firstStep + m_part->steps));
    VS_CHECK_EQ(index.size(), value.size());
    if (index.empty()) return Status::Ok();
    const size_t key = entryIndex(kind, t, bin);
    VS_CHECK(m_table[key].bytes == 0);  // a set is written once
    auto [it, fresh] = m_open.try_emplace(key);
    OpenSet& set = it->second;
    if (fresh) {
        set.kind = kind;
        set.t = t;
        set.bin = bin;
    }
    const int64_t pos = m_order[static_cast<size_t>(brick)];
    VS_CHECK_GT(pos, set.lastPos);
    set.lastPos = pos;
    const Box3 box = m_header.brickBox(brick);
    const uint64_t n = static_cast<uint64_t>(box.count());
    const uint64_t count = index.size();
    VS_CHECK_LE(count, n);

    DthtLeafEncoding enc;
    if (count == n) {
        enc = DthtLeafEncoding::kDense;
    } else if (static_cast<double>(count) > m_header.listThreshold * static_cast<double>(n)) {
        enc = DthtLeafEncoding::kBitmask;
    } else {
        enc = DthtLeafEncoding::kList;
    }
    uint32_t valueBytes = m_quant ? m_quant->codeBytes() : 4;
    m_escaped.clear();
    bool zeroCodes = false;
    if (m_quant) {
        zeroCodes = true;
        for (size_t i = 0; i < count; ++i) {
            const uint32_t code = m_quant->encode(value[i], bin);
            if (code == m_quant->escapeCode()) m_escaped.push_back(value[i]);
            zeroCodes = zeroCodes && code == 0;
        }
        // One cell a bin (T >= half the bin width) makes every code 0: the leaf keeps only its
        // indices, which matters most for small leaves that the codec cannot shrink.
        if (zeroCodes) valueBytes = 0;
    }
    const uint64_t rawBytes =
        dthtLeafRawBytes(enc, count, n, valueBytes) + 4 * uint64_t(m_escaped.size());
    m_raw.resize(static_cast<size_t>(rawBytes));
    uint8_t* r = m_raw.data();
    switch (enc) {
        case DthtLeafEncoding::kList: {
            // Quantized stores keep gaps (index − previous − 1): small numbers, which the byte
            // shuffle and the codec squeeze far better than the indices themselves.
            const bool gaps = m_quant.has_value();
            if (indexBytes(n) == 2) {
                for (size_t i = 0; i < count; ++i)
                    put<uint16_t>(r + 2 * i,
                                  static_cast<uint16_t>(gaps && i > 0 ? index[i] - index[i - 1] - 1
                                                                      : index[i]));
                r += 2 * count;
            } else if (gaps) {
                for (size_t i = 0; i < count; ++i)
                    put<uint32_t>(r + 4 * i, i > 0 ? index[i] - index[i - 1] - 1 : index[i]);
                r += 4 * count;
            } else {
                std::memcpy(r, index.data(), 4 * count);
                r += 4 * count;
            }
            break;
        }
        case DthtLeafEncoding::kBitmask: {
            const size_t maskBytes = static_cast<size_t>((n + 7) / 8);
            std::memset(r, 0, maskBytes);
            for (uint32_t i : index) r[i >> 3] = static_cast<uint8_t>(r[i >> 3] | (1u << (i & 7)));
            r += maskBytes;
            break;
        }
        case DthtLeafEncoding::kDense:
            break;
    }
    if (m_quant && !zeroCodes) {
        for (size_t i = 0; i < count; ++i) {
            const uint32_t code = m_quant->encode(value[i], bin);
            switch (valueBytes) {
                case 1:
                    r[i] = static_cast<uint8_t>(code);
                    break;
                case 2:
                    put<uint16_t>(r + 2 * i, static_cast<uint16_t>(code));
                    break;
                default:
                    put<uint32_t>(r + 4 * i, code);
            }
        }
        r += static_cast<size_t>(valueBytes) * count;
        // No escapes is the common case: an empty vector's data() may be null, which memcpy
        // must not be given even for zero bytes.
        if (!m_escaped.empty()) std::memcpy(r, m_escaped.data(), 4 * m_escaped.size());
    } else if (!m_quant) {
        std::memcpy(r, value.data(), 4 * count);
    }

    // The leaf's raw bytes join its set's stream; flush() codes the stream in frames of whole
    // leaves, so small leaves share one codec frame (and its context) instead of paying for
    // their own, and the record is a few varint bytes instead of a fixed 32.
    const uint8_t encByte =
        static_cast<uint8_t>(static_cast<uint8_t>(enc) | (zeroCodes ? kDthtLeafZeroCodes : 0));
    set.payload.insert(set.payload.end(), m_raw.begin(), m_raw.end());
    const size_t recordsBefore = set.records.size();
    appendVarint(set.records, count);
    set.records.push_back(encByte);
    if (m_quant && !zeroCodes) appendVarint(set.records, m_escaped.size());
    set.leafRaw.push_back(rawBytes);
    set.bricks.push_back(brick);
    set.voxels += count;
    m_buffered += rawBytes + (set.records.size() - recordsBefore);
    leavesByEncoding[static_cast<size_t>(enc)]++;
    return Status::Ok();
}

Status DthtWriter::flush() {
    // Sets in table order, so a step's sets lie in the file as they lie in the table.
    std::vector<size_t> keys;
    keys.reserve(m_open.size());
    for (const auto& kv : m_open) keys.push_back(kv.first);
    std::sort(keys.begin(), keys.end());
    std::vector<bool> present(static_cast<size_t>(m_grid.count()), false);
    std::vector<uint8_t> dir, frames;
    for (size_t key : keys) {
        OpenSet& set = m_open[key];
        for (int64_t b : set.bricks) present[static_cast<size_t>(b)] = true;
        const std::vector<uint8_t> masks = bonEncodeMasks(m_grid, present);
        for (int64_t b : set.bricks) present[static_cast<size_t>(b)] = false;

        DthtSetEntry& e = m_table[key];
        e.offset = m_file->size();
        // Frames of whole leaves, each at least the frame target of stream (the last may be
        // less): one codec call for most sets, bounded buffers for the largest.
        frames.clear();
        uint64_t stored = 0, at = 0;
        uint32_t frameCount = 0;
        for (size_t first = 0; first < set.leafRaw.size();) {
            size_t end = first;
            uint64_t raw = 0;
            while (end < set.leafRaw.size() && (raw < m_frameTarget || end == first))
                raw += set.leafRaw[end++];
            const uint8_t* src = set.payload.data() + at;
            const uint8_t* out = src;
            size_t outBytes = static_cast<size_t>(raw);
            uint32_t flags = kDthtFrameUncoded;
            if (m_header.codec != Codec::kNone && raw > 0) {
                m_scratch.clear();
                // Quantized streams are mostly u16 indices and narrow codes: shuffle by 2.
                VS_RETURN_IF_ERROR(encodePayload(m_header.codec, src, static_cast<size_t>(raw),
                                                 m_scratch, m_quant ? 2 : 4));
                if (m_scratch.size() < raw) {
                    out = m_scratch.data();
                    outBytes = m_scratch.size();
                    flags = 0;
                }
            }
            VS_RETURN_IF_ERROR(m_file->append(out, outBytes));
            append<uint32_t>(frames, static_cast<uint32_t>(end - first));
            append<uint32_t>(frames, static_cast<uint32_t>(outBytes));
            append<uint32_t>(frames, static_cast<uint32_t>(raw));
            append<uint32_t>(frames, flags);
            append<uint64_t>(frames, checksum64(out, outBytes));
            stored += outBytes;
            at += raw;
            ++frameCount;
            first = end;
        }
        dir.clear();
        append<uint32_t>(dir, static_cast<uint32_t>(masks.size()));
        append<uint32_t>(dir, static_cast<uint32_t>(set.bricks.size()));
        append<uint32_t>(dir, frameCount);
        append<uint32_t>(dir, static_cast<uint32_t>(set.records.size()));
        dir.insert(dir.end(), masks.begin(), masks.end());
        dir.insert(dir.end(), frames.begin(), frames.end());
        dir.insert(dir.end(), set.records.begin(), set.records.end());
        VS_RETURN_IF_ERROR(m_file->append(dir.data(), dir.size()));

        e.bytes = stored + dir.size();
        e.voxels = set.voxels;
        e.leaves = static_cast<uint32_t>(set.bricks.size());
        e.dirBytes = static_cast<uint32_t>(dir.size());
        e.dirChecksum = checksum64(dir.data(), dir.size());
        bytesByKind[static_cast<size_t>(set.kind)] += e.bytes;
        voxelsByKind[static_cast<size_t>(set.kind)] += e.voxels;
    }
    m_open.clear();
    m_buffered = 0;
    return Status::Ok();
}

Status DthtWriter::commit() {
    VS_RETURN_IF_ERROR(flush());
    if (m_part) {
        // A part's header names it (index, steps, build id); its entries go to the index.
        uint8_t head[kDthtPartHeaderBytes] = {};
        put<uint64_t>(head, kDthtPartMagic);
        put<uint32_t>(head + 8, kDthtVersion);
        put<uint32_t>(head + 12, m_partIndex);
        put<int64_t>(head + 16, m_part->firstStep);
        put<int64_t>(head + 24, m_part->steps);
        put<uint64_t>(head + 32, m_part->buildId);
        put<uint64_t>(head + 56, checksum64(head, 56));
        VS_RETURN_IF_ERROR(m_file->writeAt(0, head, sizeof head));
        return m_file->commit();
    }
    const uint64_t tableOffset = m_file->size();
    const std::vector<uint8_t> table = encodeSetTable(m_table);
    VS_RETURN_IF_ERROR(m_file->append(table.data(), table.size()));
    uint8_t header[kDthtHeaderBytes];
    dthtEncodeHeader(m_header, tableOffset, header);
    put<uint64_t>(header + 176, checksum64(table.data(), table.size()));
    put<uint64_t>(header + 248, checksum64(header, 248));
    VS_RETURN_IF_ERROR(m_file->writeAt(0, header, sizeof header));
    return m_file->commit();
}

std::string dthtPartName(const std::string& path, uint32_t index, uint64_t buildId) {
    return detail::partFileName(path, index, buildId);
}

Status writeDthtIndex(const std::string& path, const DthtHeader& header,
                      const std::vector<std::vector<DthtSetEntry>>& partTables) {
    Status v = validateHeader(header);
    if (!v.ok()) return invalidArgument(path + ": " + v.message());
    if (header.parts.empty() || header.parts.size() != partTables.size())
        return invalidArgument(path + ": an index needs one set table per part");
    const size_t entries = static_cast<size_t>(kDthtSetKinds) * static_cast<size_t>(header.steps) *
                           static_cast<size_t>(header.bins);
    std::vector<DthtSetEntry> table(entries);
    for (size_t p = 0; p < partTables.size(); ++p) {
        if (partTables[p].size() != entries)
            return invalidArgument(path + ": part " + std::to_string(p) +
                                   "'s set table has another size");
        for (size_t i = 0; i < entries; ++i) {
            const DthtSetEntry& e = partTables[p][i];
            if (e.bytes == 0) continue;
            // The entry's step must be the part's: t = (i / bins) % steps.
            const int64_t t =
                static_cast<int64_t>(i / static_cast<size_t>(header.bins)) % header.steps;
            if (header.partOf(t) != p || table[i].bytes != 0)
                return invalidArgument(path + ": part " + std::to_string(p) +
                                       " holds a set of step " + std::to_string(t) +
                                       " outside its steps");
            table[i] = e;
        }
    }
    VS_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFileWriter> file, AtomicFileWriter::create(path));
    std::vector<uint8_t> bytes(kDthtHeaderBytes);
    const std::vector<uint8_t> setTable = encodeSetTable(table);
    bytes.insert(bytes.end(), setTable.begin(), setTable.end());
    const std::vector<uint8_t> partTable = encodePartTable(header.parts);
    bytes.insert(bytes.end(), partTable.begin(), partTable.end());
    dthtEncodeHeader(header, kDthtHeaderBytes, bytes.data());
    put<uint64_t>(bytes.data() + 176,
                  checksum64(bytes.data() + kDthtHeaderBytes, entries * kDthtSetEntryBytes));
    put<uint64_t>(bytes.data() + 248, checksum64(bytes.data(), 248));
    VS_RETURN_IF_ERROR(file->append(bytes.data(), bytes.size()));
    return file->commit();
}

// ---------------------------------------------------------------------------------- reader

DthtReader::~DthtReader() = default;

Result<std::shared_ptr<DthtReader>> DthtReader::open(const std::string& path) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    std::shared_ptr<DthtReader> r(new DthtReader());
    r->m_path = path;
    r->m_fileBytes = file.size();
    auto bad = [&](const std::string& what) { return corrupt(path + ": " + what); };
    if (file.size() < kDthtHeaderBytes) return bad("truncated: shorter than the 256-byte header");
    uint8_t p[kDthtHeaderBytes];
    VS_RETURN_IF_ERROR(file.readAt(0, p, sizeof p));
    if (get<uint64_t>(p) != kDthtMagic) return bad("not a .dtht store (bad magic)");
    const uint32_t version = get<uint32_t>(p + 8);
    if (version < kDthtOldestVersion || version > kDthtVersion)
        return unsupported(path + ": .dtht version " + std::to_string(version) +
                           " (this build reads versions " + std::to_string(kDthtOldestVersion) +
                           " to " + std::to_string(kDthtVersion) + ")");
    if (get<uint64_t>(p + 248) != checksum64(p, 248)) return bad("header checksum mismatch");
    DthtHeader& h = r->m_header;
    h.version = version;
    // Version 1 has zeros here: float32 values, no tolerance.
    h.valueCoding = static_cast<DthtValueCoding>(p[81]);
    h.tolerance = get<double>(p + 184);
    h.dims = {get<int64_t>(p + 16), get<int64_t>(p + 24), get<int64_t>(p + 32)};
    h.brick = get<int32_t>(p + 40);
    h.bins = get<int32_t>(p + 44);
    h.steps = get<int64_t>(p + 48);
    h.lambda = get<double>(p + 56);
    h.rangeMin = get<double>(p + 64);
    h.rangeMax = get<double>(p + 72);
    h.codec = static_cast<Codec>(p[80]);
    h.keyframeInterval = get<int64_t>(p + 88);
    h.listThreshold = get<double>(p + 96);
    for (int i = 0; i < 3; ++i) h.spacing[static_cast<size_t>(i)] = get<double>(p + 104 + 8 * i);
    for (int i = 0; i < 3; ++i) h.origin[static_cast<size_t>(i)] = get<double>(p + 128 + 8 * i);
    h.nonFinite = get<int64_t>(p + 152);
    Status v = validateHeader(h);
    if (!v.ok()) return bad(v.message());
    if (h.valueCoding == DthtValueCoding::kQuantized) r->m_quant = *DthtQuantizer::fromHeader(h);
    const uint64_t tableOffset = get<uint64_t>(p + 160);
    const uint64_t entries = get<uint64_t>(p + 168);
    const uint64_t expect = static_cast<uint64_t>(kDthtSetKinds) * static_cast<uint64_t>(h.steps) *
                            static_cast<uint64_t>(h.bins);
    if (entries != expect) return bad("header: set table size disagrees with steps x bins");
    // Versions 1 and 2 have zeros here: a single file.
    const uint32_t partCount = version >= 3 ? get<uint32_t>(p + 192) : 0;
    const uint64_t partTableBytes = version >= 3 ? get<uint32_t>(p + 196) : 0;
    if (partCount == 0 && partTableBytes != 0) return bad("header: a part table without parts");
    if (partCount > static_cast<uint64_t>(h.steps)) return bad("header: more parts than steps");
    if (tableOffset < kDthtHeaderBytes || tableOffset > file.size() ||
        entries * kDthtSetEntryBytes + partTableBytes != file.size() - tableOffset)
        return bad("truncated or damaged: the set table does not end the file (" +
                   std::to_string(file.size()) + " bytes)");
    std::vector<uint8_t> table(static_cast<size_t>(entries * kDthtSetEntryBytes));
    VS_RETURN_IF_ERROR(file.readAt(tableOffset, table.data(), table.size()));
    if (checksum64(table.data(), table.size()) != get<uint64_t>(p + 176))
        return bad("set table checksum mismatch");
    if (partCount > 0) {
        std::vector<uint8_t> pt(static_cast<size_t>(partTableBytes));
        VS_RETURN_IF_ERROR(file.readAt(tableOffset + table.size(), pt.data(), pt.size()));
        if (checksum64(pt.data(), pt.size()) != get<uint64_t>(p + 200))
            return bad("part table checksum mismatch");
        size_t at = 0;
        int64_t next = 0;
        for (uint32_t i = 0; i < partCount; ++i) {
            if (pt.size() - at < 40) return bad("part table shorter than its parts");
            DthtPart part;
            part.firstStep = get<int64_t>(pt.data() + at);
            part.steps = get<int64_t>(pt.data() + at + 8);
            part.fileBytes = get<uint64_t>(pt.data() + at + 16);
            part.buildId = get<uint64_t>(pt.data() + at + 24);
            const uint32_t nameBytes = get<uint32_t>(pt.data() + at + 32);
            at += 40;
            if (nameBytes == 0 || nameBytes > 4096 || nameBytes > pt.size() - at)
                return bad("part " + std::to_string(i) + ": bad name length");
            part.name.assign(reinterpret_cast<const char*>(pt.data() + at), nameBytes);
            at += (nameBytes + 7) / 8 * 8;
            if (at > pt.size()) return bad("part table shorter than its parts");
            if (part.firstStep != next || part.steps < 1 || part.steps > h.steps - next)
                return bad("part " + std::to_string(i) + ": steps " +
                           std::to_string(part.firstStep) + "+" + std::to_string(part.steps) +
                           " do not follow the parts before it");
            next += part.steps;
            if (!detail::safePartName(part.name))
                return bad("part " + std::to_string(i) + ": unsafe file name '" + part.name + "'");
            h.parts.push_back(std::move(part));
        }
        if (at != pt.size() || next != h.steps)
            return bad("part table does not cover the store's steps");
    }
    r->m_table = decodeSetTable(table);
    for (size_t i = 0; i < r->m_table.size(); ++i) {
        const DthtSetEntry& e = r->m_table[i];
        if (e.bytes == 0) continue;
        // Sets lie between the header and the table, or between a part's header and its end;
        // offset + bytes may wrap: compare against what is left instead.
        uint64_t lo = kDthtHeaderBytes, hi = tableOffset;
        if (!h.parts.empty()) {
            const int64_t t = static_cast<int64_t>(i / static_cast<size_t>(h.bins)) % h.steps;
            lo = kDthtPartHeaderBytes;
            hi = h.parts[h.partOf(t)].fileBytes;
        }
        if (e.offset < lo || e.offset > hi || e.bytes > hi - e.offset || e.dirBytes > e.bytes ||
            e.dirBytes < 8)
            return bad("set table entry " + std::to_string(i) +
                       " points outside the payload region");
    }
    // Each part file: there, as long as the index says, and of this build.
    const std::filesystem::path folder = std::filesystem::path(path).parent_path();
    for (size_t i = 0; i < h.parts.size(); ++i) {
        const DthtPart& part = h.parts[i];
        const std::string partPath = (folder / part.name).string();
        auto badPart = [&](const std::string& what) {
            return corrupt(path + ": part " + std::to_string(i) + " (" + partPath + "): " + what);
        };
        auto pf = RandomAccessFile::open(partPath);
        if (!pf.ok()) return badPart(pf.status().message());
        if (pf->size() != part.fileBytes)
            return badPart("holds " + std::to_string(pf->size()) + " bytes, the index says " +
                           std::to_string(part.fileBytes) + " (truncated or from another build)");
        uint8_t head[kDthtPartHeaderBytes];
        if (part.fileBytes < sizeof head) return badPart("shorter than its header");
        VS_RETURN_IF_ERROR(pf->readAt(0, head, sizeof head));
        if (get<uint64_t>(head) != kDthtPartMagic) return badPart("not a .dtht part (bad magic)");
        if (get<uint64_t>(head + 56) != checksum64(head, 56))
            return badPart("header checksum mismatch");
        if (get<uint32_t>(head + 8) != version || get<uint32_t>(head + 12) != i ||
            get<int64_t>(head + 16) != part.firstStep || get<int64_t>(head + 24) != part.steps)
            return badPart("its header disagrees with the index");
        if (get<uint64_t>(head + 32) != part.buildId)
            return badPart("written by another build than the index's");
        r->m_parts.push_back(std::make_unique<RandomAccessFile>(std::move(*pf)));
        r->m_fileBytes += part.fileBytes;  // the store's bytes: the index and every part
    }
    r->m_file = std::make_unique<RandomAccessFile>(std::move(file));
    return r;
}

const RandomAccessFile& DthtReader::fileOf(int64_t t) const {
    return m_parts.empty() ? *m_file : *m_parts[m_header.partOf(t)];
}

bool DthtReader::validSet(DthtSetKind kind, int64_t t, int bin) const {
    if (bin < 0 || bin >= m_header.bins || t < 0) return false;
    if (kind == DthtSetKind::kActive) return t < m_header.steps;
    return t + 1 < m_header.steps;
}

const DthtSetEntry& DthtReader::entry(DthtSetKind kind, int64_t t, int bin) const {
    VS_CHECK(validSet(kind, t, bin));
    return m_table[(static_cast<size_t>(kind) * static_cast<size_t>(m_header.steps) +
                    static_cast<size_t>(t)) *
                       static_cast<size_t>(m_header.bins) +
                   static_cast<size_t>(bin)];
}

std::string DthtReader::setName(DthtSetKind kind, int64_t t, int bin) const {
    std::string s = dthtSetKindName(kind);
    switch (kind) {
        case DthtSetKind::kActive:
            s += " step " + std::to_string(t);
            break;
        case DthtSetKind::kForward:
            s += " " + std::to_string(t) + "->" + std::to_string(t + 1);
            break;
        case DthtSetKind::kReverse:
            s += " " + std::to_string(t + 1) + "->" + std::to_string(t);
            break;
    }
    return s + " bin " + std::to_string(bin);
}

Result<std::vector<uint8_t>> DthtReader::readSet(DthtSetKind kind, int64_t t, int bin) const {
    const DthtSetEntry& e = entry(kind, t, bin);
    std::vector<uint8_t> bytes(static_cast<size_t>(e.bytes));
    if (e.bytes == 0) return bytes;
    Status s = fileOf(t).readAt(e.offset, bytes.data(), bytes.size());
    if (!s.ok()) return Status(s.code(), s.message() + " (" + setName(kind, t, bin) + ")");
    return bytes;
}

Status DthtReader::readSetTo(DthtSetKind kind, int64_t t, int bin, void* out) const {
    const DthtSetEntry& e = entry(kind, t, bin);
    if (e.bytes == 0) return Status::Ok();
    Status s = fileOf(t).readAt(e.offset, out, static_cast<size_t>(e.bytes));
    if (!s.ok()) return Status(s.code(), s.message() + " (" + setName(kind, t, bin) + ")");
    return Status::Ok();
}

namespace {

/// What a leaf's record says, whichever layout it came from.
struct LeafShape {
    DthtLeafEncoding enc = DthtLeafEncoding::kList;
    bool zeroCodes = false;
    uint32_t count = 0;
    uint32_t valueBytes = 0;
    uint64_t rawBytes = 0, baseBytes = 0;  // base: without the escaped values
};

/// Checks a leaf's encoding byte, count and escapes against its brick of n voxels and fills
/// `shape`; empty on success, else what is wrong.
std::string leafShape(uint8_t encByte, uint32_t count, uint64_t escapes, uint64_t n,
                      const std::optional<DthtQuantizer>& quant, LeafShape& shape) {
    const uint8_t encValue = encByte & 0x3f;
    if (encValue > 2) return "unknown leaf encoding";
    shape.zeroCodes = (encByte & kDthtLeafZeroCodes) != 0;
    if (shape.zeroCodes && !quant) return "zero-code flag in a float32 store";
    shape.enc = static_cast<DthtLeafEncoding>(encValue);
    if (count == 0 || count > n) return "bad voxel count";
    if (escapes > count) return "more escaped values than voxels";
    shape.count = count;
    shape.valueBytes = shape.zeroCodes ? 0 : quant ? quant->codeBytes() : 4;
    shape.baseBytes = dthtLeafRawBytes(shape.enc, count, n, shape.valueBytes);
    shape.rawBytes = shape.baseBytes + 4 * escapes;
    return {};
}

/// The raw bytes of a coded unit (a version-2 leaf, a version-3 frame): decoded into `raw` unless
/// stored without the codec, where they must be as long as the raw size. Sets `r` to them;
/// empty on success, else what is wrong.
std::string rawBytesOf(Codec codec, bool uncoded, const uint8_t* src, uint32_t stored,
                       uint32_t rawBytes, std::vector<uint8_t>& raw, const uint8_t*& r) {
    r = src;
    if (codec != Codec::kNone && !uncoded) {
        raw.resize(rawBytes);
        Status d = decodePayload(codec, src, stored, raw.data(), raw.size());
        if (!d.ok()) return d.message();
        r = raw.data();
    } else if (stored != rawBytes) {
        return "stored size disagrees with its raw size";
    }
    return {};
}

/// Decodes one leaf's raw bytes (shape.rawBytes of them at r) into `leaf`; empty on success.
std::string decodeLeafBody(const LeafShape& shape, uint64_t n, const uint8_t* r, int bin,
                           const std::optional<DthtQuantizer>& quant, DthtLeaf& leaf) {
    const uint32_t count = shape.count;
    leaf.index.resize(count);
    leaf.value.resize(count);
    switch (shape.enc) {
        case DthtLeafEncoding::kList: {
            const uint32_t ib = indexBytes(n);
            const bool gaps = quant.has_value();
            uint64_t next = 0;  // gaps: the least index the next entry can name
            for (uint32_t j = 0; j < count; ++j) {
                const uint64_t entry =
                    ib == 2 ? get<uint16_t>(r + 2 * j) : get<uint32_t>(r + 4 * j);
                if (gaps) {
                    const uint64_t idx = next + entry;
                    if (idx >= n) return "list gaps run out of the brick";
                    leaf.index[j] = static_cast<uint32_t>(idx);
                    next = idx + 1;
                    continue;
                }
                leaf.index[j] = static_cast<uint32_t>(entry);
                if (leaf.index[j] >= n || (j > 0 && leaf.index[j] <= leaf.index[j - 1]))
                    return "list indices out of order or out of the brick";
            }
            r += static_cast<size_t>(ib) * count;
            break;
        }
        case DthtLeafEncoding::kBitmask: {
            uint32_t j = 0;
            const uint64_t maskBytesLeaf = (n + 7) / 8;
            for (uint64_t byte = 0; byte < maskBytesLeaf; ++byte) {
                uint8_t m = r[byte];
                while (m) {
                    const int bit = std::countr_zero(m);
                    m = static_cast<uint8_t>(m & (m - 1));
                    const uint64_t idx = byte * 8 + static_cast<uint64_t>(bit);
                    if (idx >= n || j >= count) return "bitmask disagrees with its count";
                    leaf.index[j++] = static_cast<uint32_t>(idx);
                }
            }
            if (j != count) return "bitmask disagrees with its count";
            r += maskBytesLeaf;
            break;
        }
        case DthtLeafEncoding::kDense:
            if (count != n) return "dense leaf not full";
            for (uint32_t j = 0; j < count; ++j) leaf.index[j] = j;
            break;
    }
    if (shape.zeroCodes) {
        for (uint32_t j = 0; j < count; ++j) leaf.value[j] = quant->centre(0, bin);
    } else if (quant) {
        const uint32_t escape = quant->escapeCode();
        const uint32_t vb = shape.valueBytes;
        const uint8_t* esc = r + static_cast<size_t>(vb) * count;
        const uint64_t escapes = (shape.rawBytes - shape.baseBytes) / 4;
        uint64_t used = 0;
        for (uint32_t j = 0; j < count; ++j) {
            const uint32_t code = vb == 1   ? r[j]
                                  : vb == 2 ? get<uint16_t>(r + 2 * j)
                                            : get<uint32_t>(r + 4 * j);
            if (code > escape) return "value code out of range";
            if (code < escape) {
                leaf.value[j] = quant->centre(code, bin);
                continue;
            }
            if (used == escapes) return "more escaped values than stored";
            const float v = get<float>(esc + 4 * used++);
            if (!std::isfinite(v)) return "escaped value is not finite";
            leaf.value[j] = v;
        }
        if (used != escapes) return "fewer escaped values than stored";
    } else {
        std::memcpy(leaf.value.data(), r, 4ull * count);
    }
    return {};
}

}  // namespace

Status DthtReader::decodeSet(DthtSetKind kind, int64_t t, int bin, std::span<const uint8_t> bytes,
                             const std::function<void(const DthtLeaf&)>& leafFn) const {
    const DthtSetEntry& e = entry(kind, t, bin);
    auto bad = [&](const std::string& what) {
        return corrupt(m_path + ": " + setName(kind, t, bin) + ": " + what);
    };
    if (e.bytes == 0) return Status::Ok();
    if (bytes.size() != e.bytes)
        return bad("read " + std::to_string(bytes.size()) + " bytes, expected " +
                   std::to_string(e.bytes));
    const uint8_t* dir = bytes.data() + (e.bytes - e.dirBytes);
    if (checksum64(dir, e.dirBytes) != e.dirChecksum) return bad("directory checksum mismatch");
    const bool framed = m_header.version >= 3;
    const size_t dirHead = framed ? 16 : 8;
    if (e.dirBytes < dirHead) return bad("directory shorter than its header");
    const uint32_t maskBytes = get<uint32_t>(dir);
    const uint32_t leaves = get<uint32_t>(dir + 4);
    const uint32_t frameCount = framed ? get<uint32_t>(dir + 8) : 0;
    const uint32_t recordBytes = framed ? get<uint32_t>(dir + 12) : 0;
    const uint64_t expectDir =
        framed ? dirHead + uint64_t(maskBytes) + uint64_t(frameCount) * kDthtFrameRecordBytes +
                     recordBytes
               : dirHead + uint64_t(maskBytes) + uint64_t(leaves) * kDthtLeafRecordBytes;
    if (leaves != e.leaves || leaves == 0 || expectDir != e.dirBytes)
        return bad("directory size disagrees with its leaf count");
    if (framed && (frameCount == 0 || frameCount > leaves))
        return bad("directory: bad frame count " + std::to_string(frameCount));
    const Dims3 grid = m_header.brickGrid();
    auto bricks = bonDecodeMasks(grid, std::span<const uint8_t>(dir + dirHead, maskBytes));
    if (!bricks.ok()) return bad(bricks.status().message());
    if (bricks->size() != leaves)
        return bad("octree has " + std::to_string(bricks->size()) + " leaves, directory " +
                   std::to_string(leaves));
    const uint64_t payloadEnd = e.bytes - e.dirBytes;
    auto brickName = [&](int64_t brick) {
        const Box3 box = m_header.brickBox(brick);
        return "brick " + std::to_string(brick) + " (at voxel " + std::to_string(box.lo.x) + "," +
               std::to_string(box.lo.y) + "," + std::to_string(box.lo.z) + ")";
    };
    DthtLeaf leaf;
    std::vector<uint8_t> raw;
    uint64_t total = 0;
    const uint8_t* rec = dir + dirHead + maskBytes;

    if (!framed) {
        // Versions 1 and 2: a record, a checksum and a codec frame per leaf.
        for (uint32_t i = 0; i < leaves; ++i, rec += kDthtLeafRecordBytes) {
            const int64_t brick = (*bricks)[i];
            auto badLeaf = [&](const std::string& what) {
                return bad(brickName(brick) + ": " + what);
            };
            const uint64_t rel = get<uint64_t>(rec);
            const uint32_t stored = get<uint32_t>(rec + 8);
            const uint32_t rawBytes = get<uint32_t>(rec + 12);
            const uint32_t count = get<uint32_t>(rec + 16);
            const uint8_t encByte = rec[20];
            const uint64_t sum = get<uint64_t>(rec + 24);
            const uint64_t n = static_cast<uint64_t>(m_header.brickBox(brick).count());
            LeafShape shape;
            // The escapes are what the raw size holds beyond the codes.
            const uint32_t vb = (encByte & kDthtLeafZeroCodes) ? 0
                                : m_quant                      ? m_quant->codeBytes()
                                                               : 4;
            const uint64_t base =
                (encByte & 0x3f) <= 2 && count > 0 && count <= n
                    ? dthtLeafRawBytes(static_cast<DthtLeafEncoding>(encByte & 0x3f), count, n, vb)
                    : 0;
            const uint64_t extra = rawBytes >= base ? rawBytes - base : 0;
            std::string why = leafShape(encByte, count, extra / 4, n, m_quant, shape);
            if (!why.empty()) return badLeaf(why);
            if (shape.rawBytes != rawBytes || (extra > 0 && (!m_quant || shape.zeroCodes)))
                return badLeaf("payload size disagrees with its count");
            if (rel > payloadEnd || stored > payloadEnd - rel)
                return badLeaf("payload outside its set");
            const uint8_t* src = bytes.data() + rel;
            if (checksum64(src, stored) != sum) return badLeaf("checksum mismatch");
            const uint8_t* r = nullptr;
            why = rawBytesOf(m_header.codec, (encByte & kDthtLeafUncompressed) != 0, src, stored,
                             rawBytes, raw, r);
            if (!why.empty()) return badLeaf(why);
            leaf.brick = brick;
            why = decodeLeafBody(shape, n, r, bin, m_quant, leaf);
            if (!why.empty()) return badLeaf(why);
            total += count;
            leafFn(leaf);
        }
    } else {
        // Version 3: frames of whole leaves, each one codec call and one checksum; the leaves'
        // records (varints) follow the frame table. Every record is checked against its brick
        // before any frame is decoded, so sizes are known before anything is allocated.
        const uint8_t* frame = rec;
        const uint8_t* recs = frame + uint64_t(frameCount) * kDthtFrameRecordBytes;
        const uint8_t* recsEnd = recs + recordBytes;
        std::vector<LeafShape> shapes(leaves);
        for (uint32_t i = 0; i < leaves; ++i) {
            const int64_t brick = (*bricks)[i];
            const uint64_t n = static_cast<uint64_t>(m_header.brickBox(brick).count());
            uint32_t count = 0, escapes = 0;
            if (!readVarint32(recs, recsEnd, count) || recs == recsEnd)
                return bad(brickName(brick) + ": leaf record runs out of the directory");
            const uint8_t encByte = *recs++;
            if (encByte & kDthtLeafUncompressed)
                return bad(brickName(brick) + ": unknown leaf encoding");
            if (m_quant && !(encByte & kDthtLeafZeroCodes) && !readVarint32(recs, recsEnd, escapes))
                return bad(brickName(brick) + ": leaf record runs out of the directory");
            const std::string why = leafShape(encByte, count, escapes, n, m_quant, shapes[i]);
            if (!why.empty()) return bad(brickName(brick) + ": " + why);
        }
        if (recs != recsEnd) return bad("directory: leaf records longer than their leaves");
        uint64_t at = 0;
        uint32_t first = 0;
        for (uint32_t f = 0; f < frameCount; ++f, frame += kDthtFrameRecordBytes) {
            const uint32_t inFrame = get<uint32_t>(frame);
            const uint32_t stored = get<uint32_t>(frame + 4);
            const uint32_t rawBytes = get<uint32_t>(frame + 8);
            const uint32_t flags = get<uint32_t>(frame + 12);
            const uint64_t sum = get<uint64_t>(frame + 16);
            if (inFrame == 0 || inFrame > leaves - first)
                return bad("frame " + std::to_string(f) + ": bad leaf count");
            const uint32_t end = first + inFrame;
            auto badFrame = [&](const std::string& what) {
                return bad("frame " + std::to_string(f) + " (" + brickName((*bricks)[first]) +
                           (inFrame > 1 ? " to " + brickName((*bricks)[end - 1]) : "") +
                           "): " + what);
            };
            uint64_t want = 0;
            for (uint32_t i = first; i < end; ++i) want += shapes[i].rawBytes;
            if (want != rawBytes) return badFrame("raw size disagrees with its leaves");
            if ((flags & ~kDthtFrameUncoded) != 0) return badFrame("unknown frame flags");
            if (stored > payloadEnd - at) return badFrame("payload outside its set");
            const uint8_t* src = bytes.data() + at;
            if (checksum64(src, stored) != sum) return badFrame("checksum mismatch");
            const bool uncoded = (flags & kDthtFrameUncoded) != 0;
            if (!uncoded && m_header.codec == Codec::kNone)
                return badFrame("coded frame in an uncoded store");
            const uint8_t* r = nullptr;
            const std::string unframed =
                rawBytesOf(m_header.codec, uncoded, src, stored, rawBytes, raw, r);
            if (!unframed.empty()) return badFrame(unframed);
            for (uint32_t i = first; i < end; ++i) {
                const int64_t brick = (*bricks)[i];
                const uint64_t n = static_cast<uint64_t>(m_header.brickBox(brick).count());
                leaf.brick = brick;
                const std::string why = decodeLeafBody(shapes[i], n, r, bin, m_quant, leaf);
                if (!why.empty()) return bad(brickName(brick) + ": " + why);
                r += shapes[i].rawBytes;
                total += shapes[i].count;
                leafFn(leaf);
            }
            at += stored;
            first = end;
        }
        if (first != leaves) return bad("frames hold fewer leaves than the directory");
        if (at != payloadEnd) return bad("frames do not fill the set's payload");
    }
    if (total != e.voxels)
        return bad("leaves hold " + std::to_string(total) + " voxels, table says " +
                   std::to_string(e.voxels));
    return Status::Ok();
}

}  // namespace vs::io
