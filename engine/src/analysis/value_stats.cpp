// Streaming min/max/mean/non-finite scan of a volume.
#include "volstream/analysis/value_stats.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace vs::analysis {

void ValueStats::add(const double* values, int64_t n) {
    // Local accumulators keep the loop free of member stores so it vectorises.
    double lo = min, hi = max, s = sum, c = sumCompensation;
    int64_t fin = 0, nNan = 0, nPos = 0, nNeg = 0;
    for (int64_t i = 0; i < n; ++i) {
        const double v = values[i];
        if (std::isfinite(v)) {
            ++fin;
            lo = std::min(lo, v);
            hi = std::max(hi, v);
            // Neumaier: the running sum of 1e9 samples near 1e6 keeps its low digits.
            const double t = s + v;
            c += (std::fabs(s) >= std::fabs(v)) ? (s - t) + v : (v - t) + s;
            s = t;
        } else if (std::isnan(v)) {
            ++nNan;
        } else if (v > 0) {
            ++nPos;
        } else {
            ++nNeg;
        }
    }
    voxels += n;
    finite += fin;
    nan += nNan;
    posInf += nPos;
    negInf += nNeg;
    min = lo;
    max = hi;
    sum = s;
    sumCompensation = c;
}

void ValueStats::merge(const ValueStats& o) {
    voxels += o.voxels;
    finite += o.finite;
    nan += o.nan;
    posInf += o.posInf;
    negInf += o.negInf;
    min = std::min(min, o.min);
    max = std::max(max, o.max);
    const double a = sum, b = o.sum, t = a + b;
    sumCompensation +=
        o.sumCompensation + ((std::fabs(a) >= std::fabs(b)) ? (a - t) + b : (b - t) + a);
    sum = t;
}

int64_t slabDepth(const Dims3& dims, int64_t slabBytes) {
    const int64_t sliceBytes = std::max<int64_t>(1, dims.sliceCount() * int64_t(sizeof(double)));
    return std::clamp<int64_t>(slabBytes / sliceBytes, 1, std::max<int64_t>(1, dims.z));
}

Result<ValueStats> scanVolume(io::VolumeSource& source, const SlabProgress& progress,
                              int64_t slabBytes) {
    const Dims3 dims = source.info().dims;
    const int64_t depth = slabDepth(dims, slabBytes);
    std::vector<double> slab(static_cast<size_t>(depth * dims.sliceCount()));
    ValueStats stats;
    for (int64_t z = 0; z < dims.z; z += depth) {
        const int64_t nz = std::min(depth, dims.z - z);
        VS_RETURN_IF_ERROR(source.readSlab(z, nz, slab.data()));
        stats.add(slab.data(), nz * dims.sliceCount());
        if (progress) progress(z + nz, dims.z);
    }
    return stats;
}

}  // namespace vs::analysis
