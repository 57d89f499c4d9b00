// volstream.hybon: building a HYBON store from a file or a numpy array, and reading its levels.
#include <cmath>
#include <cstring>
#include <mutex>

#include "comm.h"
#include "common.h"
#include "volstream/cl/context.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/store.h"
#include "volstream/io/volume_source.h"

namespace vs::python {
namespace {

/// One OpenCL context for every build of the process, created on first use; builds take turns
/// on it. Never destroyed: tearing PoCL down from a static destructor at interpreter exit races
/// with the driver's own exit handlers.
ClContext& buildContext(std::unique_lock<std::mutex>& lock) {
    static std::mutex mutex;
    static ClContext* ctx = nullptr;
    lock = std::unique_lock<std::mutex>(mutex);
    if (!ctx) ctx = unwrap(ClContext::create()).release();
    return *ctx;
}

py::dict summaryDict(const hybon::BuildSummary& s, const std::string& out) {
    py::dict d;
    d["path"] = out;
    d["levels"] = s.levels;
    d["bricks"] = s.bricks;
    d["payload_bricks"] = s.payloadBricks;
    d["uniform_leaves"] = s.uniformLeaves;
    d["background_leaves"] = s.backgroundLeaves;
    d["store_bytes"] = s.storeBytes;
    d["input_voxels"] = s.inputVoxels;
    d["non_finite_samples"] = s.nonFiniteSamples;
    d["background_samples"] = s.backgroundSamples;
    d["planned_memory"] = s.plannedMemory;
    d["compacted"] = s.compacted;
    d["value_range"] = py::make_tuple(s.valueMin, s.valueMax);
    d["seconds"] = s.seconds;
    d["voxels_per_second"] = s.voxelsPerSecond();
    return d;
}

py::dict build(const py::object& source, const py::object& outArg, const std::string& filter,
               int64_t brick, const py::object& codec, const py::object& progress,
               const py::object& spacing, const py::object& origin, double epsilon,
               const py::object& background, int64_t memoryBudget, int threads, bool normals,
               const py::object& toleranceArg) {
    const auto out = pathOf(outArg);
    if (!out) raise(invalidArgument("hybon.build: out must be a str or os.PathLike"));
    hybon::BuildOptions o;
    o.filter = unwrap(io::parseHybonFilter(filter));
    // None: the default lossless codec, as `volstream hybon build` without --codec.
    o.codec = codec.is_none() ? io::defaultLosslessCodec()
                              : unwrap(io::parseCodec(py::str(codec).cast<std::string>()));
    // The CLI's --tolerance grammar: data units (a number, or its text) or "N%" of the range.
    std::optional<io::Tolerance> tolerance;
    if (!toleranceArg.is_none()) {
        const std::string text = py::isinstance<py::str>(toleranceArg)
                                     ? toleranceArg.cast<std::string>()
                                     : py::str(py::float_(toleranceArg)).cast<std::string>();
        tolerance = unwrap(io::parseTolerance(text, "hybon.build: tolerance"));
        if (!io::codecIsLossy(o.codec))
            raise(invalidArgument("hybon.build: tolerance needs a lossy codec (codec='zfp'); " +
                                  std::string(io::codecName(o.codec)) + " is lossless"));
    } else if (io::codecIsLossy(o.codec)) {
        raise(invalidArgument("hybon.build: codec '" + std::string(io::codecName(o.codec)) +
                              "' needs tolerance=T (data units) or 'N%' (of the value range)"));
    }
    if (brick < 1 || brick > 1024)
        raise(invalidArgument("hybon.build: brick " + std::to_string(brick) +
                              " must be a power of two, 8 to 128"));
    o.brickSize = uint32_t(brick);
    o.epsilon = epsilon;
    if (!background.is_none()) o.background = background.cast<double>();
    if (memoryBudget <= 0) raise(invalidArgument("hybon.build: memory_budget must be positive"));
    o.memoryBudget = uint64_t(memoryBudget);
    o.threads = threads;
    o.normals = normals;

    // The samples: a file streamed slab by slab, or the caller's array converted per slab.
    std::unique_ptr<io::VolumeSource> file;
    ArrayView view;
    Dims3 dims;
    const std::optional<std::string> sourcePath = pathOf(source);
    if (const auto& path = sourcePath) {
        Result<std::unique_ptr<io::VolumeSource>> opened = [&] {
            py::gil_scoped_release nogil;
            return io::openVolume(*path);
        }();
        file = unwrap(std::move(opened));
        dims = file->info().dims;
        o.spacing = file->info().spacing;
        o.origin = file->info().origin;
    } else {
        view = viewArray(source, 3, "hybon.build: source");
        dims = view.dims3();
    }
    if (const auto s = triple(spacing, "hybon.build: spacing")) o.spacing = *s;
    if (const auto s = triple(origin, "hybon.build: origin")) o.origin = *s;
    for (double v : o.spacing)
        if (!(v > 0) || !std::isfinite(v))
            raise(invalidArgument("hybon.build: spacing must be positive and finite"));
    // Level 0 in the samples' own type, as the CLI stores it: the 8- and 16-bit integers always,
    // the wider types and float64 (kept as their native samples) with a lossless codec.
    const ScalarType inputType = file ? file->info().type : view.type;
    const bool native = io::hybonKeepsLevel0Native(inputType) && !io::codecIsLossy(o.codec);
    if (io::hybonPacksLevel0As(inputType) || native) {
        o.level0Type = inputType;
        o.level0Scale = file ? file->info().scale : 1.0;
        o.level0Offset = file ? file->info().offset : 0.0;
    }
    // Until the range is known, the parsed value stands in for an N% bound: both are > 0.
    if (tolerance) o.tolerance = tolerance->value;
    check(hybon::validateBuildOptions(dims, o));

    BuildControl control(progress);
    o.progress = [&](int64_t done, int64_t total) {
        control.report(total > 0 ? double(done) / double(total) : 1.0);
    };
    const size_t slice = static_cast<size_t>(dims.sliceCount());
    const size_t sampleBytes = scalarSize(view.type);
    SlabReader read = [&](int64_t z0, int64_t nz, float* dst) -> Status {
        // A cancelled build fails at its next read, so the builder removes its temporary file.
        if (control.cancelled()) return control.cancelStatus();
        if (file) return file->readSlab(z0, nz, dst);
        const auto* src = static_cast<const uint8_t*>(view.data) + size_t(z0) * slice * sampleBytes;
        io::convertSamples(view.type, src, int64_t(size_t(nz) * slice), 1.0, 0.0, dst);
        return Status::Ok();
    };
    Result<hybon::BuildSummary> summary = invalidArgument("not run");
    {
        py::gil_scoped_release nogil;
        std::unique_lock<std::mutex> lock;
        Result<ClContext*> ctx = [&]() -> Result<ClContext*> {
            try {
                return &buildContext(lock);
            } catch (const StatusError& e) {
                return e.status;
            }
        }();
        Result<double> bound = o.tolerance;
        if (tolerance) {
            bound = hybon::resolveBuildTolerance(*tolerance, dims, read, o.background);
            // The range pass read a file to its end; a streamed (gzip) one starts over.
            if (bound.ok() && file && tolerance->percent) {
                Result<std::unique_ptr<io::VolumeSource>> again = io::openVolume(*sourcePath);
                if (again.ok())
                    file = std::move(again).value();
                else
                    bound = again.status();
            }
            if (bound.ok()) o.tolerance = *bound;
        }
        if (!ctx.ok()) {
            summary = ctx.status();
        } else if (!bound.ok()) {
            summary = bound.status();
        } else {
            control.report(0.0);
            if (native) {
                hybon::NativeSlabs input;
                input.type = inputType;
                input.scale = o.level0Scale;
                input.offset = o.level0Offset;
                input.read = [&](int64_t z0, int64_t nz, void* dst) -> Status {
                    if (control.cancelled()) return control.cancelStatus();
                    if (file) return file->readSlabNative(z0, nz, dst);
                    const size_t bytes = size_t(nz) * slice * sampleBytes;
                    std::memcpy(
                        dst,
                        static_cast<const uint8_t*>(view.data) + size_t(z0) * slice * sampleBytes,
                        bytes);
                    return Status::Ok();
                };
                summary = hybon::buildHybon(**ctx, dims, input, *out, o);
            } else {
                summary = hybon::buildHybon(**ctx, dims, read, *out, o);
            }
        }
    }
    control.raiseIfStopped(*out);
    return summaryDict(unwrap(std::move(summary)), *out);
}

/// An open store; level() extracts one level the way `volstream hybon extract` does.
class Store {
  public:
    explicit Store(std::shared_ptr<hybon::HybonStore> s, std::string path)
        : m_store(std::move(s)), m_path(std::move(path)) {}
    const io::HybonHeader& header() const { return m_store->header(); }
    const std::string& path() const { return m_path; }

