// libFuzzer target: legacy VTK STRUCTURED_POINTS files (binary and ASCII, several arrays).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".vtk");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
