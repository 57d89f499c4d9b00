// volstream.Renderer: a scene dict (the scene JSON's keys, data a store path or a numpy array)
// rendered into numpy RGBA, with the embedding API's camera / transfer function / level / time.
#include "volstream/render/renderer.h"

#include <cmath>
#include <filesystem>
#include <mutex>

#include "comm.h"
#include "common.h"
#include "volstream/cl/context.h"
#include "volstream/hybon/store.h"
#include "volstream/io/dtht_format.h"
#include "volstream/render/memory_source.h"
#include "volstream/render/scene.h"
#if VOLSTREAM_MPI
#include "volstream/distributed/render.h"
#endif

namespace vs::python {
namespace {

/// json.dumps(obj) with numpy scalars and arrays as numbers and lists; an error names `what`.
std::string toJson(const py::handle& obj, const std::string& what) {
    py::cpp_function fallback([](const py::object& o) -> py::object {
        if (py::hasattr(o, "tolist")) return o.attr("tolist")();
        if (py::hasattr(o, "__fspath__")) return py::module_::import("os").attr("fspath")(o);
        throw py::type_error("not JSON serializable: " + std::string(py::str(py::type::of(o))));
    });
    try {
        return py::module_::import("json")
            .attr("dumps")(obj, py::arg("default") = fallback, py::arg("allow_nan") = false)
            .cast<std::string>();
    } catch (py::error_already_set& e) {
        raise(invalidArgument(what + ": " + std::string(py::str(e.value()))));
    }
}

std::string currentDir() {
    std::error_code ec;
    const auto p = std::filesystem::current_path(ec);
    return ec ? std::string(".") : p.string();
}

/// Parses one section through the scene parser, so that its checks and messages are the file's.
render::Scene parseWith(const std::string& key, const py::handle& value) {
    py::dict d;
    d["data"] = "section.hybon";
    d["transfer_function"] =
        py::dict(py::arg("points") = py::make_tuple(py::make_tuple(0, 0, 0, 0, 0)));
    d[key.c_str()] = value;
    return unwrap(render::parseScene(toJson(d, key), currentDir(), key));
}

class PyRenderer {
  public:
    PyRenderer(const py::object& sceneArg, int64_t brick, const std::string& filter,
               const py::object& memoryBudget, const py::object& comm) {
#if VOLSTREAM_MPI
        std::optional<dist::Comm> onComm;
        if (!comm.is_none()) {
            onComm = commFrom(comm, "Renderer");
            m_commObject = comm;  // mpi4py's communicator outlives the renderer's use of it
        }
        try {
            setUp(sceneArg, brick, filter, memoryBudget, onComm);
        } catch (const StatusError& e) {
            // A rank that fails before the collective opening (its scene does not parse) still
            // takes part in the agreement the others wait in, so that every rank raises.
            if (onComm && !m_agreed) {
                Status all;
                {
                    py::gil_scoped_release nogil;
                    all = dist::agree(e.status, *onComm);
                }
                raise(all);
            }
            throw;
        }
#else
        if (!comm.is_none()) refuseCommWithoutMpi("Renderer");
        setUp(sceneArg, brick, filter, memoryBudget);
#endif
    }

#if VOLSTREAM_MPI
    void setUp(const py::object& sceneArg, int64_t brick, const std::string& filter,
               const py::object& memoryBudget, const std::optional<dist::Comm>& onComm) {
#else
    void setUp(const py::object& sceneArg, int64_t brick, const std::string& filter,
               const py::object& memoryBudget) {
#endif
        if (brick < 1 || brick > 1024)
            raise(invalidArgument("Renderer: brick " + std::to_string(brick) +
                                  " must be a power of two, 8 to 128"));
        if (!py::isinstance<py::dict>(sceneArg))
            raise(invalidArgument("scene: must be a dict with the scene JSON's keys"));
        py::dict scene = sceneArg.attr("copy")();
        if (!memoryBudget.is_none()) {
            // One budget, one grammar: the argument is the scene's memory_budget key.
            if (scene.contains("memory_budget"))
                raise(
                    invalidArgument("Renderer: memory_budget given both in the scene and as an "
                                    "argument"));
            scene["memory_budget"] = memoryBudget;
        }
        py::object data = scene.contains("data") ? py::object(scene["data"]) : py::none();
        const bool arrayData = !data.is_none() && !py::isinstance<py::str>(data) &&
                               !py::isinstance<py::dict>(data) && !py::hasattr(data, "__fspath__");
        std::optional<std::array<double, 3>> spacing, origin;
        if (arrayData) {
            // The array travels beside the JSON; the parser sees a placeholder path.
            m_view = viewArray(data, 3, "scene: data");
            for (const char* k : {"spacing", "origin"})
                if (scene.contains(k)) {
                    (k[0] == 's' ? spacing : origin) = triple(scene[k], std::string("scene: ") + k);
                    PyDict_DelItemString(scene.ptr(), k);
                }
            scene["data"] = "in-memory.hybon";
        }
        render::Scene parsed =
            unwrap(render::parseScene(toJson(scene, "scene"), currentDir(), "scene"));
        render::MemorySourceOptions mo;
        mo.brickSize = uint32_t(brick);
        mo.filter = unwrap(io::parseHybonFilter(filter));
        if (spacing) {
            for (double v : *spacing)
                if (!(v > 0) || !std::isfinite(v))
                    raise(invalidArgument("scene: spacing must be positive and finite"));
            m_spacing = *spacing;
        }
        if (origin) m_origin = *origin;
        render::RendererOptions ro;
        if (arrayData) {
            m_array = m_view.array;
            if (m_view.type != ScalarType::kFloat32) {
                m_converted.resize(size_t(m_view.dims3().count()));
                convert();
            }
            m_arrayMode = true;
        }
        Status s;
        {
            py::gil_scoped_release nogil;
            s = open(parsed, mo, ro);
#if VOLSTREAM_MPI
            // Distributed: every rank opened its scene, or every rank raises the first failure.
            if (onComm) {
                s = dist::agree(s, *onComm);
                m_agreed = true;
                if (s.ok()) {
                    Result<std::unique_ptr<dist::DistributedRender>> d =
                        dist::DistributedRender::attach(*onComm, *m_renderer);
                    if (d.ok())
                        m_dist = std::move(d).value();
                    else
                        s = d.status();
                }
            }
#endif
        }
        check(s);
    }

    py::object render(const py::object& outArg, bool premultiplied) {
        const auto [w, h] = imageSize();
        py::array out;
        if (outArg.is_none()) {
            out = py::array_t<float>(std::vector<py::ssize_t>{h, w, 4});
        } else {
            if (!py::isinstance<py::array>(outArg))
                raise(invalidArgument("render: out must be a numpy float32 array"));
            out = py::reinterpret_borrow<py::array>(outArg);
            const std::string want = "(" + std::to_string(h) + ", " + std::to_string(w) + ", 4)";
            if (!out.dtype().is(py::dtype::of<float>()) && out.dtype().kind() != 'f')
                raise(invalidArgument("render: out must be float32, not " +
                                      std::string(py::str(py::handle(out.dtype())))));
            if (out.dtype().itemsize() != 4 || !out.dtype().attr("isnative").cast<bool>())
                raise(invalidArgument("render: out must be native float32, not " +
                                      std::string(py::str(py::handle(out.dtype())))));
            if (out.ndim() != 3 || out.shape(0) != h || out.shape(1) != w || out.shape(2) != 4)
                raise(invalidArgument("render: out must have shape " + want));
            if (!(out.flags() & py::array::c_style))
                raise(invalidArgument("render: out must be C-contiguous"));
            if (!out.writeable()) raise(invalidArgument("render: out is read-only"));
        }
        float* px = static_cast<float*>(out.mutable_data());
        Status s;
        {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> lock(m_mutex);
            // Straight alpha comes out of the compositing kernel: no second pass here. The stats
            // JSON is made when asked for (`stats`), not every frame.
            const auto alpha = premultiplied ? render::Renderer::Alpha::kPremultiplied
                                             : render::Renderer::Alpha::kStraight;
#if VOLSTREAM_MPI
            if (m_dist) {
                Result<dist::DistributedFrameStats> d = m_dist->render(px, alpha);
                if (d.ok()) {
                    m_last = d->stats;
                    m_lastJson = d->toJson();
                    m_haveFrame = true;
                } else {
                    s = d.status();
                }
            } else
#endif
            {
                Result<render::FrameStats> st = m_renderer->render(px, alpha);
                if (st.ok()) {
                    m_last = *st;
                    m_haveFrame = true;
                } else {
                    s = st.status();
                }
            }
        }
        check(s);
#if VOLSTREAM_MPI
        // Only rank 0 has the image: the others get None (or their `out`, untouched).
        if (m_dist && m_dist->comm().rank() != 0 && outArg.is_none()) return py::none();
#endif
        return out;
    }

    py::object stats() {
        std::string j;
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            if (m_haveFrame) j = m_lastJson.empty() ? m_last.toJson() : m_lastJson;
        }
        if (j.empty()) return py::dict();
        return py::module_::import("json").attr("loads")(j);
    }

