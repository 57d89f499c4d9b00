// Shared pieces of the Python module: Status to exception, numpy arrays as engine samples, and
// the progress/cancel bridge between a C++ build and a Python callback.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace py = pybind11;

namespace vs::python {

/// A failed Status on its way to Python: translated to volstream.Error (volstream.Cancelled for
/// kCancelled) by the module's exception translator.
struct StatusError {
    Status status;
    bool interrupted = false;  ///< Ctrl-C: raised as volstream.Interrupted
};

[[noreturn]] inline void raise(Status s) { throw StatusError{std::move(s)}; }
inline void check(const Status& s) {
    if (!s.ok()) raise(s);
}
template <typename T>
T unwrap(Result<T>&& r) {
    if (!r.ok()) raise(r.status());
    return std::move(r).value();
}

/// Registers Error, Cancelled and Interrupted in `m` and the translator that raises them.
void registerErrors(py::module_& m);

/// The engine sample type of a numpy dtype, or nullopt for types the engine does not read.
std::optional<ScalarType> scalarTypeOf(const py::dtype& dt);
/// The numpy dtype of an engine sample type.
py::dtype dtypeOf(ScalarType t);

/// A C-contiguous numpy array of an engine sample type, seen as samples (x fastest).
struct ArrayView {
    py::array array;  ///< keeps the caller's memory alive
    ScalarType type = ScalarType::kFloat32;
    std::vector<int64_t> shape;
    const void* data = nullptr;

    /// The (x, y, z) extent of the last three axes.
    Dims3 dims3() const;
};

/// Checks `obj` is a numpy array (or converts a sequence) of `ndim` axes, an engine sample type,
/// native byte order and C order, naming `what` in the error. Nothing is copied.
ArrayView viewArray(const py::handle& obj, int ndim, const std::string& what);

/// A new (z, y, x) array of `type` whose memory `fill` writes with the GIL released.
py::array newVolumeArray(const Dims3& dims, ScalarType type);

/// Moves `values` into a numpy array of `shape` without copying (the vector lives in a capsule).
py::array adoptFloats(std::vector<float>&& values, const Dims3& dims);

/// An optional (x, y, z) tuple argument.
std::optional<std::array<double, 3>> triple(const py::handle& obj, const std::string& what);
py::tuple dimsTuple(const Dims3& d);
py::tuple tripleTuple(const std::array<double, 3>& v);

/// A path argument: str or os.PathLike.
std::optional<std::string> pathOf(const py::handle& obj);

/// The Python side of a build: the caller's progress(fraction) callback, Ctrl-C, and the error
/// a callback raised. report() runs on the building thread with the GIL released around it.
class BuildControl {
  public:
    /// Refuses a `progress` that is neither None nor callable.
    explicit BuildControl(py::object progress);
    ~BuildControl();

    /// Calls progress(fraction) under the GIL; false when the build must stop (the callback
    /// returned False or raised, or Ctrl-C arrived).
    bool report(double fraction);
    bool cancelled() const { return m_cancelled; }
    /// The Status a source returns once cancelled.
    Status cancelStatus() const;
    /// After the build, with the GIL held: raises what stopped it (the callback's own exception,
    /// Interrupted, Cancelled) after removing `outPath`; returns when nothing did.
    void raiseIfStopped(const std::string& outPath);

  private:
    py::object m_progress;
    bool m_cancelled = false;
    bool m_interrupted = false;
    std::unique_ptr<py::error_already_set> m_error;
};

/// Registration of each part of the API (one file each).
void registerVolume(py::module_& m);
void registerHybon(py::module_& m);
void registerDtht(py::module_& m);
void registerRenderer(py::module_& m);

}  // namespace vs::python
