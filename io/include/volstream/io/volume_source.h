// VolumeSource: a streaming reader of one 3D volume; slabs and boxes are read without loading the
// whole file wherever the encoding allows (raw: pread; gzip/zlib: decode forward or per block).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::io {

/// Options for opening a volume. Raw files need dims and type; everything else is optional.
struct OpenOptions {
    // Headerless raw input (`--dims X,Y,Z --type T [--endian] [--offset]`); also forces the raw
    // reader for any path when `raw` is true.
    bool raw = false;
    Dims3 rawDims;
    ScalarType rawType = ScalarType::kFloat32;
    Endian rawEndian = Endian::kLittle;
    uint64_t rawOffset = 0;

    /// Multi-array formats: the array to read (VTI and legacy VTK point data, an HDF5 dataset
    /// path, a NetCDF variable). Empty: the format's default (VTI: the first or Scalars=; HDF5 and
    /// NetCDF: the only 3D or 4D array, an error listing them when there are several).
    std::string arrayName;
    /// HDF5 / NetCDF: which axis of the array is time, by dimension name or 0-based index in the
    /// file's axis order, or "none"; empty: the format's rule (a leading 4th axis; NetCDF's
    /// unlimited dimension or one named time).
    std::string timeAxis;
    /// 4D files (NIfTI dim[4], NRRD 4th axis, HDF5, NetCDF): which time step this source reads.
    int64_t timeStep = 0;

    /// Hostile-header guard: refuse volumes with more voxels than this before any allocation.
    int64_t maxVoxels = int64_t(1) << 42;
};

/// A 3D volume that can be read in z-slabs or boxes. Not thread-safe: one reader per thread.
class VolumeSource {
  public:
    virtual ~VolumeSource() = default;

    const VolumeInfo& info() const { return m_info; }
    const std::string& path() const { return m_path; }
    /// Number of time steps in the file this source came from (4D NIfTI/NRRD), else 1.
    int64_t fileTimeSteps() const { return m_fileTimeSteps; }

    /// Reads z-slab [z0, z0 + nz) as on-disk samples converted to host endianness but not to
    /// another type or scale. `out` holds nz * x * y * scalarSize(type) bytes.
    virtual Status readSlabNative(int64_t z0, int64_t nz, void* out) = 0;

    /// Reads box `box` (x fastest) as native samples. The default reads one slice at a time through
    /// readSlabNative; readers with random access override it to read only the rows needed.
    virtual Status readBoxNative(const Box3& box, void* out);
    /// Bytes a compressed (gzip, zlib) reader has inflated so far, the ones it skipped to reach
    /// a slab and those of restarts included; 0 for a reader that reads samples in place. What a
    /// distributed build reports as the cost of a rank reading only its own slab.
    virtual uint64_t decodedBytes() const { return 0; }

    /// Slab as float32 / float64 with scale/offset applied (value = raw * scale + offset).
    Status readSlab(int64_t z0, int64_t nz, float* out);
    Status readSlab(int64_t z0, int64_t nz, double* out);
    /// Box as float32 / float64 with scale/offset applied.
    Status readBox(const Box3& box, float* out);
    Status readBox(const Box3& box, double* out);

  protected:
    VolumeSource(std::string path, VolumeInfo info, int64_t fileTimeSteps = 1)
        : m_path(std::move(path)), m_info(std::move(info)), m_fileTimeSteps(fileTimeSteps) {}
    /// "PATH: " prefix for messages, so every error names the file.
    Status fail(StatusCode code, const std::string& what) const {
        return Status(code, m_path + ": " + what);
    }
    Status checkSlab(int64_t z0, int64_t nz) const;

    std::string m_path;
    VolumeInfo m_info;
    int64_t m_fileTimeSteps = 1;
};

/// Opens any supported volume, choosing the reader by options, extension and magic bytes:
/// .nrrd/.nhdr, .nii/.nii.gz, .vti, .h5, .nc, ..., raw (options.raw).
Result<std::unique_ptr<VolumeSource>> openVolume(const std::string& path,
                                                 const OpenOptions& options = {});

/// Converts `count` native samples of `type` to float/double with value = raw * scale + offset.
void convertSamples(ScalarType type, const void* in, int64_t count, double scale, double offset,
                    float* out);
void convertSamples(ScalarType type, const void* in, int64_t count, double scale, double offset,
                    double* out);
/// Byte-swaps `count` samples of `size` bytes in place.
void byteSwap(void* data, size_t size, int64_t count);

}  // namespace vs::io