    /// The camera arguments of set_camera and prefetch_view, checked: what is given replaces
    /// that part of the current camera (an automatic one resolved first).
    struct CameraArgs {
        std::optional<std::array<double, 3>> eye, center, up;
        std::optional<double> fov, orthoHeight;
    };
    static CameraArgs cameraArgs(const py::object& eye, const py::object& center,
                                 const py::object& up, const py::object& fov,
                                 const py::object& orthoHeight, const std::string& what) {
        CameraArgs a;
        a.eye = triple(eye, what + ": eye");
        a.center = triple(center, what + ": center");
        a.up = triple(up, what + ": up");
        try {
            if (!fov.is_none()) a.fov = fov.cast<double>();
            if (!orthoHeight.is_none()) a.orthoHeight = orthoHeight.cast<double>();
        } catch (const py::cast_error&) {
            raise(invalidArgument(what + ": fov and ortho_height must be numbers"));
        }
        if (a.fov && a.orthoHeight)
            raise(invalidArgument(what + ": give either fov or ortho_height"));
        if (a.fov && !(*a.fov > 0 && *a.fov < 180))
            raise(invalidArgument(what + ": fov must be a number in (0, 180)"));
        if (a.orthoHeight && !(*a.orthoHeight > 0 && std::isfinite(*a.orthoHeight)))
            raise(invalidArgument(what + ": ortho_height must be positive"));
        for (const auto* v : {&a.eye, &a.center, &a.up})
            if (*v)
                for (double x : **v)
                    if (!std::isfinite(x))
                        raise(invalidArgument(what + ": coordinates must be finite"));
        return a;
    }

