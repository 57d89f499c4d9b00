// The float64 reference of DESIGN §3 (the numbers the HYBON builder and kernels are held to):
// filter taps, one downsampling step, the whole pyramid, and the full-histogram mode.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/io/hybon_format.h"

namespace vs::hybon {

using io::HybonFilter;

/// Integer taps of a filter (their sum normalises them). Coarse voxel i reads fine sample
/// 2i + first + j for tap j: box [1,1] from 2i, tent [1,3,3,1] from 2i-1, cubic
/// [1,27,121,235,235,121,27,1] from 2i-3.
struct FilterTaps {
    int count = 2;
    int first = 0;
    std::array<int, 8> weight{};
};
FilterTaps filterTaps(HybonFilter f);

/// One level in double: μ and σ per voxel (x fastest), NaN μ (and σ) = background.
struct RefLevel {
    Dims3 dims;
    std::vector<double> mu, sigma;
};

/// Level 0: μ = f, σ = 0; non-finite samples and samples equal to `background` are background.
RefLevel referenceLevel0(const float* data, const Dims3& dims,
                         std::optional<double> background = std::nullopt);
/// Level n+1 from level n, in double, exactly as DESIGN §3 (two passes: μ' then
/// Σw(σ² + (μ − μ')²)), with μ' clamped to the tap range so constants stay exact.
RefLevel referenceDownsample(const RefLevel& fine, HybonFilter filter);
/// Levels 0 .. levels-1 (down to 1x1x1).
std::vector<RefLevel> referencePyramid(const float* data, const Dims3& dims, HybonFilter filter,
                                       std::optional<double> background = std::nullopt);

/// Statistics of one brick's z-plane at one level, in double (what vs_hybon_plane_stats computes
/// in float/double): over the stored box in x and y (one voxel of overlap), min/max of μ and the
/// code span (level 0: [min, max]; coarse: [min(μ − kσ), max(μ + kσ)]); over the owned part (no
/// overlap), the count, mean and population σ of the valid μ (level 0 only). No valid voxel:
/// min = lo = +inf, max = hi = -inf.
struct RefPlaneStats {
    double mn = 0, mx = 0, lo = 0, hi = 0, mean = 0, sigma = 0;
    int64_t valid = 0;
};
RefPlaneStats referencePlaneStats(const RefLevel& level, uint32_t levelIndex, uint32_t brickSize,
                                  int64_t bx, int64_t by, int64_t z, double codeSigmas);

/// Quantized normals of a level (io::hybonEncodeNormal of the central-difference gradient of μ
/// divided by `spacing`; one-sided next to the grid's edge or background; kHybonNoNormal for
/// background and zero gradients), in double: what vs_hybon_normals computes in float.
std::vector<uint16_t> referenceNormals(const RefLevel& level, const std::array<double, 3>& spacing);

/// Full-histogram mode (ground truth): per voxel of `level`, the filter-weighted histogram of the
/// level-0 samples over `bins` equal bins of [lo, hi] (weights composed through the levels
/// exactly like μ; background voxels have all-zero histograms). Refuses inputs over 128³.
/// Output: bins values per voxel, voxel-major (x fastest), float.
Result<std::vector<float>> fullHistograms(const std::vector<float>& level0Mu, const Dims3& dims,
                                          HybonFilter filter, uint32_t level, int bins, double lo,
                                          double hi);

}  // namespace vs::hybon
