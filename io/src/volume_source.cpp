// VolumeSource's shared parts: sample conversion, byte swapping, the slice-wise box fallback, and
// the format dispatch of openVolume().
#include "volstream/io/volume_source.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "file_util.h"
#include "readers.h"

namespace vs::io {

namespace {

// Samples are loaded with memcpy: `in` need not be aligned to the sample size (a packed HYBON
// level-0 plane of 8-byte samples follows the previous plane's 2-byte normals). On x86 the copy is
// a plain load.
template <typename In, typename Out>
void convertTyped(const void* in, int64_t count, double scale, double offset, Out* out) {
    const auto* p = static_cast<const unsigned char*>(in);
    auto load = [p](int64_t i) {
        In v;
        std::memcpy(&v, p + size_t(i) * sizeof(In), sizeof(In));
        return v;
    };
    if (scale == 1.0 && offset == 0.0) {
        for (int64_t i = 0; i < count; ++i) out[i] = static_cast<Out>(load(i));
    } else {
        for (int64_t i = 0; i < count; ++i)
            out[i] = static_cast<Out>(static_cast<double>(load(i)) * scale + offset);
    }
}

template <typename Out>
void convertAny(ScalarType type, const void* in, int64_t count, double scale, double offset,
                Out* out) {
    switch (type) {
        case ScalarType::kUInt8:
            return convertTyped<uint8_t>(in, count, scale, offset, out);
        case ScalarType::kInt8:
            return convertTyped<int8_t>(in, count, scale, offset, out);
        case ScalarType::kUInt16:
            return convertTyped<uint16_t>(in, count, scale, offset, out);
        case ScalarType::kInt16:
            return convertTyped<int16_t>(in, count, scale, offset, out);
        case ScalarType::kUInt32:
            return convertTyped<uint32_t>(in, count, scale, offset, out);
        case ScalarType::kInt32:
            return convertTyped<int32_t>(in, count, scale, offset, out);
        case ScalarType::kUInt64:
            return convertTyped<uint64_t>(in, count, scale, offset, out);
        case ScalarType::kInt64:
            return convertTyped<int64_t>(in, count, scale, offset, out);
        case ScalarType::kFloat32:
            return convertTyped<float>(in, count, scale, offset, out);
        case ScalarType::kFloat64:
            return convertTyped<double>(in, count, scale, offset, out);
    }
}

// Converts in chunks through a small native buffer so a slab never needs a second full copy.
template <typename Out>
Status readSlabAs(VolumeSource& src, int64_t z0, int64_t nz, Out* out) {
    const VolumeInfo& info = src.info();
    const size_t es = scalarSize(info.type);
    const int64_t slice = info.dims.sliceCount();
    if (info.type == ScalarType::kFloat32 && std::is_same_v<Out, float> && !info.hasScaling())
        return src.readSlabNative(z0, nz, out);
    if (info.type == ScalarType::kFloat64 && std::is_same_v<Out, double> && !info.hasScaling())
        return src.readSlabNative(z0, nz, out);
    // Read slices in groups of ~8 MiB of native data.
    const int64_t group =
        std::max<int64_t>(1, (int64_t(8) << 20) / std::max<int64_t>(1, slice * es));
    std::vector<unsigned char> native;
    for (int64_t z = z0; z < z0 + nz; z += group) {
        const int64_t n = std::min(group, z0 + nz - z);
        native.resize(static_cast<size_t>(n * slice) * es);
        VS_RETURN_IF_ERROR(src.readSlabNative(z, n, native.data()));
        convertAny(info.type, native.data(), n * slice, info.scale, info.offset,
                   out + (z - z0) * slice);
    }
    return Status::Ok();
}

template <typename Out>
Status readBoxAs(VolumeSource& src, const Box3& box, Out* out) {
    const VolumeInfo& info = src.info();
    std::vector<unsigned char> native(static_cast<size_t>(box.count()) * scalarSize(info.type));
    VS_RETURN_IF_ERROR(src.readBoxNative(box, native.data()));
    convertAny(info.type, native.data(), box.count(), info.scale, info.offset, out);
    return Status::Ok();
}

}  // namespace

void convertSamples(ScalarType type, const void* in, int64_t count, double scale, double offset,
                    float* out) {
    convertAny(type, in, count, scale, offset, out);
}
void convertSamples(ScalarType type, const void* in, int64_t count, double scale, double offset,
                    double* out) {
    convertAny(type, in, count, scale, offset, out);
}

void byteSwap(void* data, size_t size, int64_t count) {
    auto* p = static_cast<unsigned char*>(data);
    if (size <= 1) return;
    for (int64_t i = 0; i < count; ++i, p += size) std::reverse(p, p + size);
}

Status VolumeSource::checkSlab(int64_t z0, int64_t nz) const {
    if (z0 < 0 || nz < 0 || z0 + nz > m_info.dims.z)
        return fail(StatusCode::kOutOfRange, "slab z=[" + std::to_string(z0) + ", " +
                                                 std::to_string(z0 + nz) + ") outside 0.." +
                                                 std::to_string(m_info.dims.z));
    return Status::Ok();
}

Status VolumeSource::readBoxNative(const Box3& box, void* out) {
    if (!box.within(m_info.dims)) return fail(StatusCode::kOutOfRange, "box outside the volume");
    const size_t es = scalarSize(m_info.type);
    const Dims3 bs = box.size();
    std::vector<unsigned char> slice(static_cast<size_t>(m_info.dims.sliceCount()) * es);
    auto* dst = static_cast<unsigned char*>(out);
    for (int64_t z = box.lo.z; z < box.hi.z; ++z) {
        VS_RETURN_IF_ERROR(readSlabNative(z, 1, slice.data()));
        for (int64_t y = box.lo.y; y < box.hi.y; ++y) {
            const unsigned char* row =
                slice.data() + static_cast<size_t>((y * m_info.dims.x + box.lo.x)) * es;
            std::memcpy(dst, row, static_cast<size_t>(bs.x) * es);
            dst += static_cast<size_t>(bs.x) * es;
        }
    }
    return Status::Ok();
}

Status VolumeSource::readSlab(int64_t z0, int64_t nz, float* out) {
    VS_RETURN_IF_ERROR(checkSlab(z0, nz));
    return readSlabAs(*this, z0, nz, out);
}
Status VolumeSource::readSlab(int64_t z0, int64_t nz, double* out) {
    VS_RETURN_IF_ERROR(checkSlab(z0, nz));
    return readSlabAs(*this, z0, nz, out);
}
Status VolumeSource::readBox(const Box3& box, float* out) { return readBoxAs(*this, box, out); }
Status VolumeSource::readBox(const Box3& box, double* out) { return readBoxAs(*this, box, out); }

Status checkDims(const std::string& path, const Dims3& dims, const OpenOptions& options) {
    if (dims.x <= 0 || dims.y <= 0 || dims.z <= 0)
        return invalidArgument(path + ": dimensions " + toString(dims) + " are not positive");
    const int64_t limit = options.maxVoxels;
    // Multiply with an overflow check: a hostile header may claim 2^40 per axis.
    if (dims.x > limit || dims.y > limit / dims.x || dims.z > limit / (dims.x * dims.y))
        return resourceExhausted(path + ": dimensions " + toString(dims) + " exceed the limit of " +
                                 std::to_string(limit) + " voxels");
    return Status::Ok();
}

namespace {

// Samples decoded at open; slabs and boxes are copies.
class MemorySource final : public VolumeSource {
  public:
    MemorySource(std::string path, VolumeInfo info, std::vector<unsigned char> native)
        : VolumeSource(std::move(path), std::move(info)), m_native(std::move(native)) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t sliceBytes =
            static_cast<size_t>(m_info.dims.sliceCount()) * scalarSize(m_info.type);
        std::memcpy(out, m_native.data() + static_cast<size_t>(z0) * sliceBytes,
                    static_cast<size_t>(nz) * sliceBytes);
        return Status::Ok();
    }