    /// The current camera with `a` applied; call with m_mutex held.
    Result<render::Camera> cameraWith(const CameraArgs& a, const std::string& what) {
        VS_ASSIGN_OR_RETURN(render::Camera cam, currentCamera());
        cam.autoFit = false;
        if (a.eye) cam.eye = *a.eye;
        if (a.center) cam.center = *a.center;
        if (a.up) cam.up = *a.up;
        if (a.fov) {
            cam.fovDegrees = *a.fov;
            cam.orthographic = false;
        }
        if (a.orthoHeight) {
            cam.orthoHeight = *a.orthoHeight;
            cam.orthographic = true;
        }
        if (cam.eye == cam.center) return invalidArgument(what + ": eye and center must differ");
        return cam;
    }

    void setCamera(const py::object& eye, const py::object& center, const py::object& up,
                   const py::object& fov, const py::object& orthoHeight) {
        const CameraArgs a = cameraArgs(eye, center, up, fov, orthoHeight, "set_camera");
        Status s;
        {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> lock(m_mutex);
            Result<render::Camera> cam = cameraWith(a, "set_camera");
            s = cam.ok() ? m_renderer->setCamera(*cam) : cam.status();
        }
        check(s);
    }

    py::dict prefetchView(const py::object& eye, const py::object& center, const py::object& up,
                          const py::object& fov, const py::object& orthoHeight, int64_t maxBytes) {
        const CameraArgs a = cameraArgs(eye, center, up, fov, orthoHeight, "prefetch_view");
        if (maxBytes < 0) raise(invalidArgument("prefetch_view: max_bytes must be >= 0"));
        Result<render::PrefetchStats> r = [&]() -> Result<render::PrefetchStats> {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> lock(m_mutex);
            VS_ASSIGN_OR_RETURN(render::Camera cam, cameraWith(a, "prefetch_view"));
            return m_renderer->prefetchView(cam, uint64_t(maxBytes));
        }();
        const render::PrefetchStats st = unwrap(std::move(r));
        py::dict d;
        d["level"] = st.level;
        d["bricks"] = st.bricks;
        d["resident"] = st.resident;
        d["requested"] = st.requested;
        d["refused"] = st.refused;
        d["bytes"] = st.bytes;
        d["ms"] = st.ms;
        return d;
    }

