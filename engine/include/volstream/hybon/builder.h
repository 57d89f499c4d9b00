// The HYBON builder: streams a volume in z-slabs through the OpenCL downsampling kernel, cuts
// every level into bricks with one voxel of overlap as they complete, and writes the .hybon store
// (docs/FORMATS.md) under a temporary name, renamed when complete.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "volstream/analysis/brick_stats.h"
#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/io/codec.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/tolerance.h"
#include "volstream/io/volume_source.h"

namespace vs {
class ClContext;
}

namespace vs::hybon {

struct BuildOptions {
    io::HybonFilter filter = io::HybonFilter::kBox;
    uint32_t brickSize = 32;  ///< B: a power of two, 8 to 128
    /// Uniform compression: a subtree whose σ over all its level-0 samples is below ε (and which
    /// holds no background) becomes one leaf. 0 disables it.
    double epsilon = 0.0;
    std::optional<double> background;  ///< samples equal to this are background
    uint64_t memoryBudget = uint64_t(1) << 30;
    int threads = 0;  ///< compression workers; 0 = hardware threads
    /// The payload codec. The library's default stores bricks as they are; `volstream hybon
    /// build` defaults to io::defaultLosslessCodec().
    io::Codec codec = io::Codec::kNone;
    /// A lossy codec's absolute bound on every decoded μ and σ (data units; > 0 with zfp, 0 with
    /// a lossless codec). Bricks the codec cannot bound are kept with `losslessCodec`.
    double tolerance = 0.0;
    io::Codec losslessCodec = io::defaultLosslessCodec();
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    /// Quantized normals per voxel at every level (io::hybonEncodeNormal), computed on the device;
    /// needs whole brick layers to fit in the budget.
    bool normals = false;
    /// Cut bricks plane by plane (many small writes) even where whole brick layers fit in the
    /// budget; the builder falls back to it by itself when they do not. For tests and benches.
    bool planeByPlane = false;
    /// The sample type level 0 is stored in (value = raw * level0Scale + level0Offset): float32;
    /// an 8- or 16-bit integer type whose values every level-0 sample is (a sample the type
    /// cannot give back exactly fails the build with an error naming it); or, with a lossless
    /// codec and a NativeSlabs build, a 32- or 64-bit integer type or float64, kept as the
    /// input's own samples (io::hybonKeepsLevel0Native). buildHybon from a VolumeSource sets
    /// them from the input.
    ScalarType level0Type = ScalarType::kFloat32;
    double level0Scale = 1.0;
    double level0Offset = 0.0;
    /// Called after each level-0 slab: (slices done, total slices).
    std::function<void(int64_t, int64_t)> progress;
};

struct BuildSummary {
    uint32_t levels = 0;
    uint64_t bricks = 0;         ///< records in the index
    uint64_t payloadBricks = 0;  ///< bricks with a payload
    uint64_t uniformLeaves = 0;
    uint64_t backgroundLeaves = 0;
    uint64_t storeBytes = 0;
    uint64_t inputVoxels = 0;
    uint64_t nonFiniteSamples = 0;
    uint64_t backgroundSamples = 0;
    uint64_t plannedMemory = 0;  ///< the builder's own estimate of its peak working memory
    bool compacted = false;      ///< dead payloads were squeezed out at the end
    double valueMin = 0.0, valueMax = 0.0;
    double seconds = 0.0;
    double voxelsPerSecond() const { return seconds > 0 ? double(inputVoxels) / seconds : 0.0; }
};

/// One level's μ and σ in full (x fastest): background μ and σ NaN, level-0 σ 0 elsewhere,
/// exactly as extractLevel gives a stored level.
struct LevelArrays {
    Dims3 dims;
    std::vector<float> mu, sigma;
};

/// Validates options against dims (brick size, ε, budget) before any work.
Status validateBuildOptions(const Dims3& dims, const BuildOptions& options);

/// The absolute bound BuildOptions::tolerance takes for `tolerance`: its value, or for "N%" that
/// share of the range of the finite, non-background samples `read` delivers (one pass over them,
/// so a streamed source must be opened again before the build). A volume with no range (constant
/// or all background) is kept almost exactly: the smallest normal float.
Result<double> resolveBuildTolerance(const io::Tolerance& tolerance, const Dims3& dims,
                                     const SlabReader& read,
                                     const std::optional<double>& background);

/// The range [lo, hi] of the finite, non-background samples `read` delivers over dims (lo > hi
/// when there is none): resolveBuildTolerance's pass, which a build in parts runs per slab.
Result<std::pair<double, double>> finiteRange(const Dims3& dims, const SlabReader& read,
                                              const std::optional<double>& background);
/// The absolute bound of `tolerance` over the range [lo, hi] (as resolveBuildTolerance).
double toleranceOverRange(const io::Tolerance& tolerance, double lo, double hi);
/// The bytes the builder will hold at once for `dims` (input slab, device rings, brick staging).
uint64_t plannedBuildMemory(const Dims3& dims, const BuildOptions& options);

/// Builds `outPath` from the z-slabs `read` delivers (in order, each once). Nothing appears under
/// `outPath` unless the build completes.
Result<BuildSummary> buildHybon(ClContext& ctx, const Dims3& dims, const SlabReader& read,
                                const std::string& outPath, const BuildOptions& options);

/// Fills `out` with z-slab [z0, z0 + nz) as native samples of NativeSlabs::type, host byte order
/// (io::VolumeSource::readSlabNative).
using NativeSlabReader = std::function<Status(int64_t z0, int64_t nz, void* out)>;

/// An input read as its own samples. The builder converts them to the float32 it computes in
/// (value = raw * scale + offset, io::convertSamples); where options.level0Type is a type level 0
/// keeps natively (io::hybonKeepsLevel0Native), it must be `type` with the same scale and offset,
/// and level 0 stores the samples as read.
struct NativeSlabs {
    ScalarType type = ScalarType::kFloat32;
    double scale = 1.0, offset = 0.0;
    NativeSlabReader read;
};

/// Builds `outPath` from native slabs (in order, each once). Integer inputs of 2^24 or more in
/// magnitude are refused with a lossy codec (zfp's bound is on the float32 the engine reads).
Result<BuildSummary> buildHybon(ClContext& ctx, const Dims3& dims, const NativeSlabs& input,
                                const std::string& outPath, const BuildOptions& options);

/// The same from an opened volume (its spacing and origin go into the header; level 0 in its own
/// sample type wherever the codec is lossless, and for the 8- and 16-bit integers always).
Result<BuildSummary> buildHybon(ClContext& ctx, io::VolumeSource& source,
                                const std::string& outPath, BuildOptions options);

/// Every level of the pyramid of `samples` (dims.count() floats, x fastest), computed by the
/// same windows and kernels as buildHybon without writing a store: with epsilon 0 each level
/// equals extractLevel of the store buildHybon builds from the same samples, bit for bit.
/// `options.normals` and `options.codec` are ignored; a uniform subtree (epsilon > 0) keeps its
/// own voxels rather than its leaf's mean. Holds all levels at once (about 8/7 of 8 bytes per
/// sample) beside the build's working memory.
Result<std::vector<LevelArrays>> buildLevelsInMemory(ClContext& ctx, const Dims3& dims,
                                                     const float* samples,
                                                     const BuildOptions& options);

}  // namespace vs::hybon
