// libFuzzer target: NRRD files with an attached header (every encoding the reader supports).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".nrrd");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