    py::dict camera() {
        Result<render::Camera> c = [&] {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> lock(m_mutex);
            return currentCamera();
        }();
        const render::Camera cam = unwrap(std::move(c));
        py::dict d;
        d["eye"] = tripleTuple(cam.eye);
        d["center"] = tripleTuple(cam.center);
        d["up"] = tripleTuple(cam.up);
        if (cam.orthographic)
            d["ortho_height"] = cam.orthoHeight;
        else
            d["fov"] = cam.fovDegrees;
        return d;
    }

    void setTransferFunction(const py::object& points) {
        py::object tf = py::isinstance<py::dict>(points)
                            ? points
                            : py::object(py::dict(py::arg("points") = points));
        const render::Scene s = parseWith("transfer_function", tf);
        locked([&] { return m_renderer->setTransferFunction(s.transferFunction); });
    }

    void setLevel(const py::object& level, const py::object& budgetMs) {
        render::LevelChoice lc;
        if (py::isinstance<py::str>(level) && level.cast<std::string>() == "auto") {
            lc.automatic = true;
            if (!budgetMs.is_none()) lc.budgetMs = budgetMs.cast<double>();
            if (!(lc.budgetMs > 0) || !std::isfinite(lc.budgetMs))
                raise(invalidArgument("set_level: budget_ms must be positive"));
        } else if (py::isinstance<py::int_>(level) && !py::isinstance<py::bool_>(level)) {
            const auto l = level.cast<int64_t>();
            const uint32_t n = m_renderer->levels();
            if (l < 0 || l >= int64_t(n))
                raise(outOfRange("set_level: level " + std::to_string(l) + " outside 0.." +
                                 std::to_string(n - 1)));
            lc.level = int(l);
        } else {
            raise(invalidArgument("set_level: expected a level number or 'auto'"));
        }
        locked([&] { return m_renderer->setLevel(lc); });
    }

    void setTime(int64_t t) {
        locked([&] { return m_renderer->setTime(t); });
    }
    void setRange(double lo, double hi) {
        if (std::isnan(lo) || std::isnan(hi) || lo > hi)
            raise(invalidArgument("set_range: expected lo <= hi"));
        locked([&] { return m_renderer->setRange(lo, hi); });
    }

    void dataChanged() {
        if (!m_arrayMode)
            raise(invalidArgument("data_changed: the scene's data is a store, not an array"));
        locked([&] {
            if (!m_converted.empty()) convert();
            m_memory->bumpVersion();
            return Status::Ok();
        });
    }

    void dropTiles() {
        locked([&] {
            m_renderer->dropTiles();
            return Status::Ok();
        });
    }

    py::tuple dims() { return dimsTuple(m_renderer->dims()); }
    uint32_t levels() { return m_renderer->levels(); }
    py::tuple valueRange() {
        const auto r = m_renderer->valueRange();
        return py::make_tuple(r.first, r.second);
    }
    py::tuple imageShape() {
        const auto [w, h] = imageSize();
        return py::make_tuple(h, w, 4);
    }

  private:
    std::pair<int, int> imageSize() {
        std::lock_guard<std::mutex> lock(m_mutex);
        return {m_renderer->scene().image.width, m_renderer->scene().image.height};
    }

    template <typename F>
    void locked(F f) {
        Status s;
        {
            py::gil_scoped_release nogil;
            std::lock_guard<std::mutex> lock(m_mutex);
            s = f();
        }
        check(s);
    }

