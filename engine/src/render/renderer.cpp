// The renderer: bricks of one level in visibility order, each splatted into its own image tile
// (cached in the shared pool while brick, transfer function and view stay the same), then the
// tiles composited; only the kernels and passes a scene needs are built and run. This file holds
// the public API and the frame as its list of phases; each phase has its own file
// (renderer_impl.h lists them).
#include "volstream/render/renderer.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <numeric>

#include "renderer_impl.h"

namespace vs::render {

Status RenderSource::setTime(int64_t) {
    return invalidArgument("renderer: setTime needs a DTHT scene");
}
Status RenderSource::setRange(double, double) {
    return invalidArgument("renderer: setRange needs a DTHT scene");
}

Result<ClBuffer*> Renderer::Impl::grown(ClBuffer& b, size_t bytes) {
    if (!b.valid() || b.size() < bytes) {
        VS_ASSIGN_OR_RETURN(b, ClBuffer::create(*ctx, bytes));
    }
    return &b;
}

Result<ClKernel*> Renderer::Impl::kernel(std::string_view program, std::string_view name,
                                         std::string_view options) {
    VS_ASSIGN_OR_RETURN(ClKernel * k, ctx->programs().kernel(program, name, options));
    kernelsBuilt.insert(std::string(name));
    return k;
}

void Renderer::Impl::useSource(std::shared_ptr<RenderSource> s) {
    // Drop everything of the previous data, tiles included (their keys would not say so).
    source.reset();
    pool->clear();
    openPath.clear();
    source = std::move(s);
    regionSent = false;
}

Status Renderer::Impl::openData(const SceneData& d) {
    if (callerSource && d.path.empty()) return Status::Ok();  // the caller's source stays
    if (source && !callerSource && d.path == openPath && d.kind == openKind) {
        if (!source->timeVarying()) return Status::Ok();
        const auto full = source->valueRange();
        const auto r = d.range ? *d.range : std::array<double, 2>{full.first, full.second};
        VS_RETURN_IF_ERROR(source->setTime(d.time));
        return source->setRange(r[0], r[1]);
    }
    useSource(nullptr);
    callerSource = false;
    SourceResources res;
    res.pool = pool;
    res.executor = executor.get();
    res.ioThreads = opt.ioThreads;
    VS_ASSIGN_OR_RETURN(std::shared_ptr<RenderSource> s, openSceneSource(d, res));
    source = std::move(s);
    openPath = d.path;
    openKind = d.kind;
    return Status::Ok();
}

// What a frame shows apart from its level: when it equals the last frame's, the camera has
// stopped and nothing else changed.
uint64_t Renderer::Impl::stillKey() const {
    const Camera& c = scene.camera;
    uint64_t h = hashMix(0x511, uint64_t(c.autoFit) << 1 | uint64_t(c.orthographic));
    for (const auto* v : {&c.eye, &c.center, &c.up})
        for (double x : *v) h = hashDouble(h, x);
    h = hashDouble(hashDouble(h, c.fovDegrees), c.orthoHeight);
    h = hashMix(h, uint64_t(scene.image.width) << 32 | uint64_t(scene.image.height));
    h = hashMix(hashMix(h, scene.transferFunction.hash()), uint64_t(scene.distribution));
    h = hashMix(h, uint64_t(scene.method));
    h = hashDouble(hashDouble(h, scene.opacityFloor), scene.level.budgetMs);
    for (const Isosurface& s : scene.isosurfaces) h = hashDouble(h, s.value);
    h = hashMix(hashMix(h, uint64_t(scene.shading.enabled)), uint64_t(source->time() + 1));
    return hashMix(h, source->contentVersion());
}

// Fixed: the scene's level. Automatic: while the view changes, the finest level the cost model
// fits in the budget; once it stops, one level finer per frame down to level 0, so a still view
// sharpens to full resolution (each such frame may exceed the budget).
uint32_t Renderer::Impl::chooseLevel(const View& view, std::string& why) {
    const uint32_t n = source->levels();
    if (!scene.level.automatic) {
        why = "fixed";
        return std::min<uint32_t>(uint32_t(scene.level.level), n - 1);
    }
    const uint64_t key = stillKey();
    const bool still = haveLast && key == lastStillKey;
    lastStillKey = key;
    if (still) {
        why = "refine";
        return lastLevel > 0 ? lastLevel - 1 : 0;
    }
    why = "budget";
    const Dims3 d = source->dims();
    for (uint32_t l = 0; l + 1 < n; ++l) {
        double ms;
        if (lastMeasured >= 0) {
            ms = levelCost[size_t(lastMeasured)].ms * std::pow(stepFactor, lastMeasured - int(l));
        } else {  // nothing measured yet: samples ~ pixels the volume covers x sheets along a ray
            const double depth = std::max({d.x, d.y, d.z}) * std::ldexp(1.0, -int(l));
            ms = double(view.width) * view.height * depth * nsPerSample * 1e-6;
        }
        if (ms <= scene.level.budgetMs) return l;
    }
    return n - 1;
}

// The scene's method, or automatic: splatting for a time-varying store (a step redraws only the
// changed bricks' tiles); for a static one, the method with the lower measured cost per
// composited sample, each measured on the frames it draws (first splatting, then the ray marcher
// once, then the other again every kExplore frames, so that a change of scene can turn the
// choice).
bool Renderer::Impl::chooseMethod(std::string& why) {
    if (scene.method != RenderMethod::kAuto) {
        why = "scene";
        return scene.method == RenderMethod::kRaymarch;
    }
    if (source->timeVarying()) {
        why = "auto: time-varying store";
        return false;
    }
    constexpr uint64_t kExplore = 32;
    ++autoFrames;
    if (!(methodNs[0] > 0) || !(methodNs[1] > 0)) {
        why = "auto: measuring";
        return methodNs[0] > 0;
    }
    const bool marchCheaper = methodNs[1] < methodNs[0];
    if (autoFrames % kExplore == 0) {
        why = "auto: measuring";
        return !marchCheaper;
    }
    why = "auto: lower cost per sample";
    return marchCheaper;
}

// A frame drawn in full at `level` took `ms`: the model's reference, and with a recent full
// frame at an adjacent level, the cost of one level step.
void Renderer::Impl::learnLevelCost(uint32_t level, double ms) {
    if (level >= levelCost.size() || !(ms > 0)) return;
    ++frameCount;
    levelCost[level] = {ms, frameCount};
    const auto recent = [&](uint32_t l) {
        return l < levelCost.size() && levelCost[l].frame > 0 &&
               frameCount - levelCost[l].frame <= 4;
    };
    double f = 0;
    if (recent(level + 1))
        f = ms / levelCost[level + 1].ms;
    else if (level > 0 && recent(level - 1))
        f = levelCost[level - 1].ms / ms;
    if (f > 0) stepFactor = std::clamp(0.5 * stepFactor + 0.5 * f, 1.5, 8.0);
    lastMeasured = int(level);
}

Status Renderer::Impl::setUpView(Frame& fr, FrameStats& st) {
    fr.width = scene.image.width, fr.height = scene.image.height;
    fr.camera = scene.camera.autoFit
                    ? fitCamera(source->dims(), source->spacing(), source->origin(),
                                double(fr.width) / double(fr.height))
                    : scene.camera;
    {  // A camera without a view direction, or whose up lies along it, has no image plane.
        const Vec3 fwd = vec(fr.camera.center) - vec(fr.camera.eye);
        const double len = glm::length(fwd);
        if (!(len > 0.0)) return invalidArgument("render: camera eye and center coincide");
        if (!(glm::length(glm::cross(fwd / len, vec(fr.camera.up))) >
              1e-9 * glm::length(vec(fr.camera.up))))
            return invalidArgument("render: camera up is parallel to the view direction");
    }
    fr.view = makeView(fr.camera, fr.width, fr.height);
    fr.level = chooseLevel(fr.view, st.levelChoice);
    fr.gaussian = scene.distribution == Distribution::kGaussian && fr.level > 0;
    fr.iso = !scene.isosurfaces.empty();
    fr.shade = scene.shading.enabled;
    fr.occlusion = opt.occlusion && source->occlusionAllowed();
    fr.march = chooseMethod(st.methodChoice);
    st.method = fr.march ? "raymarch" : "splat";
    st.level = fr.level;
    st.distribution = fr.gaussian ? "gaussian" : "mean";
    st.opacityFloor = scene.opacityFloor;
    // What drew the frame, for comparing timings across runs and machines (PoCL's workers pinned
    // or not changes the frame-to-frame spread: docs/BENCHMARKS.md).
    st.device = ctx->info().deviceName;
    if (const char* pin = std::getenv("POCL_AFFINITY")) st.poclAffinity = pin;
    VS_RETURN_IF_ERROR(ensureTables(fr.level, fr.gaussian, st));

    const auto t0 = Clock::now();
    fr.range = source->valueRange();
    fr.space =
        LevelSpace{vec(source->spacing()), vec(source->origin()), std::ldexp(1.0, int(fr.level))};
    fr.levelDims = source->levelDims(fr.level);
    VS_ASSIGN_OR_RETURN(
        fr.params, frameParameters(scene, fr.view, fr.space, fr.levelDims, fr.range, fr.gaussian,
                                   fr.occlusion, opt.tfSize, opt.muSize, opt.sigmaSize));
    fr.viewHash = viewIdentity(scene, fr.params, fr.level, tfUploaded);
    std::tie(fr.vis0, fr.vis1) = scene.transferFunction.visibleRange();
    st.passMs["setup"] = msSince(t0);
    return Status::Ok();
}

Result<FrameStats> Renderer::Impl::render(float* rgba, Alpha alpha) {
    if (!haveScene || !source) return invalidArgument("render: no scene set");
    FrameStats st;
    {
        Frame fr;
        fr.start = Clock::now();
        fr.straightAlpha = alpha == Alpha::kStraight;
        balanceMemory();  // the pool gets what the rest leaves
        framePeak = 0;
        VS_RETURN_IF_ERROR(setUpView(fr, st));  // camera, level, tables, kernel parameters
        lastView = fr.view, lastSpace = fr.space, lastViewLevel = fr.level, haveView = true;
        if (!regionSent) {  // a source may keep only what the region's tiles read
            VS_RETURN_IF_ERROR(source->setRegion(region));
            regionSent = true;
        }
        const uint64_t read0 = source->storageBytesRead();
        VS_RETURN_IF_ERROR(collectBricks(fr, st));  // classify, cull, reuse cached tiles
        sortBricks(fr, st);                         // back-to-front order, occlusion batches
        if (fr.march) {
            VS_RETURN_IF_ERROR(raymarchPass(fr, rgba, st));  // rays through chunks of bricks
        } else {
            VS_RETURN_IF_ERROR(splatPass(fr, st));  // the missing tiles, front to back
            VS_RETURN_IF_ERROR(composite(fr, rgba, st));
        }
        st.storageBytesRead = source->storageBytesRead() - read0;
        finishStats(fr, st);
        if (st.splats > 0 && (fr.march || st.tilesReused == 0)) {
            double& ns = methodNs[fr.march ? 1 : 0];
            const double now = st.frameMs * 1e6 / double(st.splats);
            ns = ns > 0 ? 0.5 * ns + 0.5 * now : now;
        }
        st.methodCostNs = methodNs;
        if (scene.level.automatic) {
            // Only frames drawn in full measure a level's cost (reused tiles cost nothing; a
            // ray-marched frame is always drawn in full).
            if (st.tilesReused == 0) learnLevelCost(fr.level, st.frameMs);
            lastLevel = fr.level;
            haveLast = true;
        }
    }
    // Once the frame lets go of its tiles: staging may have grown, and the pool gives back what
    // it holds over the rest before the next frame.
    balanceMemory();
    st.cache = pool->stats();
    st.memory = memoryUse();
    st.memoryPeak = std::max(framePeak, st.memory.total());
    return st;
}

// A frame's first phases for another camera (view, level, classification, culling, order), then
// its payload bricks front to back to the source's read-ahead. The choices a frame makes as it
// goes (the automatic level's stillness, the automatic method's frame count) are put back: this
// frame is never drawn.
Result<PrefetchStats> Renderer::Impl::prefetchView(const Camera& camera, uint64_t maxBytes) {
    if (!haveScene || !source) return invalidArgument("prefetch_view: no scene set");
    const auto t0 = Clock::now();
    const Camera drawn = scene.camera;
    const uint64_t stillKept = lastStillKey, autoKept = autoFrames;
    scene.camera = camera;
    Frame fr;
    FrameStats st;
    Status s = setUpView(fr, st);
    if (s.ok()) s = collectBricks(fr, st);
    if (s.ok()) sortBricks(fr, st);
    scene.camera = drawn;
    lastStillKey = stillKept, autoFrames = autoKept;
    VS_RETURN_IF_ERROR(s);
    std::vector<bool> cached(fr.refs.size(), true);
    for (size_t i : fr.missing) cached[i] = false;
    std::vector<BrickKey> keys;
    for (size_t i = fr.order.size(); i-- > 0;) {  // front to back: the first needed first
        const BrickRef& r = fr.refs[fr.order[i]];
        if (!r.uniform() && (fr.march || !cached[fr.order[i]])) keys.push_back(r.source.key);
    }
    const RenderSource::AheadStats a =
        source->prefetchAhead(fr.level, keys, maxBytes > 0 ? maxBytes : budget / 2);
    PrefetchStats out;
    out.level = fr.level;
    out.bricks = int64_t(keys.size());
    out.resident = a.resident;
    out.requested = a.requested;
    out.refused = a.refused;
    out.bytes = a.bytes;
    out.ms = msSince(t0);
    return out;
}

// --- Public -------------------------------------------------------------------------------------

Renderer::Renderer() : m_impl(std::make_unique<Impl>()) {}
Renderer::~Renderer() {
    if (m_impl) {
        m_impl->source.reset();  // cancels reads before the executor goes
        m_impl->executor.reset();
    }
}

Result<std::unique_ptr<Renderer>> Renderer::create(const RendererOptions& options) {
    VS_ASSIGN_OR_RETURN(std::unique_ptr<ClContext> ctx, ClContext::create(options.cl));
    ClContext& ref = *ctx;
    VS_ASSIGN_OR_RETURN(std::unique_ptr<Renderer> r, create(ref, options));
    r->m_impl->ownContext = std::move(ctx);
    return r;
}

Result<std::unique_ptr<Renderer>> Renderer::create(ClContext& context,
                                                   const RendererOptions& options) {
    if (options.tfSize < 2 || options.muSize < 2 || options.sigmaSize < 2)
        return invalidArgument("renderer: table sizes must be at least 2");
    std::unique_ptr<Renderer> r(new Renderer());
    Impl& m = *r->m_impl;
    m.opt = options;
    m.ctx = &context;
    if (options.memoryBudget == 0)
        return invalidArgument("renderer: the memory budget must be > 0");
    m.budget = options.memoryBudget;
    m.pool = std::make_shared<CachePool>(options.memoryBudget);
    // Spare tile storage up to 1/16 of the budget: several frames' worth of tiles.
    m.tileCache = std::make_unique<TileCache>(m.pool, size_t(options.memoryBudget / 16));
    m.executor = std::make_unique<ThreadPoolExecutor>(size_t(std::max(1, options.ioThreads)));
    m.workers = std::make_unique<WorkerPool>(std::max(1u, std::thread::hardware_concurrency()));
    return r;
}

Status Renderer::setScene(const Scene& scene) {
    VS_RETURN_IF_ERROR(m_impl->openData(scene.data));
    if (scene.memoryBudget > 0) VS_RETURN_IF_ERROR(setMemoryBudget(scene.memoryBudget));
    m_impl->scene = scene;
    m_impl->haveScene = true;
    return Status::Ok();
}
Status Renderer::setSource(std::shared_ptr<RenderSource> source) {
    if (!source) return invalidArgument("renderer: null source");
    m_impl->useSource(std::move(source));
    m_impl->callerSource = true;
    return Status::Ok();
}
Status Renderer::setCamera(const Camera& camera) {
    m_impl->scene.camera = camera;
    return Status::Ok();
}
Status Renderer::setTransferFunction(const TransferFunction& tf) {
    if (tf.points().empty()) return invalidArgument("renderer: empty transfer function");
    m_impl->scene.transferFunction = tf;
    return Status::Ok();
}
Status Renderer::setDistribution(Distribution d) {
    m_impl->scene.distribution = d;
    return Status::Ok();
}
Status Renderer::setLevel(const LevelChoice& level) {
    if (!level.automatic && level.level < 0) return invalidArgument("renderer: negative level");
    m_impl->scene.level = level;
    return Status::Ok();
}
Status Renderer::setIsosurfaces(const std::vector<Isosurface>& isos) {
    if (isos.size() > VS_RENDER_MAX_ISO)
        return invalidArgument("renderer: at most " + std::to_string(VS_RENDER_MAX_ISO) +
                               " isosurfaces");
    m_impl->scene.isosurfaces = isos;
    return Status::Ok();
}
Status Renderer::setMethod(RenderMethod method) {
    m_impl->scene.method = method;
    return Status::Ok();
}
Status Renderer::setTime(int64_t t) {
    if (!m_impl->source || !m_impl->source->timeVarying())
        return invalidArgument("renderer: setTime needs a DTHT scene");
    VS_RETURN_IF_ERROR(m_impl->source->setTime(t));
    m_impl->scene.data.time = t;
    return Status::Ok();
}
Status Renderer::setRange(double lo, double hi) {
    if (!m_impl->source || !m_impl->source->timeVarying())
        return invalidArgument("renderer: setRange needs a DTHT scene");
    VS_RETURN_IF_ERROR(m_impl->source->setRange(lo, hi));
    m_impl->scene.data.range = std::array<double, 2>{lo, hi};
    return Status::Ok();
}

Status Renderer::setMemoryBudget(uint64_t bytes) {
    if (bytes == 0) return invalidArgument("renderer: the memory budget must be > 0");
    m_impl->budget = bytes;
    m_impl->balanceMemory();
    return Status::Ok();
}
uint64_t Renderer::memoryBudget() const { return m_impl->budget; }

const Scene& Renderer::scene() const { return m_impl->scene; }
Dims3 Renderer::dims() const { return m_impl->source ? m_impl->source->dims() : Dims3{}; }
uint32_t Renderer::levels() const { return m_impl->source ? m_impl->source->levels() : 0u; }
std::pair<double, double> Renderer::valueRange() const {
    return m_impl->source ? m_impl->source->valueRange() : std::pair<double, double>{0, 1};
}
void Renderer::dropTiles() { m_impl->tileCache->dropAll(); }

void Renderer::setBrickRegion(const std::optional<BrickRegion>& region) {
    const auto& was = m_impl->region;
    const bool same = region.has_value() == was.has_value() &&
                      (!region || (region->lo == was->lo && region->hi == was->hi));
    m_impl->region = region;
    if (!same) m_impl->regionSent = false;
}

Result<Dims3> Renderer::brickGrid(uint32_t level) const {
    if (!m_impl->source) return invalidArgument("renderer: no scene set");
    if (level >= m_impl->source->levels())
        return invalidArgument("renderer: level " + std::to_string(level) + " of " +
                               std::to_string(m_impl->source->levels()));
    const int64_t B = m_impl->source->brickSize();
    const Dims3 d = m_impl->source->levelDims(level);
    return Dims3{(d.x + B - 1) / B, (d.y + B - 1) / B, (d.z + B - 1) / B};
}

Result<std::vector<size_t>> Renderer::slabsFrontToBack(const std::vector<BrickRegion>& slabs,
                                                       int axis) const {
    const Impl& m = *m_impl;
    if (!m.haveView || !m.source) return invalidArgument("renderer: no frame rendered yet");
    if (axis < 0 || axis > 2) return invalidArgument("renderer: axis must be 0, 1 or 2");
    // The eye (or, orthographic, the side the view comes from) in the last frame's level voxel
    // space; a ray moves monotonically along the axis, so slabs nearer the eye along it lie in
    // front, and slabs on opposite sides of the eye never share a ray (any order between them).
    const double B = double(m.source->brickSize());
    const double eye = m.lastSpace.toVoxel(m.lastView.eye)[axis];
    const double fwd = m.lastSpace.dirToVoxel(m.lastView.fwd)[axis];
    std::vector<double> dist(slabs.size());
    for (size_t i = 0; i < slabs.size(); ++i) {
        // A brick owns cells [lo B - 0.5, hi B - 0.5) of sample positions along the axis.
        const double lo = double(slabs[i].lo[size_t(axis)]) * B - 0.5;
        const double hi = double(slabs[i].hi[size_t(axis)]) * B - 0.5;
        if (m.lastView.ortho)
            dist[i] = fwd > 0 ? lo : -hi;
        else
            dist[i] = eye < lo ? lo - eye : (eye > hi ? eye - hi : 0.0);
    }
    std::vector<size_t> order(slabs.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return dist[a] < dist[b]; });
    return order;
}
ClContext& Renderer::context() { return *m_impl->ctx; }
CachePool& Renderer::cache() { return *m_impl->pool; }

