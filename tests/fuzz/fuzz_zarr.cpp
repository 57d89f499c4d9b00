// libFuzzer target: a Zarr v2 array store; the input is the .zarray text, a NUL byte, then the
// bytes of chunk 0 (written under both separators' keys, so either .zarray reaches the decoder).
#include <unistd.h>

#include <cstdlib>
#include <filesystem>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    namespace fs = std::filesystem;
    const char* tmp = std::getenv("TMPDIR");
    const std::string dir = std::string(tmp && *tmp ? tmp : "/tmp") + "/volstream-fuzz-" +
                            std::to_string(::getpid()) + ".zarr";
    std::error_code ec;
    fs::remove_all(dir, ec);
    fs::create_directories(dir + "/0/0", ec);
    const uint8_t* nul = static_cast<const uint8_t*>(std::memchr(data, 0, size));
    const size_t metaBytes = nul ? static_cast<size_t>(nul - data) : size;
    const size_t chunkAt = nul ? metaBytes + 1 : size;
    auto put = [&](const std::string& path, const uint8_t* p, size_t n) {
        FILE* f = std::fopen(path.c_str(), "wb");
        if (!f) std::abort();
        if (n && std::fwrite(p, 1, n, f) != n) std::abort();
        std::fclose(f);
    };
    put(dir + "/.zarray", data, metaBytes);
    if (nul) {
        put(dir + "/0.0.0", data + chunkAt, size - chunkAt);
        put(dir + "/0/0/0", data + chunkAt, size - chunkAt);
    }
    vs::fuzz::exerciseVolume(dir, {});
    fs::remove_all(dir, ec);
    return 0;
}