    Status open(render::Scene scene, const render::MemorySourceOptions& mo,
                const render::RendererOptions& ro) {
        VS_ASSIGN_OR_RETURN(m_ctx, ClContext::create(ro.cl));
        VS_ASSIGN_OR_RETURN(m_renderer, render::Renderer::create(*m_ctx, ro));
        if (m_arrayMode) {
            render::MemoryVolume v;
            v.dims = m_view.dims3();
            v.samples =
                m_converted.empty() ? static_cast<const float*>(m_view.data) : m_converted.data();
            v.spacing = m_spacing;
            v.origin = m_origin;
            VS_ASSIGN_OR_RETURN(m_memory, render::MemorySource::create(*m_ctx, v, mo));
            VS_RETURN_IF_ERROR(m_renderer->setSource(m_memory));
            scene.data.path.clear();
        } else if (scene.data.kind == render::SceneData::Kind::kHybon) {
            VS_ASSIGN_OR_RETURN(auto f, io::HybonFile::open(scene.data.path));
            m_spacing = f->header().spacing;
            m_origin = f->header().origin;
        } else {
            VS_ASSIGN_OR_RETURN(auto r, io::DthtReader::open(scene.data.path));
            m_spacing = r->header().spacing;
            m_origin = r->header().origin;
        }
        return m_renderer->setScene(scene);
    }

    /// The camera the next frame uses; an automatic one resolved as the renderer frames it.
    Result<render::Camera> currentCamera() const {
        const render::Scene& s = m_renderer->scene();
        if (!s.camera.autoFit) return s.camera;
        if (m_haveFrame) return m_last.camera;
        return render::fitCamera(m_renderer->dims(), m_spacing, m_origin,
                                 double(s.image.width) / double(s.image.height));
    }

    void convert() {
        io::convertSamples(m_view.type, m_view.data, int64_t(m_converted.size()), 1.0, 0.0,
                           m_converted.data());
    }

