// DTHT render source: bricks with no active voxel are empty; a brick's version folds in those of
// its + neighbours, whose first layer its tile draws as overlap.
#include "dtht_source.h"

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
    s->m_active = std::make_unique<dtht::ActiveSet>(s->m_reader);
    const auto& h = s->m_reader->header();
    const auto r = range ? *range : std::array<double, 2>{h.rangeMin, h.rangeMax};
    auto q = s->m_active->reset(time, r[0], r[1]);
    if (!q.ok()) return q.status();
    s->m_brickVersion.assign(size_t(h.brickCount()), 0);
    s->m_field.assign(size_t(h.dims.count()), std::numeric_limits<float>::quiet_NaN());
    for (auto& v : s->m_brickVersion) v = s->m_versionCounter++;
    s->m_active->materialize(s->m_field.data());
    return s;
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
    const auto& h = m_reader->header();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int64_t index : m_active->changedBricks()) {
        m_brickVersion[size_t(index)] = m_versionCounter++;
        const Box3 box = h.brickBox(index);
        const Dims3 s = box.size();
        const dtht::ActiveBrick* b = m_active->brick(index);
        for (int64_t z = 0; z < s.z; ++z)
            for (int64_t y = 0; y < s.y; ++y) {
                float* row =
                    m_field.data() +
                    size_t(((box.lo.z + z) * h.dims.y + box.lo.y + y) * h.dims.x + box.lo.x);
                if (b)
                    std::memcpy(row, b->value.data() + size_t((z * s.y + y) * s.x),
                                size_t(s.x) * sizeof(float));
                else
                    std::fill(row, row + s.x, nan);
            }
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
    const Dims3 s = box.size();
    const Dims3& d = m_reader->header().dims;
    float* dst = out;
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y, dst += s.x)
            std::memcpy(
                dst,
                m_field.data() + size_t(((box.lo.z + z) * d.y + box.lo.y + y) * d.x + box.lo.x),
                size_t(s.x) * sizeof(float));
    return uint64_t(0);
}

}  // namespace vs::render
