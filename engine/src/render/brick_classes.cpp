// Brick classification (see brick_classes.h): summaries of staged bricks, the classifier's
// visibility test, cell and sheet classes, and their cache.
#include "brick_classes.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "view.h"

namespace vs::render {

bool Classifier::isoIn(float lo, float hi) const {
    for (uint32_t i = 0; i < f->isoCount; ++i)
        if (f->isoValue[i] >= lo && f->isoValue[i] <= hi) return true;
    return false;
}

bool Classifier::visible(float lo, float hi, float sigma) const {
    if (!(lo <= hi)) return false;  // all background (NaN)
    // A spread (Gaussian, sigma > 0) reaches into the range whatever its mean; a point does not.
    // (HYBON's coarse means stay within their taps' span, so a mean at the end has sigma 0 there;
    // the exception is for sources whose pairs do not.)
    if (!(gaussian && sigma > 0.0f) &&
        (double(hi) <= clearAtOrBelow || double(lo) >= clearAtOrAbove))
        return isoIn(lo, hi);
    const double w = gaussian ? 3.0 * double(sigma) : 0.0;
    bool shows = hi + w >= vis0 && lo - w <= vis1;
    // The kernel drops samples of table opacity <= floor; a blend of entries exceeds the
    // largest by at most rounding, hence the 1e-5 margin.
    if (shows && alphaMax) shows = alphaMax->query(lo, hi, sigma) * (1.0f + 1e-5f) >= floor;
    return shows || isoIn(lo, hi);
}

uint64_t Classifier::identity(uint64_t table) const {
    uint64_t h = hashDouble(hashDouble(hashMix(0xc1a55, gaussian), vis0), vis1);
    h = hashDouble(hashDouble(h, clearAtOrBelow), clearAtOrAbove);
    // With the floor in Gaussian mode the classes follow the table, not just the visible
    // interval.
    if (alphaMax) h = hashDouble(hashMix(h, table), floor);
    for (uint32_t i = 0; i < f->isoCount; ++i) h = hashDouble(h, f->isoValue[i]);
    return h;
}

size_t BrickSummary::bytes() const {
    size_t n = cellLo.size() * 3;
    for (int a = 0; a < 3; ++a) n += sheetLo[a].size() * 3;
    return n * sizeof(float) + sizeof(*this);
}

std::shared_ptr<BrickSummary> summarize(const BrickRef& r, const float* mu, bool hasSigma) {
    auto out = std::make_shared<BrickSummary>();
    const float inf = std::numeric_limits<float>::infinity();
    const Dims3 s = r.box.size();
    for (int a = 0; a < 3; ++a) {
        out->sheetLo[a].assign(size_t(s[a]), inf);
        out->sheetHi[a].assign(size_t(s[a]), -inf);
        out->sheetSigma[a].assign(size_t(s[a]), 0.0f);
    }
    // Disjoint cells of the payload box first, dilated below.
    constexpr int64_t C = VS_RENDER_CELL, S = VS_RENDER_CELL_LOG2;
    static_assert(C >= 2,
                  "an isosurface's reach, cells c - 1 .. c + 1, must cover two voxels past c");
    const int64_t bx = (s.x + C - 1) / C, by = (s.y + C - 1) / C, bz = (s.z + C - 1) / C;
    std::vector<float> clo(size_t(bx * by * bz), inf), chi(clo.size(), -inf), csg(clo.size(), 0.0f);
    const int64_t pair = hasSigma ? 2 : 1;  // (mu, sigma) pairs above level 0
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y) {
            const float* row = mu + (z * s.y + y) * s.x * pair;
            const size_t crow = size_t(((z >> S) * by + (y >> S)) * bx);
            float rlo = inf, rhi = -inf, rsg = 0.0f;  // the row, for the y and z sheets
            for (int64_t x = 0; x < s.x; ++x) {
                const float v = row[x * pair];
                if (std::isnan(v)) continue;
                const float sig = hasSigma ? row[x * pair + 1] : 0.0f;
                rlo = std::min(rlo, v), rhi = std::max(rhi, v), rsg = std::max(rsg, sig);
                float& xl = out->sheetLo[0][size_t(x)];
                float& xh = out->sheetHi[0][size_t(x)];
                float& xs = out->sheetSigma[0][size_t(x)];
                xl = std::min(xl, v), xh = std::max(xh, v), xs = std::max(xs, sig);
                const size_t c = crow + size_t(x >> S);
                clo[c] = std::min(clo[c], v), chi[c] = std::max(chi[c], v);
                csg[c] = std::max(csg[c], sig);
            }
            for (int a = 1; a < 3; ++a) {
                const size_t k = size_t(a == 1 ? y : z);
                out->sheetLo[a][k] = std::min(out->sheetLo[a][k], rlo);
                out->sheetHi[a][k] = std::max(out->sheetHi[a][k], rhi);
                out->sheetSigma[a][k] = std::max(out->sheetSigma[a][k], rsg);
            }
        }
    const Dims3 os = r.own.size();
    const int64_t nx = (os.x + C - 1) / C, ny = (os.y + C - 1) / C, nz = (os.z + C - 1) / C;
    out->cells[0] = nx, out->cells[1] = ny, out->cells[2] = nz;
    out->cellLo.assign(size_t(nx * ny * nz), inf);
    out->cellHi.assign(out->cellLo.size(), -inf);
    out->cellSigma.assign(out->cellLo.size(), 0.0f);
    // A sample owned by cell c (voxels [Cc, Cc + C) of an axis) reads its bilinear corners,
    // voxels [Cc, Cc + C] on its own sheet: within the payload's disjoint cells c and c + 1.
    for (int64_t cz = 0; cz < nz; ++cz)
        for (int64_t cy = 0; cy < ny; ++cy)
            for (int64_t cx = 0; cx < nx; ++cx) {
                float l = inf, h = -inf, g = 0.0f;
                for (int64_t z = cz; z <= std::min(cz + 1, bz - 1); ++z)
                    for (int64_t y = cy; y <= std::min(cy + 1, by - 1); ++y)
                        for (int64_t x = cx; x <= std::min(cx + 1, bx - 1); ++x) {
                            const size_t c = size_t((z * by + y) * bx + x);
                            l = std::min(l, clo[c]), h = std::max(h, chi[c]);
                            g = std::max(g, csg[c]);
                        }
                const size_t c = size_t((cz * ny + cy) * nx + cx);
                out->cellLo[c] = l, out->cellHi[c] = h, out->cellSigma[c] = g;
            }
    return out;
}

