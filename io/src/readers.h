// Private: the per-format reader factories openVolume() dispatches to.
#pragma once

#include "volstream/io/volume_source.h"

namespace vs::io {

Result<std::unique_ptr<VolumeSource>> openRaw(const std::string& path, const OpenOptions& options);
Result<std::unique_ptr<VolumeSource>> openNrrd(const std::string& path, const OpenOptions& options);
Result<std::unique_ptr<VolumeSource>> openNifti(const std::string& path,
                                                const OpenOptions& options);
Result<std::unique_ptr<VolumeSource>> openVti(const std::string& path, const OpenOptions& options);

/// Refuses dims that are non-positive, overflow, or exceed options.maxVoxels — before allocating.
Status checkDims(const std::string& path, const Dims3& dims, const OpenOptions& options);

}  // namespace vs::io
