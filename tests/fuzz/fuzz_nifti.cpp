// libFuzzer target: NIfTI-1 single files, plain (.nii) or gzip-compressed (.nii.gz) by magic.
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const bool gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
    const std::string path = vs::fuzz::writeInput(data, size, gz ? ".nii.gz" : ".nii");
    vs::fuzz::exerciseVolume(path, {});
    return 0;
}
