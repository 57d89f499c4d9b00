// DTHT scenario benchmark: list/array crossover of leaf encodings, storage as a share of the raw
// series (thesis Table 3.1), and direct versus differential playback time (thesis Fig. 3.9).
// Usage: dtht_bench [DATA_DIR] [OUT_DIR]   (DATA_DIR defaults to ../shared/data)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/codec.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"

using namespace vs;

namespace {

/// Encoded bytes of one 32³ leaf at `fill`, as the writer would store it with `enc` and `codec`.
size_t leafBytes(io::DthtLeafEncoding enc, io::Codec codec, const std::vector<uint32_t>& idx,
                 const std::vector<float>& val, uint32_t n) {
    std::vector<uint8_t> raw;
    if (enc == io::DthtLeafEncoding::kList) {
        for (uint32_t i : idx) raw.push_back(uint8_t(i)), raw.push_back(uint8_t(i >> 8));
    } else {
        raw.assign((n + 7) / 8, 0);
        for (uint32_t i : idx) raw[i >> 3] |= uint8_t(1u << (i & 7));
    }
    const size_t off = raw.size();
    raw.resize(off + 4 * val.size());
    std::memcpy(raw.data() + off, val.data(), 4 * val.size());
    if (codec == io::Codec::kNone) return raw.size();
    std::vector<uint8_t> out;
    (void)io::encodePayload(codec, raw.data(), raw.size(), out);
    return std::min(out.size(), raw.size());
}

void crossover(const std::vector<float>& values) {
    std::printf(
        "\n== Leaf encoding crossover (32^3 brick, values from the data, clustered active "
        "voxels)\n");
    std::printf("%-6s %-6s %10s %10s\n", "codec", "fill%", "list B", "bitmask B");
    const uint32_t n = 32 * 32 * 32;
    for (io::Codec codec : {io::Codec::kNone, io::Codec::kZstd, io::Codec::kLz4}) {
        double cross = -1;
        for (double fill : {0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.10, 0.12, 0.15, 0.2,
                            0.3, 0.45, 0.6}) {
            std::mt19937 rng(7);
            std::vector<uint32_t> idx;
            std::vector<float> val;
            // Clustered like an active set: runs of active voxels along x.
            for (uint32_t i = 0; i < n; ++i) {
                const double p = (std::sin(i * 0.013) * 0.5 + 0.5) * 2 * fill;
                if (std::uniform_real_distribution<double>(0, 1)(rng) < p) {
                    idx.push_back(i);
                    val.push_back(values[i % values.size()]);
                }
            }
            const size_t l = leafBytes(io::DthtLeafEncoding::kList, codec, idx, val, n);
            const size_t m = leafBytes(io::DthtLeafEncoding::kBitmask, codec, idx, val, n);
            if (cross < 0 && m < l) cross = 100.0 * double(idx.size()) / n;
            std::printf("%-6s %6.2f %10zu %10zu\n", io::codecName(codec), 100.0 * idx.size() / n, l,
                        m);
        }
        std::printf("-> %s: bitmask array smaller from about %.1f%% fill\n", io::codecName(codec),
                    cross);
    }
}

struct Row {
    double lambda;
    uint64_t raw, active, diff, first, flatList;
    double directMs[4], diffMs[4];
    uint64_t directBytes[4], diffBytes[4];
};

double playMs(const std::shared_ptr<io::DthtReader>& r, double lo, double hi, bool direct,
              uint64_t* bytes) {
    dtht::ActiveSet set(r);
    (void)set.reset(0, lo, hi);
    double ms = 0;
    *bytes = 0;
    for (int64_t t = 1; t < r->header().steps; ++t) {
        auto q = direct ? set.reload(t) : set.setTime(t);
        if (!q.ok()) {
            std::fprintf(stderr, "%s\n", q.status().toString().c_str());
            return NAN;
        }
        ms += q->ms;
        *bytes += q->bytesRead;
    }
    return ms;
}

void runDataset(const std::string& name, const std::vector<std::string>& specs,
                const std::string& outDir) {
    const double widths[4] = {0.1, 0.25, 0.5, 1.0};
    std::printf("\n== %s (%zu series)\n", name.c_str(), specs.size());
    std::vector<Row> rows;
    for (double lambda : {0.0, 0.003, 0.01, 0.03}) {
        Row row{};
        row.lambda = lambda;
        for (const std::string& spec : specs) {
            auto series = io::Series::open(spec);
            if (!series.ok()) {
                std::fprintf(stderr, "%s\n", series.status().toString().c_str());
                return;
            }
            auto src = dtht::seriesSource(*series);
            dtht::BuildOptions opt;
            opt.lambda = lambda;
            opt.keyframeInterval = 1;
            const std::string path = outDir + "/" + name + ".dtht";
            auto sum = dtht::buildDtht(*src, path, opt);
            if (!sum.ok()) {
                std::fprintf(stderr, "%s\n", sum.status().toString().c_str());
                return;
            }
            auto r = *io::DthtReader::open(path);
            row.raw += sum->rawBytes;
            row.active += sum->activeBytes;
            row.diff += sum->differentialBytes();
            for (int k = 0; k < r->header().bins; ++k)
                row.first += r->entry(io::DthtSetKind::kActive, 0, k).bytes;
            // Thesis "List": every active voxel with a 32-bit position and a float value.
            row.flatList += 8 * (sum->activeVoxels + sum->arrowVoxels);
            const double lo = r->header().rangeMin, span = r->header().rangeMax - lo;
            for (int w = 0; w < 4; ++w) {
                uint64_t b1 = 0, b2 = 0;
                // Left-aligned transfer functions of growing width (thesis Fig. 3.9).
                row.directMs[w] += playMs(r, lo, lo + widths[w] * span, true, &b1);
                row.diffMs[w] += playMs(r, lo, lo + widths[w] * span, false, &b2);
                row.directBytes[w] += b1;
                row.diffBytes[w] += b2;
            }
            std::filesystem::remove(path);
        }
        rows.push_back(row);
    }
    std::printf("%-7s %12s %12s %12s %12s   (share of the raw float32 series)\n", "lambda",
                "flat list", "all active", "1st active", "diff only");
    for (const Row& r : rows) {
        const double raw = double(r.raw);
        std::printf("%-6.1f%% %11.1f%% %11.1f%% %11.1f%% %11.1f%%\n", 100 * r.lambda,
                    100 * r.flatList / raw, 100 * (r.active + r.diff) / raw,
                    100 * (r.first + r.diff) / raw, 100 * r.diff / raw);
    }
    std::printf("%-7s %-6s %12s %12s %8s %14s %14s %8s\n", "lambda", "width", "direct ms",
                "diff ms", "ratio", "direct bytes", "diff bytes", "ratio");
    for (const Row& r : rows)
        for (int w = 0; w < 4; ++w)
            std::printf("%-6.1f%% %5.0f%% %12.2f %12.2f %8.2f %14llu %14llu %8.2f\n",
                        100 * r.lambda, 100 * widths[w], r.directMs[w], r.diffMs[w],
                        r.directMs[w] / r.diffMs[w], (unsigned long long)r.directBytes[w],
                        (unsigned long long)r.diffBytes[w],
                        double(r.directBytes[w]) / double(std::max<uint64_t>(1, r.diffBytes[w])));
}

}  // namespace

