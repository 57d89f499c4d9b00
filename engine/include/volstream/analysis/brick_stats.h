// Brick statistics: per B³ brick of a float32 volume, min/max of the finite samples, NaN/Inf
// count and a histogram over a given range — on the OpenCL device (vs_brick_stats), streamed in
// z-slabs, plus the C++ double reference the tests hold it to.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs {

class ClContext;

/// What to compute. Binning: b equal bins over [lo, hi]; a finite sample v with lo <= v <= hi
/// goes to bin floor((v - lo) / (hi - lo) * b), and v == hi to the last bin. Finite samples
/// outside [lo, hi] are counted in no bin (only in BrickStats::outside); NaN and +-Inf are counted
/// in nonFinite and nowhere else (not in min/max either).
struct BrickStatsParams {
    int brickSize = 32;  ///< B: a power of two from 8 to 128; edge bricks are partial
    int bins = 32;       ///< 1 to 4096
    float lo = 0.0f;     ///< finite, lo < hi
    float hi = 1.0f;
    /// Device memory for one slab of input: the volume is uploaded in z-slabs of whole brick
    /// layers (at least one), so device memory stays bounded whatever the volume size.
    uint64_t slabBytes = uint64_t(256) << 20;
    /// Work-items per brick (a power of two); 0 picks min(256, B², the kernel's limit).
    int workGroupSize = 0;
    /// Work-items side by side along x (a power of two); 0 picks 1 on CPUs (each work-item
    /// walks whole rows) and min(B, work-group size) elsewhere (coalesced loads).
    int rowThreads = 0;
    /// CPU devices read host slabs in place (CL_MEM_USE_HOST_PTR, no upload copy); false forces
    /// the upload path every other device takes.
    bool allowInPlace = true;
};

/// One brick's result. With no finite sample, min = +INF and max = -INF.
struct BrickStats {
    Box3 box;  ///< the voxels of this brick (partial at the volume's far edges)
    float min = 0.0f;
    float max = 0.0f;
    uint32_t nonFinite = 0;  ///< NaN and +-Inf samples
    uint32_t outside = 0;    ///< finite samples outside [lo, hi]

    /// Samples counted in the histogram: box.count() - nonFinite - outside.
    int64_t binned() const { return box.count() - nonFinite - outside; }
};

/// All bricks, x fastest (index = bx + gx * (by + gy * bz)), with histograms in one flat array.
struct BrickStatsSet {
    Dims3 dims;  ///< the volume
    Dims3 grid;  ///< bricks per axis: ceil(dims / B)
    int brickSize = 0;
    int bins = 0;
    float lo = 0.0f;
    float hi = 0.0f;
    std::vector<BrickStats> bricks;
    std::vector<uint32_t> histograms;  ///< bricks.size() * bins counts
    int64_t slabs = 0;                 ///< slabs the device pass used (0 for the reference)

    size_t brickIndex(int64_t bx, int64_t by, int64_t bz) const {
        return static_cast<size_t>(bx + grid.x * (by + grid.y * bz));
    }
    std::span<const uint32_t> histogram(size_t brick) const {
        return {histograms.data() + brick * static_cast<size_t>(bins), static_cast<size_t>(bins)};
    }
};

/// InvalidArgument naming the bad field (brick size, bins, range, dims); ResourceExhausted when
/// the result itself would be unaffordably large.
Status validateBrickStatsParams(const Dims3& dims, const BrickStatsParams& params);

/// Runs vs_brick_stats over `data` (dims.x * dims.y * dims.z floats, x fastest). `data` is read
/// in place, one slab at a time.
Result<BrickStatsSet> computeBrickStats(ClContext& ctx, const float* data, const Dims3& dims,
                                        const BrickStatsParams& params);

/// Fills `out` with z-slab [z0, z0 + nz) (nz * dims.x * dims.y floats, x fastest).
using SlabReader = std::function<Status(int64_t z0, int64_t nz, float* out)>;

/// The streaming variant: slabs come from `read` (e.g. io::VolumeSource::readSlab), in order.
/// Two host slabs alternate, so reading slab s + 1 overlaps the device's work on slab s; host
/// and device memory stay at about 2 and 1 slabs of `params.slabBytes`.
Result<BrickStatsSet> computeBrickStatsStreaming(ClContext& ctx, const Dims3& dims,
                                                 const SlabReader& read,
                                                 const BrickStatsParams& params);

/// The plain C++ reference (brickStatsBin per sample, in double arithmetic), single-threaded.
Result<BrickStatsSet> computeBrickStatsReference(const float* data, const Dims3& dims,
                                                 const BrickStatsParams& params);

/// The bin of finite `v` under the rule above, or -1 when v is outside [lo, hi] or not finite.
/// Exact for all floats: a double estimate checked with error-free (TwoSum) arithmetic.
int brickStatsBin(float v, float lo, float hi, int bins);

/// edges[k] (0 < k < bins) = the smallest float v with brickStatsBin(v) >= k; edges[0] = lo,
/// edges[bins] = hi. The device corrects its float guess of a bin against these, which makes
/// its bins identical to brickStatsBin.
std::vector<float> brickStatsEdges(float lo, float hi, int bins);

}  // namespace vs
