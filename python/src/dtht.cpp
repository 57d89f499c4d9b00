// volstream.dtht: building a DTHT store from a series on disk or numpy arrays, extracting a step
// and replaying a navigation through time.
#include <cmath>
#include <limits>

#include "comm.h"
#include "common.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"

namespace vs::python {
namespace {

/// Steps held by the caller as numpy arrays (one 4D array or a list of 3D ones), converted to
/// float32 one step at a time.
class ArraySteps final : public dtht::StepSource {
  public:
    explicit ArraySteps(std::vector<ArrayView> steps, Dims3 dims, int64_t count)
        : m_steps(std::move(steps)), m_dims(dims), m_count(count) {}
    Dims3 dims() const override { return m_dims; }
    int64_t steps() const override { return m_count; }
    Status read(int64_t t, float* out) override {
        // One 4D array: step t is the t-th block of it; a list: its t-th array.
        const ArrayView& v = m_steps.size() == 1 && m_count > 1 ? m_steps[0] : m_steps[size_t(t)];
        const size_t n = size_t(m_dims.count());
        const size_t offset = m_steps.size() == 1 ? size_t(t) * n * scalarSize(v.type) : 0;
        io::convertSamples(v.type, static_cast<const uint8_t*>(v.data) + offset, int64_t(n), 1.0,
                           0.0, out);
        return Status::Ok();
    }

  private:
    std::vector<ArrayView> m_steps;
    Dims3 m_dims;
    int64_t m_count;
};

/// Wraps any step source: stops at the next step once the build is cancelled, and overrides
/// spacing and origin when the caller gave them.
class ControlledSteps final : public dtht::StepSource {
  public:
    ControlledSteps(dtht::StepSource& inner, BuildControl& control,
                    std::optional<std::array<double, 3>> spacing,
                    std::optional<std::array<double, 3>> origin)
        : m_inner(inner), m_control(control), m_spacing(spacing), m_origin(origin) {}
    Dims3 dims() const override { return m_inner.dims(); }
    int64_t steps() const override { return m_inner.steps(); }
    Status read(int64_t t, float* out) override {
        if (m_control.cancelled()) return m_control.cancelStatus();
        return m_inner.read(t, out);
    }
    std::string stepName(int64_t t) const override { return m_inner.stepName(t); }
    std::array<double, 3> spacing() const override {
        return m_spacing ? *m_spacing : m_inner.spacing();
    }
    std::array<double, 3> origin() const override {
        return m_origin ? *m_origin : m_inner.origin();
    }

