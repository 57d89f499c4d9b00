// Distributed runs (issue 19): MPI started only under mpirun, each rank's share of the cores for
// PoCL, agreement between ranks (every rank's status, hashes), and IceT's ordered blending of the
// ranks' premultiplied RGBA images. Built only with -DVOLSTREAM_MPI=ON.
#pragma once

#include <cstdint>
#include <functional>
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

/// An MPI communicator, opaque here so that this header needs no <mpi.h>: the world of a run
/// mpirun started (world()), or an embedding application's own (fromMpi: an MPI_Comm from C++,
/// or mpi4py's through the Python module). Copies name the same communicator, which must
/// outlive them; MPI must be initialised (by start(), or by the application) before any
/// collective.
class Comm {
  public:
    /// MPI_COMM_WORLD.
    static Comm world();
    /// The caller's communicator, given by address: `Comm::fromMpi(&myComm)` with an MPI_Comm
    /// (the value is copied). Fails when MPI is not initialised or the communicator is null.
    static Result<Comm> fromMpi(const void* mpiComm);
    int rank() const { return m_rank; }
    int size() const { return m_size; }
    /// The MPI_Comm, written to `*out` (an MPI_Comm*), for code that includes <mpi.h>.
    void toMpi(void* out) const;

  private:
    uint64_t m_handle = 0;  // the MPI_Comm's bits (a pointer in Open MPI, an int in MPICH)
    int m_rank = 0, m_size = 1;
};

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
/// On `comm` (every function here: MPI_COMM_WORLD when not given).
Status agree(const Status& local, const Comm& comm = Comm::world());

/// Collective: Ok when every rank's `value` (a hash of what it opened) equals rank 0's, else
/// on every rank "rank R has another WHAT than rank 0" for the first such R.
Status sameEverywhere(uint64_t value, const std::string& what, const Comm& comm = Comm::world());

/// Collective: rank `r`'s value for every r.
std::vector<uint64_t> allGather(uint64_t value, const Comm& comm = Comm::world());
std::vector<double> allGather(double value, const Comm& comm = Comm::world());

/// Collective: rank 0 gets every rank's `bytes` (index r: rank r's); the others get nothing.
std::vector<std::vector<uint8_t>> gatherToRoot(const std::vector<uint8_t>& bytes,
                                               const Comm& comm = Comm::world());

/// Collective: rank 0 calls `take(r, bytes)` with every rank's `bytes` in rank order, one at a
/// time (so it holds one rank's bytes at once, not every rank's); the others only send. A
/// failing `take` makes the later ones skip (their bytes are still received and dropped); its
/// status is returned on rank 0 (callers agree() after).
Status gatherToRootEach(const std::vector<uint8_t>& bytes,
                        const std::function<Status(int, const std::vector<uint8_t>&)>& take,
                        const Comm& comm = Comm::world());
/// Collective: every rank sends sendTo[r] to rank r (an empty vector sends nothing; sendTo has
/// one entry per rank or none); returns what each rank sent to this one (index: the sender).
/// Point to point underneath, in pieces MPI's int counts can take.
std::vector<std::vector<uint8_t>> exchange(const std::vector<std::vector<uint8_t>>& sendTo,
                                           const Comm& comm = Comm::world());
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
                      std::vector<float>& out, CompositeStats& stats,
                      const Comm& comm = Comm::world());

}  // namespace vs::dist
