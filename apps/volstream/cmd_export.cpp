// `volstream export STORE.hybon -o OUT.zarr`: every level of a HYBON store's μ and σ as an
// OME-Zarr (NGFF 0.4) multiscale image, for viewers and tools that read Zarr.
#include <cmath>
#include <cstdio>
#include <memory>

#include "cli_common.h"
#include "commands.h"
#include "volstream/hybon/store.h"
#include "volstream/io/ome_zarr.h"

namespace vs::cli {
namespace {

struct ExportArgs {
    std::string store, out;
    int threads = 0;
};

Status runExport(const ExportArgs& a) {
    VS_ASSIGN_OR_RETURN(auto store, hybon::HybonStore::open(a.store));
    const io::HybonHeader& h = store->header();
    io::OmeZarrOptions o;
    o.spacing = h.spacing;
    o.origin = h.origin;
    o.chunk = h.brickSize;
    o.threads = a.threads;
    o.name = a.store;
    // An unscaled 8- or 16-bit level 0 goes out in its own type (Zarr v2 has no scale and
    // offset); background, if the store has any, as its value, the array's fill_value. Wider
    // types and float64 go out as the float32 the engine reads (the slabs are float32, which
    // does not hold them; `hybon extract --native` gives their own samples).
    if (io::hybonPacksLevel0As(h.level0Type) && h.level0Scale == 1.0 && h.level0Offset == 0.0) {
        o.level0Type = h.level0Type;
        if ((h.flags & io::kHybonHasBackground) && h.background == std::floor(h.background))
            o.level0Fill = static_cast<int64_t>(h.background);
    }
    uint64_t bricks = 0, bytes = 0;
    Progress progress("export");
    std::vector<Dims3> dims;
    int64_t layers = 0, done = 0;
    for (uint32_t l = 0; l < h.levels; ++l) {
        dims.push_back(store->levelDims(l));
        layers += (dims.back().z + h.brickSize - 1) / h.brickSize;
    }
    VS_RETURN_IF_ERROR(io::writeOmeZarr(
        a.out, dims,
        [&](uint32_t level, int64_t z0, int64_t nz) -> Result<io::OmeZarrSlab> {
            progress.update(done++, layers, "brick layers");
            VS_ASSIGN_OR_RETURN(
                hybon::ExtractedLevel l,
                hybon::extractSlab(store, level, z0, nz, a.threads > 0 ? a.threads : 2));
            bricks += l.bricksRead;
            bytes += l.bytesRead;
            return io::OmeZarrSlab{std::move(l.mu), std::move(l.sigma)};
        },
        o));
    progress.finish();
    std::printf(
        "wrote %s (OME-Zarr 0.4: %u levels of mu, and sigma/; %s level 0, chunks %u^3; "
        "%llu bricks, %s read)\n",
        a.out.c_str(), h.levels, toString(h.dims).c_str(), h.brickSize,
        static_cast<unsigned long long>(bricks), humanBytes(double(bytes)).c_str());
    return Status::Ok();
}

}  // namespace

void addExportCommand(CLI::App& app, Action& action) {
    auto a = std::make_shared<ExportArgs>();
    CLI::App* ex = app.add_subcommand(
        "export", "Write a HYBON store's levels (mu, and sigma/) as an OME-Zarr multiscale image");
    ex->add_option("store", a->store, "a .hybon store")->required();
    ex->add_option("-o,--out", a->out, "the OME-Zarr directory to write (OUT.zarr)")->required();
    ex->add_option("--threads", a->threads, "reader and encoder threads (0 = all cores)");
    ex->callback([a, &action] { action = [a] { return runExport(*a); }; });
}

}  // namespace vs::cli
