// Headerless raw volumes: dims, type, endianness and offset come from OpenOptions.
#include "file_util.h"
#include "payload_source.h"
#include "readers.h"

namespace vs::io {

Result<std::unique_ptr<VolumeSource>> openRaw(const std::string& path, const OpenOptions& options) {
    VS_RETURN_IF_ERROR(checkDims(path, options.rawDims, options));
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a raw file holds one volume");
    VS_ASSIGN_OR_RETURN(const uint64_t size, fileSize(path));
    const uint64_t es = scalarSize(options.rawType);
    uint64_t sampleBytes = 0, expected = 0;
    if (!checkedMul(static_cast<uint64_t>(options.rawDims.count()), es, &sampleBytes) ||
        !checkedAdd(sampleBytes, options.rawOffset, &expected))
        return resourceExhausted(path + ": raw data size overflows 64 bits");
    // A raw file has no header to cross-check, so its size is the only guard against wrong dims.
    if (size != expected)
        return invalidArgument(path + ": file has " + std::to_string(size) + " bytes, but offset " +
                               std::to_string(options.rawOffset) + " + " +
                               toString(options.rawDims) + " x " + std::to_string(es) + " bytes (" +
                               scalarTypeName(options.rawType) + ") = " + std::to_string(expected) +
                               " bytes");
    VolumeInfo info;
    info.dims = options.rawDims;
    info.type = options.rawType;
    info.format = "raw";
    PayloadLayout layout;
    layout.files.push_back(PayloadFile{path, options.rawOffset, 0});
    layout.endian = options.rawEndian;
    layout.rowsPerFile = info.dims.y * info.dims.z;
    return openPayload(path, std::move(info), 1, std::move(layout));
}

}  // namespace vs::io
