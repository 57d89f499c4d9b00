// The HYBON builder's entry points: level-0 slabs are read in order and pushed through the
// Builder (builder_impl.h), which writes a store or, for buildLevelsInMemory, captures the levels.
#include "volstream/hybon/builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>
#include <utility>
#include <vector>

#include "builder_impl.h"

namespace vs::hybon {
namespace {

/// Reads every level-0 slab in order into the builder: the first one slice longer, so that every
/// slab ends on a brick layer's overlap slice (see slabSlices). Reading overlaps building: while
/// the builder takes one slab, a reader thread reads the next into a staging slab (one more slab
/// of memory, in the plan), so a build waits on the input only where reading is slower than
/// computing and writing, instead of for every slab.
Status pushSlabs(detail::Builder& b, const Dims3& dims, const SlabReader& read,
                 const BuildOptions& options) {
    const int64_t S = detail::slabSlices(dims, options);
    std::vector<std::pair<int64_t, int64_t>> slabs;  // (z0, nz)
    for (int64_t z0 = 0; z0 < dims.z;) {
        const int64_t nz = std::min(z0 == 0 ? S + 1 : S, dims.z - z0);
        slabs.emplace_back(z0, nz);
        z0 += nz;
    }
    std::vector<float> staged(size_t(std::min(S + 1, dims.z)) * size_t(dims.sliceCount()));
    Status readStatus;
    std::thread reader;
    auto startRead = [&](size_t i) {
        reader = std::thread(
            [&, i] { readStatus = read(slabs[i].first, slabs[i].second, staged.data()); });
    };
    Status status;
    if (!slabs.empty()) startRead(0);
    for (size_t i = 0; i < slabs.size(); ++i) {
        reader.join();
        if (!readStatus.ok()) {
            status = readStatus;
            break;
        }
        const auto [z0, nz] = slabs[i];
        std::memcpy(b.level0Room(nz), staged.data(),
                    size_t(nz) * size_t(dims.sliceCount()) * sizeof(float));
        if (i + 1 < slabs.size()) startRead(i + 1);
        status = b.pushLevel0(z0, nz);
        if (!status.ok()) break;
        if (options.progress) options.progress(z0 + nz, dims.z);
    }
    if (reader.joinable()) reader.join();  // a failed push: the read in flight ends first
    return status;
}

}  // namespace

Result<BuildSummary> buildHybon(ClContext& ctx, const Dims3& dims, const SlabReader& read,
                                const std::string& outPath, const BuildOptions& options) {
    const auto t0 = std::chrono::steady_clock::now();
    VS_RETURN_IF_ERROR(validateBuildOptions(dims, options));
    VS_ASSIGN_OR_RETURN(auto file, io::HybonWriter::create(outPath));
    detail::PayloadCoding coding;
    coding.codec = options.codec;
    coding.tolerance = options.tolerance;
    coding.losslessCodec = options.losslessCodec;
    coding.normals = options.normals;
    VS_ASSIGN_OR_RETURN(coding.packing,
                        io::HybonPacking::fromHeader(detail::packingHeader(options)));
    detail::PayloadWriter writer(*file, coding);
    detail::Builder b(ctx, dims, options, &writer, nullptr);
    VS_RETURN_IF_ERROR(b.init());
    VS_RETURN_IF_ERROR(pushSlabs(b, dims, read, options));
    VS_ASSIGN_OR_RETURN(BuildSummary s, b.finish());
    s.plannedMemory = plannedBuildMemory(dims, options);
    s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return s;
}

Result<BuildSummary> buildHybon(ClContext& ctx, io::VolumeSource& source,
                                const std::string& outPath, BuildOptions options) {
    options.spacing = source.info().spacing;
    options.origin = source.info().origin;
    // Level 0 in the input's own type where that is narrower than float32: the store then
    // holds what the input holds (a scaled type keeps its raw values, scale and offset).
    const bool narrow = io::hybonPacksLevel0As(source.info().type);
    options.level0Type = narrow ? source.info().type : ScalarType::kFloat32;
    options.level0Scale = narrow ? source.info().scale : 1.0;
    options.level0Offset = narrow ? source.info().offset : 0.0;
    // zfp codes the float32 the engine reads, and bounds its error against it. Integers of
    // 2^24 or more in magnitude may already differ from that float by up to half its ulp, so
    // the bound in data units would not hold: such inputs are refused in lossy mode.
    const ScalarType type = source.info().type;
    const bool wideInt = io::codecIsLossy(options.codec) &&
                         (type == ScalarType::kInt32 || type == ScalarType::kUInt32 ||
                          type == ScalarType::kInt64 || type == ScalarType::kUInt64);
    const double scale = source.info().scale, offset = source.info().offset;
    const Dims3 dims = source.info().dims;
    return buildHybon(
        ctx, dims,
        [&](int64_t z0, int64_t nz, float* out) {
            VS_RETURN_IF_ERROR(source.readSlab(z0, nz, out));
            if (!wideInt) return Status::Ok();
            const size_t n = static_cast<size_t>(nz * dims.sliceCount());
            for (size_t i = 0; i < n; ++i) {
                const double raw = (double(out[i]) - offset) / scale;
                if (!(std::abs(raw) < 16777216.0) && std::isfinite(out[i])) {
                    const int64_t at = z0 * dims.sliceCount() + int64_t(i);
                    return invalidArgument(
                        "hybon build: the " + std::string(scalarTypeName(type)) + " sample " +
                        std::to_string(int64_t(raw)) + " at voxel (" + std::to_string(at % dims.x) +
                        "," + std::to_string((at / dims.x) % dims.y) + "," +
                        std::to_string(at / dims.sliceCount()) +
                        ") is 2^24 or more in magnitude, where float32 no longer holds every "
                        "integer: codec " +
                        io::codecName(options.codec) +
                        "'s bound in data units would not hold; build it with a lossless codec");
                }
            }
            return Status::Ok();
        },
        outPath, options);
}

Result<std::vector<LevelArrays>> buildLevelsInMemory(ClContext& ctx, const Dims3& dims,
                                                     const float* samples,
                                                     const BuildOptions& options) {
    // Nothing is cut or written: the windows need no brick layers, normals or codec.
    BuildOptions o = options;
    o.normals = false;
    o.planeByPlane = true;
    o.codec = io::Codec::kNone;
    o.tolerance = 0.0;
    VS_RETURN_IF_ERROR(validateBuildOptions(dims, o));
    std::vector<LevelArrays> levels;
    detail::Builder b(ctx, dims, o, nullptr, &levels);
    VS_RETURN_IF_ERROR(b.init());
    const size_t slice = static_cast<size_t>(dims.sliceCount());
    VS_RETURN_IF_ERROR(pushSlabs(
        b, dims,
        [&](int64_t z0, int64_t nz, float* out) {
            std::memcpy(out, samples + static_cast<size_t>(z0) * slice,
                        static_cast<size_t>(nz) * slice * sizeof(float));
            return Status::Ok();
        },
        o));
    return levels;
}

}  // namespace vs::hybon
