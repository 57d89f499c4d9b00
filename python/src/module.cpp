// The _volstream extension: exceptions, numpy helpers, the build/cancel bridge, and registration
// of the volume, HYBON, DTHT and renderer parts.
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "common.h"

namespace vs::python {
namespace {

PyObject* g_error = nullptr;
PyObject* g_cancelled = nullptr;
PyObject* g_interrupted = nullptr;

PyObject* newException(py::module_& m, const char* name, PyObject* bases, const char* doc) {
    const std::string full = std::string("volstream.") + name;
    PyObject* type = PyErr_NewExceptionWithDoc(full.c_str(), doc, bases, nullptr);
    if (!type) throw py::error_already_set();
    m.add_object(name, py::reinterpret_borrow<py::object>(type));
    return type;
}

}  // namespace

void registerErrors(py::module_& m) {
    g_error = newException(m, "Error", PyExc_RuntimeError,
                           "Any failure the engine reports: bad input, missing or damaged files, "
                           "OpenCL errors. The message is the engine's one line, naming the file "
                           "or argument at fault.");
    g_cancelled = newException(m, "Cancelled", g_error,
                               "A build stopped by its progress callback (which returned False) "
                               "or by Ctrl-C; nothing is left under the output path.");
    py::tuple bases = py::make_tuple(py::reinterpret_borrow<py::object>(g_cancelled),
                                     py::reinterpret_borrow<py::object>(PyExc_KeyboardInterrupt));
    g_interrupted = newException(m, "Interrupted", bases.ptr(),
                                 "A build stopped by Ctrl-C: both a volstream.Cancelled and a "
                                 "KeyboardInterrupt.");
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const StatusError& e) {
            PyObject* type = e.interrupted                               ? g_interrupted
                             : e.status.code() == StatusCode::kCancelled ? g_cancelled
                                                                         : g_error;
            PyErr_SetString(type, e.status.message().c_str());
        }
    });
}

std::optional<ScalarType> scalarTypeOf(const py::dtype& dt) {
    const char kind = dt.kind();
    const auto size = dt.itemsize();
    if (kind == 'u') {
        if (size == 1) return ScalarType::kUInt8;
        if (size == 2) return ScalarType::kUInt16;
        if (size == 4) return ScalarType::kUInt32;
        if (size == 8) return ScalarType::kUInt64;
    } else if (kind == 'i') {
        if (size == 1) return ScalarType::kInt8;
        if (size == 2) return ScalarType::kInt16;
        if (size == 4) return ScalarType::kInt32;
        if (size == 8) return ScalarType::kInt64;
    } else if (kind == 'f') {
        if (size == 4) return ScalarType::kFloat32;
        if (size == 8) return ScalarType::kFloat64;
    }
    return std::nullopt;
}

py::dtype dtypeOf(ScalarType t) {
    switch (t) {
        case ScalarType::kUInt8:
            return py::dtype::of<uint8_t>();
        case ScalarType::kInt8:
            return py::dtype::of<int8_t>();
        case ScalarType::kUInt16:
            return py::dtype::of<uint16_t>();
        case ScalarType::kInt16:
            return py::dtype::of<int16_t>();
        case ScalarType::kUInt32:
            return py::dtype::of<uint32_t>();
        case ScalarType::kInt32:
            return py::dtype::of<int32_t>();
        case ScalarType::kUInt64:
            return py::dtype::of<uint64_t>();
        case ScalarType::kInt64:
            return py::dtype::of<int64_t>();
        case ScalarType::kFloat32:
            return py::dtype::of<float>();
        case ScalarType::kFloat64:
            return py::dtype::of<double>();
    }
    return py::dtype::of<float>();
}

Dims3 ArrayView::dims3() const {
    const size_t n = shape.size();
    return {shape[n - 1], shape[n - 2], shape[n - 3]};
}

ArrayView viewArray(const py::handle& obj, int ndim, const std::string& what) {
    ArrayView v;
    if (py::isinstance<py::array>(obj)) {
        v.array = py::reinterpret_borrow<py::array>(obj);
    } else {
        // Sequences become arrays the way numpy.asarray makes them; anything else is refused.
        try {
            v.array = py::module_::import("numpy").attr("asarray")(obj);
        } catch (py::error_already_set& e) {
            raise(invalidArgument(what + ": not an array (" + std::string(e.what()) + ")"));
        }
    }
    const py::array& a = v.array;
    if (a.ndim() != ndim)
        raise(invalidArgument(what + ": expected a " + std::to_string(ndim) + "D array, got " +
                              std::to_string(a.ndim()) + "D"));
    const py::dtype dt = a.dtype();
    const std::string dtName = py::str(dt.attr("name"));
    const auto type = scalarTypeOf(dt);
    if (!type)
        raise(invalidArgument(what + ": dtype " + dtName +
                              " is not an engine sample type (uint8..uint64, int8..int64, "
                              "float32, float64)"));
    if (!dt.attr("isnative").cast<bool>())
        raise(invalidArgument(what + ": dtype " + std::string(py::str(py::handle(dt))) +
                              " is not in native byte order (use arr.astype(arr.dtype.newbyteorder"
                              "('=')))"));
    if (!(a.flags() & py::array::c_style))
        raise(invalidArgument(what +
                              ": array is not C-contiguous (use numpy.ascontiguousarray(arr))"));
    v.type = *type;
    for (py::ssize_t i = 0; i < a.ndim(); ++i) {
        if (a.shape(i) <= 0)
            raise(invalidArgument(what + ": axis " + std::to_string(i) + " is empty"));
        v.shape.push_back(static_cast<int64_t>(a.shape(i)));
    }
    v.data = a.data();
    return v;
}

