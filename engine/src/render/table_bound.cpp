// TableOpacityBound: running maxima over the sigma rows, a sparse table over mu.
#include "volstream/render/table_bound.h"

#include <algorithm>
#include <cmath>

namespace vs::render {

void TableOpacityBound::build(const std::vector<float>& rgba, uint32_t muSize, uint32_t sigmaSize,
                              float valueMin, float valueMax, float sigmaMax) {
    m_mu = muSize, m_sigma = sigmaSize;
    m_vmin = valueMin;
    m_muScale = double(muSize - 1) / double(valueMax - valueMin);
    m_sigmaScale = 1.0 / double(sigmaMax);
    m_levels = 1;
    while ((uint32_t(1) << m_levels) <= muSize) ++m_levels;
    m_max.assign(size_t(m_levels) * sigmaSize * muSize, 0.0f);
    for (uint32_t r = 0; r < sigmaSize; ++r)
        for (uint32_t i = 0; i < muSize; ++i) {
            const float a = rgba[(size_t(i) * sigmaSize + r) * 4 + 3];
            at(0, r, i) = std::max(a, r > 0 ? at(0, r - 1, i) : 0.0f);
        }
    for (uint32_t k = 1; k < m_levels; ++k)
        for (uint32_t r = 0; r < sigmaSize; ++r)
            for (uint32_t i = 0; i + (uint32_t(1) << k) <= muSize; ++i)
                at(k, r, i) = std::max(at(k - 1, r, i), at(k - 1, r, i + (1u << (k - 1))));
}

float TableOpacityBound::query(float lo, float hi, float sigma) const {
    // The entries the kernel can blend, widened by a thousandth of an entry for the float
    // rounding of its index arithmetic and native_sqrt.
    auto muIndex = [&](double v, double slack) {
        const double x = std::clamp((v - m_vmin) * m_muScale + slack, 0.0, double(m_mu - 1));
        return std::min(uint32_t(x), m_mu - 2);
    };
    const uint32_t ia = muIndex(lo, -1e-3), ib = muIndex(hi, 1e-3) + 1;
    const double y =
        std::min(std::sqrt(std::max(double(sigma), 0.0) * m_sigmaScale) * (1.0 + 1e-4), 1.0) *
            double(m_sigma - 1) +
        1e-3;
    const uint32_t r = std::min(uint32_t(y), m_sigma - 2) + 1;
    uint32_t k = 0;
    while ((uint32_t(2) << k) <= ib - ia + 1) ++k;
    return std::max(at(k, r, ia), at(k, r, ib + 1 - (uint32_t(1) << k)));
}

}  // namespace vs::render
