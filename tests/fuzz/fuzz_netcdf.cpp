// libFuzzer target: NetCDF files, classic and NetCDF-4 (libnetcdf parses; the reader unpacks).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".nc");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
