// In-memory render source: bricks are views of the caller's samples (level 0) or of the levels the
// HYBON builder's kernels computed in memory; codes and emptiness follow the builder's rules, so a
// frame skips and draws exactly the bricks a store built from the same samples would.
#include "volstream/render/memory_source.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace vs::render {
namespace {

constexpr uint32_t kMemoryStoreId = 2;

/// The histogram code of a payload brick as the builder records it: the span of
/// [mu - k sigma, mu + k sigma] over the stored box (overlap included), in double as the stats
/// kernel forms it (k sigma of a float sigma is exact in double), clamped to the range.
/// Returns false when no voxel of the owned box is valid (the builder's background leaf).
bool brickCode(const float* mu, const float* sigma, const Dims3& d, const Box3& box,
               const Box3& own, double vmin, double vmax, uint32_t* code) {
    const double k = double(io::kHybonCodeSigmas);
    double lo = INFINITY, hi = -INFINITY;
    bool ownedValid = false;
    for (int64_t z = box.lo.z; z < box.hi.z; ++z)
        for (int64_t y = box.lo.y; y < box.hi.y; ++y) {
            const size_t row = size_t((z * d.y + y) * d.x);
            const bool ownRow = z < own.hi.z && y < own.hi.y;
            for (int64_t x = box.lo.x; x < box.hi.x; ++x) {
                const float m = mu[row + size_t(x)];
                if (m != m) continue;
                const double sd = sigma ? k * double(sigma[row + size_t(x)]) : 0.0;
                lo = std::min(lo, double(m) - sd);
                hi = std::max(hi, double(m) + sd);
                ownedValid = ownedValid || (ownRow && x < own.hi.x);
            }
        }
    if (!ownedValid) return false;
    *code = io::hybonHistogramCode(std::max(lo, vmin), std::min(hi, vmax), vmin, vmax);
    if (lo > vmax) *code = 1u << 31;
    if (hi < vmin) *code = 1u;
    return true;
}

}  // namespace

Result<std::shared_ptr<MemorySource>> MemorySource::create(ClContext& ctx,
                                                           const MemoryVolume& volume,
                                                           const MemorySourceOptions& options) {
    if (volume.samples == nullptr) return invalidArgument("memory source: no samples");
    if (volume.dims.x <= 0 || volume.dims.y <= 0 || volume.dims.z <= 0)
        return invalidArgument("memory source: empty dims " + toString(volume.dims));
    hybon::BuildOptions bo;
    bo.brickSize = options.brickSize;
    bo.filter = options.filter;
    VS_RETURN_IF_ERROR(hybon::validateBuildOptions(volume.dims, bo));
    for (double s : volume.spacing)
        if (!(s > 0) || !std::isfinite(s))
            return invalidArgument("memory source: spacing must be positive and finite");
    std::shared_ptr<MemorySource> s(new MemorySource(ctx, volume, options));
    s->m_levelCount = io::hybonLevelCount(volume.dims);
    s->measure();
    return s;
}

void MemorySource::bumpVersion() {
    ++m_version;
    m_levels.clear();
    measure();
}

Dims3 MemorySource::levelDims(uint32_t level) const {
    return io::hybonLevelDims(m_volume.dims, level);
}

void MemorySource::measure() {
    const Dims3 d = m_volume.dims;
    const size_t n = size_t(d.count());
    float mn = std::numeric_limits<float>::infinity(), mx = -mn;
    for (size_t i = 0; i < n; ++i) {
        const float v = m_volume.samples[i];
        if (!std::isfinite(v)) continue;
        mn = std::min(mn, v), mx = std::max(mx, v);
    }
    m_range = mn <= mx ? std::pair<double, double>{mn, mx} : std::pair<double, double>{0.0, 0.0};
    const uint32_t B = m_options.brickSize;
    const Dims3 g = io::hybonBrickGrid(d, 0, B);
    m_level0Codes.assign(size_t(g.count()), 0u);
    for (int64_t bz = 0; bz < g.z; ++bz)
        for (int64_t by = 0; by < g.y; ++by)
            for (int64_t bx = 0; bx < g.x; ++bx) {
                const Box3 box = io::hybonBrickBox(d, bx, by, bz, B);
                const Box3 own{
                    box.lo,
                    {std::min<int64_t>(d.x, (bx + 1) * B), std::min<int64_t>(d.y, (by + 1) * B),
                     std::min<int64_t>(d.z, (bz + 1) * B)}};
                uint32_t code = 0;
                if (brickCode(m_volume.samples, nullptr, d, box, own, m_range.first, m_range.second,
                              &code))
                    m_level0Codes[size_t((bz * g.y + by) * g.x + bx)] = code;
            }
}

