// HYBON build throughput: `hybon build` of a generated float32 volume (raw file in page cache) for
// box, tent and cubic, in input voxels per second, plus a memcpy baseline (copy bandwidth).
// Usage: hybon_bench [--size=N] [--dir=D] [--report] [Google Benchmark flags]
//   --size: edge of the cube (default 512); --dir: where the input and stores go (default /tmp);
//   --report: print the per-kernel device-time report after the runs.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "volstream/cl/context.h"
#include "volstream/hybon/builder.h"
#include "volstream/io/volume_source.h"

using namespace vs;

namespace {

int64_t g_size = 512;
std::string g_dir = "/tmp";
bool g_report = false;

std::string inputPath() { return g_dir + "/hybon_bench_" + std::to_string(g_size) + ".raw"; }

/// Writes the random input once (uniform [0, 1), fixed seed), slice by slice.
void ensureInput() {
    const std::string path = inputPath();
    const uint64_t bytes = uint64_t(g_size) * g_size * g_size * 4;
    if (std::filesystem::exists(path) && std::filesystem::file_size(path) == bytes) return;
    std::ofstream out(path, std::ios::binary);
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<float> slice(size_t(g_size * g_size));
    for (int64_t z = 0; z < g_size; ++z) {
        for (float& v : slice) v = u(rng);
        out.write(reinterpret_cast<const char*>(slice.data()), std::streamsize(slice.size() * 4));
    }
}

ClContext& context() {
    static std::unique_ptr<ClContext> ctx = [] {
        auto r = ClContext::create();
        if (!r.ok()) {
            std::fprintf(stderr, "%s\n", r.status().toString().c_str());
            std::exit(2);
        }
        return std::move(r).value();
    }();
    return *ctx;
}

void BM_HybonBuild(benchmark::State& state) {
    ensureInput();
    const auto filter = static_cast<io::HybonFilter>(state.range(0));
    io::OpenOptions oo;
    oo.raw = true;
    oo.rawDims = Dims3{g_size, g_size, g_size};
    oo.rawType = ScalarType::kFloat32;
    const std::string out = g_dir + "/hybon_bench_out.hybon";
    hybon::BuildSummary last;
    for (auto _ : state) {
        // The previous iteration's store is deleted untimed: replacing a 700 MB file costs
        // ~0.3 s of page-cache truncation in rename(), which is not build work.
        state.PauseTiming();
        std::filesystem::remove(out);
        state.ResumeTiming();
        auto src = io::openVolume(inputPath(), oo);
        if (!src.ok()) {
            state.SkipWithError(src.status().toString().c_str());
            return;
        }
        hybon::BuildOptions o;
        o.filter = filter;
        auto s = hybon::buildHybon(context(), **src, out, o);
        if (!s.ok()) {
            state.SkipWithError(s.status().toString().c_str());
            return;
        }
        last = *s;
    }
    std::filesystem::remove(out);
    state.SetItemsProcessed(int64_t(state.iterations()) * g_size * g_size * g_size);
    state.SetBytesProcessed(int64_t(state.iterations()) * g_size * g_size * g_size * 4);
    state.SetLabel(std::string(io::hybonFilterName(filter)) + ", " + std::to_string(g_size) +
                   "^3 float32, store " + std::to_string(last.storeBytes >> 20) + " MiB");
}
BENCHMARK(BM_HybonBuild)
    ->Arg(int(io::HybonFilter::kBox))
    ->Arg(int(io::HybonFilter::kTent))
    ->Arg(int(io::HybonFilter::kCubic))
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2.0);

/// Copy bandwidth: one memcpy of the input's size between two buffers (both touched first).
void BM_Memcpy(benchmark::State& state) {
    const size_t n = size_t(g_size) * g_size * g_size;
    std::vector<float> a(n, 1.0f), b(n, 0.0f);
    for (auto _ : state) {
        std::memcpy(b.data(), a.data(), n * sizeof(float));
        benchmark::DoNotOptimize(b.data());
        benchmark::ClobberMemory();
    }
    state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(n));
    state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(n * sizeof(float)));
}
BENCHMARK(BM_Memcpy)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
    std::vector<char*> rest;
    for (int i = 0; i < argc; ++i) {
        const std::string a = argv[i];
        if (a.rfind("--size=", 0) == 0)
            g_size = std::stoll(a.substr(7));
        else if (a.rfind("--dir=", 0) == 0)
            g_dir = a.substr(6);
        else if (a == "--report")
            g_report = true;
        else
            rest.push_back(argv[i]);
    }
    int n = int(rest.size());
    benchmark::Initialize(&n, rest.data());
    benchmark::RunSpecifiedBenchmarks();
    if (g_report) {
        auto t = context().profiler().timings();
        if (t.ok()) std::printf("%s", formatTimingReport(*t).c_str());
    }
    benchmark::Shutdown();
    return 0;
}