    uint32_t checkLevel(int64_t level) const {
        if (level < 0 || level >= int64_t(header().levels))
            raise(outOfRange(m_path + ": level " + std::to_string(level) + " outside 0.." +
                             std::to_string(header().levels - 1)));
        return uint32_t(level);
    }
    py::tuple levelDims(int64_t level) const {
        return dimsTuple(m_store->levelDims(checkLevel(level)));
    }
    py::tuple level(int64_t level, int threads) const {
        const uint32_t l = checkLevel(level);
        if (threads < 1) raise(invalidArgument("hybon level: threads must be at least 1"));
        Result<hybon::ExtractedLevel> r = [&] {
            py::gil_scoped_release nogil;
            return hybon::extractLevel(m_store, l, threads);
        }();
        hybon::ExtractedLevel e = unwrap(std::move(r));
        const Dims3 d = e.dims;
        py::array mu = adoptFloats(std::move(e.mu), d);
        py::array sigma = adoptFloats(std::move(e.sigma), d);
        return py::make_tuple(mu, sigma);
    }

    py::array nativeLevel0() const {
        Result<hybon::NativeLevel0> r = [&] {
            py::gil_scoped_release nogil;
            return hybon::extractLevel0Native(*m_store);
        }();
        hybon::NativeLevel0 n = unwrap(std::move(r));
        py::array out = newVolumeArray(n.dims, n.type);
        std::memcpy(out.mutable_data(), n.samples.data(), n.samples.size());
        return out;
    }