uint64_t MemorySource::heldBytes() const {
    uint64_t bytes = m_level0Codes.capacity() * sizeof(uint32_t);
    for (const hybon::LevelArrays& L : m_levels)
        bytes += (L.mu.capacity() + L.sigma.capacity()) * sizeof(float);
    return bytes;
}

Status MemorySource::ensureLevels() {
    if (!m_levels.empty()) return Status::Ok();
    hybon::BuildOptions bo;
    bo.brickSize = m_options.brickSize;
    bo.filter = m_options.filter;
    bo.spacing = m_volume.spacing;
    bo.origin = m_volume.origin;
    VS_ASSIGN_OR_RETURN(m_levels,
                        hybon::buildLevelsInMemory(m_ctx, m_volume.dims, m_volume.samples, bo));
    if (m_levels.size() != m_levelCount)
        return internalError("memory source: the builder made " + std::to_string(m_levels.size()) +
                             " levels, expected " + std::to_string(m_levelCount));
    return Status::Ok();
}

Result<SourceBrick> MemorySource::classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                           uint32_t visCode) {
    SourceBrick out;
    if (level >= m_levelCount) return out;
    const uint32_t B = m_options.brickSize;
    const Dims3 d = levelDims(level);
    const Dims3 g = io::hybonBrickGrid(m_volume.dims, level, B);
    if (bx < 0 || by < 0 || bz < 0 || bx >= g.x || by >= g.y || bz >= g.z) return out;
    uint32_t code = 0;
    if (level == 0) {
        code = m_level0Codes[size_t((bz * g.y + by) * g.x + bx)];
    } else {
        VS_RETURN_IF_ERROR(ensureLevels());
        const hybon::LevelArrays& L = m_levels[level];
        const Box3 box = io::hybonBrickBox(d, bx, by, bz, B);
        const Box3 own{box.lo,
                       {std::min<int64_t>(d.x, (bx + 1) * B), std::min<int64_t>(d.y, (by + 1) * B),
                        std::min<int64_t>(d.z, (bz + 1) * B)}};
        if (!brickCode(L.mu.data(), L.sigma.data(), d, box, own, m_range.first, m_range.second,
                       &code))
            code = 0;
    }
    if (code == 0) return out;  // no valid voxel: nothing to draw
    if ((code & visCode) == 0) {
        out.kind = BrickClass::kSkipped;
        return out;
    }
    out.kind = BrickClass::kPayload;
    out.key = BrickKey{kMemoryStoreId, uint16_t(level), BrickKind::kBrick,
                       uint64_t((bz * g.y + by) * g.x + bx)};
    out.version = m_version;
    return out;
}

Result<uint64_t> MemorySource::stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                                     float* out) {
    (void)brick;
    const Dims3 d = levelDims(level);
    const Dims3 s = box.size();
    if (level == 0) {
        float* dst = out;
        for (int64_t z = 0; z < s.z; ++z)
            for (int64_t y = 0; y < s.y; ++y, dst += s.x)
                std::memcpy(dst,
                            m_volume.samples +
                                size_t(((box.lo.z + z) * d.y + box.lo.y + y) * d.x + box.lo.x),
                            size_t(s.x) * sizeof(float));
        return uint64_t(0);
    }
    VS_RETURN_IF_ERROR(ensureLevels());
    const hybon::LevelArrays& L = m_levels[level];
    float* dst = out;
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y) {
            const size_t row = size_t(((box.lo.z + z) * d.y + box.lo.y + y) * d.x + box.lo.x);
            for (int64_t x = 0; x < s.x; ++x, dst += 2) {
                dst[0] = L.mu[row + size_t(x)];
                dst[1] = L.sigma[row + size_t(x)];
            }
        }
    return uint64_t(0);
}

}  // namespace vs::render
