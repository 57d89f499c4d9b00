// The builder's memory plan: slab height, layer-mode chunk, the working memory it will hold, and
// the option checks that refuse a build before any work.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "builder_impl.h"

namespace vs::hybon {
namespace detail {

int64_t slabSlices(const Dims3& dims, const BuildOptions& o) {
    const uint64_t slice = static_cast<uint64_t>(dims.sliceCount()) * sizeof(float);
    const uint64_t target = std::max<uint64_t>(o.memoryBudget / 16, uint64_t(4) << 20);
    const int64_t S =
        std::clamp<int64_t>(static_cast<int64_t>(target / std::max<uint64_t>(slice, 1)), 1,
                            std::min<int64_t>(dims.z, 64));
    // Whole brick layers per slab: with the first slab one slice longer (see buildHybon), every
    // slab ends on a layer's overlap slice, and level 0's window keeps almost nothing.
    return S >= int64_t(o.brickSize) ? S / o.brickSize * o.brickSize : S;
}

/// About one MiB, which stays in cache between the gather and the kernel's copy into the page
/// cache (pwrite of 32 MiB pieces ran at a third of the speed of 1 MiB pieces here).
uint64_t layerChunkBytes(const BuildOptions& o) {
    (void)o;
    return uint64_t(1) << 20;
}

uint64_t planMemory(const Dims3& dims, const BuildOptions& o, bool layers) {
    const FilterTaps t = filterTaps(o.filter);
    const uint32_t levels = io::hybonLevelCount(dims);
    const uint64_t B = o.brickSize;
    const double S = double(slabSlices(dims, o));
    // The read-ahead slab (pushSlabs): the next level-0 slab read while the builder takes one.
    // A native level 0 (io::hybonKeepsLevel0Native) stages and windows its samples beside the
    // floats, and its level-0 payloads take that sample size.
    const double native =
        io::hybonKeepsLevel0Native(o.level0Type) ? double(scalarSize(o.level0Type)) : 0.0;
    double total =
        std::min(S + 1.0, double(dims.z)) * double(dims.sliceCount()) * (sizeof(float) + native);
    double bricks = 0;
    for (uint32_t n = 0; n < levels; ++n) {
        const Dims3 d = io::hybonLevelDims(dims, n);
        const Dims3 g = io::hybonBrickGrid(dims, n, o.brickSize);
        const double per = n == 0 ? 4.0 + native : 8.0;
        bricks += double(g.count());
        // The host window: the slices a push brings plus the taps kept from the last one (and in
        // layer mode the layer being completed).
        const double incoming = std::ceil(S / double(uint64_t(1) << std::min(n, 62u))) + 2.0;
        const double halo = o.normals ? 2.0 : 0.0;
        const double kept =
            double(t.count) + (layers ? double(std::min<uint64_t>(B + 1, d.z)) + halo : 0);
        total += (incoming + kept) * double(d.sliceCount()) * per;
        total += incoming * double(g.x) * double(g.y) * sizeof(VsHybonPlaneStats) * 2.0;
        if (n + 1 < levels) {
            const Dims3 c = io::hybonHalf(d);
            total += (incoming / 2.0 + 1.0) * double(c.sliceCount()) * 8.0;  // device outputs
        }
        if (!layers && o.codec != io::Codec::kNone) {
            // One layer of staging plus its compressed copy.
            const double layer = double(g.x) * double(g.y) * double(B + 1) * double(B + 1) *
                                 double(std::min<uint64_t>(B + 1, uint64_t(d.z)));
            total += 2.0 * layer * per;
        }
    }
    // Layer mode: the gather chunk, and as much again for its compressed copy.
    if (layers && o.normals)  // one layer of level 0's normals, host and device
        total += 2.0 * double(std::min<uint64_t>(B + 1, uint64_t(dims.z))) *
                 double(dims.sliceCount()) * 2.0;
    if (layers) {
        const double chunk = std::max(double(layerChunkBytes(o)), std::pow(double(B + 1), 3) * 8.0);
        total += chunk * (o.codec != io::Codec::kNone ? 2.0 : 1.0);
    }
    total += bricks * (sizeof(BrickInfo) + 2.0 * sizeof(io::HybonRecord));
    return static_cast<uint64_t>(total);
}

bool layerModeFits(const Dims3& dims, const BuildOptions& o) {
    return !o.planeByPlane && planMemory(dims, o, true) <= o.memoryBudget;
}

}  // namespace detail

uint64_t plannedBuildMemory(const Dims3& dims, const BuildOptions& o) {
    return detail::planMemory(dims, o, detail::layerModeFits(dims, o));
}

Result<std::pair<double, double>> finiteRange(const Dims3& dims, const SlabReader& read,
                                              const std::optional<double>& background) {
    const int64_t slices =
        std::max<int64_t>(1, (int64_t(16) << 20) / (4 * std::max<int64_t>(1, dims.sliceCount())));
    std::vector<float> slab;
    double lo = INFINITY, hi = -INFINITY;
    for (int64_t z = 0; z < dims.z; z += slices) {
        const int64_t nz = std::min(slices, dims.z - z);
        slab.resize(static_cast<size_t>(nz * dims.sliceCount()));
        VS_RETURN_IF_ERROR(read(z, nz, slab.data()));
        for (float v : slab)
            if (std::isfinite(v) && !(background && double(v) == *background)) {
                lo = std::min(lo, double(v));
                hi = std::max(hi, double(v));
            }
    }
    return std::make_pair(lo, hi);
}

double toleranceOverRange(const io::Tolerance& tolerance, double lo, double hi) {
    if (!tolerance.percent) return tolerance.value;
    return hi > lo ? tolerance.resolve(lo, hi) : double(std::numeric_limits<float>::min());
}

Result<double> resolveBuildTolerance(const io::Tolerance& tolerance, const Dims3& dims,
                                     const SlabReader& read,
                                     const std::optional<double>& background) {
    if (!tolerance.percent) return tolerance.value;
    // A share of the range needs the range before the first brick is coded: one more pass.
    VS_ASSIGN_OR_RETURN(auto range, finiteRange(dims, read, background));
    return toleranceOverRange(tolerance, range.first, range.second);
}

Status validateBuildOptions(const Dims3& dims, const BuildOptions& o) {
    const bool pow2 = o.brickSize && (o.brickSize & (o.brickSize - 1)) == 0;
    if (dims.empty()) return invalidArgument("hybon build: empty volume " + toString(dims));
    if (o.brickSize < 8 || o.brickSize > 128 || !pow2)
        return invalidArgument("hybon build: --brick must be a power of two from 8 to 128, not " +
                               std::to_string(o.brickSize));
    if (!(o.epsilon >= 0) || !std::isfinite(o.epsilon))
        return invalidArgument("hybon build: --epsilon must be a finite number >= 0");
    if (io::codecIsLossy(o.codec) && (!(o.tolerance > 0) || !std::isfinite(o.tolerance)))
        return invalidArgument(std::string("hybon build: codec ") + io::codecName(o.codec) +
                               " needs a positive --tolerance (data units or N% of the range)");
    if (!io::codecIsLossy(o.codec) && o.tolerance != 0)
        return invalidArgument(std::string("hybon build: --tolerance needs a lossy codec (zfp); ") +
                               io::codecName(o.codec) + " is lossless");
    if (!io::hybonStoresLevel0As(o.level0Type))
        return invalidArgument(std::string("hybon build: level 0 cannot be stored as ") +
                               scalarTypeName(o.level0Type));
    if (io::hybonKeepsLevel0Native(o.level0Type) && io::codecIsLossy(o.codec))
        return invalidArgument(std::string("hybon build: a ") + scalarTypeName(o.level0Type) +
                               " level 0 is kept natively, which needs a lossless codec; codec " +
                               io::codecName(o.codec) + " codes float32");
    if (!std::isfinite(o.level0Scale) || o.level0Scale == 0.0 || !std::isfinite(o.level0Offset))
        return invalidArgument(
            "hybon build: the level-0 scale must be finite and non-zero and "
            "the offset finite");
    if (io::codecIsLossy(o.losslessCodec))
        return invalidArgument("hybon build: the fallback codec must be lossless");
    if (o.background && !std::isfinite(*o.background))
        return invalidArgument(
            "hybon build: --background must be finite (NaN/Inf are always "
            "background)");
    if (dims.x > (int64_t(1) << 31) || dims.y > (int64_t(1) << 31) || dims.z > (int64_t(1) << 31))
        return unsupported("hybon build: axes past 2^31 voxels are not supported: " +
                           toString(dims));
    if (io::hybonRootLevel(dims, o.brickSize) > 20)
        return unsupported("hybon build: the octree of " + toString(dims) +
                           " is deeper than 64-bit node indices allow");
    if (o.normals && !detail::layerModeFits(dims, o))
        return resourceExhausted(
            "hybon build: --normals needs whole brick layers in memory: a " + toString(dims) +
            " volume with " + std::to_string(o.brickSize) + "-voxel bricks needs about " +
            std::to_string(detail::planMemory(dims, o, true) >> 20) +
            " MiB, over the --memory-budget of " + std::to_string(o.memoryBudget >> 20) +
            " MiB (raise it or use a smaller --brick)");
    const uint64_t need = plannedBuildMemory(dims, o);
    if (need > o.memoryBudget)
        return resourceExhausted(
            "hybon build: a " + toString(dims) + " volume with " + std::to_string(o.brickSize) +
            "-voxel bricks and codec " + io::codecName(o.codec) + " needs about " +
            std::to_string(need >> 20) + " MiB of working memory, over the --memory-budget of " +
            std::to_string(o.memoryBudget >> 20) +
            " MiB (raise it, use a smaller --brick, or --codec none, which writes bricks "
            "plane by plane without staging)");
    return Status::Ok();
}

}  // namespace vs::hybon
