// ValueStats: min, max, mean and non-finite counts of a volume, accumulated slab by slab.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>

#include "volstream/core/status.h"
#include "volstream/io/volume_source.h"

namespace vs::analysis {

/// Statistics over the samples of one volume. min/max/sum are over finite samples only: NaN and
/// ±Inf are counted and never folded into sums (DESIGN §2).
struct ValueStats {
    int64_t voxels = 0;
    int64_t finite = 0;
    int64_t nan = 0;
    int64_t posInf = 0;
    int64_t negInf = 0;
    double min = std::numeric_limits<double>::infinity();
    double max = -std::numeric_limits<double>::infinity();
    double sum = 0.0;  ///< Neumaier-compensated sum of finite samples
    double sumCompensation = 0.0;

    bool hasFinite() const { return finite > 0; }
    int64_t nonFinite() const { return nan + posInf + negInf; }
    double mean() const {
        return finite ? (sum + sumCompensation) / static_cast<double>(finite)
                      : std::numeric_limits<double>::quiet_NaN();
    }
    /// Folds `n` samples in.
    void add(const double* values, int64_t n);
    /// Folds another accumulator in (for per-slab or per-thread partials).
    void merge(const ValueStats& other);
};

/// Called after each slab with the number of z-slices done; return false to stop early.
using SlabProgress = std::function<void(int64_t slicesDone, int64_t slicesTotal)>;

/// Streams the whole volume in z-slabs of about `slabBytes` of doubles and returns its stats.
Result<ValueStats> scanVolume(io::VolumeSource& source, const SlabProgress& progress = {},
                              int64_t slabBytes = int64_t(64) << 20);

/// z-slices per slab so that one slab of doubles is about `slabBytes`.
int64_t slabDepth(const Dims3& dims, int64_t slabBytes);

}  // namespace vs::analysis
