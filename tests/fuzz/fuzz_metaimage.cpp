// libFuzzer target: MetaImage with the header and samples in one file (raw or zlib).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".mha");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