    Status readBoxNative(const Box3& box, void* out) override {
        if (!box.within(m_info.dims))
            return fail(StatusCode::kOutOfRange, "box outside the volume");
        const size_t es = scalarSize(m_info.type);
        const size_t rowBytes = static_cast<size_t>(box.size().x) * es;
        auto* dst = static_cast<unsigned char*>(out);
        for (int64_t z = box.lo.z; z < box.hi.z; ++z)
            for (int64_t y = box.lo.y; y < box.hi.y; ++y, dst += rowBytes) {
                const size_t at =
                    static_cast<size_t>((z * m_info.dims.y + y) * m_info.dims.x + box.lo.x) * es;
                std::memcpy(dst, m_native.data() + at, rowBytes);
            }
        return Status::Ok();
    }

  private:
    std::vector<unsigned char> m_native;
};

// "NRRD (.nrrd, .nhdr), NIfTI-1 (.nii, .nii.gz), ..." for the unknown-format message.
std::string formatList() {
    std::string out;
    for (const FormatReader* f : volumeFormats()) {
        out += std::string(out.empty() ? "" : ", ") + f->name + " (";
        for (size_t i = 0; i < f->extensions.size(); ++i) out += (i ? ", " : "") + f->extensions[i];
        out += ")";
    }
    return out;
}

}  // namespace

