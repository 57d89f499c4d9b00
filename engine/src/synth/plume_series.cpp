// Plume series generator: separable Gaussians (one 1D table per axis and plume) keep it fast.
#include "volstream/synth/plume_series.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace vs::synth {

namespace {

struct Plume {
    double cx, cy, cz;  // path centre, in [0, 1]
    double ax, ay, az;  // path amplitude
    double wx, wy, wz;  // path angular speeds (radians per step)
    double px, py, pz;  // path phases
    double sigma;       // core radius, fraction of the smallest extent
    double amp, ampSpeed, ampPhase;
};

}  // namespace

void plumeStep(const PlumeSeriesParams& p, int t, float* out) {
    const Dims3 d = p.dims;
    std::mt19937_64 rng(p.seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Plume> plumes(static_cast<size_t>(std::max(0, p.plumes)));
    for (Plume& q : plumes) {
        q = {0.3 + 0.4 * u(rng),   0.3 + 0.4 * u(rng),  0.3 + 0.4 * u(rng),   0.1 + 0.15 * u(rng),
             0.1 + 0.15 * u(rng),  0.05 + 0.1 * u(rng), 0.02 + 0.04 * u(rng), 0.02 + 0.04 * u(rng),
             0.01 + 0.03 * u(rng), 6.283 * u(rng),      6.283 * u(rng),       6.283 * u(rng),
             0.05 + 0.07 * u(rng), 0.6 + 0.6 * u(rng),  0.03 + 0.05 * u(rng), 6.283 * u(rng)};
    }
    const double minExtent = static_cast<double>(std::min({d.x, d.y, d.z}));
    const int64_t slice = d.sliceCount();
    // Background: stratified in z plus a ripple whose phase drifts slowly with time.
    std::vector<double> bz(static_cast<size_t>(d.z)), rx(static_cast<size_t>(d.x)),
        ry(static_cast<size_t>(d.y));
    for (int64_t z = 0; z < d.z; ++z)
        bz[static_cast<size_t>(z)] =
            0.25 * (1.0 - static_cast<double>(z) / std::max<int64_t>(1, d.z - 1));
    for (int64_t x = 0; x < d.x; ++x)
        rx[static_cast<size_t>(x)] =
            std::sin(6.283 * 3.0 * x / static_cast<double>(d.x) + 0.05 * t);
    for (int64_t y = 0; y < d.y; ++y)
        ry[static_cast<size_t>(y)] =
            std::sin(6.283 * 2.0 * y / static_cast<double>(d.y) - 0.03 * t);
    for (int64_t z = 0; z < d.z; ++z)
        for (int64_t y = 0; y < d.y; ++y) {
            float* row = out + z * slice + y * d.x;
            const double base = bz[static_cast<size_t>(z)];
            const double ripple = 0.02 * ry[static_cast<size_t>(y)];
            for (int64_t x = 0; x < d.x; ++x)
                row[x] = static_cast<float>(base + ripple * rx[static_cast<size_t>(x)]);
        }
    std::vector<double> gx, gy, gz;
    for (const Plume& q : plumes) {
        const double s = q.sigma * minExtent;
        const double cx = (q.cx + q.ax * std::sin(q.wx * t + q.px)) * (d.x - 1);
        const double cy = (q.cy + q.ay * std::sin(q.wy * t + q.py)) * (d.y - 1);
        const double cz = (q.cz + q.az * std::sin(q.wz * t + q.pz)) * (d.z - 1);
        const double amp = q.amp * (0.75 + 0.25 * std::sin(q.ampSpeed * t + q.ampPhase));
        auto table = [&](std::vector<double>& g, int64_t n, double c) {
            g.resize(static_cast<size_t>(n));
            for (int64_t i = 0; i < n; ++i) {
                const double r = (static_cast<double>(i) - c) / s;
                g[static_cast<size_t>(i)] = std::exp(-0.5 * r * r);
            }
        };
        table(gx, d.x, cx);
        table(gy, d.y, cy);
        table(gz, d.z, cz);
        for (int64_t z = 0; z < d.z; ++z) {
            const double az = amp * gz[static_cast<size_t>(z)];
            if (az < 1e-4) continue;  // the tail is far below float resolution of the field
            for (int64_t y = 0; y < d.y; ++y) {
                const double ayz = az * gy[static_cast<size_t>(y)];
                if (ayz < 1e-4) continue;
                float* row = out + z * slice + y * d.x;
                for (int64_t x = 0; x < d.x; ++x)
                    row[x] += static_cast<float>(ayz * gx[static_cast<size_t>(x)]);
            }
        }
    }
}

}  // namespace vs::synth
