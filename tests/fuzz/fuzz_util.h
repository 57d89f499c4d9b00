// Shared helpers of the libFuzzer targets: the readers take paths, so each input goes through a
// scratch file, and the stores' checksums are recomputed so mutations reach the parsers behind
// them.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "volstream/core/types.h"
#include "volstream/io/codec.h"
#include "volstream/io/volume_source.h"

namespace vs::fuzz {

/// Writes `data` to this process's scratch file ending in `suffix` (reused by every input, so a
/// long run leaves one file behind, removed at exit) and returns its path.
inline std::string writeInput(const uint8_t* data, size_t size, const std::string& suffix) {
    static std::vector<std::string> created;
    const char* dir = std::getenv("TMPDIR");
    const std::string path = std::string(dir && *dir ? dir : "/tmp") + "/volstream-fuzz-" +
                             std::to_string(::getpid()) + suffix;
    if (std::find(created.begin(), created.end(), path) == created.end()) {
        if (created.empty())
            std::atexit([] {
                for (const std::string& p : created) std::remove(p.c_str());
            });
        created.push_back(path);
    }
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();  // the harness itself is broken, not the reader
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
    return path;
}

template <typename T>
T load(const uint8_t* p) {
    T v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
template <typename T>
void store(uint8_t* p, T v) {
    std::memcpy(p, &v, sizeof v);
}

/// True when [offset, offset + n) lies inside a buffer of `size` bytes (no overflow).
inline bool within(uint64_t offset, uint64_t n, size_t size) {
    return offset <= size && n <= size - offset;
}

/// Reads a bounded part of an open volume through every public read path: the first and last
/// slabs (at most ~1M samples), a box in the middle, and the last time step of a 4D file.
inline void exerciseVolume(const std::string& path, const io::OpenOptions& options) {
    auto src = io::openVolume(path, options);
    if (!src.ok()) return;
    const VolumeInfo info = (*src)->info();
    const Dims3 d = info.dims;
    const int64_t kSamples = int64_t(1) << 20;
    if (d.x > 0 && d.y > 0 && d.z > 0 && d.x <= kSamples && d.y <= kSamples / d.x) {
        const int64_t nz = std::clamp<int64_t>(kSamples / d.sliceCount(), 1, d.z);
        std::vector<float> f(static_cast<size_t>(nz * d.sliceCount()));
        if ((*src)->readSlab(0, nz, f.data()).ok()) (void)(*src)->readSlab(d.z - nz, nz, f.data());
        std::vector<double> g(static_cast<size_t>(d.sliceCount()));
        (void)(*src)->readSlab(d.z / 2, 1, g.data());
    }
    Box3 box;
    box.lo = {d.x / 2, d.y / 2, d.z / 2};
    box.hi = {std::min(d.x, box.lo.x + 7), std::min(d.y, box.lo.y + 5),
              std::min(d.z, box.lo.z + 3)};
    if (!box.empty()) {
        std::vector<float> b(static_cast<size_t>(box.count()));
        (void)(*src)->readBox(box, b.data());
    }
    const int64_t steps = (*src)->fileTimeSteps();
    if (steps > 1 && !options.raw) {
        io::OpenOptions last = options;
        last.timeStep = steps - 1;
        auto other = io::openVolume(path, last);
        if (other.ok() && !box.empty()) {
            std::vector<float> b(static_cast<size_t>(box.count()));
            (void)(*other)->readBox(box, b.data());
        }
    }
}

}  // namespace vs::fuzz
