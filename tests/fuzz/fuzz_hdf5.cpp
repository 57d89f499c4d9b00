// libFuzzer target: HDF5 files (libhdf5 parses; the reader picks the dataset and hyperslabs).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".h5");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
