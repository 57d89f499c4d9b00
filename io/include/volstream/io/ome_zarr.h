// OME-Zarr (NGFF 0.4 on Zarr v2) export of a multi-resolution μ/σ pyramid: the tree is written
// under a temporary name and renamed into place once complete (docs/FORMATS.md shows it).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::io {

/// Slices [z0, z0 + nz) of one level of the pyramid: μ and σ, x fastest, background NaN.
struct OmeZarrSlab {
    std::vector<float> mu, sigma;
};

struct OmeZarrOptions {
    /// Level 0's voxel spacing and first voxel's position, x first. Level l gets a scale of
    /// spacing × 2^l and a translation of origin + 0.5·(2^l − 1)·spacing.
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    /// Chunk edge (the store's brick size).
    uint32_t chunk = 32;
    /// Encoding threads (0 = the hardware's).
    int threads = 0;
    /// The multiscales "name".
    std::string name = "volstream";
    /// The type of level 0's μ array (σ and coarser levels stay float32): float32, or an 8- or
    /// 16-bit integer type whose values every level-0 μ is (a store's unscaled integer level 0);
    /// its NaN (background) voxels are written as `level0Fill`, the array's fill_value.
    ScalarType level0Type = ScalarType::kFloat32;
    int64_t level0Fill = 0;
};

/// Writes `out` as an NGFF 0.4 multiscale group: arrays "0" .. "levels-1" of μ (float32 or, for
/// level 0, options.level0Type; blosc
/// lz4 + shuffle, `/` separator, fill_value NaN; chunks wholly NaN are not written), axes z, y,
/// x, and a sibling group "sigma/" of the same layout with σ. `slab(l, z0, nz)` is called for
/// one layer of chunks at a time, levels and layers in order, so memory holds one layer.
/// Everything is flushed to disk (syncfs) before the tree is renamed into place. An existing
/// `out` is replaced only if it is a Zarr store; anything else is refused. On failure nothing
/// is left under `out` or beside it.
Status writeOmeZarr(
    const std::string& out, const std::vector<Dims3>& levelDims,
    const std::function<Result<OmeZarrSlab>(uint32_t level, int64_t z0, int64_t nz)>& slab,
    const OmeZarrOptions& options);

}  // namespace vs::io