    // Declaration order is destruction order reversed: the renderer goes before the source it
    // draws, the source before the context and the samples it reads.
    py::object m_array;
    ArrayView m_view;
    std::vector<float> m_converted;
    bool m_arrayMode = false;
    std::array<double, 3> m_spacing{1, 1, 1}, m_origin{0, 0, 0};
    std::unique_ptr<ClContext> m_ctx;
    std::shared_ptr<render::MemorySource> m_memory;
    std::unique_ptr<render::Renderer> m_renderer;
#if VOLSTREAM_MPI
    py::object m_commObject;
    std::unique_ptr<dist::DistributedRender> m_dist;  // after m_renderer: destroyed before it
    bool m_agreed = false;                            // the constructor's agreement on opening ran
#endif
    std::mutex m_mutex;
    render::FrameStats m_last;
    std::string m_lastJson;  // a distributed frame's stats, with the per-rank "mpi" object
    bool m_haveFrame = false;
};

}  // namespace

void registerRenderer(py::module_& m) {
    py::class_<PyRenderer>(
        m, "Renderer",
        "Renderer(scene, brick=32, filter='box', memory_budget=None, comm=None)\n\n"
        "Renders a scene: a dict with the keys of the scene JSON (docs/SCENE.md). `data` is a "
        ".hybon path, {'dtht': path, 'time': t, 'range': [lo, hi]}, or a C-contiguous 3D numpy "
        "array (z, y, x) of any engine sample type drawn in place (float32) or through one "
        "float32 copy (other types), with optional 'spacing' and 'origin' (x, y, z) keys beside "
        "it; `brick` and `filter` set how an array's coarse levels are built. Relative paths "
        "are against the current directory. A Renderer is used from one thread at a time (calls "
        "from several threads are serialized); several renderers may run in parallel threads, "
        "each on its own OpenCL context. memory_budget bounds everything the renderer keeps "
        "(bytes, or text such as '256M'): the scene's memory_budget key, given here instead; "
        "without either, 1 GiB. comm (an mpi4py communicator; modules built with MPI): every "
        "rank of it makes the same calls, draws its slab of the level's bricks, and IceT blends "
        "the slabs in view order: render() returns the image on rank 0 and None on the others; "
        "stats gain an 'mpi' object (per-rank times and counts). The level must be fixed.")
        .def(py::init<const py::object&, int64_t, const std::string&, const py::object&,
                      const py::object&>(),
             py::arg("scene"), py::arg("brick") = 32, py::arg("filter") = "box",
             py::arg("memory_budget") = py::none(), py::arg("comm") = py::none())
        .def("render", &PyRenderer::render, py::arg("out") = py::none(),
             py::arg("premultiplied") = false,
             "render(out=None, premultiplied=False) -> (height, width, 4) float32 RGBA\n\n"
             "Draws one frame with the GIL released. Straight alpha by default; "
             "premultiplied=True gives the premultiplied pixels `volstream render --exr` stores. "
             "With `out` (float32, C-contiguous, that shape) the frame is written there and "
             "`out` returned: no copy.")
        .def_property_readonly("stats", &PyRenderer::stats,
                               "The last frame's statistics as a dict: the keys of `volstream "
                               "render --stats` (frame_ms, level, passes, bricks_visited, "
                               "splats, camera, cache, ...); {} before the first frame.")
        .def("set_camera", &PyRenderer::setCamera, py::arg("eye") = py::none(),
             py::arg("center") = py::none(), py::arg("up") = py::none(),
             py::arg("fov") = py::none(), py::arg("ortho_height") = py::none(),
             "set_camera(eye=None, center=None, up=None, fov=None, ortho_height=None): world "
             "coordinates (x, y, z); what is not given keeps its value (an automatic camera is "
             "resolved first). fov in degrees (perspective) or ortho_height (orthographic).")
        .def("prefetch_view", &PyRenderer::prefetchView, py::arg("eye") = py::none(),
             py::arg("center") = py::none(), py::arg("up") = py::none(),
             py::arg("fov") = py::none(), py::arg("ortho_height") = py::none(),
             py::arg("max_bytes") = 0,
             "prefetch_view(eye=None, center=None, up=None, fov=None, ortho_height=None, "
             "max_bytes=0) -> dict: starts reading, on the loader's workers, the bricks a frame "
             "from that camera (set_camera's arguments; the current camera where not given) "
             "would draw, nearest first, up to max_bytes (0: half the memory budget) not already "
             "resident, and returns without waiting (level, bricks, resident, requested, "
             "refused, bytes, ms). Call it between frames with the next view's camera.")
        .def_property_readonly("camera", &PyRenderer::camera,
                               "The camera of the next frame: dict of eye, center, up and fov "
                               "or ortho_height.")
        .def("set_transfer_function", &PyRenderer::setTransferFunction, py::arg("points"),
             "set_transfer_function(points): [[value, r, g, b, a], ...] (a list or an (n, 5) "
             "array), or a dict as the scene's transfer_function ({'points': ...} or "
             "{'paraview': file, 'name': ..., 'range': ...}). Checked as the scene parser "
             "checks it.")
        .def("set_level", &PyRenderer::setLevel, py::arg("level"),
             py::arg("budget_ms") = py::none(),
             "set_level(level, budget_ms=None): a fixed level 0..levels-1, or 'auto' (the "
             "finest level whose estimated frame time fits budget_ms, default 100).")
        .def("set_time", &PyRenderer::setTime, py::arg("t"),
             "set_time(t): DTHT scenes: moves to step t by a differential update; tiles of "
             "bricks it leaves alone are reused.")
        .def("set_range", &PyRenderer::setRange, py::arg("lo"), py::arg("hi"),
             "set_range(lo, hi): DTHT scenes: the value range of the active set.")
        .def("data_changed", &PyRenderer::dataChanged,
             "data_changed(): after changing the array passed as data, in place: the next frame "
             "draws the new samples (a non-float32 array is converted again).")
        .def("drop_tiles", &PyRenderer::dropTiles,
             "drop_tiles(): forgets cached tiles, so the next frame renders all of them.")
        .def_property_readonly("dims", &PyRenderer::dims, "(x, y, z) of the data's level 0.")
        .def_property_readonly("levels", &PyRenderer::levels, "Levels of the data.")
        .def_property_readonly("value_range", &PyRenderer::valueRange, "(min, max) of the data.")
        .def_property_readonly("image_shape", &PyRenderer::imageShape,
                               "(height, width, 4): the shape of render()'s result.");
}

}  // namespace vs::python
