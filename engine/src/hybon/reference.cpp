// The float64 reference of the HYBON downsampling (DESIGN §3) and the full-histogram mode.
#include "volstream/hybon/reference.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace vs::hybon {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Tap range [a, b) of coarse index c inside a fine axis of n samples.
void tapRange(const FilterTaps& t, int64_t c, int64_t n, int64_t* x0, int* a, int* b) {
    *x0 = 2 * c + t.first;
    *a = static_cast<int>(std::max<int64_t>(0, -*x0));
    *b = static_cast<int>(std::min<int64_t>(t.count, n - *x0));
}

}  // namespace

FilterTaps filterTaps(HybonFilter f) {
    FilterTaps t;
    switch (f) {
        case HybonFilter::kBox:
            t.count = 2, t.first = 0, t.weight = {1, 1};
            break;
        case HybonFilter::kTent:
            t.count = 4, t.first = -1, t.weight = {1, 3, 3, 1};
            break;
        case HybonFilter::kCubic:
            t.count = 8, t.first = -3, t.weight = {1, 27, 121, 235, 235, 121, 27, 1};
            break;
    }
    return t;
}

RefPlaneStats referencePlaneStats(const RefLevel& level, uint32_t levelIndex, uint32_t brickSize,
                                  int64_t bx, int64_t by, int64_t z, double codeSigmas) {
    const Dims3 d = level.dims;
    const int64_t B = brickSize;
    const int64_t x0 = bx * B, y0 = by * B;
    const int64_t ox1 = std::min(d.x, x0 + B), oy1 = std::min(d.y, y0 + B);
    const int64_t x1 = std::min(d.x, x0 + B + 1), y1 = std::min(d.y, y0 + B + 1);
    RefPlaneStats r;
    r.mn = r.lo = std::numeric_limits<double>::infinity();
    r.mx = r.hi = -std::numeric_limits<double>::infinity();
    double sum = 0;
    auto at = [&](int64_t x, int64_t y) { return static_cast<size_t>((z * d.y + y) * d.x + x); };
    for (int64_t y = y0; y < y1; ++y)
        for (int64_t x = x0; x < x1; ++x) {
            const double m = level.mu[at(x, y)];
            if (std::isnan(m)) continue;
            const double s = levelIndex > 0 ? codeSigmas * level.sigma[at(x, y)] : 0.0;
            r.mn = std::min(r.mn, m);
            r.mx = std::max(r.mx, m);
            r.lo = std::min(r.lo, m - s);
            r.hi = std::max(r.hi, m + s);
            if (x < ox1 && y < oy1) {
                ++r.valid;
                sum += m;
            }
        }
    if (levelIndex == 0 && r.valid > 0) {
        r.mean = sum / double(r.valid);
        double m2 = 0;
        for (int64_t y = y0; y < oy1; ++y)
            for (int64_t x = x0; x < ox1; ++x) {
                const double m = level.mu[at(x, y)];
                if (!std::isnan(m)) m2 += (m - r.mean) * (m - r.mean);
            }
        r.sigma = std::sqrt(m2 / double(r.valid));
    }
    return r;
}

std::vector<uint16_t> referenceNormals(const RefLevel& level,
                                       const std::array<double, 3>& spacing) {
    const Dims3 d = level.dims;
    std::vector<uint16_t> out(static_cast<size_t>(d.count()), io::kHybonNoNormal);
    auto at = [&](int64_t x, int64_t y, int64_t z) {
        return level.mu[static_cast<size_t>((z * d.y + y) * d.x + x)];
    };
    const int64_t n[3] = {d.x, d.y, d.z};
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y)
            for (int64_t x = 0; x < d.x; ++x) {
                const double c = at(x, y, z);
                if (std::isnan(c)) continue;
                double g[3];
                for (int a = 0; a < 3; ++a) {
                    int64_t p[3] = {x, y, z}, q[3] = {x, y, z};
                    --p[a];
                    ++q[a];
                    const bool okA = p[a] >= 0 && !std::isnan(at(p[0], p[1], p[2]));
                    const bool okB = q[a] < n[a] && !std::isnan(at(q[0], q[1], q[2]));
                    const double va = okA ? at(p[0], p[1], p[2]) : 0.0;
                    const double vb = okB ? at(q[0], q[1], q[2]) : 0.0;
                    g[a] = okA && okB ? 0.5 * (vb - va) : okB ? vb - c : okA ? c - va : 0.0;
                    g[a] /= spacing[static_cast<size_t>(a)];
                }
                out[static_cast<size_t>((z * d.y + y) * d.x + x)] =
                    io::hybonEncodeNormal(g[0], g[1], g[2]);
            }
    return out;
}

RefLevel referenceLevel0(const float* data, const Dims3& dims, std::optional<double> background) {
    RefLevel l;
    l.dims = dims;
    const size_t n = static_cast<size_t>(dims.count());
    l.mu.resize(n);
    l.sigma.assign(n, 0.0);
    for (size_t i = 0; i < n; ++i) {
        const float v = data[i];
        const bool bg = !std::isfinite(v) || (background && static_cast<double>(v) == *background);
        l.mu[i] = bg ? kNaN : static_cast<double>(v);
        if (bg) l.sigma[i] = kNaN;
    }
    return l;
}

