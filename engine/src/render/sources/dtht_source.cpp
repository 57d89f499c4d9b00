// DTHT render source: bricks with no active voxel are empty; a brick's version folds in those of
// its + neighbours, whose first layer its tile draws as overlap.
#include "dtht_source.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <limits>

namespace vs::render {
namespace {
constexpr uint32_t kDthtStoreId = 1;

uint64_t versionMix(uint64_t h, uint64_t v) { return mixBits64(h ^ (v + 0x9e3779b97f4a7c15ull)); }
}  // namespace

Result<std::shared_ptr<DthtSource>> DthtSource::open(const std::string& path, int64_t time,
                                                     std::optional<std::array<double, 2>> range) {
    std::shared_ptr<DthtSource> s(new DthtSource());
    VS_ASSIGN_OR_RETURN(s->m_reader, io::DthtReader::open(path));
    const auto& h = s->m_reader->header();
    s->m_brickVersion.assign(size_t(h.brickCount()), 0);
    VS_RETURN_IF_ERROR(
        s->load(time, range ? *range : std::array<double, 2>{h.rangeMin, h.rangeMax}, {}));
    return s;
}

Status DthtSource::load(int64_t time, std::array<double, 2> range,
                        const std::optional<BrickRegion>& region) {
    const auto& h = m_reader->header();
    dtht::ActiveSetOptions o;
    Box3 fieldBox{{0, 0, 0}, h.dims};
    if (region) {
        // The region's bricks and the + neighbours whose first voxel layer its tiles draw.
        const Dims3 g = h.brickGrid();
        const int64_t B = h.brick;
        std::array<int64_t, 3> lo{}, hi{};
        for (int a = 0; a < 3; ++a) {
            lo[size_t(a)] = std::clamp<int64_t>(region->lo[size_t(a)], 0, g[a]);
            hi[size_t(a)] = std::clamp<int64_t>(region->hi[size_t(a)] + 1, lo[size_t(a)], g[a]);
        }
        o.region = {{lo, hi}};
        fieldBox.lo = {lo[0] * B, lo[1] * B, lo[2] * B};
        fieldBox.hi = {std::min(h.dims.x, hi[0] * B), std::min(h.dims.y, hi[1] * B),
                       std::min(h.dims.z, hi[2] * B)};
    }
    auto active = std::make_unique<dtht::ActiveSet>(m_reader, o);
    auto q = active->reset(time, range[0], range[1]);
    if (!q.ok()) return q.status();
    // Everything is new: the old field, active set and region go only once this one is in.
    m_active = std::move(active);
    m_range = range;
    m_region = region;
    m_fieldBox = fieldBox;
    std::vector<float>(size_t(fieldBox.count()), std::numeric_limits<float>::quiet_NaN())
        .swap(m_field);
    for (auto& v : m_brickVersion) v = m_versionCounter++;
    for (int64_t index : m_active->bricks()) copyBrick(index);
    return Status::Ok();
}

Status DthtSource::setRegion(const std::optional<BrickRegion>& region) {
    const bool same = region.has_value() == m_region.has_value() &&
                      (!region || (region->lo == m_region->lo && region->hi == m_region->hi));
    if (same) return Status::Ok();
    return load(m_active->time(), m_range, region);
}

void DthtSource::copyBrick(int64_t index) {
    const auto& h = m_reader->header();
    const Box3 box = h.brickBox(index);
    const Dims3 s = box.size(), f = m_fieldBox.size();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const dtht::ActiveBrick* b = m_active->brick(index);
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y) {
            float* row =
                m_field.data() +
                size_t(((box.lo.z - m_fieldBox.lo.z + z) * f.y + box.lo.y - m_fieldBox.lo.y + y) *
                           f.x +
                       box.lo.x - m_fieldBox.lo.x);
            if (b)
                std::memcpy(row, b->value.data() + size_t((z * s.y + y) * s.x),
                            size_t(s.x) * sizeof(float));
            else
                std::fill(row, row + s.x, nan);
        }
}

Status DthtSource::setTime(int64_t t) {
    if (m_active->time() == t) return Status::Ok();
    const auto t0 = std::chrono::steady_clock::now();
    auto q = m_active->setTime(t);
    if (!q.ok()) return q.status();
    updateActive();
    m_updateMs +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return Status::Ok();
}

Status DthtSource::setRange(double lo, double hi) {
    if (m_active->binsFor(lo, hi) == std::make_pair(m_active->binFirst(), m_active->binLast()))
        return Status::Ok();
    auto q = m_active->setRange(lo, hi);
    if (!q.ok()) return q.status();
    m_range = {lo, hi};
    updateActive();
    return Status::Ok();
}

uint64_t DthtSource::heldBytes() const {
    return m_field.capacity() * sizeof(float) + m_brickVersion.capacity() * sizeof(uint64_t) +
           m_active->heldBytes();
}

double DthtSource::takeUpdateMs() {
    const double ms = m_updateMs;
    m_updateMs = 0;
    return ms;
}

void DthtSource::updateActive() {
    for (int64_t index : m_active->changedBricks()) {
        m_brickVersion[size_t(index)] = m_versionCounter++;
        copyBrick(index);  // only held bricks change
    }
}

Result<SourceBrick> DthtSource::classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                         uint32_t visCode) {
    (void)level, (void)visCode;  // one level; the active set already holds only the range
    SourceBrick out;
    const Dims3 d = m_reader->header().dims;
    const int64_t B = m_reader->header().brick;
    const Dims3 grid{(d.x + B - 1) / B, (d.y + B - 1) / B, (d.z + B - 1) / B};
    const int64_t linear = (bz * grid.y + by) * grid.x + bx;
    if (!m_active->brick(linear)) return out;
    // The tile shows the brick and the overlap layer of its + neighbours.
    uint64_t v = 0;
    for (int c = 0; c < 8; ++c) {
        const int64_t nx = bx + (c & 1), ny = by + ((c >> 1) & 1), nz = bz + (c >> 2);
        if (nx < grid.x && ny < grid.y && nz < grid.z)
            v = versionMix(v, m_brickVersion[size_t((nz * grid.y + ny) * grid.x + nx)]);
    }
    out.kind = BrickClass::kPayload;
    out.version = v;
    out.key = BrickKey{kDthtStoreId, 0, BrickKind::kBrick, uint64_t(linear)};
    return out;
}

Result<uint64_t> DthtSource::stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                                   float* out) {
    (void)level, (void)brick;
    const Dims3 s = box.size(), f = m_fieldBox.size();
    for (int a = 0; a < 3; ++a)
        if (box.lo[a] < m_fieldBox.lo[a] || box.hi[a] > m_fieldBox.hi[a])
            return internalError(m_reader->path() +
                                 ": a brick outside the region this DTHT source holds was staged");
    float* dst = out;
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y, dst += s.x)
            std::memcpy(dst,
                        m_field.data() + size_t(((box.lo.z - m_fieldBox.lo.z + z) * f.y + box.lo.y -
                                                 m_fieldBox.lo.y + y) *
                                                    f.x +
                                                box.lo.x - m_fieldBox.lo.x),
                        size_t(s.x) * sizeof(float));
    return uint64_t(0);
}

}  // namespace vs::render
