// The folder of a store in parts, shared by the distributed builds (`mpirun -n N volstream
// dtht build` and `hybon build`): made ready before a build, cleared of other builds after.
#pragma once
#if VOLSTREAM_MPI
#include <chrono>
#include <cstdint>
#include <set>
#include <string>

#include "volstream/core/status.h"

namespace vs::cli {

/// Rank 0, before a build: the parts folder `OUT.d` exists, and temporaries left by a build
/// that was killed (the atomic writer's ".NAME.tmp-PID-N" files, for the parts and the index)
/// are gone.
Status preparePartsFolder(const std::string& out);
/// Rank 0, after the index is in place: every "part-*" file under `OUT.d` whose name is not in
/// `keep` (file names of the parts the new index names) goes: the parts of earlier builds.
void removeOtherParts(const std::string& out, const std::set<std::string>& keep);
/// Collective: one random id for this build (rank 0's), in every part's header and name and in
/// the index, so that a new build never overwrites the parts an older index names.
uint64_t newBuildId();
/// Seconds since `t0`, for the per-rank report.
double secondsSince(std::chrono::steady_clock::time_point t0);

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