int main(int argc, char** argv) {
    const std::string data = argc > 1 ? argv[1] : "../shared/data";
    const std::string out = argc > 2 ? argv[2] : std::filesystem::temp_directory_path().string();
    const std::string vf = data + "/ttk_viscous_fingers_run01";
    const std::string isabel = data + "/ttk_isabel_velmag";
    if (!std::filesystem::exists(vf)) {
        std::fprintf(stderr, "dtht_bench: %s not found\n", vf.c_str());
        return 1;
    }
    {
        auto s = io::Series::open(vf);
        auto src = s.ok() ? s->openStep(0) : Result<std::unique_ptr<io::VolumeSource>>(s.status());
        if (!src.ok()) return 1;
        std::vector<float> v(static_cast<size_t>((*src)->info().dims.count()));
        if (!(*src)->readSlab(0, (*src)->info().dims.z, v.data()).ok()) return 1;
        crossover(v);
    }
    runDataset("ttk_viscous_fingers_run01", {vf}, out);
    if (std::filesystem::exists(isabel)) {
        // The three bursts of consecutive hours, each its own series (list files).
        std::vector<std::string> lists;
        for (auto burst : {std::vector<int>{2, 3, 4, 5}, {30, 31, 32, 33}, {45, 46, 47, 48}}) {
            const std::string list = out + "/isabel_burst_" + std::to_string(burst[0]) + ".txt";
            FILE* f = std::fopen(list.c_str(), "w");
            if (!f) return 1;
            for (int h : burst) std::fprintf(f, "%s/isabel_%02d.vti\n", isabel.c_str(), h);
            std::fclose(f);
            lists.push_back(list);
        }
        runDataset("ttk_isabel_velmag", lists, out);
    }
    return 0;
}
