// mpi4py's C API (PyMPIComm_Get) behind vs::python::commFrom; see comm.h.
#include "comm.h"

#if VOLSTREAM_MPI
#include <mpi4py/mpi4py.h>
#endif

namespace vs::python {

bool mpiBuilt() { return VOLSTREAM_MPI != 0; }

void refuseCommWithoutMpi(const std::string& what) {
    raise(unsupported(what + ": comm needs a volstream built with -DVOLSTREAM_MPI=ON (and "
                             "mpi4py); this one has no MPI"));
}

#if VOLSTREAM_MPI
dist::Comm commFrom(const py::handle& obj, const std::string& what) {
    static const bool imported = import_mpi4py() == 0;
    if (!imported) {
        PyErr_Clear();
        raise(unsupported(what + ": comm needs mpi4py (Debian's python3-mpi4py), which did not "
                                 "import"));
    }
    const py::module_ mpi = py::module_::import("mpi4py.MPI");
    if (!py::isinstance(obj, mpi.attr("Comm")))
        raise(invalidArgument(what + ": comm must be an mpi4py.MPI.Comm (MPI.COMM_WORLD, ...)"));
    MPI_Comm* handle = PyMPIComm_Get(obj.ptr());
    if (!handle) throw py::error_already_set();
    return unwrap(dist::Comm::fromMpi(handle));
}

void checkEverywhere(const dist::Comm& comm, const Status& local, uint64_t digest,
                     const std::string& what) {
    Status s;
    {
        py::gil_scoped_release nogil;
        s = dist::agree(local, comm);
        if (s.ok()) {
            s = dist::sameEverywhere(digest, "store", comm);
            if (!s.ok()) s = Status(s.code(), what + ": " + s.message());
        }
    }
    check(s);
}
#endif

}  // namespace vs::python
