// Private: the table of volume formats openVolume() dispatches to. Each reader file defines its
// format's entry (name, extensions, magic-byte test, opener); volumeFormats() lists them.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "volstream/io/volume_source.h"

namespace vs::io {

/// Bytes of a file's start handed to FormatReader::sniff (fewer for a smaller file).
inline constexpr size_t kSniffBytes = 1024;

/// One volume format: how openVolume() recognises a file as this format and opens it.
struct FormatReader {
    /// Shown to users ("NRRD", "MetaImage").
    const char* name;
    /// Lower-case file-name endings with the dot (".nii.gz"); a match skips sniffing.
    std::vector<std::string> extensions;
    /// True when a file's first bytes (`n` <= kSniffBytes) are this format's; tried in table
    /// order for files whose name matched no extension.
    bool (*sniff)(const unsigned char* head, size_t n);
    Result<std::unique_ptr<VolumeSource>> (*open)(const std::string& path,
                                                  const OpenOptions& options);
    /// For formats stored as a directory (Zarr): true when the directory at `path` is one.
    bool (*isDirectoryVolume)(const std::string& path) = nullptr;
};

// One entry per reader file. A new format adds its function here and one line to
// volumeFormats() (volume_source.cpp): a static-library object that registers itself from a
// global constructor would be dropped by the linker when nothing else references it.
const FormatReader& nrrdFormat();
const FormatReader& niftiFormat();
const FormatReader& vtiFormat();
const FormatReader& metaImageFormat();
const FormatReader& legacyVtkFormat();
const FormatReader& slcFormat();
const FormatReader& bovFormat();
const FormatReader& zarrFormat();
const FormatReader& hdf5Format();
const FormatReader& netcdfFormat();
const FormatReader& tiffStackFormat();

/// Every format, in the order sniffing tries them.
const std::vector<const FormatReader*>& volumeFormats();

/// The entry whose isDirectoryVolume accepts the directory `path`, or null.
const FormatReader* formatForDirectory(const std::string& path);

/// The entry whose extension `path`'s file name ends with (case-insensitive), or null.
const FormatReader* formatForExtension(const std::string& path);

Result<std::unique_ptr<VolumeSource>> openRaw(const std::string& path, const OpenOptions& options);
Result<std::unique_ptr<VolumeSource>> openNrrd(const std::string& path, const OpenOptions& options);
Result<std::unique_ptr<VolumeSource>> openNifti(const std::string& path,
                                                const OpenOptions& options);
Result<std::unique_ptr<VolumeSource>> openVti(const std::string& path, const OpenOptions& options);
/// NetCDF (classic, 64-bit offset, CDF5, NetCDF-4); the HDF5 reader hands NetCDF-4 files over.
Result<std::unique_ptr<VolumeSource>> openNetcdf(const std::string& path,
                                                 const OpenOptions& options);
/// An HDF5 dataset, never handed to the NetCDF reader: the NetCDF reader reads the chunks of a
/// NetCDF-4 variable through it, so they decode in parallel.
Result<std::unique_ptr<VolumeSource>> openHdf5Dataset(const std::string& path,
                                                      const OpenOptions& options);

/// Refuses dims that are non-positive, overflow, or exceed options.maxVoxels — before allocating.
Status checkDims(const std::string& path, const Dims3& dims, const OpenOptions& options);

/// A source whose slabs are boxes of whole slices (the array formats read both by hyperslab or
/// by chunk): subclasses implement one read of a box already checked to lie inside the volume
/// and to be non-empty.
class BoxReadSource : public VolumeSource {
  public:
    Status readSlabNative(int64_t z0, int64_t nz, void* out) final {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        return readBoxNative(Box3{{0, 0, z0}, {m_info.dims.x, m_info.dims.y, z0 + nz}}, out);
    }
    Status readBoxNative(const Box3& box, void* out) final {
        if (!box.within(m_info.dims))
            return fail(StatusCode::kOutOfRange, "box outside the volume");
        if (box.empty()) return Status::Ok();
        return readInside(box, out);
    }

  protected:
    using VolumeSource::VolumeSource;
    virtual Status readInside(const Box3& box, void* out) = 0;
};

/// A source over samples already decoded into memory (ASCII encodings, RLE slices read at open).
/// `native` holds dims.count() samples of info.type in host byte order.
std::unique_ptr<VolumeSource> makeMemorySource(const std::string& path, VolumeInfo info,
                                               std::vector<unsigned char> native);

}  // namespace vs::io