std::unique_ptr<VolumeSource> makeMemorySource(const std::string& path, VolumeInfo info,
                                               std::vector<unsigned char> native) {
    info.storedBytes = info.storedBytes ? info.storedBytes : info.rawBytes();
    return std::make_unique<MemorySource>(path, std::move(info), std::move(native));
}

const std::vector<const FormatReader*>& volumeFormats() {
    // Sniffing order: formats with strong magic first; SLC's bare number and BOV's keywords last.
    static const std::vector<const FormatReader*> kFormats = {
        &nrrdFormat(),      &niftiFormat(), &vtiFormat(),    &metaImageFormat(),
        &legacyVtkFormat(), &hdf5Format(),  &netcdfFormat(), &tiffStackFormat(),
        &slcFormat(),       &bovFormat(),   &zarrFormat()};
    return kFormats;
}

const FormatReader* formatForDirectory(const std::string& path) {
    for (const FormatReader* f : volumeFormats())
        if (f->isDirectoryVolume && f->isDirectoryVolume(path)) return f;
    return nullptr;
}

const FormatReader* formatForExtension(const std::string& path) {
    const std::string name = detail::lowerName(path);
    for (const FormatReader* f : volumeFormats())
        for (const std::string& ext : f->extensions)
            if (detail::endsWith(name, ext)) return f;
    return nullptr;
}

Result<std::unique_ptr<VolumeSource>> openVolume(const std::string& path,
                                                 const OpenOptions& options) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) return notFound(path + ": no such file");
    if (std::filesystem::is_directory(path, ec)) {
        if (const FormatReader* f = formatForDirectory(path)) return f->open(path, options);
        return invalidArgument(path + ": is a directory, not a volume (open it as a series)");
    }
    if (options.raw) return openRaw(path, options);
    if (const FormatReader* f = formatForExtension(path)) return f->open(path, options);
    // Unknown extension: each format looks at the first bytes.
    std::ifstream in(path, std::ios::binary);
    unsigned char head[kSniffBytes] = {};
    in.read(reinterpret_cast<char*>(head), sizeof(head));
    const size_t got = static_cast<size_t>(std::max<std::streamsize>(0, in.gcount()));
    for (const FormatReader* f : volumeFormats())
        if (f->sniff && f->sniff(head, got)) return f->open(path, options);
    return unsupported(path + ": unknown volume format (expected " + formatList() +
                       ", or raw with --dims and --type)");
}

}  // namespace vs::io
