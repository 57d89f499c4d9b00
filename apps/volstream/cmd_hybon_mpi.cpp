// `mpirun -n N volstream hybon build INPUT -o OUT.hybon` (issue 19): the ranks split the volume
// into slabs of brick layers (hybon::planParts); each reads only its own level-0 slices, sends
// its neighbours the edge slices their halos need and gets its own halos from them, builds
// levels 0..top of its slab into its part `OUT.hybon.d/part-K-ID`, and sends rank 0 its bricks'
// summaries and its level-top slices, one rank after another; rank 0 builds the levels above,
// collapses the tree, hands each rank the records its part keeps (each squeezes out the rest and
// renames its part into place) and writes the index `OUT.hybon` last. Any failure makes every rank
// fail with the failed rank named, and removes every part of this build: nothing is left under the
// final name.
#if VOLSTREAM_MPI
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <set>

#include "cli_common.h"
#include "commands.h"
#include "mpi_parts.h"
#include "volstream/distributed/mpi.h"
#include "volstream/hybon/parts.h"

namespace vs::cli {
namespace {

namespace fs = std::filesystem;

/// Level-0 slices [z0, z1) as they travel: float32 samples, then the native ones (if any).
struct Slices {
    int64_t z0 = 0, z1 = 0;
    std::vector<uint8_t> bytes;
};

Status readSlices(const hybon::Level0Input& in, const Dims3& dims, int64_t z0, int64_t z1,
                  Slices& out) {
    out.z0 = z0;
    out.z1 = std::max(z0, z1);
    const size_t n = size_t(out.z1 - z0) * size_t(dims.sliceCount());
    out.bytes.resize(n * (sizeof(float) + in.nativeBytes));
    if (n == 0) return Status::Ok();
    auto* f = reinterpret_cast<float*>(out.bytes.data());
    return in.read(z0, out.z1 - z0, f,
                   in.nativeBytes ? out.bytes.data() + n * sizeof(float) : nullptr);
}

/// Copies slices [z0, z0 + nz) ⊂ [s.z0, s.z1) of `s` out.
void copySlices(const Slices& s, const Dims3& dims, size_t nativeBytes, int64_t z0, int64_t nz,
                float* f, uint8_t* native) {
    const size_t slice = size_t(dims.sliceCount());
    const size_t all = size_t(s.z1 - s.z0) * slice, at = size_t(z0 - s.z0) * slice;
    const size_t n = size_t(nz) * slice;
    std::memcpy(f, s.bytes.data() + at * sizeof(float), n * sizeof(float));
    if (nativeBytes)
        std::memcpy(native, s.bytes.data() + all * sizeof(float) + at * nativeBytes,
                    n * nativeBytes);
}

std::vector<uint8_t> recordBytes(const std::vector<io::HybonRecord>& r) {
    std::vector<uint8_t> b(r.size() * sizeof(io::HybonRecord));
    if (!b.empty()) std::memcpy(b.data(), r.data(), b.size());
    return b;
}

Result<std::vector<io::HybonRecord>> recordsOf(const std::vector<uint8_t>& b) {
    if (b.size() % sizeof(io::HybonRecord) != 0)
        return internalError("hybon build: a part's records arrived damaged");
    std::vector<io::HybonRecord> r(b.size() / sizeof(io::HybonRecord));
    if (!b.empty()) std::memcpy(r.data(), b.data(), b.size());
    return r;
}

}  // namespace

Result<hybon::BuildSummary> buildHybonMpi(ClContext& ctx, io::VolumeSource& source,
                                          const std::string& out, hybon::BuildOptions o,
                                          const std::optional<io::Tolerance>& tolerance,
                                          std::string& perRank) {
    const int rank = dist::rank(), ranks = dist::size();
    const Dims3 dims = source.info().dims;
    const hybon::Level0Input in = hybon::level0Input(source, o);
    // Every rank opened the input itself: the same volume, or nobody builds.
    const std::string what = toString(dims) + " " + scalarTypeName(source.info().type) + " " +
                             std::to_string(source.info().scale) + " " +
                             std::to_string(source.info().offset);
    VS_RETURN_IF_ERROR(dist::sameEverywhere(dist::hashBytes(what), "input volume"));
    // A share of the range: every rank's range over its own slices, then the union.
    if (tolerance && tolerance->percent) {
        // Any split will do for the range: an even one, before the layout is known.
        const int64_t from = dims.z * rank / ranks, to = dims.z * (rank + 1) / ranks;
        const Dims3 mine{dims.x, dims.y, to - from};
        std::vector<uint8_t> scratch;
        const SlabReader read = [&](int64_t z0, int64_t nz, float* f) {
            scratch.resize(size_t(nz * dims.sliceCount()) * std::max<size_t>(1, in.nativeBytes));
            return in.read(from + z0, nz, f, in.nativeBytes ? scratch.data() : nullptr);
        };
        Result<std::pair<double, double>> range = hybon::finiteRange(mine, read, o.background);
        VS_RETURN_IF_ERROR(dist::agree(range.status()));
        double lo = INFINITY, hi = -INFINITY;
        for (double v : dist::allGather(range->first)) lo = std::min(lo, v);
        for (double v : dist::allGather(range->second)) hi = std::max(hi, v);
        o.tolerance = hybon::toleranceOverRange(*tolerance, lo, hi);
        VS_RETURN_IF_ERROR(dist::agree(hybon::validateBuildOptions(dims, o)));
    }

    Result<hybon::PartLayout> planned = hybon::planParts(dims, o, ranks);
    VS_RETURN_IF_ERROR(dist::agree(planned.status()));
    const hybon::PartLayout layout = std::move(planned).value();
    const hybon::PartLayout::Share& me = layout.shares[size_t(rank)];

    VS_RETURN_IF_ERROR(dist::agree(rank == 0 ? preparePartsFolder(out) : Status::Ok()));
    const uint64_t id = newBuildId();
    const std::string name = io::hybonPartName(out, uint32_t(rank), id);
    const fs::path partPath = fs::path(out).parent_path() / name;
    auto dropPart = [&] {
        std::error_code e;
        fs::remove(partPath, e);
    };

    // Halos: the edge slices each neighbour's windows need, read here (the top edge first, so
    // that a streamed gzip input inflates forward from the bottom edge on, once more than its
    // prefix and slab) and sent there; the rank keeps its own copies for its build.
    const auto t0 = std::chrono::steady_clock::now();
    Slices down, up, below, above;  // sent to rank - 1 and rank + 1; received from them
    Status edges = Status::Ok();
    if (rank + 1 < ranks)
        edges = readSlices(in, dims, std::max(me.ownLo, layout.shares[size_t(rank) + 1].needLo),
                           me.ownHi, up);
    if (edges.ok() && rank > 0)
        edges = readSlices(in, dims, me.ownLo,
                           std::min(me.ownHi, layout.shares[size_t(rank) - 1].needHi), down);
    VS_RETURN_IF_ERROR(dist::agree(edges));
    std::vector<std::vector<uint8_t>> send(static_cast<size_t>(ranks));
    if (rank > 0) send[size_t(rank) - 1] = down.bytes;
    if (rank + 1 < ranks) send[size_t(rank) + 1] = up.bytes;
    std::vector<std::vector<uint8_t>> got = dist::exchange(send);
    below = {me.needLo, me.ownLo,
             rank > 0 ? std::move(got[size_t(rank) - 1]) : std::vector<uint8_t>()};
    above = {me.ownHi, me.needHi,
             rank + 1 < ranks ? std::move(got[size_t(rank) + 1]) : std::vector<uint8_t>()};
    const size_t sampleBytes = sizeof(float) + in.nativeBytes;
    const uint64_t haloBytes = below.bytes.size() + above.bytes.size();
    const size_t slice = size_t(dims.sliceCount());
    Status halos = Status::Ok();
    if (below.bytes.size() != size_t(below.z1 - below.z0) * slice * sampleBytes ||
        above.bytes.size() != size_t(above.z1 - above.z0) * slice * sampleBytes)
        halos = internalError("hybon build: a halo arrived with the wrong size");
    VS_RETURN_IF_ERROR(dist::agree(halos));

    // The slab: halos and the rank's own edges from memory, the rest from the input, in order.
    const uint64_t ownRead = uint64_t(me.ownHi - me.ownLo) * slice * scalarSize(source.info().type);
    const Slices* held[] = {&below, &down, &up, &above};
    const hybon::Level0Reader read = [&](int64_t z0, int64_t nz, float* f,
                                         uint8_t* native) -> Status {
        const int64_t z1 = z0 + nz;
        for (int64_t z = z0; z < z1;) {
            const Slices* s = nullptr;
            int64_t end = z1;  // the input's run ends at the next held slices
            for (const Slices* h : held) {
                if (h->z0 <= z && z < h->z1) s = h;
                if (h->z0 > z) end = std::min(end, h->z0);
            }
            if (s) end = std::min(z1, s->z1);
            const size_t at = size_t(z - z0) * slice;
            uint8_t* nat = native ? native + at * in.nativeBytes : nullptr;
            if (s)
                copySlices(*s, dims, in.nativeBytes, z, end - z, f + at, nat);
            else
                VS_RETURN_IF_ERROR(in.read(z, end - z, f + at, nat));
            z = end;
        }
        return Status::Ok();
    };
    Result<std::unique_ptr<hybon::PartBuild>> created =
        hybon::PartBuild::create(ctx, dims, o, layout, rank, partPath.string());
    VS_RETURN_IF_ERROR(dist::agree(created.status()));
    std::unique_ptr<hybon::PartBuild> part = std::move(created).value();
    VS_RETURN_IF_ERROR(dist::agree(part->buildSlab(read, in.nativeBytes)));
    const double slabSeconds = secondsSince(t0);

    // Rank 0: the levels above, the tree, and each part's records.
    const auto t1 = std::chrono::steady_clock::now();
    // One rank's share at a time: rank 0 holds one slab's level-top slices, not all of them.
    Status topped = dist::gatherToRootEach(
        part->share(), [&](int r, const std::vector<uint8_t>& b) { return part->addShare(r, b); });
    std::vector<std::vector<uint8_t>> toParts(static_cast<size_t>(ranks));
    if (rank == 0 && topped.ok()) {
        Result<std::vector<std::vector<io::HybonRecord>>> r = part->endTop();
        topped = r.status();
        if (r.ok())
            for (int k = 0; k < ranks; ++k) toParts[size_t(k)] = recordBytes((*r)[size_t(k)]);
    }
    VS_RETURN_IF_ERROR(dist::agree(topped));
    const double topSeconds = secondsSince(t1);
    const std::vector<std::vector<uint8_t>> mine = dist::exchange(toParts);
    Result<std::vector<io::HybonRecord>> records = recordsOf(mine[0]);
    Status finished = records.status();
    if (finished.ok()) finished = part->finishPart(*records, id);
    if (Status s = dist::agree(finished); !s.ok()) {
        dropPart();
        return s;
    }

    // Rank 0 writes the index, renamed last.
    const std::vector<std::vector<uint8_t>> back = dist::gatherToRoot(recordBytes(*records));
    const std::vector<uint64_t> sizes = dist::allGather(part->partBytes());
    Status indexed = Status::Ok();
    std::set<std::string> keep;
    if (rank == 0) {
        std::vector<std::vector<io::HybonRecord>> all;
        std::vector<io::HybonPart> files;
        for (int k = 0; k < ranks && indexed.ok(); ++k) {
            Result<std::vector<io::HybonRecord>> r = recordsOf(back[size_t(k)]);
            indexed = r.status();
            if (r.ok()) all.push_back(std::move(r).value());
            files.push_back({sizes[size_t(k)], io::hybonPartName(out, uint32_t(k), id)});
            keep.insert(fs::path(files.back().name).filename().string());
        }
        if (indexed.ok()) indexed = part->writeIndex(out, all, files, id);
    }
    if (Status s = dist::agree(indexed); !s.ok()) {
        dropPart();
        return s;
    }
    if (rank == 0) removeOtherParts(out, keep);

    // Every rank's line for the report.
    const std::vector<uint64_t> owns = dist::allGather(ownRead);
    const std::vector<uint64_t> inflated = dist::allGather(source.decodedBytes());
    const std::vector<uint64_t> halo = dist::allGather(haloBytes);
    const std::vector<double> slabs = dist::allGather(slabSeconds);
    for (int r = 0; r < ranks; ++r) {
        const hybon::PartLayout::Share& s = layout.shares[size_t(r)];
        const std::string gz = inflated[size_t(r)]
                                   ? " (inflated " + humanBytes(double(inflated[size_t(r)])) + ")"
                                   : std::string();
        char top[96] = "";
        if (r == 0)
            std::snprintf(top, sizeof top, ", then levels %u and above %.2f s", layout.top + 1,
                          topSeconds);
        char line[384];
        std::snprintf(line, sizeof line,
                      "  rank %d: slices %lld-%lld (levels 0-%u), read %s of its own samples%s, "
                      "got %s of halos (slices %lld-%lld), wrote %s, slab %.2f s%s\n",
                      r, static_cast<long long>(s.ownLo), static_cast<long long>(s.ownHi - 1),
                      layout.top, humanBytes(double(owns[size_t(r)])).c_str(), gz.c_str(),
                      humanBytes(double(halo[size_t(r)])).c_str(), static_cast<long long>(s.needLo),
                      static_cast<long long>(s.needHi - 1),
                      humanBytes(double(sizes[size_t(r)])).c_str(), slabs[size_t(r)], top);
        perRank += line;
    }
    hybon::BuildSummary sum = rank == 0 ? part->summary() : hybon::BuildSummary{};
    sum.seconds = secondsSince(t0);
    return sum;
}

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