namespace {

// Whether an isosurface crosses the cell's reach: its crossings lie between a sample on sheet k
// and the ray's point on the next sheet (the walk's, either side), up to a voxel away in-plane,
// so the reach is voxels [Cc - 1, Cc + C + 2) per axis: the samples' spans of cells c - 1 and c.
bool isoInReach(const BrickSummary& sum, int64_t cx, int64_t cy, int64_t cz,
                const Classifier& cls) {
    const int64_t nx = sum.cells[0], ny = sum.cells[1];
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (int64_t z = std::max<int64_t>(cz - 1, 0); z <= cz; ++z)
        for (int64_t y = std::max<int64_t>(cy - 1, 0); y <= cy; ++y)
            for (int64_t x = std::max<int64_t>(cx - 1, 0); x <= cx; ++x) {
                const size_t c = size_t((z * ny + y) * nx + x);
                lo = std::min(lo, sum.cellLo[c]), hi = std::max(hi, sum.cellHi[c]);
            }
    return lo <= hi && cls.isoIn(lo, hi);
}

}  // namespace

CellClasses classifyCells(const BrickRef& r, const BrickSummary& sum, const Classifier& cls) {
    CellClasses out;
    for (int m = 0; m < 3; ++m) {
        const int n = int(r.own.hi[m] - r.own.lo[m]);
        const std::vector<float>& lo = sum.sheetLo[size_t(m)];
        const std::vector<float>& hi = sum.sheetHi[size_t(m)];
        const std::vector<float>& sg = sum.sheetSigma[size_t(m)];
        for (int k = 0; k < n; ++k) {
            const size_t a = size_t(k);
            bool keep = cls.visible(lo[a], hi[a], sg[a]);
            if (!keep && a + 1 < lo.size() && lo[a + 1] <= hi[a + 1])
                // the cell from sheet k to k+1 holds crossings of the values between the two
                keep = cls.isoIn(std::min(lo[a], lo[a + 1]), std::max(hi[a], hi[a + 1]));
            if (keep) out.sheetMask[m][k >> 5] |= 1u << (k & 31);
        }
    }
    const int64_t nx = sum.cells[0], ny = sum.cells[1], nz = sum.cells[2];
    out.bits.assign(size_t((nx * ny * nz + 31) / 32), 0u);
    int64_t keptLo[3] = {r.own.hi.x, r.own.hi.y, r.own.hi.z},
            keptHi[3] = {r.own.lo.x, r.own.lo.y, r.own.lo.z};
    const bool iso = cls.f && cls.f->isoCount > 0;
    for (int64_t cz = 0; cz < nz; ++cz)
        for (int64_t cy = 0; cy < ny; ++cy)
            for (int64_t cx = 0; cx < nx; ++cx) {
                const size_t bit = size_t((cz * ny + cy) * nx + cx);
                if (!cls.visible(sum.cellLo[bit], sum.cellHi[bit], sum.cellSigma[bit]) &&
                    !(iso && isoInReach(sum, cx, cy, cz, cls)))
                    continue;
                out.bits[bit / 32] |= 1u << (bit % 32);
                const int64_t c[3] = {cx, cy, cz};
                for (int a = 0; a < 3; ++a) {
                    constexpr int64_t C = VS_RENDER_CELL;
                    keptLo[a] = std::min(keptLo[a], r.own.lo[a] + C * c[a]);
                    keptHi[a] =
                        std::max(keptHi[a], std::min(r.own.hi[a], r.own.lo[a] + C * c[a] + C));
                }
            }
    if (!(keptLo[0] < keptHi[0]))
        out.kept = Box3{r.own.lo, r.own.lo};
    else
        out.kept = Box3{{keptLo[0], keptLo[1], keptLo[2]}, {keptHi[0], keptHi[1], keptHi[2]}};
    return out;
}

