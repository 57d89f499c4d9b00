// Zarr reader throughput: streams the store named by $VOLSTREAM_ZARR_BENCH (bench/zarr_vs_python.sh
// writes a 512³ float32 blosc store with 64³ chunks) whole, in 64-slice slabs and as 64³ boxes.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "volstream/io/volume_source.h"

namespace {

std::string storePath() {
    const char* p = std::getenv("VOLSTREAM_ZARR_BENCH");
    return p ? p : "";
}

void BM_ZarrSlabs(benchmark::State& state) {
    const std::string path = storePath();
    if (path.empty()) return state.SkipWithError("set VOLSTREAM_ZARR_BENCH to a Zarr store");
    auto src = vs::io::openVolume(path);
    if (!src.ok()) return state.SkipWithError(src.status().message().c_str());
    const vs::Dims3 d = (*src)->info().dims;
    const int64_t nz = state.range(0);
    std::vector<float> slab(static_cast<size_t>(nz * d.sliceCount()));
    for (auto _ : state) {
        for (int64_t z = 0; z < d.z; z += nz) {
            const int64_t n = std::min(nz, d.z - z);
            if (!(*src)->readSlab(z, n, slab.data()).ok())
                return state.SkipWithError("read failed");
        }
        benchmark::DoNotOptimize(slab.data());
    }
    state.SetBytesProcessed(state.iterations() * d.count() * 4);
}
BENCHMARK(BM_ZarrSlabs)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ZarrBox(benchmark::State& state) {
    const std::string path = storePath();
    if (path.empty()) return state.SkipWithError("set VOLSTREAM_ZARR_BENCH to a Zarr store");
    auto src = vs::io::openVolume(path);
    if (!src.ok()) return state.SkipWithError(src.status().message().c_str());
    const vs::Dims3 d = (*src)->info().dims;
    const vs::Box3 box{
        {d.x / 3, d.y / 3, d.z / 3},
        {std::min(d.x, d.x / 3 + 64), std::min(d.y, d.y / 3 + 64), std::min(d.z, d.z / 3 + 64)}};
    std::vector<float> out(static_cast<size_t>(box.count()));
    for (auto _ : state)
        if (!(*src)->readBox(box, out.data()).ok()) return state.SkipWithError("read failed");
    state.SetBytesProcessed(state.iterations() * box.count() * 4);
}
BENCHMARK(BM_ZarrBox)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
