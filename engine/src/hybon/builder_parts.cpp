// A build in parts (volstream/hybon/parts.h): the split into slabs of brick layers with their
// halos, a rank's slab build, part 0's build of the levels above, and the brick summaries that
// travel between them.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <optional>

#include "builder_impl.h"
#include "volstream/hybon/parts.h"
#include "volstream/hybon/reference.h"

namespace vs::hybon {
namespace detail {
namespace {

template <typename T>
void append(std::vector<uint8_t>& out, const T& v) {
    const auto* p = reinterpret_cast<const uint8_t*>(&v);
    out.insert(out.end(), p, p + sizeof v);
}

/// Reads a T at `at`, advancing it; false past the end.
template <typename T>
bool take(const uint8_t* bytes, size_t n, size_t& at, T* v) {
    if (n - at < sizeof(T) || at > n) return false;
    std::memcpy(v, bytes + at, sizeof(T));
    at += sizeof(T);
    return true;
}

}  // namespace

Status Builder::pushAt(uint32_t n, int64_t z0, int64_t nz) {
    Level& L = m_L[n];
    VS_CHECK_EQ(z0, L.winZ0 + L.winCount);
    L.winCount += nz;
    return pushSlab(n, z0, nz);
}

// Layout: u64 non-finite, u64 background, u64 count, then count × (u32 level, u32 0, u64 brick,
// BrickInfo). Both ends run the same build of volstream, so a BrickInfo travels as its bytes.
std::vector<uint8_t> Builder::brickSummaries() const {
    std::vector<uint8_t> out;
    append<uint64_t>(out, m_nonFinite);
    append<uint64_t>(out, m_background);
    uint64_t count = 0;
    for (uint32_t n = m_first; n <= m_last; ++n)
        count += uint64_t(std::max<int64_t>(0, m_L[n].layerHi - m_L[n].layerLo)) *
                 uint64_t(m_L[n].grid.x * m_L[n].grid.y);
    append<uint64_t>(out, count);
    for (uint32_t n = m_first; n <= m_last; ++n) {
        const Level& L = m_L[n];
        const size_t perLayer = size_t(L.grid.x * L.grid.y);
        for (size_t i = size_t(L.layerLo) * perLayer; i < size_t(L.layerHi) * perLayer; ++i) {
            append<uint32_t>(out, n);
            append<uint32_t>(out, 0);
            append<uint64_t>(out, i);
            append(out, L.bricks[i]);
        }
    }
    return out;
}

Status Builder::takeBrickSummaries(const uint8_t* bytes, size_t n, uint32_t part) {
    size_t at = 0;
    uint64_t nonFinite = 0, background = 0, count = 0;
    const auto bad = [&] {
        return internalError("hybon build: part " + std::to_string(part) +
                             "'s brick summaries are malformed");
    };
    if (!take(bytes, n, at, &nonFinite) || !take(bytes, n, at, &background) ||
        !take(bytes, n, at, &count))
        return bad();
    for (uint64_t k = 0; k < count; ++k) {
        uint32_t level = 0, zero = 0;
        uint64_t i = 0;
        BrickInfo info;
        if (!take(bytes, n, at, &level) || !take(bytes, n, at, &zero) || !take(bytes, n, at, &i) ||
            !take(bytes, n, at, &info) || level >= m_levels || i >= m_L[level].bricks.size())
            return bad();
        info.part = part;
        m_L[level].bricks[size_t(i)] = info;
    }
    if (at != n) return bad();
    m_nonFinite += nonFinite;
    m_background += background;
    return Status::Ok();
}

}  // namespace detail

Result<PartLayout> planParts(const Dims3& dims, const BuildOptions& o, int ranks) {
    if (ranks < 1) return invalidArgument("hybon build: a build in parts needs ranks");
    VS_RETURN_IF_ERROR(validateBuildOptions(dims, o));
    const int64_t B = o.brickSize;
    const FilterTaps taps = filterTaps(o.filter);
    const int64_t h = detail::normalHalo(o);
    const uint32_t root = io::hybonRootLevel(dims, o.brickSize);
    const int64_t layers0 = io::hybonBrickGrid(dims, 0, o.brickSize).z;
    if (layers0 < ranks)
        return invalidArgument("hybon build: " + std::to_string(ranks) + " ranks need at least " +
                               std::to_string(ranks) + " brick layers along z; " + toString(dims) +
                               " in bricks of " + std::to_string(B) + " has " +
                               std::to_string(layers0));
    // One candidate per level: its layers split evenly, each rank's needs computed from the top
    // down (its own bricks' slices with overlap and the normals' halo, and the taps of the
    // coarser slices it computes).
    auto layout = [&](uint32_t top) -> std::optional<PartLayout> {
        const int64_t G = io::hybonBrickGrid(dims, top, o.brickSize).z;
        if (G < ranks) return std::nullopt;
        PartLayout p;
        p.top = top;
        for (int r = 0; r <= ranks; ++r) p.bounds.push_back(G * r / ranks);
        for (int r = 0; r < ranks; ++r) {
            PartLayout::Share s;
            s.layerLo.resize(top + 1);
            s.layerHi.resize(top + 1);
            s.firstSlice.resize(top + 1);
            int64_t a = 0, b = 0;  // the level above's needs, in its slices
            for (int64_t n = top; n >= 0; --n) {
                const Dims3 g = io::hybonBrickGrid(dims, uint32_t(n), o.brickSize);
                const int64_t D = io::hybonLevelDims(dims, uint32_t(n)).z;
                const int64_t lo = std::min(p.bounds[size_t(r)] << (top - n), g.z);
                const int64_t hi = std::min(p.bounds[size_t(r) + 1] << (top - n), g.z);
                s.layerLo[size_t(n)] = lo;
                s.layerHi[size_t(n)] = hi;
                int64_t needLo = std::max<int64_t>(0, lo * B - h);
                int64_t needHi = std::min(hi * B + 1 + h, D);
                if (n < int64_t(top)) {
                    needLo = std::min(needLo, std::max<int64_t>(0, 2 * a + taps.first));
                    needHi = std::max(needHi, std::min(D, 2 * (b - 1) + taps.first + taps.count));
                }
                s.firstSlice[size_t(n)] = needLo;
                if (n == int64_t(top)) {
                    s.topLo = lo * B;
                    s.topHi = std::min(hi * B, D);
                }
                a = needLo;
                b = needHi;
            }
            s.needLo = a;
            s.needHi = b;
            s.ownLo = std::min(s.layerLo[0] * B, dims.z);
            s.ownHi = std::min(s.layerHi[0] * B, dims.z);
            p.shares.push_back(std::move(s));
        }
        // Halos come from the next rank on each side only.
        for (int r = 0; r < ranks; ++r) {
            const PartLayout::Share& s = p.shares[size_t(r)];
            if (s.ownLo >= s.ownHi) return std::nullopt;
            if (r > 0 && s.needLo < p.shares[size_t(r) - 1].ownLo) return std::nullopt;
            if (r + 1 < ranks && s.needHi > p.shares[size_t(r) + 1].ownHi) return std::nullopt;
        }
        return p;
    };
    // The build's time in units of one process building it all: the slowest rank's slab, then
    // rank 0 alone on the levels above top (each an eighth of the one below, so (1/8)^(top+1) ·
    // 8/7 of the work).
    auto cost = [&](const PartLayout& p) {
        int64_t most = 0;
        for (const PartLayout::Share& s : p.shares) most = std::max(most, s.ownHi - s.ownLo);
        return double(most) / double(dims.z) + std::pow(0.125, double(p.top) + 1) * 8.0 / 7.0;
    };
    std::optional<PartLayout> best;
    for (int64_t top = root; top >= 0; --top) {
        std::optional<PartLayout> p = layout(uint32_t(top));
        if (p && (!best || cost(*p) < cost(*best))) best = std::move(p);
    }
    if (!best)
        return invalidArgument("hybon build: no split of " + toString(dims) + " among " +
                               std::to_string(ranks) +
                               " ranks keeps every halo within the neighbouring slab");
    return *best;
}

struct PartBuild::Impl {
    ClContext* ctx = nullptr;
    Dims3 dims;
    BuildOptions options;
    PartLayout layout;
    int rank = 0;
    std::unique_ptr<io::HybonWriter> file;
    detail::PayloadCoding coding;
    std::unique_ptr<detail::PayloadWriter> writer;
    std::unique_ptr<detail::Builder> slab, top;
    BuildSummary summary;
    io::HybonHeader header;
    std::vector<io::HybonRecord> leaves;  // part 0: the records without a payload
    int nextShare = 0;                    // part 0: the rank whose share addShare takes next
    std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
};

PartBuild::PartBuild(std::unique_ptr<Impl> impl) : m(std::move(impl)) {}
PartBuild::~PartBuild() = default;

Result<std::unique_ptr<PartBuild>> PartBuild::create(ClContext& ctx, const Dims3& dims,
                                                     const BuildOptions& options,
                                                     const PartLayout& layout, int rank,
                                                     const std::string& partPath) {
    VS_RETURN_IF_ERROR(validateBuildOptions(dims, options));
    if (rank < 0 || rank >= layout.ranks())
        return invalidArgument("hybon build: rank " + std::to_string(rank) + " of a split in " +
                               std::to_string(layout.ranks()));
    auto m = std::make_unique<Impl>();
    m->ctx = &ctx;
    m->dims = dims;
    m->options = options;
    m->layout = layout;
    m->rank = rank;
    VS_ASSIGN_OR_RETURN(m->file, io::HybonWriter::create(partPath));
    m->coding.codec = options.codec;
    m->coding.tolerance = options.tolerance;
    m->coding.losslessCodec = options.losslessCodec;
    m->coding.normals = options.normals;
    VS_ASSIGN_OR_RETURN(m->coding.packing,
                        io::HybonPacking::fromHeader(detail::packingHeader(options)));
    m->writer = std::make_unique<detail::PayloadWriter>(*m->file, m->coding);
    return std::unique_ptr<PartBuild>(new PartBuild(std::move(m)));
}

Status PartBuild::buildSlab(const Level0Reader& read, size_t nativeBytes) {
    const PartLayout::Share& s = m->layout.shares[size_t(m->rank)];
    detail::BuildShare share;
    share.firstLevel = 0;
    share.lastLevel = m->layout.top;
    share.layerLo = s.layerLo;
    share.layerHi = s.layerHi;
    share.firstSlice = s.firstSlice;
    share.countLo = s.ownLo;
    share.countHi = s.ownHi;
    share.exportLast = true;
    share.exportLo = s.topLo;
    share.exportHi = s.topHi;
    m->slab = std::make_unique<detail::Builder>(*m->ctx, m->dims, m->options, m->writer.get(),
                                                nullptr, share);
    VS_RETURN_IF_ERROR(m->slab->init());
    return detail::pushSlabs(*m->slab, m->dims, read, m->options, nativeBytes, s.needLo, s.needHi,
                             s.ownLo);
}

std::vector<uint8_t> PartBuild::share() const {
    // Summaries, then the level-top slices: u64 μ count, μ, u64 σ count, σ.
    std::vector<uint8_t> out = m->slab->brickSummaries();
    for (const std::vector<float>* v : {&m->slab->exportedMu(), &m->slab->exportedSigma()}) {
        detail::append<uint64_t>(out, v->size());
        const auto* p = reinterpret_cast<const uint8_t*>(v->data());
        out.insert(out.end(), p, p + v->size() * sizeof(float));
    }
    return out;
}

Result<std::vector<std::vector<io::HybonRecord>>> PartBuild::buildTop(
    const std::vector<std::vector<uint8_t>>& shares) {
    if (int(shares.size()) != m->layout.ranks())
        return invalidArgument("hybon build: part 0 builds the top from every rank's share");
    for (int r = 0; r < m->layout.ranks(); ++r) VS_RETURN_IF_ERROR(addShare(r, shares[size_t(r)]));
    return endTop();
}

Status PartBuild::addShare(int r, const std::vector<uint8_t>& bytes) {
    const PartLayout& layout = m->layout;
    const uint32_t top = layout.top;
    if (m->rank != 0 || r != m->nextShare || r >= layout.ranks())
        return invalidArgument("hybon build: part 0 takes the shares of ranks 0, 1, ... in order");
    if (r == 0) {
        // The levels above top, cutting none of level top (the ranks' own).
        const uint32_t levels = io::hybonLevelCount(m->dims);
        detail::BuildShare share;
        share.firstLevel = top;
        share.layerLo.assign(levels, 0);
        share.layerHi.assign(levels, std::numeric_limits<int64_t>::max());
        share.layerHi[top] = 0;
        share.countHi = 0;  // level 0 is counted by the ranks
        m->top = std::make_unique<detail::Builder>(*m->ctx, m->dims, m->options, m->writer.get(),
                                                   nullptr, share);
        VS_RETURN_IF_ERROR(m->top->init());
    }
    ++m->nextShare;
    const Dims3 topDims = io::hybonLevelDims(m->dims, top);
    const size_t slice = size_t(topDims.sliceCount());
    // Level top goes up in pieces of at most a slab's worth of slices, so the top builder's
    // windows stay the size they were planned for.
    const int64_t piece =
        std::max<int64_t>(1, detail::slabSlices(m->dims, m->options) >> std::min(top, 30u));
    const PartLayout::Share& s = layout.shares[size_t(r)];
    // The summaries end where the slices start: their count says where.
    size_t at = 16;
    uint64_t count = 0;
    const auto bad = [&] {
        return internalError("hybon build: rank " + std::to_string(r) + "'s share is malformed");
    };
    if (!detail::take(bytes.data(), bytes.size(), at, &count) ||
        count > bytes.size() / sizeof(detail::BrickInfo))
        return bad();
    const size_t summaryEnd = at + size_t(count) * (16 + sizeof(detail::BrickInfo));
    if (summaryEnd > bytes.size()) return bad();
    VS_RETURN_IF_ERROR(m->top->takeBrickSummaries(bytes.data(), summaryEnd, uint32_t(r)));
    at = summaryEnd;
    const size_t want = size_t(s.topHi - s.topLo) * slice;
    uint64_t nMu = 0, nSigma = 0;
    if (!detail::take(bytes.data(), bytes.size(), at, &nMu) || nMu != want) return bad();
    const auto* mu = reinterpret_cast<const float*>(bytes.data() + at);
    at += want * sizeof(float);
    if (!detail::take(bytes.data(), bytes.size(), at, &nSigma) || nSigma != (top > 0 ? want : 0) ||
        bytes.size() - at != nSigma * sizeof(float))
        return bad();
    const auto* sigma = reinterpret_cast<const float*>(bytes.data() + at);
    for (int64_t z = s.topLo; z < s.topHi; z += piece) {
        const int64_t nz = std::min(piece, s.topHi - z);
        const size_t from = size_t(z - s.topLo) * slice, n = size_t(nz) * slice;
        auto [dm, ds] = m->top->levelRoom(top, nz);
        std::memcpy(dm, mu + from, n * sizeof(float));
        if (top > 0) std::memcpy(ds, sigma + from, n * sizeof(float));
        VS_RETURN_IF_ERROR(m->top->pushAt(top, z, nz));
    }
    return Status::Ok();
}

Result<std::vector<std::vector<io::HybonRecord>>> PartBuild::endTop() {
    if (m->rank != 0 || m->nextShare != m->layout.ranks())
        return invalidArgument("hybon build: part 0 ends the top after every rank's share");
    detail::Collapsed c = m->top->collapseAll();
    m->header = c.header;
    m->summary = c.summary;
    std::vector<std::vector<io::HybonRecord>> perPart(size_t(m->layout.ranks()));
    m->leaves.clear();
    for (const io::HybonRecord& r : c.records) {
        if (r.hasPayload())
            perPart[r.part()].push_back(r);
        else
            m->leaves.push_back(r);
    }
    return perPart;
}

Status PartBuild::finishPart(std::vector<io::HybonRecord>& records, uint64_t buildId) {
    for (const io::HybonRecord& r : records)
        if (!r.hasPayload() || r.part() != uint32_t(m->rank))
            return invalidArgument("hybon build: part " + std::to_string(m->rank) +
                                   " was given a record of another part");
    return m->file->finishPart(uint32_t(m->rank), uint32_t(m->layout.ranks()), buildId, records);
}

uint64_t PartBuild::partBytes() const { return m->file->finishedBytes(); }

Status PartBuild::writeIndex(const std::string& out,
                             const std::vector<std::vector<io::HybonRecord>>& parts,
                             const std::vector<io::HybonPart>& files, uint64_t buildId) {
    if (m->rank != 0 || !m->top)
        return invalidArgument("hybon build: part 0 writes the index after buildTop");
    std::vector<io::HybonRecord> all = m->leaves;
    for (const auto& p : parts) all.insert(all.end(), p.begin(), p.end());
    VS_RETURN_IF_ERROR(io::writeHybonIndex(out, m->header, std::move(all), buildId, files));
    std::error_code ec;
    m->summary.storeBytes = std::filesystem::file_size(out, ec);
    for (const io::HybonPart& f : files) m->summary.storeBytes += f.fileBytes;
    m->summary.plannedMemory = plannedBuildMemory(m->dims, m->options);
    m->summary.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - m->t0).count();
    return Status::Ok();
}

const BuildSummary& PartBuild::summary() const { return m->summary; }

}  // namespace vs::hybon
