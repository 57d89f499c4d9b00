// Distributed runs (issue 19): MPI started only under mpirun, each rank's share of the cores for
// PoCL, agreement between ranks (every rank's status, hashes), and IceT's ordered blending of the
// ranks' premultiplied RGBA images. Built only with -DVOLSTREAM_MPI=ON.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "volstream/core/status.h"

namespace vs::dist {

/// True when the process was started by mpirun / mpiexec (Open MPI's or PMIx's environment
/// variables are set). Reads the environment only: MPI is not touched.
bool startedByMpirun();

/// Gives PoCL this rank's share of the cores before any OpenCL call: POCL_CPU_MAX_CU_COUNT
/// (and the older POCL_MAX_PTHREAD_COUNT) = cores / ranks on this node, at least 1, and
/// POCL_AFFINITY=0, since PoCL pins worker i to core i and every rank would pin to the same
/// cores. Values the user set win. Call before MPI or any thread exists.
void shareCoresForPocl();

/// MPI for the process's lifetime: MPI_Init in start(), MPI_Finalize at exit of main (stop()).
/// Only started when startedByMpirun().
Status start(int* argc, char*** argv);
void stop();
/// start() succeeded and stop() has not run.
bool active();
int rank();
int size();

/// Collective: every rank passes its own status; returns Ok on every rank when all are Ok, else
/// the same error on every rank, naming the first failed rank and its cause ("rank K: ...").
Status agree(const Status& local);

/// Collective: rank `r`'s value for every r.
std::vector<uint64_t> allGather(uint64_t value);
std::vector<double> allGather(double value);

/// Collective: rank 0 gets every rank's `bytes` (index r: rank r's); the others get nothing.
std::vector<std::vector<uint8_t>> gatherToRoot(const std::vector<uint8_t>& bytes);

/// FNV-1a 64 of `bytes`: a hash every rank computes alike (the scene's text, a store's header).
uint64_t hashBytes(const std::string& bytes, uint64_t seed = 0xcbf29ce484222325ull);

/// What compositing did on this rank.
struct CompositeStats {
    double ms = 0;         ///< icetCompositeImage on this rank
    std::string strategy;  ///< IceT's names: strategy / single-image strategy
};

/// Collective: blends every rank's `rgba` (width * height premultiplied RGBA floats, the same
/// size on every rank) with IceT in `frontToBack` order (ranks, the front one first) over a
/// transparent background. Rank 0 gets the blended image in `out` (resized); the others get
/// nothing. Errors are IceT's, returned on the rank that saw them (callers agree() after).
Status compositeBlend(const float* rgba, int width, int height, const std::vector<int>& frontToBack,
                      std::vector<float>& out, CompositeStats& stats);

}  // namespace vs::dist
