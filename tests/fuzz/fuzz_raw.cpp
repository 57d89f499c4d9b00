// libFuzzer target: headerless raw volumes. The first 34 input bytes are the options a user
// passes on the command line (dims as three int64, type, endian, offset as uint64), unfiltered so
// that hostile values (2^40 dims, negative or overflowing sizes, offsets past the end) come up;
// the rest is the file.
#include "fuzz_util.h"

namespace {
constexpr size_t kOptionBytes = 34;
constexpr int kScalarTypes = 10;  // ScalarType::kUInt8 .. kFloat64
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size < kOptionBytes) return 0;
    vs::io::OpenOptions options;
    options.raw = true;
    options.rawDims = {vs::fuzz::load<int64_t>(data), vs::fuzz::load<int64_t>(data + 8),
                       vs::fuzz::load<int64_t>(data + 16)};
    options.rawType = static_cast<vs::ScalarType>(data[24] % kScalarTypes);
    options.rawEndian = (data[25] & 1) ? vs::Endian::kBig : vs::Endian::kLittle;
    options.rawOffset = vs::fuzz::load<uint64_t>(data + 26);
    const std::string path = vs::fuzz::writeInput(data + kOptionBytes, size - kOptionBytes, ".raw");
    vs::fuzz::exerciseVolume(path, options);
    return 0;
}