  private:
    dtht::StepSource& m_inner;
    BuildControl& m_control;
    std::optional<std::array<double, 3>> m_spacing, m_origin;
};

std::unique_ptr<dtht::StepSource> arraySteps(const py::object& series) {
    std::vector<ArrayView> views;
    if (py::isinstance<py::list>(series) || py::isinstance<py::tuple>(series)) {
        py::sequence seq = py::reinterpret_borrow<py::sequence>(series);
        if (py::len(seq) == 0) raise(invalidArgument("dtht.build: the series is empty"));
        for (size_t i = 0; i < py::len(seq); ++i) {
            views.push_back(viewArray(seq[i], 3, "dtht.build: series[" + std::to_string(i) + "]"));
            if (views.back().dims3() != views.front().dims3())
                raise(invalidArgument("dtht.build: series[" + std::to_string(i) + "] has shape " +
                                      toString(views.back().dims3()) + ", step 0 " +
                                      toString(views.front().dims3())));
        }
        const Dims3 d = views.front().dims3();
        const auto count = int64_t(views.size());
        return std::make_unique<ArraySteps>(std::move(views), d, count);
    }
    ArrayView v = viewArray(series, 4,
                            "dtht.build: series (a path, a list of 3D arrays or a 4D "
                            "array with time first)");
    const Dims3 d = v.dims3();
    const int64_t count = v.shape[0];
    views.push_back(std::move(v));
    return std::make_unique<ArraySteps>(std::move(views), d, count);
}

py::dict summaryDict(const dtht::BuildSummary& s, const std::string& out) {
    py::dict d;
    d["path"] = out;
    d["steps"] = s.steps;
    d["voxels_per_step"] = s.voxelsPerStep;
    d["value_range"] = py::make_tuple(s.rangeMin, s.rangeMax);
    d["non_finite"] = s.nonFinite;
    d["active_bytes"] = s.activeBytes;
    d["forward_bytes"] = s.forwardBytes;
    d["reverse_bytes"] = s.reverseBytes;
    d["differential_bytes"] = s.differentialBytes();
    d["active_voxels"] = s.activeVoxels;
    d["arrow_voxels"] = s.arrowVoxels;
    d["leaves_list"] = s.leavesList;
    d["leaves_bitmask"] = s.leavesBitmask;
    d["leaves_dense"] = s.leavesDense;
    d["file_bytes"] = s.fileBytes;
    d["raw_bytes"] = s.rawBytes;
    d["peak_buffer_bytes"] = s.peakBufferBytes;
    d["scan_seconds"] = s.scanSeconds;
    d["build_seconds"] = s.buildSeconds;
    return d;
}

int64_t keyframesOf(const py::object& k) {
    if (py::isinstance<py::str>(k)) {
        const std::string s = k.cast<std::string>();
        if (s == "first") return 0;
        if (s == "all") return 1;
    } else if (py::isinstance<py::int_>(k) && !py::isinstance<py::bool_>(k)) {
        const auto v = k.cast<int64_t>();
        if (v >= 1) return v;
    }
    raise(invalidArgument("dtht.build: keyframes must be 'first', 'all' or a step interval >= 1"));
}

py::dict build(const py::object& series, const py::object& outArg, double lam, int bins, int brick,
               const py::object& keyframes, const py::object& codec,
               const py::object& listThreshold, bool strict, const py::object& progress,
               const py::object& spacing, const py::object& origin) {
    const auto out = pathOf(outArg);
    if (!out) raise(invalidArgument("dtht.build: out must be a str or os.PathLike"));
    dtht::BuildOptions o;
    o.lambda = lam;
    o.bins = bins;
    o.brick = brick;
    o.strict = strict;
    o.keyframeInterval = keyframesOf(keyframes);
    if (!codec.is_none()) o.codec = unwrap(io::parseCodec(py::str(codec).cast<std::string>()));
    if (!listThreshold.is_none()) o.listThreshold = listThreshold.cast<double>();
    const auto sp = triple(spacing, "dtht.build: spacing");
    const auto org = triple(origin, "dtht.build: origin");

    std::unique_ptr<dtht::StepSource> inner;
    if (const auto path = pathOf(series)) {
        Result<io::Series> s = [&] {
            py::gil_scoped_release nogil;
            return io::Series::open(*path);
        }();
        inner = dtht::seriesSource(unwrap(std::move(s)));
    } else {
        inner = arraySteps(series);
    }
    BuildControl control(progress);
    ControlledSteps steps(*inner, control, sp, org);
    // Two passes over the series (range scan, then the build): each is half the progress.
    o.progress = [&](const char* phase, int64_t step, int64_t total) {
        const double f = total > 0 ? double(step) / double(total) : 1.0;
        control.report(std::string(phase) == "range" ? 0.5 * f : 0.5 + 0.5 * f);
    };
    Result<dtht::BuildSummary> summary = [&] {
        py::gil_scoped_release nogil;
        return dtht::buildDtht(steps, *out, o);
    }();
    control.raiseIfStopped(*out);
    return summaryDict(unwrap(std::move(summary)), *out);
}

std::pair<double, double> rangeOf(const py::object& range, const std::string& what) {
    if (range.is_none())
        return {-std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
    double lo = 0, hi = 0;
    try {
        if (!py::isinstance<py::sequence>(range) || py::isinstance<py::str>(range))
            throw py::value_error();
        py::sequence s = py::reinterpret_borrow<py::sequence>(range);
        if (py::len(s) != 2) throw py::value_error();
        lo = s[0].cast<double>();
        hi = s[1].cast<double>();
    } catch (const std::exception&) {
        raise(invalidArgument(what + ": range must be (lo, hi)"));
    }
    if (std::isnan(lo) || std::isnan(hi) || lo > hi)
        raise(invalidArgument(what + ": range must be (lo, hi) with lo <= hi"));
    return {lo, hi};
}

py::dict statsDict(int64_t t, const dtht::QueryStats& q) {
    // The columns of `volstream dtht play --csv`.
    py::dict d;
    d["step"] = t;
    d["bytes_read"] = q.bytesRead + q.bytesCached;
    d["voxels_added"] = q.added;
    d["voxels_removed"] = q.removed;
    d["ms"] = q.ms;
    return d;
}

/// An open store.
class DthtStore {
  public:
    DthtStore(std::shared_ptr<io::DthtReader> r, std::string path)
        : m_reader(std::move(r)), m_path(std::move(path)) {}
    const io::DthtHeader& header() const { return m_reader->header(); }
    const std::string& path() const { return m_path; }

    void checkStep(int64_t t) const {
        if (t < 0 || t >= header().steps)
            raise(outOfRange(m_path + ": step " + std::to_string(t) + " outside 0.." +
                             std::to_string(header().steps - 1)));
    }

    py::array extract(int64_t t, const py::object& range) const {
        checkStep(t);
        const auto [lo, hi] = rangeOf(range, m_path + ": extract");
        std::vector<float> out;
        Status s;
        {
            py::gil_scoped_release nogil;
            dtht::ActiveSet set(m_reader);
            Result<dtht::QueryStats> q = set.reset(t, lo, hi);
            if (q.ok()) {
                out.resize(size_t(header().dims.count()));
                set.materialize(out.data());
            } else {
                s = q.status();
            }
        }
        check(s);
        return adoptFloats(std::move(out), header().dims);
    }

    std::shared_ptr<io::DthtReader> reader() const { return m_reader; }

  private:
    std::shared_ptr<io::DthtReader> m_reader;
    std::string m_path;
};

/// The generator play() returns: one query per next().
class Player {
  public:
    Player(const DthtStore& store, std::vector<int64_t> steps, std::pair<double, double> range,
           bool direct)
        : m_set(store.reader()), m_steps(std::move(steps)), m_range(range), m_direct(direct) {}

    py::dict next() {
        if (m_i >= m_steps.size()) throw py::stop_iteration();
        const int64_t t = m_steps[m_i];
        Result<dtht::QueryStats> q = [&] {
            py::gil_scoped_release nogil;
            return m_i == 0   ? m_set.reset(t, m_range.first, m_range.second)
                   : m_direct ? m_set.reload(t)
                              : m_set.setTime(t);
        }();
        ++m_i;
        return statsDict(t, unwrap(std::move(q)));
    }

  private:
    dtht::ActiveSet m_set;
    std::vector<int64_t> m_steps;
    std::pair<double, double> m_range;
    bool m_direct;
    size_t m_i = 0;
};

std::unique_ptr<Player> play(const DthtStore& s, int64_t t0, int64_t t1, const py::object& range,
                             const std::string& mode) {
    if (mode != "differential" && mode != "direct")
        raise(invalidArgument(s.path() + ": play mode '" + mode +
                              "': expected 'differential' or 'direct'"));
    s.checkStep(t0);
    s.checkStep(t1);
    std::vector<int64_t> steps;
    for (int64_t t = t0;; t += t0 <= t1 ? 1 : -1) {
        steps.push_back(t);
        if (t == t1) break;
    }
    return std::make_unique<Player>(s, std::move(steps), rangeOf(range, s.path() + ": play"),
                                    mode == "direct");
}

std::unique_ptr<DthtStore> openStore(const py::object& pathArg, const py::object& comm) {
    const auto path = pathOf(pathArg);
    if (!path) raise(invalidArgument("dtht.open: path must be a str or os.PathLike"));
    Result<std::shared_ptr<io::DthtReader>> r = [&] {
        py::gil_scoped_release nogil;
        return io::DthtReader::open(*path);
    }();
    if (!comm.is_none()) {
#if VOLSTREAM_MPI
        // Every rank opens it: the first failure raises on every rank, and every rank must have
        // opened the same store (its geometry, steps, bins, bound and range).
        uint64_t digest = 0;
        if (r.ok()) {
            const io::DthtHeader& h = (*r)->header();
            const std::string what = toString(h.dims) + "|" + std::to_string(h.steps) + "|" +
                                     std::to_string(h.bins) + "|" + std::to_string(h.brick) + "|" +
                                     std::to_string(h.lambda) + "|" + std::to_string(h.rangeMin) +
                                     "|" + std::to_string(h.rangeMax) + "|" +
                                     std::to_string(h.parts.size());
            digest = dist::hashBytes(what);
        }
        checkEverywhere(commFrom(comm, "dtht.open"), r.status(), digest, "dtht.open");
#else
        refuseCommWithoutMpi("dtht.open");
#endif
    }
    return std::make_unique<DthtStore>(unwrap(std::move(r)), *path);
}

}  // namespace

void registerDtht(py::module_& m) {
    py::module_ d = m.def_submodule("dtht", "DTHT differential time-histogram stores.");
    py::class_<Player>(d, "Player",
                       "Iterator over a navigation (DthtStore.play): one dict per step with the "
                       "keys of `volstream dtht play --csv`: step, bytes_read, voxels_added, "
                       "voxels_removed, ms.")
        .def("__iter__", [](py::object self) { return self; })
        .def("__next__", &Player::next);
    py::class_<DthtStore>(d, "Store", "An open .dtht store (volstream.dtht.open).")
        .def_property_readonly("path", &DthtStore::path, "The store's path.")
        .def_property_readonly(
            "dims", [](const DthtStore& s) { return dimsTuple(s.header().dims); },
            "(x, y, z) of every step.")
        .def_property_readonly(
            "steps", [](const DthtStore& s) { return s.header().steps; }, "Time steps.")
        .def_property_readonly(
            "bins", [](const DthtStore& s) { return s.header().bins; }, "Value bins.")
        .def_property_readonly(
            "brick", [](const DthtStore& s) { return s.header().brick; }, "Leaf brick edge.")
        .def_property_readonly(
            "lam", [](const DthtStore& s) { return s.header().lambda; },
            "Error bound as a fraction of the value range.")
        .def_property_readonly(
            "value_range",
            [](const DthtStore& s) {
                return py::make_tuple(s.header().rangeMin, s.header().rangeMax);
            },
            "(min, max) over the whole series.")
        .def_property_readonly(
            "codec",
            [](const DthtStore& s) { return std::string(io::codecName(s.header().codec)); },
            "Leaf codec.")
        .def_property_readonly(
            "spacing", [](const DthtStore& s) { return tripleTuple(s.header().spacing); },
            "(x, y, z) spacing.")
        .def_property_readonly(
            "origin", [](const DthtStore& s) { return tripleTuple(s.header().origin); },
            "(x, y, z) origin.")
        .def("extract", &DthtStore::extract, py::arg("t"), py::arg("range") = py::none(),
             "extract(t, range=None) -> float32 array (z, y, x): the represented field c_t of "
             "step t, NaN outside the bins overlapping range=(lo, hi) (None: everything): what "
             "`volstream dtht extract` writes.")
        .def("play", &play, py::arg("t0"), py::arg("t1"), py::arg("range") = py::none(),
             py::arg("mode") = "differential",
             "play(t0, t1, range=None, mode='differential') -> iterator of dicts\n\n"
             "Replays the steps t0..t1 (either direction) as `volstream dtht play` does: the "
             "first step loads in one go, later ones by the stored arrows (mode 'differential') "
             "or reloaded from the store ('direct'). Each dict has step, bytes_read, "
             "voxels_added, voxels_removed, ms. Bad steps or mode raise at the call.",
             py::keep_alive<0, 1>());

    d.def("open", &openStore, py::arg("path"), py::arg("comm") = py::none(),
          "open(path, comm=None) -> Store: opens a .dtht store. With comm (an mpi4py "
          "communicator; modules built with MPI), collective: every rank opens it, the first "
          "failure raises on every rank naming its rank, and ranks that opened different stores "
          "raise.");
    d.def("build", &build, py::arg("series"), py::arg("out"), py::arg("lam") = 0.01,
          py::arg("bins") = 100, py::arg("brick") = 32, py::arg("keyframes") = "first",
          py::arg("codec") = py::none(), py::arg("list_threshold") = py::none(),
          py::arg("strict") = false, py::arg("progress") = py::none(),
          py::arg("spacing") = py::none(), py::arg("origin") = py::none(),
          "build(series, out, lam=0.01, bins=100, brick=32, keyframes='first', codec=None, "
          "list_threshold=None, strict=False, progress=None, spacing=None, origin=None) -> dict\n\n"
          "Builds the .dtht store `out` from `series`: a path (4D file, folder, glob, list "
          "file), a list of 3D arrays (z, y, x) of one shape, or a 4D array (t, z, y, x). lam is "
          "the error bound as a fraction of the range; keyframes 'first', 'all' or every K "
          "steps. progress(fraction) returning False cancels (volstream.Cancelled, nothing left "
          "under `out`). Returns the build summary. The GIL is released while building.");
}

}  // namespace vs::python
