// libFuzzer target: VTK ImageData XML (.vti), inline ascii/base64 and appended raw/compressed data.
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".vti");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
