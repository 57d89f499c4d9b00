// Building a DTHT store (thesis §3.3.1): a range scan, then one pass over the series holding two
// steps that writes active sets at keyframes and both arrows of every step pair.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/io/codec.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"
#include "volstream/io/tolerance.h"

namespace vs::dtht {

/// Where the builder gets its steps: a Series on disk, or anything that can produce a step.
class StepSource {
  public:
    virtual ~StepSource() = default;
    virtual Dims3 dims() const = 0;
    virtual int64_t steps() const = 0;
    /// Writes step t (x fastest) as float32 into out[dims().count()].
    virtual Status read(int64_t t, float* out) = 0;
    /// How messages name step t (its file, or "step t").
    virtual std::string stepName(int64_t t) const { return "step " + std::to_string(t); }
    virtual std::array<double, 3> spacing() const { return {1, 1, 1}; }
    virtual std::array<double, 3> origin() const { return {0, 0, 0}; }
};

/// The steps of an io::Series (each step opened when read; a changed shape is an error naming it).
std::unique_ptr<StepSource> seriesSource(io::Series series);

/// A source whose steps a function writes (synthetic series, tests).
std::unique_ptr<StepSource> functionSource(Dims3 dims, int64_t steps,
                                           std::function<Status(int64_t t, float* out)> fn);

/// Default list/array switch per codec: a leaf with more than this fraction of its voxels active
/// is a bitmask array. Measured (bench/dtht_bench.cpp, "crossover", 32³ leaves of real values):
/// uncompressed, a list costs 6 bytes a voxel and a bitmask array B³/8 + 4, so sizes cross at
/// 1/16 (measured 6–7%); lz4 crosses at about 4%, zstd at about 1% (it squeezes the sparse mask
/// better than the indices).
inline double defaultListThreshold(io::Codec codec) {
    switch (codec) {
        case io::Codec::kZstd:
            return 0.01;
        case io::Codec::kLz4:
            return 0.04;
        default:
            return 1.0 / 16.0;
    }
}

struct BuildOptions {
    double lambda = 0.01;  ///< error bound, fraction of the global range
    int bins = 100;
    int brick = 32;
    int64_t keyframeInterval = 0;  ///< 0 = first step only, 1 = all steps, K = every K steps
    io::Codec codec = io::Codec::kNone;
    double listThreshold = -1;  ///< < 0: defaultListThreshold(codec)
    /// Non-finite samples are background (never active) unless strict, where they are an error.
    bool strict = false;
    /// Quantized values (io::DthtQuantizer, error-bounded): a voxel that changes takes the
    /// quantized ĉ = Q(f) instead of f, and the temporal test compares f with ĉ, so the bound is
    /// max(λ_t·range, T) and never the sum. Leaf payloads still use `codec` (lossless).
    bool quantize = false;
    /// The quantizer's share T (absolute or N% of the range), below L·range; unset: half of it.
    std::optional<io::Tolerance> tolerance;
    /// phase is "range" or "build"; step counts 0..steps.
    std::function<void(const char* phase, int64_t step, int64_t steps)> progress;
};

struct BuildSummary {
    int64_t steps = 0;
    int64_t voxelsPerStep = 0;
    double rangeMin = 0, rangeMax = 0;
    int64_t nonFinite = 0;
    /// Quantized stores: T in data units (0 otherwise), and the updated values the grid could
    /// not hold within T in their bin, stored exactly.
    double tolerance = 0;
    uint64_t escapedValues = 0;
    uint64_t activeBytes = 0, forwardBytes = 0, reverseBytes = 0;  ///< stored, incl. directories
    uint64_t activeVoxels = 0, arrowVoxels = 0;  ///< arrowVoxels counts both directions
    uint64_t leavesList = 0, leavesBitmask = 0, leavesDense = 0;
    uint64_t fileBytes = 0;
    uint64_t rawBytes = 0;         ///< the series as float32: steps × voxels × 4
    uint64_t peakBufferBytes = 0;  ///< largest writer buffer (one step's sets)
    double scanSeconds = 0, buildSeconds = 0;

    uint64_t differentialBytes() const { return forwardBytes + reverseBytes; }
};

/// Builds `path` from `source`. Nothing appears under `path` unless the build completes.
Result<BuildSummary> buildDtht(StepSource& source, const std::string& path,
                               const BuildOptions& options);

/// Pass 1 over steps [first, last): the finite range and the non-finite count (an error for a
/// non-finite sample when `strict`). lo > hi when no sample was finite.
struct StepRange {
    double lo = std::numeric_limits<double>::infinity();
    double hi = -std::numeric_limits<double>::infinity();
    int64_t nonFinite = 0;
};
Result<StepRange> scanSteps(StepSource& source, int64_t first, int64_t last, bool strict,
                            const std::function<void(const char*, int64_t, int64_t)>& progress);

/// One part of a store built by several processes (docs/FORMATS.md "parts"): steps
/// [firstStep, firstStep + steps) of the series, in the series' global range (every process's
/// scanSteps combined; lo > hi: no finite sample).
struct PartSpec {
    uint32_t index = 0;
    int64_t firstStep = 0, steps = 0;
    double rangeMin = 0, rangeMax = 0;
    int64_t nonFinite = 0;  ///< of the whole series
    uint64_t buildId = 0;   ///< the same in every part and in the index
};
struct PartBuildResult {
    BuildSummary summary;                 ///< of this part's steps
    io::DthtHeader header;                ///< the whole store's header, without its parts
    std::vector<io::DthtSetEntry> table;  ///< this part's entries, for io::writeDthtIndex
    uint64_t fileBytes = 0;
};
/// Builds the part file `path`: the represented field restarts at the part's first step (a
/// keyframe, c = f as at step 0, so it differs from a single-process store's after it while
/// keeping the bound) and, unless the part ends the series, the part also holds the arrows from
/// its last step to the next part's first, so queries run across the seam. The part appears
/// under `path` only when complete; the index (io::writeDthtIndex) names it.
Result<PartBuildResult> buildDthtPart(StepSource& source, const std::string& path,
                                      const BuildOptions& options, const PartSpec& spec);

/// The represented-field update of one step (DESIGN §4): c = f where |f − c| > threshold, the
/// previous c elsewhere; non-finite f is background (NaN); a background c takes any finite f.
/// Returns whether the voxel changed.
inline bool updateRepresented(float& c, float f, double threshold) {
    const bool fFinite = std::isfinite(f);
    const bool cBg = std::isnan(c);
    float next;
    if (!fFinite) {
        next = std::numeric_limits<float>::quiet_NaN();
    } else if (cBg || std::abs(static_cast<double>(f) - static_cast<double>(c)) > threshold) {
        next = f;
    } else {
        next = c;
    }
    const bool changed = std::isnan(next) ? !cBg : (cBg || next != c);
    c = next;
    return changed;
}

}  // namespace vs::dtht