RefLevel referenceDownsample(const RefLevel& fine, HybonFilter filter) {
    const FilterTaps t = filterTaps(filter);
    RefLevel c;
    c.dims = io::hybonHalf(fine.dims);
    const size_t n = static_cast<size_t>(c.dims.count());
    c.mu.resize(n);
    c.sigma.resize(n);
    const Dims3 f = fine.dims;
    for (int64_t z = 0; z < c.dims.z; ++z)
        for (int64_t y = 0; y < c.dims.y; ++y)
            for (int64_t x = 0; x < c.dims.x; ++x) {
                int64_t x0, y0, z0;
                int ja, jb, ka, kb, la, lb;
                tapRange(t, x, f.x, &x0, &ja, &jb);
                tapRange(t, y, f.y, &y0, &ka, &kb);
                tapRange(t, z, f.z, &z0, &la, &lb);
                double sw = 0, swm = 0, mn = INFINITY, mx = -INFINITY;
                auto at = [&](int j, int k, int l) {
                    return static_cast<size_t>((z0 + l) * f.y * f.x + (y0 + k) * f.x + x0 + j);
                };
                for (int l = la; l < lb; ++l)
                    for (int k = ka; k < kb; ++k)
                        for (int j = ja; j < jb; ++j) {
                            const double m = fine.mu[at(j, k, l)];
                            if (std::isnan(m)) continue;
                            const double w = double(t.weight[j]) * t.weight[k] * t.weight[l];
                            sw += w;
                            swm += w * m;
                            mn = std::min(mn, m);
                            mx = std::max(mx, m);
                        }
                const size_t o = static_cast<size_t>((z * c.dims.y + y) * c.dims.x + x);
                if (sw == 0) {
                    c.mu[o] = c.sigma[o] = kNaN;
                    continue;
                }
                const double mu = std::clamp(swm / sw, mn, mx);
                double s2 = 0;
                for (int l = la; l < lb; ++l)
                    for (int k = ka; k < kb; ++k)
                        for (int j = ja; j < jb; ++j) {
                            const size_t i = at(j, k, l);
                            const double m = fine.mu[i];
                            if (std::isnan(m)) continue;
                            const double w = double(t.weight[j]) * t.weight[k] * t.weight[l];
                            const double s = fine.sigma[i];
                            s2 += w * (s * s + (m - mu) * (m - mu));
                        }
                c.mu[o] = mu;
                c.sigma[o] = std::sqrt(s2 / sw);
            }
    return c;
}

std::vector<RefLevel> referencePyramid(const float* data, const Dims3& dims, HybonFilter filter,
                                       std::optional<double> background) {
    std::vector<RefLevel> levels;
    levels.push_back(referenceLevel0(data, dims, background));
    const uint32_t count = io::hybonLevelCount(dims);
    for (uint32_t l = 1; l < count; ++l)
        levels.push_back(referenceDownsample(levels.back(), filter));
    return levels;
}

Result<std::vector<float>> fullHistograms(const std::vector<float>& mu0, const Dims3& dims,
                                          HybonFilter filter, uint32_t level, int bins, double lo,
                                          double hi) {
    if (dims.count() > 128 * 128 * 128)
        return resourceExhausted("full-histogram mode is for volumes up to 128^3 voxels, not " +
                                 toString(dims));
    if (bins < 1 || bins > 4096) return invalidArgument("full histograms: bad bin count");
    if (level >= io::hybonLevelCount(dims))
        return outOfRange("full histograms: level " + std::to_string(level) + " does not exist");
    const FilterTaps t = filterTaps(filter);
    const size_t B = static_cast<size_t>(bins);
    // Level 0 as histograms: one count in the sample's bin (background: none).
    Dims3 d = dims;
    std::vector<float> h(static_cast<size_t>(d.count()) * B, 0.0f);
    for (size_t i = 0; i < mu0.size(); ++i) {
        const float v = mu0[i];
        if (std::isnan(v)) continue;
        const double u = hi > lo ? (v - lo) / (hi - lo) * bins : 0.0;
        h[i * B + static_cast<size_t>(std::clamp(std::floor(u), 0.0, double(bins - 1)))] = 1.0f;
    }
    std::vector<double> acc(B);
    for (uint32_t n = 0; n < level; ++n) {
        const Dims3 c = io::hybonHalf(d);
        std::vector<float> ch(static_cast<size_t>(c.count()) * B, 0.0f);
        for (int64_t z = 0; z < c.z; ++z)
            for (int64_t y = 0; y < c.y; ++y)
                for (int64_t x = 0; x < c.x; ++x) {
                    int64_t x0, y0, z0;
                    int ja, jb, ka, kb, la, lb;
                    tapRange(t, x, d.x, &x0, &ja, &jb);
                    tapRange(t, y, d.y, &y0, &ka, &kb);
                    tapRange(t, z, d.z, &z0, &la, &lb);
                    std::fill(acc.begin(), acc.end(), 0.0);
                    double sw = 0;
                    for (int l = la; l < lb; ++l)
                        for (int k = ka; k < kb; ++k)
                            for (int j = ja; j < jb; ++j) {
                                const size_t i =
                                    static_cast<size_t>(((z0 + l) * d.y + (y0 + k)) * d.x + x0 + j);
                                const float* src = h.data() + i * B;
                                double total = 0;
                                for (size_t b = 0; b < B; ++b) total += src[b];
                                if (total == 0) continue;  // background
                                const double w = double(t.weight[j]) * t.weight[k] * t.weight[l];
                                sw += w;
                                for (size_t b = 0; b < B; ++b) acc[b] += w * src[b];
                            }
                    if (sw == 0) continue;
                    float* dst = ch.data() + static_cast<size_t>((z * c.y + y) * c.x + x) * B;
                    for (size_t b = 0; b < B; ++b) dst[b] = static_cast<float>(acc[b] / sw);
                }
        h.swap(ch);
        d = c;
    }
    return h;
}

}  // namespace vs::hybon