Result<FrameStats> Renderer::render(float* rgba, Alpha alpha) {
    return m_impl->render(rgba, alpha);
}

Result<PrefetchStats> Renderer::prefetchView(const Camera& camera, uint64_t maxBytes) {
    return m_impl->prefetchView(camera, maxBytes);
}

Result<FrameStats> Renderer::renderRgba8(uint8_t* rgba) {
    const size_t n = size_t(m_impl->scene.image.width) * size_t(m_impl->scene.image.height);
    std::vector<float> f(n * 4);
    VS_ASSIGN_OR_RETURN(FrameStats st, render(f.data(), Alpha::kStraight));
    for (size_t i = 0; i < n; ++i) {
        const float a = f[4 * i + 3];
        for (int c = 0; c < 3; ++c) {
            const float v = f[4 * i + c];
            rgba[4 * i + c] = uint8_t(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f));
        }
        rgba[4 * i + 3] = uint8_t(std::lround(std::clamp(a, 0.0f, 1.0f) * 255.0f));
    }
    return st;
}

Camera fitCamera(const Dims3& dims, const std::array<double, 3>& spacing,
                 const std::array<double, 3>& origin, double aspect) {
    const Vec3 ext =
        Vec3(double(dims.x - 1), double(dims.y - 1), double(dims.z - 1)) * vec(spacing);
    const Vec3 centre = vec(origin) + ext * 0.5;
    const double radius = std::max(glm::length(ext) * 0.5, 1e-9);
    Camera c;
    c.fovDegrees = 30.0;
    const double half = c.fovDegrees * M_PI / 360.0;
    const double fit = std::min(std::tan(half), std::tan(half) * aspect);
    const double dist = radius / std::sin(std::atan(fit)) * 1.05;
    const Vec3 dir = glm::normalize(Vec3(0.6, -0.45, 0.65));
    const Vec3 eye = centre + dir * dist;
    c.eye = {eye.x, eye.y, eye.z};
    c.center = {centre.x, centre.y, centre.z};
    c.up = {0, 0, 1};
    c.autoFit = false;
    return c;
}

}  // namespace vs::render
