// Writing volumes: NRRD (attached header, raw encoding), through a temporary name and a rename.
#pragma once

#include <array>
#include <string>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::io {

struct NrrdWriteOptions {
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    std::string comment;  ///< written as a "# ..." line
};

/// Writes `dims.count()` float32 samples (x fastest) as `path` (a .nrrd with attached header, raw,
/// little endian). The file appears under its name only once completely written; on any failure
/// (disk full, no permission) nothing is left under `path` and an error names the file.
Status writeNrrd(const std::string& path, const Dims3& dims, const float* data,
                 const NrrdWriteOptions& options = {});
/// The same for `dims.count()` samples of `type` (host order, written little endian).
Status writeNrrd(const std::string& path, const Dims3& dims, ScalarType type, const void* data,
                 const NrrdWriteOptions& options = {});

}  // namespace vs::io