  private:
    std::shared_ptr<hybon::HybonStore> m_store;
    std::string m_path;
};

std::unique_ptr<Store> openStore(const py::object& pathArg, const py::object& comm) {
    const auto path = pathOf(pathArg);
    if (!path) raise(invalidArgument("hybon.open: path must be a str or os.PathLike"));
    Result<std::shared_ptr<hybon::HybonStore>> s = [&] {
        py::gil_scoped_release nogil;
        return hybon::HybonStore::open(*path);
    }();
    if (!comm.is_none()) {
#if VOLSTREAM_MPI
        // Every rank opens it: the first failure raises on every rank, and every rank must have
        // opened the same store (its header).
        uint64_t digest = 0;
        if (s.ok()) {
            const std::vector<uint8_t> h = io::encodeHybonHeader((*s)->header());
            digest = dist::hashBytes(std::string(h.begin(), h.end()));
        }
        checkEverywhere(commFrom(comm, "hybon.open"), s.status(), digest, "hybon.open");
#else
        refuseCommWithoutMpi("hybon.open");
#endif
    }
    return std::make_unique<Store>(unwrap(std::move(s)), *path);
}

}  // namespace

void registerHybon(py::module_& m) {
    py::module_ h = m.def_submodule("hybon", "HYBON multi-resolution (mu, sigma) stores.");
    py::class_<Store>(h, "Store",
                      "An open .hybon store (volstream.hybon.open). Level l has dims "
                      "ceil(dims / 2^l); level 0 holds the samples themselves (sigma 0).")
        .def_property_readonly("path", &Store::path, "The store's path.")
        .def_property_readonly(
            "dims", [](const Store& s) { return dimsTuple(s.header().dims); },
            "(x, y, z) of level 0.")
        .def_property_readonly(
            "levels", [](const Store& s) { return s.header().levels; },
            "Number of levels; the last is 1x1x1.")
        .def_property_readonly(
            "brick", [](const Store& s) { return s.header().brickSize; }, "Brick edge B.")
        .def_property_readonly(
            "filter",
            [](const Store& s) { return std::string(io::hybonFilterName(s.header().filter)); },
            "'box', 'tent' or 'cubic'.")
        .def_property_readonly(
            "codec", [](const Store& s) { return std::string(io::codecName(s.header().codec)); },
            "Payload codec: 'none', 'zstd', 'lz4', 'blosc-lz4', 'blosc-zstd' or 'zfp'.")
        .def_property_readonly(
            "level0_type",
            [](const Store& s) { return std::string(scalarTypeName(s.header().level0Type)); },
            "The sample type level 0 is stored in: the input's own type (a lossy store: its "
            "8- or 16-bit integer type, else 'float32'). level() always returns float32; "
            "native_level0() the stored samples.")
        .def_property_readonly(
            "value_range",
            [](const Store& s) { return py::make_tuple(s.header().valueMin, s.header().valueMax); },
            "(min, max) of the finite, non-background samples.")
        .def_property_readonly(
            "spacing", [](const Store& s) { return tripleTuple(s.header().spacing); },
            "(x, y, z) level-0 spacing.")
        .def_property_readonly(
            "origin", [](const Store& s) { return tripleTuple(s.header().origin); },
            "(x, y, z) origin.")
        .def_property_readonly(
            "tolerance",
            [](const Store& s) -> py::object {
                if (!io::codecIsLossy(s.header().codec)) return py::none();
                return py::float_(s.header().tolerance);
            },
            "The lossy codec's bound on every decoded mu and sigma (data units), None when "
            "the store is lossless.")
        .def("level_dims", &Store::levelDims, py::arg("level"),
             "level_dims(l) -> (x, y, z) extent of level l.")
        .def("level", &Store::level, py::arg("level"), py::arg("threads") = 2,
             "level(l, threads=2) -> (mu, sigma): float32 arrays (z, y, x) of level l, background "
             "NaN: the numbers `volstream hybon extract --level l` writes. The arrays own the "
             "decoded memory (no copy); read with the GIL released.")
        .def("native_level0", &Store::nativeLevel0,
             "native_level0() -> array (z, y, x) of level0_type: level 0 exactly as stored, the "
             "input's own samples (raw values of a scaled type, before its scale and offset; "
             "background leaves hold the background's raw value). Refused for zfp-coded bricks "
             "and uniform leaves (epsilon > 0).")
        .def("__repr__", [](const Store& s) {
            return "<volstream.hybon.Store " + s.path() + " " + toString(s.header().dims) + " " +
                   std::to_string(s.header().levels) + " levels>";
        });

    h.def("open", &openStore, py::arg("path"), py::arg("comm") = py::none(),
          "open(path, comm=None) -> Store: opens a .hybon store (header and index; payloads on "
          "demand). With comm (an mpi4py communicator; modules built with MPI), collective: "
          "every rank opens it, the first failure raises on every rank naming its rank, and "
          "ranks that opened different stores raise.");
    h.def("build", &build, py::arg("source"), py::arg("out"), py::arg("filter") = "box",
          py::arg("brick") = 32, py::arg("codec") = py::none(), py::arg("progress") = py::none(),
          py::arg("spacing") = py::none(), py::arg("origin") = py::none(), py::arg("epsilon") = 0.0,
          py::arg("background") = py::none(), py::arg("memory_budget") = int64_t(1) << 30,
          py::arg("threads") = 0, py::arg("normals") = false, py::arg("tolerance") = py::none(),
          "build(source, out, filter='box', brick=32, codec=None, progress=None, spacing=None, "
          "origin=None, epsilon=0.0, background=None, memory_budget=2**30, threads=0, "
          "normals=False, tolerance=None) -> dict\n\n"
          "Builds the .hybon store `out` from `source`: a volume path, or a C-contiguous 3D "
          "numpy array (z, y, x) of any engine sample type (read in place, converted slab by "
          "slab). filter 'box', 'tent' or 'cubic'; brick a power of two 8..128; codec None (the "
          "default lossless codec, as the CLI), 'none', 'zstd', 'lz4', 'blosc-lz4', "
          "'blosc-zstd' or the lossy 'zfp', which needs tolerance: a bound on every decoded "
          "mu and sigma in data units (a number) or 'N%' of the value range, as the CLI's "
          "--tolerance; bricks zfp cannot bound are kept losslessly. spacing/origin (x, y, z) "
          "override the file's. "
          "progress(fraction) is called as slabs complete; returning False cancels the build, "
          "which then raises volstream.Cancelled and leaves nothing under `out` (Ctrl-C does "
          "the same, raising volstream.Interrupted). Returns the build summary. The GIL is "
          "released while building.");
}

}  // namespace vs::python
