// libFuzzer target: BOV headers and their data file. The input is HEADER NUL DATA; the harness
// writes both into this process's scratch folder, DATA under the name the seeds' headers use
// (fuzz.dat), so mutations reach the header parser and the sample reads behind it.
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "fuzz_util.h"

namespace {

std::string scratchDir() {
    // Never destroyed: the atexit cleanup below runs after function-local statics are destroyed
    // (it is registered inside this initializer, before the static's own destructor).
    static const std::string* const dir = new std::string([] {
        const char* tmp = std::getenv("TMPDIR");
        std::string d = std::string(tmp && *tmp ? tmp : "/tmp") + "/volstream-fuzz-bov-" +
                        std::to_string(::getpid());
        ::mkdir(d.c_str(), 0700);
        std::atexit([] {
            const std::string base = scratchDir();
            std::remove((base + "/in.bov").c_str());
            std::remove((base + "/fuzz.dat").c_str());
            ::rmdir(base.c_str());
        });
        return d;
    }());
    return *dir;
}

void put(const std::string& path, const uint8_t* data, size_t size) {
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();  // the harness itself is broken, not the reader
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const uint8_t* nul = static_cast<const uint8_t*>(std::memchr(data, 0, size));
    const size_t headerSize = nul ? static_cast<size_t>(nul - data) : size;
    const std::string dir = scratchDir();
    put(dir + "/in.bov", data, headerSize);
    put(dir + "/fuzz.dat", nul ? nul + 1 : data, nul ? size - headerSize - 1 : 0);
    vs::fuzz::exerciseVolume(dir + "/in.bov", {});
    return 0;
}
