// Private: the VolumeSource behind raw, NRRD and NIfTI — samples in one or more files, raw (pread)
// or gzip (streamed), at known offsets. The format readers only parse headers and fill a layout.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "volstream/io/volume_source.h"

namespace vs::io {

/// One file holding a run of consecutive x-rows of the sample array.
struct PayloadFile {
    std::string path;
    /// Byte offset of the encoded data: past an attached header and any skipped lines.
    uint64_t start = 0;
    /// Bytes to skip before the samples: raw, from `start`; gzip, of decoded data. -1 (raw only):
    /// the samples are the last bytes of the file (NRRD `byte skip: -1`).
    int64_t byteSkip = 0;
};

/// Where the samples of one volume (one time step of a 4D file) lie.
struct PayloadLayout {
    std::vector<PayloadFile> files;
    bool gzip = false;
    /// With `gzip`: the streams are zlib (RFC 1950, MetaImage CompressedData), not gzip members.
    bool zlib = false;
    Endian endian = Endian::kLittle;
    /// X-rows each file holds (every file holds the same number).
    int64_t rowsPerFile = 0;
    /// Global row (counted over all files) where this volume begins: timeStep * y * z.
    int64_t firstRow = 0;
    /// Shown in errors about the data files, when it is not the data file itself (a .nhdr).
    std::string headerPath;
};

/// Makes the reader. Checks now that every file exists and that raw files hold all the samples
/// the header claims (a Corrupt error naming the file, the bytes expected and the bytes present);
/// gzip payloads are checked as they are decoded. Sets info.encoding and info.storedBytes.
Result<std::unique_ptr<VolumeSource>> openPayload(const std::string& path, VolumeInfo info,
                                                  int64_t fileTimeSteps, PayloadLayout layout);

/// a * b, or nullopt-style false when it overflows 64 bits (hostile headers).
inline bool checkedMul(uint64_t a, uint64_t b, uint64_t* out) {
    return !__builtin_mul_overflow(a, b, out);
}
inline bool checkedAdd(uint64_t a, uint64_t b, uint64_t* out) {
    return !__builtin_add_overflow(a, b, out);
}

}  // namespace vs::io