py::array newVolumeArray(const Dims3& dims, ScalarType type) {
    return py::array(dtypeOf(type), std::vector<py::ssize_t>{dims.z, dims.y, dims.x});
}

py::array adoptFloats(std::vector<float>&& values, const Dims3& dims) {
    auto* owned = new std::vector<float>(std::move(values));
    py::capsule owner(owned, [](void* p) { delete static_cast<std::vector<float>*>(p); });
    return py::array_t<float>(std::vector<py::ssize_t>{dims.z, dims.y, dims.x}, owned->data(),
                              owner);
}

std::optional<std::array<double, 3>> triple(const py::handle& obj, const std::string& what) {
    if (obj.is_none()) return std::nullopt;
    std::array<double, 3> v{};
    try {
        if (!py::isinstance<py::sequence>(obj) || py::isinstance<py::str>(obj))
            throw py::value_error();
        py::sequence s = py::reinterpret_borrow<py::sequence>(obj);
        if (py::len(s) != 3) throw py::value_error();
        for (size_t i = 0; i < 3; ++i) v[i] = s[i].cast<double>();
    } catch (const std::exception&) {
        raise(invalidArgument(what + ": expected three numbers (x, y, z)"));
    }
    return v;
}

py::tuple dimsTuple(const Dims3& d) { return py::make_tuple(d.x, d.y, d.z); }
py::tuple tripleTuple(const std::array<double, 3>& v) { return py::make_tuple(v[0], v[1], v[2]); }

std::optional<std::string> pathOf(const py::handle& obj) {
    if (py::isinstance<py::str>(obj)) return obj.cast<std::string>();
    if (py::hasattr(obj, "__fspath__")) {
        py::object p = py::module_::import("os").attr("fspath")(obj);
        if (py::isinstance<py::str>(p)) return p.cast<std::string>();
    }
    return std::nullopt;
}

BuildControl::BuildControl(py::object progress) : m_progress(std::move(progress)) {
    if (!m_progress.is_none() && !PyCallable_Check(m_progress.ptr()))
        raise(invalidArgument("progress must be a callable progress(fraction) or None"));
}

BuildControl::~BuildControl() {
    if (m_error) {
        py::gil_scoped_acquire gil;
        m_error.reset();
    }
}

bool BuildControl::report(double fraction) {
    if (m_cancelled) return false;
    py::gil_scoped_acquire gil;
    // Ctrl-C: Python's handler only sets a flag; the build must look at it to stop.
    if (PyErr_CheckSignals() != 0) {
        PyErr_Clear();
        m_cancelled = m_interrupted = true;
        return false;
    }
    if (m_progress.is_none()) return true;
    try {
        py::object r = m_progress(fraction);
        if (r.is(py::bool_(false))) m_cancelled = true;
    } catch (py::error_already_set& e) {
        m_error = std::make_unique<py::error_already_set>(std::move(e));
        m_cancelled = true;
    }
    return !m_cancelled;
}

Status BuildControl::cancelStatus() const {
    return vs::cancelled(m_interrupted ? "build interrupted (Ctrl-C)"
                                       : "build cancelled by the progress callback");
}

void BuildControl::raiseIfStopped(const std::string& outPath) {
    if (!m_cancelled) return;
    // A cancel seen after the last slab lets the build finish: its file goes too.
    std::error_code ec;
    std::filesystem::remove_all(outPath, ec);
    if (m_error) {
        std::unique_ptr<py::error_already_set> e = std::move(m_error);
        throw py::error_already_set(std::move(*e));
    }
    StatusError err{cancelStatus()};
    err.interrupted = m_interrupted;
    throw err;
}

}  // namespace vs::python

PYBIND11_MODULE(_volstream, m) {
    // As the CLI does before its first OpenCL call: PoCL's workers pinned to cores unless the
    // user chose otherwise (docs/BENCHMARKS.md has why); __init__.py sets it before loading too.
    setenv("POCL_AFFINITY", "1", /*overwrite=*/0);
    m.doc() =
        "volstream's engine (C++/OpenCL) from Python: volumes, HYBON and DTHT stores, the "
        "renderer. Use the `volstream` package rather than this module.";
    vs::python::registerErrors(m);
    vs::python::registerVolume(m);
    vs::python::registerHybon(m);
    vs::python::registerDtht(m);
    vs::python::registerRenderer(m);
}
