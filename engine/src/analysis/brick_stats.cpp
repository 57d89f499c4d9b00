// Brick statistics on the device (vs_brick_stats over z-slabs) and the C++ double reference.
#include "volstream/analysis/brick_stats.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "volstream/cl/buffer.h"
#include "volstream/cl/context.h"
#include "volstream/cl/error.h"
#include "volstream/cl/launch.h"
#include "volstream/kernels/shared/brick_stats.h"

namespace vs {
namespace {

constexpr int kMaxBins = 4096;
// Result histograms past this many counts (16 GiB) are refused rather than attempted.
constexpr uint64_t kMaxHistogramEntries = uint64_t(1) << 32;

int64_t ceilDiv(int64_t a, int64_t b) { return (a + b - 1) / b; }

bool isPow2(int64_t v) { return v > 0 && (v & (v - 1)) == 0; }

size_t floorPow2(size_t v) {
    size_t p = 1;
    while (p * 2 <= v) p *= 2;
    return p;
}

BrickStatsSet emptySet(const Dims3& dims, const BrickStatsParams& p) {
    BrickStatsSet set;
    set.dims = dims;
    set.brickSize = p.brickSize;
    set.bins = p.bins;
    set.lo = p.lo;
    set.hi = p.hi;
    const int64_t B = p.brickSize;
    set.grid = {ceilDiv(dims.x, B), ceilDiv(dims.y, B), ceilDiv(dims.z, B)};
    set.bricks.resize(static_cast<size_t>(set.grid.count()));
    for (int64_t bz = 0; bz < set.grid.z; ++bz)
        for (int64_t by = 0; by < set.grid.y; ++by)
            for (int64_t bx = 0; bx < set.grid.x; ++bx) {
                BrickStats& b = set.bricks[set.brickIndex(bx, by, bz)];
                b.box.lo = {bx * B, by * B, bz * B};
                b.box.hi = {std::min(dims.x, (bx + 1) * B), std::min(dims.y, (by + 1) * B),
                            std::min(dims.z, (bz + 1) * B)};
                b.min = std::numeric_limits<float>::infinity();
                b.max = -std::numeric_limits<float>::infinity();
            }
    set.histograms.assign(set.bricks.size() * static_cast<size_t>(p.bins), 0u);
    return set;
}

/// Drains the queue on every exit path, so no transfer still targets host memory being freed.
struct FinishOnExit {
    ClContext& ctx;
    ~FinishOnExit() { clFinish(ctx.queue()); }
};

/// Hands the device pass slab `slab` = [z0, z0 + nz) as host floats. `parityDone` completes
/// once the device no longer reads the slab two before (the same host staging buffer).
using SlabProvider =
    std::function<Result<const float*>(int64_t slab, int64_t z0, int64_t nz, ClEvent& parityDone)>;

struct SlabPlan {
    int64_t layers = 1;      // brick layers per slab
    int64_t slabVoxels = 0;  // voxels of the largest slab
};

Result<SlabPlan> planSlabs(ClContext& ctx, const Dims3& dims, const BrickStatsParams& p) {
    const uint64_t layerBytes = static_cast<uint64_t>(dims.sliceCount()) *
                                static_cast<uint64_t>(p.brickSize) * sizeof(float);
    const uint64_t maxAlloc = ctx.info().maxAllocBytes;
    if (layerBytes > maxAlloc)
        return resourceExhausted("brick stats: one layer of " + std::to_string(p.brickSize) +
                                 "-voxel bricks of a " + toString(dims) + " volume needs " +
                                 std::to_string(layerBytes) + " bytes, past the device's " +
                                 std::to_string(maxAlloc) + "-byte allocation limit");
    SlabPlan plan;
    const int64_t gz = ceilDiv(dims.z, p.brickSize);
    const uint64_t budget = std::min<uint64_t>(p.slabBytes, maxAlloc);
    plan.layers = std::clamp<int64_t>(static_cast<int64_t>(budget / layerBytes), 1, gz);
    const int64_t gx = ceilDiv(dims.x, p.brickSize), gy = ceilDiv(dims.y, p.brickSize);
    // Group ids are 32-bit in the kernel.
    while (plan.layers > 1 && gx * gy * plan.layers > int64_t(UINT32_MAX)) --plan.layers;
    if (gx * gy > int64_t(UINT32_MAX))
        return resourceExhausted("brick stats: " + std::to_string(gx * gy) +
                                 " bricks per layer is past the 2^32 a launch can index");
    plan.slabVoxels = dims.sliceCount() * std::min<int64_t>(plan.layers * p.brickSize, dims.z);
    return plan;
}

Result<BrickStatsSet> runDevice(ClContext& ctx, const Dims3& dims, const BrickStatsParams& params,
                                const SlabProvider& provide) {
    VS_RETURN_IF_ERROR(validateBrickStatsParams(dims, params));
    VS_ASSIGN_OR_RETURN(SlabPlan plan, planSlabs(ctx, dims, params));
    VS_ASSIGN_OR_RETURN(ClKernel * kernel, ctx.programs().kernel("brick_stats", "vs_brick_stats"));

    const int B = params.brickSize;
    const int bins = params.bins;
    size_t L = params.workGroupSize > 0 ? static_cast<size_t>(params.workGroupSize)
                                        : std::min<size_t>(256, static_cast<size_t>(B) * B);
    if (!isPow2(static_cast<int64_t>(L)))
        return invalidArgument("brick stats: work-group size " + std::to_string(L) +
                               " is not a power of two");
    L = floorPow2(std::min({L, kernel->workGroupSize(), ctx.info().maxWorkGroupSize}));
    const uint64_t localMem = ctx.info().localMemBytes;
    auto localNeed = [&](size_t l) { return uint64_t(bins) * 4 + uint64_t(l) * 16; };
    while (L > 1 && localNeed(L) > localMem) L /= 2;
    if (localNeed(L) > localMem)
        return resourceExhausted("brick stats: " + std::to_string(bins) + " bins need " +
                                 std::to_string(localNeed(L)) + " bytes of local memory; " +
                                 ctx.info().deviceName + " has " + std::to_string(localMem));

    BrickStatsSet set = emptySet(dims, params);
    const int64_t gx = set.grid.x, gy = set.grid.y, gz = set.grid.z;
    const int64_t bricksPerLayer = gx * gy;
    const int64_t maxSlabBricks = bricksPerLayer * plan.layers;

    std::vector<float> edges = brickStatsEdges(params.lo, params.hi, bins);
    if (edges.size() * sizeof(float) > ctx.info().constantMemBytes)
        return resourceExhausted("brick stats: " + std::to_string(bins) +
                                 " bin edges exceed the device's constant memory");
    VS_ASSIGN_OR_RETURN(ClBuffer edgeBuf,
                        ClBuffer::fromVector(ctx, edges, BufferAccess::kReadOnly));
    // CPU devices read the host slabs in place (no upload copy, which took half of a pass);
    // other devices get one device slab, refilled per slab.
    const bool inPlace = params.allowInPlace && ctx.info().kind == DeviceKind::kCpu;
    ClBuffer slabBuf;
    if (!inPlace) {
        VS_ASSIGN_OR_RETURN(
            slabBuf, ClBuffer::create(ctx, static_cast<size_t>(plan.slabVoxels) * sizeof(float),
                                      BufferAccess::kReadOnly));
    }
    VS_ASSIGN_OR_RETURN(
        ClBuffer recBuf,
        ClBuffer::create(ctx, static_cast<size_t>(maxSlabBricks) * sizeof(VsBrickStatsRecord),
                         BufferAccess::kWriteOnly));
    VS_ASSIGN_OR_RETURN(
        ClBuffer histBuf,
        ClBuffer::create(
            ctx, static_cast<size_t>(maxSlabBricks) * static_cast<size_t>(bins) * sizeof(uint32_t),
            BufferAccess::kWriteOnly));
    std::vector<VsBrickStatsRecord> records(set.bricks.size());

    VsBrickStatsParams kp{};
    kp.dimX = static_cast<vs_u32>(dims.x);
    kp.dimY = static_cast<vs_u32>(dims.y);
    kp.brickSize = static_cast<vs_u32>(B);
    kp.bricksX = static_cast<vs_u32>(gx);
    kp.bricksY = static_cast<vs_u32>(gy);
    kp.bins = static_cast<vs_u32>(bins);
    kp.rowThreads = static_cast<vs_u32>(
        params.rowThreads > 0 ? params.rowThreads
                              : (inPlace ? 1 : std::min<size_t>(L, static_cast<size_t>(B))));
    kp.lo = params.lo;
    kp.hi = params.hi;
    kp.scale = static_cast<float>(bins / (static_cast<double>(params.hi) - params.lo));

    FinishOnExit drain{ctx};
    ClEvent slabDone[2];
    int64_t slab = 0;
    for (int64_t layer = 0; layer < gz; layer += plan.layers, ++slab) {
        const int64_t layers = std::min(plan.layers, gz - layer);
        const int64_t z0 = layer * B;
        const int64_t nz = std::min<int64_t>(layers * B, dims.z - z0);
        const int64_t nBricks = layers * bricksPerLayer;
        const size_t firstBrick = static_cast<size_t>(layer * bricksPerLayer);

        VS_ASSIGN_OR_RETURN(const float* src, provide(slab, z0, nz, slabDone[slab % 2]));
        const size_t slabBytes = static_cast<size_t>(nz * dims.sliceCount()) * sizeof(float);
        ClBuffer wrapped;
        if (inPlace) {
            VS_ASSIGN_OR_RETURN(wrapped, ClBuffer::wrapHost(ctx, src, slabBytes));
        } else {
            VS_RETURN_IF_ERROR(slabBuf.uploadAsync(src, slabBytes));
        }
        kp.slabZ = static_cast<vs_u32>(nz);
        VS_RETURN_IF_ERROR(launch(ctx, *kernel, NDRange(static_cast<size_t>(nBricks) * L),
                                  NDRange(L), inPlace ? wrapped : slabBuf, kp, edgeBuf, recBuf,
                                  histBuf, LocalMemory{size_t(bins) * 4}, LocalMemory{L * 4},
                                  LocalMemory{L * 4}, LocalMemory{L * 8}));
        // In order: the marker completes once the kernel has read the slab.
        VS_CL_RETURN_IF_ERROR(
            "clEnqueueMarkerWithWaitList",
            clEnqueueMarkerWithWaitList(ctx.queue(), 0, nullptr, slabDone[slab % 2].out()),
            "brick stats slab");
        VS_RETURN_IF_ERROR(
            recBuf.downloadAsync(records.data() + firstBrick,
                                 static_cast<size_t>(nBricks) * sizeof(VsBrickStatsRecord)));
        VS_RETURN_IF_ERROR(histBuf.downloadAsync(
            set.histograms.data() + firstBrick * static_cast<size_t>(bins),
            static_cast<size_t>(nBricks) * static_cast<size_t>(bins) * sizeof(uint32_t)));
    }
    VS_RETURN_IF_ERROR(ctx.finish());
    set.slabs = slab;
    for (size_t i = 0; i < set.bricks.size(); ++i) {
        set.bricks[i].min = records[i].min;
        set.bricks[i].max = records[i].max;
        set.bricks[i].nonFinite = records[i].nonFinite;
        set.bricks[i].outside = records[i].outside;
    }
    return set;
}

}  // namespace

Status validateBrickStatsParams(const Dims3& dims, const BrickStatsParams& p) {
    if (dims.empty())
        return invalidArgument("brick stats: volume dims " + toString(dims) + " are empty");
    if (dims.x > int64_t(UINT32_MAX) || dims.y > int64_t(UINT32_MAX))
        return invalidArgument("brick stats: volume dims " + toString(dims) +
                               " exceed 2^32 - 1 in x or y");
    if (!isPow2(p.brickSize) || p.brickSize < 8 || p.brickSize > 128)
        return invalidArgument("brick stats: brick size " + std::to_string(p.brickSize) +
                               " is not a power of two from 8 to 128");
    if (p.bins < 1 || p.bins > kMaxBins)
        return invalidArgument("brick stats: " + std::to_string(p.bins) + " bins (1 to " +
                               std::to_string(kMaxBins) + " allowed)");
    if (!std::isfinite(p.lo) || !std::isfinite(p.hi) || !(p.lo < p.hi))
        return invalidArgument("brick stats: histogram range [" + std::to_string(p.lo) + ", " +
                               std::to_string(p.hi) + "] must be finite with lo < hi");
    if (p.workGroupSize < 0 || (p.workGroupSize > 0 && !isPow2(p.workGroupSize)))
        return invalidArgument("brick stats: work-group size " + std::to_string(p.workGroupSize) +
                               " is not a power of two");
    if (p.rowThreads < 0 || (p.rowThreads > 0 && !isPow2(p.rowThreads)))
        return invalidArgument("brick stats: row threads " + std::to_string(p.rowThreads) +
                               " is not a power of two");
    const int64_t B = p.brickSize;
    const uint64_t bricks = static_cast<uint64_t>(ceilDiv(dims.x, B)) *
                            static_cast<uint64_t>(ceilDiv(dims.y, B)) *
                            static_cast<uint64_t>(ceilDiv(dims.z, B));
    if (bricks * static_cast<uint64_t>(p.bins) > kMaxHistogramEntries)
        return resourceExhausted("brick stats: " + std::to_string(bricks) + " bricks x " +
                                 std::to_string(p.bins) +
                                 " bins is too large a result; use "
                                 "larger bricks or fewer bins");
    return Status();
}

namespace {

/// s + err == a + b exactly (Knuth's TwoSum; round-to-nearest doubles, no overflow).
inline double twoSum(double a, double b, double* err) {
    const double s = a + b;
    const double bb = s - a;
    *err = (a - (s - bb)) + (b - bb);
    return s;
}

/// Exactly whether v is in bin k or above: (v - lo) * bins >= k * (hi - lo), rewritten as
/// bins*v + (k - bins)*lo - k*hi >= 0. Each term is a float times an integer below 2^13, so it is
/// an exact double; the sum's sign comes from a nonoverlapping expansion (Shewchuk's
/// Grow-Expansion), whose most significant nonzero component carries the sign of the total.
bool atLeastBin(float v, float lo, float hi, int bins, int k) {
    const double t1 = static_cast<double>(bins) * v;
    const double t2 = static_cast<double>(k - bins) * lo;
    const double t3 = -static_cast<double>(k) * hi;
    double h1 = 0.0;
    const double q = twoSum(t2, t1, &h1);  // expansion [h1, q]
    double k1 = 0.0, k2 = 0.0;
    double r = twoSum(t3, h1, &k1);
    r = twoSum(r, q, &k2);  // expansion [k1, k2, r], increasing magnitude
    if (r != 0.0) return r > 0.0;
    if (k2 != 0.0) return k2 > 0.0;
    return k1 >= 0.0;
}

}  // namespace

int brickStatsBin(float v, float lo, float hi, int bins) {
    if (!std::isfinite(v) || !(v >= lo && v <= hi)) return -1;
    // A double estimate, then exact corrections (one step at most but in contrived cases).
    const double t = (static_cast<double>(v) - lo) * bins / (static_cast<double>(hi) - lo);
    int b = std::clamp(static_cast<int>(std::floor(t)), 0, bins - 1);
    while (b > 0 && !atLeastBin(v, lo, hi, bins, b)) --b;
    while (b + 1 < bins && atLeastBin(v, lo, hi, bins, b + 1)) ++b;
    return b;
}

std::vector<float> brickStatsEdges(float lo, float hi, int bins) {
    std::vector<float> edges(static_cast<size_t>(bins) + 1);
    edges[0] = lo;
    edges[static_cast<size_t>(bins)] = hi;
    const float down = -std::numeric_limits<float>::infinity();
    const float up = std::numeric_limits<float>::infinity();
    for (int k = 1; k < bins; ++k) {
        // Start at the rounded real edge, then walk to the smallest float the rule puts in bin
        // >= k; brickStatsBin is monotone in v, so the walk is short and the result unique.
        double e = static_cast<double>(lo) + (static_cast<double>(hi) - lo) * k / bins;
        float f = std::clamp(static_cast<float>(e), lo, hi);
        while (f > lo && brickStatsBin(std::nextafter(f, down), lo, hi, bins) >= k)
            f = std::nextafter(f, down);
        while (brickStatsBin(f, lo, hi, bins) < k) f = std::nextafter(f, up);
        edges[static_cast<size_t>(k)] = f;
    }
    return edges;
}

Result<BrickStatsSet> computeBrickStats(ClContext& ctx, const float* data, const Dims3& dims,
                                        const BrickStatsParams& params) {
    if (!data) return invalidArgument("brick stats: null volume data");
    const int64_t slice = dims.sliceCount();
    return runDevice(ctx, dims, params,
                     [&](int64_t, int64_t z0, int64_t, ClEvent&) -> Result<const float*> {
                         return data + z0 * slice;
                     });
}

Result<BrickStatsSet> computeBrickStatsStreaming(ClContext& ctx, const Dims3& dims,
                                                 const SlabReader& read,
                                                 const BrickStatsParams& params) {
    VS_RETURN_IF_ERROR(validateBrickStatsParams(dims, params));
    VS_ASSIGN_OR_RETURN(SlabPlan plan, planSlabs(ctx, dims, params));
    std::vector<float> staging[2];
    return runDevice(
        ctx, dims, params,
        [&](int64_t slab, int64_t z0, int64_t nz, ClEvent& parityDone) -> Result<const float*> {
            // The device may still read this staging buffer for the slab two back.
            if (parityDone) {
                cl_event e = parityDone.get();
                VS_CL_RETURN_IF_ERROR("clWaitForEvents", clWaitForEvents(1, &e), "slab two back");
            }
            std::vector<float>& buf = staging[slab % 2];
            buf.resize(static_cast<size_t>(plan.slabVoxels));
            Status s = read(z0, nz, buf.data());
            if (!s.ok())
                return s.withContext("brick stats: slab z " + std::to_string(z0) + ".." +
                                     std::to_string(z0 + nz));
            return static_cast<const float*>(buf.data());
        });
}

Result<BrickStatsSet> computeBrickStatsReference(const float* data, const Dims3& dims,
                                                 const BrickStatsParams& params) {
    VS_RETURN_IF_ERROR(validateBrickStatsParams(dims, params));
    if (!data) return invalidArgument("brick stats: null volume data");
    BrickStatsSet set = emptySet(dims, params);
    const int64_t B = params.brickSize;
    const size_t bins = static_cast<size_t>(params.bins);
    for (int64_t z = 0; z < dims.z; ++z) {
        for (int64_t y = 0; y < dims.y; ++y) {
            const float* row = data + (z * dims.y + y) * dims.x;
            for (int64_t x = 0; x < dims.x; ++x) {
                const size_t bi = set.brickIndex(x / B, y / B, z / B);
                BrickStats& b = set.bricks[bi];
                const double v = row[x];
                if (!std::isfinite(v)) {
                    ++b.nonFinite;
                    continue;
                }
                b.min = static_cast<float>(std::min<double>(b.min, v));
                b.max = static_cast<float>(std::max<double>(b.max, v));
                const int bin = brickStatsBin(row[x], params.lo, params.hi, params.bins);
                if (bin < 0)
                    ++b.outside;
                else
                    ++set.histograms[bi * bins + static_cast<size_t>(bin)];
            }
        }
    }
    return set;
}

}  // namespace vs