Box3 classifyBrick(const BrickRef& r, VsRenderTile& t, const CellClasses* classes,
                   const Classifier& cls, std::vector<uint32_t>& cellBits) {
    std::fill(std::begin(t.sheetMask), std::end(t.sheetMask), 0u);
    if (t.flags & VS_TILE_UNIFORM) {
        if (!cls.visible(r.source.mu, r.source.mu, r.source.sigma)) return Box3{r.own.lo, r.own.lo};
        const int n = int(r.own.hi[t.major] - r.own.lo[t.major]);
        for (int k = 0; k < n; ++k) t.sheetMask[k >> 5] |= 1u << (k & 31);
        return r.own;
    }
    std::copy(std::begin(classes->sheetMask[t.major]), std::end(classes->sheetMask[t.major]),
              std::begin(t.sheetMask));
    t.cellOffset = uint32_t(cellBits.size());
    t.flags |= VS_TILE_CELLS;
    cellBits.insert(cellBits.end(), classes->bits.begin(), classes->bits.end());
    return classes->kept;
}

void CellClassCache::use(uint64_t classifierIdentity) {
    if (classifierIdentity != m_for || m_bytes > m_limit) {
        m_classes.clear();
        m_bytes = 0;
        m_for = classifierIdentity;
    }
}

const CellClasses* CellClassCache::find(uint64_t summaryIdentity) const {
    auto it = m_classes.find(summaryIdentity);
    return it == m_classes.end() ? nullptr : &it->second;
}

const CellClasses& CellClassCache::insert(uint64_t summaryIdentity, CellClasses classes) {
    m_bytes += bytesOf(classes);
    auto [it, added] = m_classes.try_emplace(summaryIdentity);
    if (!added) m_bytes -= bytesOf(it->second);
    it->second = std::move(classes);
    return it->second;
}

}  // namespace vs::render
