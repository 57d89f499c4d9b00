// The largest opacity the (mu, sigma) transfer-function table can give the samples of a region,
// for the renderer's opacity floor (Scene::opacityFloor): a cell whose bound is at most the floor
// holds no sample the splat kernel would composite, so it is skipped without sampling.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace vs::render {

/// Built from the device table (muSize rows of sigmaSize premultiplied RGBA entries, sigma axis
/// quadratic: entry j at sigmaMax (j / (sigmaSize - 1))^2, as vs_render_gaussian_table lays it
/// out). Per sigma row r it keeps the running maximum of opacity over the rows 0..r, and over
/// those a sparse table of maxima of 2^k neighbouring mu entries, so that a query is two lookups.
class TableOpacityBound {
  public:
    void build(const std::vector<float>& rgba, uint32_t muSize, uint32_t sigmaSize, float valueMin,
               float valueMax, float sigmaMax);
    bool empty() const { return m_max.empty(); }

    /// At least the opacity of every lookup the splat kernel makes at a mu in [lo, hi] and a sigma
    /// in [0, sigma] (bilinear between the four entries around a point, with the kernel's float
    /// index arithmetic and native_sqrt), and no more than the largest entry of the entries
    /// those lookups blend, widened by one on each side.
    float query(float lo, float hi, float sigma) const;

  private:
    float at(uint32_t k, uint32_t r, uint32_t i) const {
        return m_max[(std::size_t(k) * m_sigma + r) * m_mu + i];
    }
    float& at(uint32_t k, uint32_t r, uint32_t i) {
        return m_max[(std::size_t(k) * m_sigma + r) * m_mu + i];
    }
    uint32_t m_mu = 0, m_sigma = 0, m_levels = 0;
    double m_vmin = 0, m_muScale = 0, m_sigmaScale = 0;
    std::vector<float> m_max;  // [level][sigma row][mu]
};

}  // namespace vs::render
