// libFuzzer target: multi-page TIFF files (the reader's own directory walk and strip decoder,
// and OpenImageIO for the layouts it leaves to libtiff).
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = vs::fuzz::writeInput(data, size, ".tif");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
