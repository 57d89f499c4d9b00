// An MPI communicator from Python (issue 19): an mpi4py Comm becomes a dist::Comm, in modules
// built with -DVOLSTREAM_MPI=ON; elsewhere a comm argument is refused with one clear line.
#pragma once

#include <memory>

#include "common.h"

#if VOLSTREAM_MPI
#include "volstream/distributed/mpi.h"
#endif

namespace vs::python {

/// Whether this module can take a communicator.
bool mpiBuilt();

#if VOLSTREAM_MPI
/// `obj`'s communicator: an mpi4py.MPI.Comm (MPI initialised by mpi4py); raises otherwise.
dist::Comm commFrom(const py::handle& obj, const std::string& what);

/// Collective on `comm`: `local` agreed (every rank raises the first failed rank's error), then
/// `digest` (what every rank opened) compared with rank 0's.
void checkEverywhere(const dist::Comm& comm, const Status& local, uint64_t digest,
                     const std::string& what);
#endif

/// Refuses a communicator in a module without MPI (call with a non-None `comm`).
void refuseCommWithoutMpi(const std::string& what);

}  // namespace vs::python
