// libFuzzer target: VolVis SLC files (raw and run-length-encoded slices).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".slc");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
