// The HYBON builder's entry points: level-0 slabs are read in order and pushed through the
// Builder (builder_impl.h), which writes a store or, for buildLevelsInMemory, captures the levels.
#include "volstream/hybon/builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <thread>
#include <utility>
#include <vector>

#include "builder_impl.h"
#include "volstream/core/host_buffer.h"
#include "volstream/hybon/parts.h"

namespace vs::hybon {
namespace detail {

Status pushSlabs(Builder& b, const Dims3& dims, const Level0Reader& read,
                 const BuildOptions& options, size_t nativeBytes, int64_t zBegin, int64_t zEnd,
                 int64_t alignAt) {
    // The first slab one slice longer (and, in a build in parts, longer by the halo below the
    // rank's own slices), so that every slab ends on a brick layer's overlap slice (see
    // slabSlices). Reading overlaps building: while the builder takes one slab, a reader thread
    // reads the next into a staging slab (one more slab of memory, in the plan), so a build
    // waits on the input only where reading is slower than computing and writing, instead of
    // for every slab. `nativeBytes`: level 0 is kept native, in samples of that size, staged
    // beside the floats.
    const int64_t S = slabSlices(dims, options);
    std::vector<std::pair<int64_t, int64_t>> slabs;  // (z0, nz)
    int64_t longest = 0;
    for (int64_t z0 = zBegin; z0 < zEnd;) {
        const int64_t end = z0 == zBegin ? std::max(z0 + 1, alignAt + S + 1) : z0 + S;
        const int64_t nz = std::min(end, zEnd) - z0;
        slabs.emplace_back(z0, nz);
        longest = std::max(longest, nz);
        z0 += nz;
    }
    // Written by the reader before anything reads it: not zero-filled, and in huge pages
    // (HostBuffer), since its first touch costs a page fault per page (about 15k of 4 KiB for a
    // 512^2 slab of 60 slices).
    const size_t stagedSamples = size_t(longest) * size_t(dims.sliceCount());
    HostBuffer<float> staged(stagedSamples);
    HostBuffer<uint8_t> stagedNative(nativeBytes ? stagedSamples * nativeBytes : 0);
    Status readStatus;
    std::thread reader;
    auto startRead = [&](size_t i) {
        reader = std::thread([&, i] {
            readStatus = read(slabs[i].first, slabs[i].second, staged.data(),
                              nativeBytes ? stagedNative.data() : nullptr);
        });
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
        const size_t n = size_t(nz) * size_t(dims.sliceCount());
        std::memcpy(b.level0Room(nz), staged.data(), n * sizeof(float));
        if (nativeBytes) std::memcpy(b.level0NativeRoom(), stagedNative.data(), n * nativeBytes);
        if (i + 1 < slabs.size()) startRead(i + 1);
        status = b.pushLevel0(z0, nz);
        if (!status.ok()) break;
        if (options.progress) options.progress(z0 + nz - zBegin, zEnd - zBegin);
    }
    if (reader.joinable()) reader.join();  // a failed push: the read in flight ends first
    return status;
}

}  // namespace detail

namespace {

Status pushSlabs(detail::Builder& b, const Dims3& dims, const Level0Reader& read,
                 const BuildOptions& options, size_t nativeBytes) {
    return detail::pushSlabs(b, dims, read, options, nativeBytes, 0, dims.z, 0);
}

Result<BuildSummary> buildFrom(ClContext& ctx, const Dims3& dims, const Level0Reader& read,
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
    const size_t nativeBytes = coding.packing.level0Native() ? scalarSize(options.level0Type) : 0;
    VS_RETURN_IF_ERROR(pushSlabs(b, dims, read, options, nativeBytes));
    VS_ASSIGN_OR_RETURN(BuildSummary s, b.finish());
    s.plannedMemory = plannedBuildMemory(dims, options);
    s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return s;
}

/// Whether a build of `type` with `codec` checks its samples with checkLossyIntegers.
bool checksLossyIntegers(ScalarType type, io::Codec codec) {
    return io::codecIsLossy(codec) && !isFloatingPoint(type) && scalarSize(type) >= 4;
}

/// The zfp refusal of integers float32 cannot hold: zfp codes the float32 the engine reads and
/// bounds its error against it; an integer of 2^24 or more in magnitude may already differ from
/// that float by up to half its ulp, so the bound in data units would not hold.
Status checkLossyIntegers(ScalarType type, double scale, double offset, const Dims3& dims,
                          int64_t z0, int64_t nz, const float* f, io::Codec codec) {
    const size_t n = static_cast<size_t>(nz * dims.sliceCount());
    for (size_t i = 0; i < n; ++i) {
        const double raw = (double(f[i]) - offset) / scale;
        if (!(std::abs(raw) < 16777216.0) && std::isfinite(f[i])) {
            const int64_t at = z0 * dims.sliceCount() + int64_t(i);
            return invalidArgument(
                "hybon build: the " + std::string(scalarTypeName(type)) + " sample " +
                std::to_string(int64_t(raw)) + " at voxel (" + std::to_string(at % dims.x) + "," +
                std::to_string((at / dims.x) % dims.y) + "," +
                std::to_string(at / dims.sliceCount()) +
                ") is 2^24 or more in magnitude, where float32 no longer holds every "
                "integer: codec " +
                io::codecName(codec) +
                "'s bound in data units would not hold; build it with a lossless codec");
        }
    }
    return Status::Ok();
}

}  // namespace

Result<BuildSummary> buildHybon(ClContext& ctx, const Dims3& dims, const SlabReader& read,
                                const std::string& outPath, const BuildOptions& options) {
    if (io::hybonKeepsLevel0Native(options.level0Type))
        return invalidArgument(std::string("hybon build: a ") + scalarTypeName(options.level0Type) +
                               " level 0 is kept from the input's native samples: build it from "
                               "NativeSlabs, not from float32 slabs");
    return buildFrom(
        ctx, dims, [&](int64_t z0, int64_t nz, float* f, uint8_t*) { return read(z0, nz, f); },
        outPath, options);
}

Result<BuildSummary> buildHybon(ClContext& ctx, const Dims3& dims, const NativeSlabs& input,
                                const std::string& outPath, const BuildOptions& options) {
    const bool native = io::hybonKeepsLevel0Native(options.level0Type);
    if (native && (options.level0Type != input.type || options.level0Scale != input.scale ||
                   options.level0Offset != input.offset))
        return invalidArgument(std::string("hybon build: a native ") +
                               scalarTypeName(options.level0Type) +
                               " level 0 needs input samples of that type, scale and offset, not " +
                               scalarTypeName(input.type));
    const bool wideInt = checksLossyIntegers(input.type, options.codec);
    // Native samples of one slab, for the conversion when level 0 does not keep them.
    std::vector<uint8_t> scratch;
    return buildFrom(
        ctx, dims,
        [&](int64_t z0, int64_t nz, float* f, uint8_t* keep) -> Status {
            const int64_t n = nz * dims.sliceCount();
            uint8_t* raw = keep;
            if (!raw) {
                scratch.resize(size_t(n) * scalarSize(input.type));
                raw = scratch.data();
            }
            VS_RETURN_IF_ERROR(input.read(z0, nz, raw));
            io::convertSamples(input.type, raw, n, input.scale, input.offset, f);
            if (wideInt)
                return checkLossyIntegers(input.type, input.scale, input.offset, dims, z0, nz, f,
                                          options.codec);
            return Status::Ok();
        },
        outPath, options);
}

Level0Input level0Input(io::VolumeSource& source, BuildOptions& options) {
    const VolumeInfo info = source.info();
    options.spacing = info.spacing;
    options.origin = info.origin;
    // Level 0 in the input's own type: the store then holds what the input holds (a scaled type
    // keeps its raw values, scale and offset). A lossy store's level 0 is the float32 zfp codes.
    const bool own = io::hybonPacksLevel0As(info.type) ||
                     (io::hybonKeepsLevel0Native(info.type) && !io::codecIsLossy(options.codec));
    options.level0Type = own ? info.type : ScalarType::kFloat32;
    options.level0Scale = own ? info.scale : 1.0;
    options.level0Offset = own ? info.offset : 0.0;
    Level0Input in;
    if (io::hybonKeepsLevel0Native(options.level0Type)) {
        // The samples as read go into level 0; the build computes in their float32.
        in.nativeBytes = scalarSize(info.type);
        in.read = [&source, info](int64_t z0, int64_t nz, float* f, uint8_t* raw) -> Status {
            VS_RETURN_IF_ERROR(source.readSlabNative(z0, nz, raw));
            io::convertSamples(info.type, raw, nz * info.dims.sliceCount(), info.scale, info.offset,
                               f);
            return Status::Ok();
        };
        return in;
    }
    // Otherwise the reader converts in small chunks (no native copy of a whole slab).
    const bool wideInt = checksLossyIntegers(info.type, options.codec);
    const io::Codec codec = options.codec;
    in.read = [&source, info, wideInt, codec](int64_t z0, int64_t nz, float* f,
                                              uint8_t*) -> Status {
        VS_RETURN_IF_ERROR(source.readSlab(z0, nz, f));
        return wideInt ? checkLossyIntegers(info.type, info.scale, info.offset, info.dims, z0, nz,
                                            f, codec)
                       : Status::Ok();
    };
    return in;
}

Result<BuildSummary> buildHybon(ClContext& ctx, io::VolumeSource& source,
                                const std::string& outPath, BuildOptions options) {
    const Level0Input in = level0Input(source, options);
    return buildFrom(ctx, source.info().dims, in.read, outPath, options);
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
        [&](int64_t z0, int64_t nz, float* out, uint8_t*) {
            std::memcpy(out, samples + static_cast<size_t>(z0) * slice,
                        static_cast<size_t>(nz) * slice * sizeof(float));
            return Status::Ok();
        },
        o, 0));
    return levels;
}

}  // namespace vs::hybon
