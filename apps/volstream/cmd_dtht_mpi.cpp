// `mpirun -n N volstream dtht build SERIES -o OUT.dtht` (issue 19): the ranks split the series
// by time range, each range starting with a keyframe; the global value range comes from every
// rank's scan (allgather); each rank writes its part `OUT.dtht.d/part-K-ID` (with the arrows
// across its seam to the next range), rank 0 writes the index `OUT.dtht` last, once every part
// is complete. Any failure makes every rank fail with the failed rank named, and removes every
// part of this build: nothing is left under the final name.
#if VOLSTREAM_MPI
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>

#include "cli_common.h"
#include "commands.h"
#include "mpi_parts.h"
#include "volstream/distributed/mpi.h"
#include "volstream/io/dtht_format.h"

namespace vs::cli {

namespace fs = std::filesystem;

Result<dtht::BuildSummary> buildDthtMpi(dtht::StepSource& source, const std::string& out,
                                        const dtht::BuildOptions& opt, std::string& perRank) {
    const int rank = dist::rank(), ranks = dist::size();
    const int64_t steps = source.steps();
    if (steps < ranks)
        return invalidArgument(out + ": " + std::to_string(ranks) + " ranks need at least " +
                               std::to_string(ranks) + " steps (the series has " +
                               std::to_string(steps) + ")");
    const int64_t first = steps * rank / ranks, last = steps * (rank + 1) / ranks;
    VS_RETURN_IF_ERROR(dist::agree(rank == 0 ? preparePartsFolder(out) : Status::Ok()));

    const uint64_t id = newBuildId();

    // Pass 1 on every rank over its own steps; the range is the union.
    const auto t0 = std::chrono::steady_clock::now();
    Result<dtht::StepRange> scanned = dtht::scanSteps(source, first, last, opt.strict, {});
    VS_RETURN_IF_ERROR(dist::agree(scanned.status()));
    const double scanSeconds = secondsSince(t0);
    dtht::StepRange all;
    for (double v : dist::allGather(scanned->lo)) all.lo = std::min(all.lo, v);
    for (double v : dist::allGather(scanned->hi)) all.hi = std::max(all.hi, v);
    for (uint64_t v : dist::allGather(uint64_t(scanned->nonFinite))) all.nonFinite += int64_t(v);

    dtht::PartSpec spec;
    spec.index = uint32_t(rank);
    spec.firstStep = first;
    spec.steps = last - first;
    spec.rangeMin = all.lo;
    spec.rangeMax = all.hi;
    spec.nonFinite = all.nonFinite;
    spec.buildId = id;
    const std::string name = io::dthtPartName(out, spec.index, id);
    const fs::path partPath = fs::path(out).parent_path() / name;
    const auto t1 = std::chrono::steady_clock::now();
    Result<dtht::PartBuildResult> part = dtht::buildDthtPart(source, partPath.string(), opt, spec);
    const double buildSeconds = secondsSince(t1);
    auto dropPart = [&] {
        std::error_code e;
        fs::remove(partPath, e);
    };
    if (Status s = dist::agree(part.status()); !s.ok()) {
        dropPart();
        return s;
    }

    // Rank 0 gathers the parts' tables and sizes and writes the index, renamed last.
    const std::vector<std::vector<uint8_t>> tables =
        dist::gatherToRoot(io::encodeSetTable(part->table));
    const std::vector<uint64_t> sizes = dist::allGather(part->fileBytes);
    io::DthtHeader h = part->header;
    Status indexed = Status::Ok();
    if (rank == 0) {
        std::vector<std::vector<io::DthtSetEntry>> decoded;
        for (int r = 0; r < ranks; ++r) {
            const int64_t a = steps * r / ranks, b = steps * (r + 1) / ranks;
            h.parts.push_back(
                {a, b - a, sizes[size_t(r)], id, io::dthtPartName(out, uint32_t(r), id)});
            decoded.push_back(io::decodeSetTable(tables[size_t(r)]));
        }
        indexed = io::writeDthtIndex(out, h, decoded);
    }
    if (Status s = dist::agree(indexed); !s.ok()) {
        dropPart();
        return s;
    }
    if (rank == 0) {
        std::set<std::string> keep;
        for (const io::DthtPart& p : h.parts) keep.insert(fs::path(p.name).filename().string());
        removeOtherParts(out, keep);
    }

    // The whole store's summary on rank 0; every rank's line for the report.
    const dtht::BuildSummary& mine = part->summary;
    dtht::BuildSummary sum = mine;
    sum.steps = steps;
    sum.rawBytes = uint64_t(sum.voxelsPerStep) * 4 * uint64_t(steps);
    auto total = [](uint64_t v) {
        uint64_t t = 0;
        for (uint64_t x : dist::allGather(v)) t += x;
        return t;
    };
    sum.activeBytes = total(mine.activeBytes);
    sum.forwardBytes = total(mine.forwardBytes);
    sum.reverseBytes = total(mine.reverseBytes);
    sum.activeVoxels = total(mine.activeVoxels);
    sum.arrowVoxels = total(mine.arrowVoxels);
    sum.leavesList = total(mine.leavesList);
    sum.leavesBitmask = total(mine.leavesBitmask);
    sum.leavesDense = total(mine.leavesDense);
    sum.escapedValues = total(mine.escapedValues);
    sum.fileBytes = total(part->fileBytes) + (rank == 0 ? fs::file_size(out) : 0);
    sum.fileBytes = dist::allGather(sum.fileBytes)[0];
    sum.peakBufferBytes = 0;
    for (uint64_t v : dist::allGather(mine.peakBufferBytes))
        sum.peakBufferBytes = std::max(sum.peakBufferBytes, v);
    const std::vector<double> scans = dist::allGather(scanSeconds);
    const std::vector<double> builds = dist::allGather(buildSeconds);
    sum.scanSeconds = *std::max_element(scans.begin(), scans.end());
    sum.buildSeconds = *std::max_element(builds.begin(), builds.end());
    const double stepBytes = double(sum.voxelsPerStep) * 4;
    for (int r = 0; r < ranks; ++r) {
        const int64_t a = steps * r / ranks, b = steps * (r + 1) / ranks;
        const bool seam = b < steps;
        // Steps read: the range twice (scan, build) and the next range's first step once.
        const double read = stepBytes * double(2 * (b - a) + (seam ? 1 : 0));
        char line[256];
        std::snprintf(line, sizeof line,
                      "  rank %d: steps %lld-%lld%s, read %s of float32 samples, wrote %s, scan "
                      "%.2f s, build %.2f s\n",
                      r, static_cast<long long>(a), static_cast<long long>(b - 1),
                      seam ? " (+ arrows to the next range)" : "", humanBytes(read).c_str(),
                      humanBytes(double(sizes[size_t(r)])).c_str(), scans[size_t(r)],
                      builds[size_t(r)]);
        perRank += line;
    }
    return sum;
}

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
