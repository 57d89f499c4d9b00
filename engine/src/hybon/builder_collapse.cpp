// The builder's last stage: moments of every subtree bottom-up, then top-down the largest
// subtrees that are all background or uniform become leaves; the index and header are written.
#include <algorithm>

#include "builder_impl.h"

namespace vs::hybon::detail {
namespace {

/// Calls f(level, bx, by, bz) for each child of brick (bx, by, bz) of level n: its octants, or
/// above the root level the single brick below.
template <typename F>
void forChildren(const std::vector<Level>& levels, uint32_t root, uint32_t n, int64_t bx,
                 int64_t by, int64_t bz, F&& f) {
    if (n == 0) return;
    if (n > root) {
        f(n - 1, 0, 0, 0);
        return;
    }
    const Dims3 g = levels[n - 1].grid;
    for (int c = 0; c < 8; ++c) {
        const int64_t x = 2 * bx + (c & 1), y = 2 * by + ((c >> 1) & 1),
                      z = 2 * bz + ((c >> 2) & 1);
        if (x < g.x && y < g.y && z < g.z) f(n - 1, x, y, z);
    }
}

}  // namespace

void Moments::merge(const Moments& o) {
    if (o.count == 0) return;
    if (count == 0) {
        *this = o;
        return;
    }
    const double n = count + o.count, d = o.mean - mean;
    mean += d * (o.count / n);
    m2 += o.m2 + d * d * (count * o.count / n);
    count = n;
}

void Builder::aggregateMoments() {
    for (uint32_t n = 1; n < m_levels; ++n) {
        const Dims3 g = m_L[n].grid;
        for (int64_t bz = 0; bz < g.z; ++bz)
            for (int64_t by = 0; by < g.y; ++by)
                for (int64_t bx = 0; bx < g.x; ++bx) {
                    BrickInfo& info = brickAt(n, bx, by, bz);
                    forChildren(m_L, m_root, n, bx, by, bz,
                                [&](uint32_t cn, int64_t x, int64_t y, int64_t z) {
                                    const BrickInfo& ch = brickAt(cn, x, y, z);
                                    info.agg.merge(ch.agg);
                                    info.aggMin = std::min(info.aggMin, ch.aggMin);
                                    info.aggMax = std::max(info.aggMax, ch.aggMax);
                                });
                }
    }
}

void Builder::collapse(std::vector<io::HybonRecord>& records, BuildSummary& s) {
    const int64_t B = m_opt.brickSize;
    auto extentVoxels = [&](uint32_t n, int64_t bx, int64_t by, int64_t bz) {
        const int64_t e = B << n;
        auto axis = [&](int64_t b, int64_t d) { return std::min(d, (b + 1) * e) - b * e; };
        return double(axis(bx, m_dims.x)) * double(axis(by, m_dims.y)) * double(axis(bz, m_dims.z));
    };
    auto visit = [&](auto&& self, uint32_t n, int64_t bx, int64_t by, int64_t bz) -> void {
        BrickInfo& info = brickAt(n, bx, by, bz);
        io::HybonRecord r;
        r.nodeIndex = io::hybonNodeIndex(n, m_root, bx, by, bz);
        r.level = static_cast<uint16_t>(n);
        r.mu = static_cast<float>(info.agg.mean);
        r.sigma = static_cast<float>(info.agg.sigma());
        bool leaf = true;
        if (info.ownedValid == 0) {
            r.flags = io::kHybonBackground;
            r.min = r.max = kNaNf;
            r.code = 0;
            ++s.backgroundLeaves;
        } else if (m_opt.epsilon > 0 && info.ownedValid == info.ownedTotal &&
                   info.agg.count == extentVoxels(n, bx, by, bz) &&
                   info.agg.sigma() < m_opt.epsilon) {
            r.flags = io::kHybonUniform;
            r.min = static_cast<float>(info.aggMin);
            r.max = static_cast<float>(info.aggMax);
            r.code = io::hybonHistogramCode(info.aggMin, info.aggMax, m_min, m_max);
            ++s.uniformLeaves;
        } else {
            leaf = false;
            r.offset = info.payload.offset;
            r.reserved[0] = info.part;
            r.storedBytes = info.payload.stored;
            r.checksum = info.payload.checksum;
            r.flags = info.payload.raw        ? io::kHybonRawPayload
                      : info.payload.lossless ? io::kHybonLosslessPayload
                                              : 0;
            r.min = info.mn;
            r.max = info.mx;
            r.code = io::hybonHistogramCode(std::max(info.spanLo, m_min),
                                            std::min(info.spanHi, m_max), m_min, m_max);
            if (info.spanLo > m_max) r.code = 1u << 31;
            if (info.spanHi < m_min) r.code = 1u;
            ++s.payloadBricks;
        }
        records.push_back(r);
        if (!leaf)
            forChildren(
                m_L, m_root, n, bx, by, bz,
                [&](uint32_t cn, int64_t x, int64_t y, int64_t z) { self(self, cn, x, y, z); });
    };
    visit(visit, m_levels - 1, 0, 0, 0);
}

io::HybonHeader packingHeader(const BuildOptions& o) {
    io::HybonHeader h;
    h.flags = (o.background ? uint32_t(io::kHybonHasBackground) : 0u) |
              (o.normals ? uint32_t(io::kHybonHasNormals) : 0u);
    h.background = o.background.value_or(0.0);
    h.level0Type = o.level0Type;
    h.level0Scale = o.level0Type == ScalarType::kFloat32 ? 1.0 : o.level0Scale;
    h.level0Offset = o.level0Type == ScalarType::kFloat32 ? 0.0 : o.level0Offset;
    // A lossy store bounds every decoded σ by its tolerance, which a 16-bit code need not keep.
    h.sigmaForm =
        io::codecIsLossy(o.codec) ? io::HybonSigmaForm::kFloat32 : io::HybonSigmaForm::kU16PerPlane;
    return h;
}

io::HybonHeader Builder::header() const {
    io::HybonHeader h = packingHeader(m_opt);
    h.dims = m_dims;
    h.levels = m_levels;
    h.brickSize = m_opt.brickSize;
    h.filter = m_opt.filter;
    h.codec = m_opt.codec;
    if (io::codecIsLossy(m_opt.codec)) {
        h.losslessCodec = m_opt.losslessCodec;
        h.tolerance = m_opt.tolerance;
    }
    h.valueMin = m_min;
    h.valueMax = m_max;
    h.epsilon = m_opt.epsilon;
    h.nonFiniteSamples = m_nonFinite;
    h.backgroundSamples = m_background;
    h.spacing = m_opt.spacing;
    h.origin = m_opt.origin;
    return h;
}

Collapsed Builder::collapseAll() {
    for (Level& L : m_L) VS_CHECK_LT(L.layer, 0);
    Collapsed c;
    BuildSummary& s = c.summary;
    s.levels = m_levels;
    for (const BrickInfo& b : m_L[0].bricks) {
        m_min = std::min(m_min, double(b.mn));
        m_max = std::max(m_max, double(b.mx));
    }
    if (!(m_min <= m_max)) m_min = m_max = 0.0;  // no valid sample at all
    aggregateMoments();
    collapse(c.records, s);
    uint64_t live = 0;
    for (const auto& r : c.records) live += r.hasPayload() ? r.storedBytes : 0;
    s.bricks = c.records.size();
    s.storeBytes = io::kHybonHeaderBytes + live + c.records.size() * io::kHybonRecordBytes;
    s.nonFiniteSamples = m_nonFinite;
    s.backgroundSamples = m_background;
    s.valueMin = m_min;
    s.valueMax = m_max;
    s.inputVoxels = static_cast<uint64_t>(m_dims.count());
    c.header = header();
    return c;
}

Result<BuildSummary> Builder::finish() {
    VS_CHECK(m_writer != nullptr);
    Collapsed c = collapseAll();
    uint64_t live = 0;
    for (const auto& r : c.records) live += r.hasPayload() ? r.storedBytes : 0;
    c.summary.compacted = live != m_writer->payloadBytes();
    VS_RETURN_IF_ERROR(m_writer->finish(c.header, std::move(c.records)));
    return c.summary;
}

}  // namespace vs::hybon::detail
