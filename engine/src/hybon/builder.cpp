// The streaming HYBON builder: level-0 slabs in; each level keeps a host window of consecutive
// z-slices that the device reads in place. Per slab, vs_hybon_plane_stats gives every brick
// plane's range, code span and moments, one vs_hybon_downsample launch produces every coarse slice
// the window allows, and the host cuts bricks while the device computes: whole brick layers
// gathered and written in large pieces when a layer fits in the memory budget, else plane by plane.
#include "volstream/hybon/builder.h"

#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "volstream/kernels/shared/hybon.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/context.h"
#include "volstream/cl/launch.h"
#include "volstream/hybon/reference.h"

namespace vs::hybon {
namespace {

using io::HybonRecord;

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
constexpr size_t kGroupX = 8, kGroupY = 4;
/// The kernel is specialised per filter (constant tap counts unroll and vectorise).
constexpr const char* kFilterOptions[3] = {"-DVS_HYBON_FILTER=0", "-DVS_HYBON_FILTER=1",
                                           "-DVS_HYBON_FILTER=2"};

int64_t slabSlices(const Dims3& dims, const BuildOptions& o);
uint64_t layerChunkBytes(const BuildOptions& o);
bool layerModeFits(const Dims3& dims, const BuildOptions& o);

bool isPow2(uint32_t v) { return v && (v & (v - 1)) == 0; }

/// Count, mean and M2 of a set of samples; merged with Chan et al.'s pairwise formula, which has
/// no catastrophic cancellation (no Σx² anywhere).
struct Moments {
    double count = 0, mean = 0, m2 = 0;
    void merge(const Moments& o) {
        if (o.count == 0) return;
        if (count == 0) {
            *this = o;
            return;
        }
        const double n = count + o.count, d = o.mean - mean;
        mean += d * (o.count / n);
        m2 += o.m2 + d * d * (count * o.count / n);
        count = n;
    }
    double sigma() const { return count > 0 ? std::sqrt(std::max(0.0, m2 / count)) : 0.0; }
};

/// Window memory: not zero-filled, and 2 MiB-aligned with a huge-page hint. The windows are
/// written by pread and the device before anything reads them, and in this VM faulting in
/// 4 KiB pages cost more than filling them (12% of a 512³ build went to growing std::vectors).
class HostFloats {
  public:
    float* data() { return m_p.get(); }
    const float* data() const { return m_p.get(); }
    size_t size() const { return m_size; }
    /// Grows to at least n floats, keeping the contents; never shrinks.
    void resize(size_t n) {
        if (n <= m_size) return;
        constexpr size_t kAlign = size_t(2) << 20;
        const size_t bytes = (n * sizeof(float) + kAlign - 1) / kAlign * kAlign;
        float* p = static_cast<float*>(std::aligned_alloc(kAlign, bytes));
        VS_CHECK(p != nullptr);
        (void)::madvise(p, bytes, MADV_HUGEPAGE);  // a hint: failure only costs speed
        if (m_size) std::memcpy(p, m_p.get(), m_size * sizeof(float));
        m_p.reset(p);
        m_size = bytes / sizeof(float);
    }

  private:
    struct Free {
        void operator()(float* p) const { std::free(p); }
    };
    std::unique_ptr<float, Free> m_p;
    size_t m_size = 0;
};

/// Threads kept for the whole build: bricks are gathered once per 1 MiB chunk, and starting
/// threads per chunk cost about 0.5 s of a 512³ build (790 clone3 calls with their stacks).
class WorkerPool {
  public:
    explicit WorkerPool(unsigned threads) : m_size(std::max(1u, threads)) {
        for (unsigned t = 1; t < m_size; ++t) m_workers.emplace_back([this, t] { loop(t); });
    }
    ~WorkerPool() {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            m_stop = true;
        }
        m_wake.notify_all();
        for (auto& w : m_workers) w.join();
    }
    unsigned size() const { return m_size; }
    /// Runs f(t) for every t in [0, size()), t = 0 on the caller, and waits for all of them.
    void run(const std::function<void(unsigned)>& f) {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            m_job = &f;
            m_pending = m_size - 1;
            ++m_generation;
        }
        m_wake.notify_all();
        f(0);
        std::unique_lock<std::mutex> lock(m_mutex);
        m_done.wait(lock, [&] { return m_pending == 0; });
        m_job = nullptr;
    }

  private:
    void loop(unsigned t) {
        uint64_t seen = 0;
        std::unique_lock<std::mutex> lock(m_mutex);
        for (;;) {
            m_wake.wait(lock, [&] { return m_stop || m_generation != seen; });
            if (m_stop) return;
            seen = m_generation;
            const auto* job = m_job;
            lock.unlock();
            (*job)(t);
            lock.lock();
            if (--m_pending == 0) m_done.notify_all();
        }
    }
    const unsigned m_size;
    std::vector<std::thread> m_workers;
    std::mutex m_mutex;
    std::condition_variable m_wake, m_done;
    const std::function<void(unsigned)>* m_job = nullptr;
    uint64_t m_generation = 0;
    unsigned m_pending = 0;
    bool m_stop = false;
};

/// What the builder remembers of every brick until the index is written.
struct BrickInfo {
    uint64_t offset = 0, stored = 0, checksum = 0;
    bool written = false, raw = false;
    float mn = INFINITY, mx = -INFINITY;  // μ over stored voxels
    double spanLo = INFINITY, spanHi = -INFINITY;
    int64_t ownedValid = 0, ownedTotal = 0;  // owned = not overlap
    Moments agg;                             // of the level-0 samples in the extent
    double aggMin = INFINITY, aggMax = -INFINITY;
};

/// One brick of the layer being cut.
struct BrickAcc {
    uint64_t slot = 0;
    std::vector<float> staging;  // compressed codecs: the payload so far
};

struct Level {
    uint32_t index = 0;
    Dims3 dims, grid;
    Dims3 childDims;  // dims of the level below, unused at 0
    std::vector<BrickInfo> bricks;
    int64_t layer = -1;
    std::vector<BrickAcc> acc;  // grid.x * grid.y while a layer is open
    // Window: this level's slices [winZ0, winZ0 + winCount), x fastest; σ only above level 0.
    HostFloats winMu, winSigma;
    int64_t winZ0 = 0, winCount = 0;
    // Downsampling towards index + 1:
    ClBuffer outMu, outSigma;  // device outputs, outSlices coarse slices each
    int64_t outSlices = 0;
    int64_t nextCoarse = 0;
    std::vector<float> plane;  // one brick's plane being gathered (plane mode)
    int64_t nextLayer = 0;     // layer mode: the next brick layer to cut
    ClBuffer statsOut;         // vs_hybon_plane_stats output
    int64_t statsSlices = 0;
    std::vector<VsHybonPlaneStats> stats;
};

/// Extra slices around a brick layer the normals' z differences read.
int64_t normalHalo(const BuildOptions& o) { return o.normals ? 1 : 0; }

class Builder {
  public:
    Builder(ClContext& ctx, const Dims3& dims, const BuildOptions& o, io::HybonWriter& writer)
        : m_ctx(ctx), m_dims(dims), m_opt(o), m_writer(writer), m_taps(filterTaps(o.filter)) {}

    Status init();
    /// Room for `slices` more level-0 slices at the end of level 0's window.
    float* level0Room(int64_t slices) { return room(m_L[0], slices).first; }
    /// The `nz` level-0 slices from z0 just written at level0Room(): background and non-finite
    /// samples become NaN, then they go through every level.
    Status pushLevel0(int64_t z0, int64_t nz);
    Result<BuildSummary> finish(const std::string& outPath);

  private:
    std::pair<float*, float*> room(Level& L, int64_t slices);
    Status pushSlab(uint32_t n, int64_t z0, int64_t nz);
    Status cutSlice(Level& L, int64_t z, const float* mu, const float* sigma);
    Status addToLayer(Level& L, int64_t layer, int64_t z, const float* mu, const float* sigma);
    Status openLayer(Level& L, int64_t layer);
    Status closeLayer(Level& L);
    void mergePlaneStats(Level& L, int64_t z0, int64_t nz);
    Status cutLayer(Level& L, int64_t layer);
    Status layerNormals(Level& L, int64_t layer);
    void aggregateAndCollapse(std::vector<HybonRecord>& records, BuildSummary& s);

    ClContext& m_ctx;
    Dims3 m_dims;
    BuildOptions m_opt;
    io::HybonWriter& m_writer;
    FilterTaps m_taps;
    uint32_t m_levels = 1, m_root = 0;
    std::vector<Level> m_L;
    uint64_t m_nonFinite = 0, m_background = 0;
    double m_min = INFINITY, m_max = -INFINITY;
    unsigned m_threads = 1;
    bool m_layerMode = false;         // whole brick layers stay in the windows (see layerModeFits)
    std::vector<uint8_t> m_chunk;     // layer mode: bricks gathered for one write
    std::vector<uint16_t> m_normals;  // --normals: the layer being cut
    ClBuffer m_normalsOut;
    std::unique_ptr<WorkerPool> m_pool;
};

Status Builder::init() {
    m_levels = io::hybonLevelCount(m_dims);
    m_root = io::hybonRootLevel(m_dims, m_opt.brickSize);
    m_threads = m_opt.threads > 0 ? unsigned(m_opt.threads)
                                  : std::max(1u, std::thread::hardware_concurrency());
    m_layerMode = layerModeFits(m_dims, m_opt);
    m_pool = std::make_unique<WorkerPool>(m_threads);
    m_L.resize(m_levels);
    for (uint32_t n = 0; n < m_levels; ++n) {
        Level& L = m_L[n];
        L.index = n;
        L.dims = io::hybonLevelDims(m_dims, n);
        L.grid = io::hybonBrickGrid(m_dims, n, m_opt.brickSize);
        L.bricks.resize(static_cast<size_t>(L.grid.count()));
        const int64_t B = m_opt.brickSize;
        auto owned = [&](int64_t b, int64_t d) { return std::min(d, (b + 1) * B) - b * B; };
        for (int64_t bz = 0; bz < L.grid.z; ++bz)
            for (int64_t by = 0; by < L.grid.y; ++by)
                for (int64_t bx = 0; bx < L.grid.x; ++bx)
                    L.bricks[static_cast<size_t>((bz * L.grid.y + by) * L.grid.x + bx)].ownedTotal =
                        owned(bx, L.dims.x) * owned(by, L.dims.y) * owned(bz, L.dims.z);
        const size_t B1 = m_opt.brickSize + 1;
        L.plane.resize(B1 * B1 * 2);
        // The window's largest extent (as plannedBuildMemory counts it), allocated once.
        const int64_t S = slabSlices(m_dims, m_opt) + 1;
        const int64_t incoming = (n < 62 ? (S + (int64_t(1) << n) - 1) >> n : 1) + 2;
        const int64_t kept = m_taps.count + (m_layerMode ? B + 1 + 2 * normalHalo(m_opt) : 0);
        const size_t slices = static_cast<size_t>(std::min(L.dims.z, incoming + kept));
        L.winMu.resize(slices * static_cast<size_t>(L.dims.sliceCount()));
        if (n > 0) L.winSigma.resize(slices * static_cast<size_t>(L.dims.sliceCount()));
    }
    return Status::Ok();
}

std::pair<float*, float*> Builder::room(Level& L, int64_t slices) {
    // Keep only the slices the next coarse slice's taps still reach.
    int64_t keepFrom = L.index + 1 < m_levels
                           ? std::max<int64_t>(0, 2 * L.nextCoarse + m_taps.first)
                           : L.winZ0 + L.winCount;
    // Layer mode also keeps the brick layer being completed (its first slice on).
    if (m_layerMode)
        keepFrom = std::min<int64_t>(
            keepFrom, std::max<int64_t>(0, L.nextLayer * m_opt.brickSize - normalHalo(m_opt)));
    const int64_t drop = std::clamp<int64_t>(keepFrom - L.winZ0, 0, L.winCount);
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const bool sigma = L.index > 0;
    if (drop > 0) {
        const size_t from = static_cast<size_t>(drop) * slice;
        const size_t keep = static_cast<size_t>(L.winCount - drop) * slice;
        std::memmove(L.winMu.data(), L.winMu.data() + from, keep * sizeof(float));
        if (sigma) std::memmove(L.winSigma.data(), L.winSigma.data() + from, keep * sizeof(float));
        L.winZ0 += drop;
        L.winCount -= drop;
    }
    if (L.winCount == 0) L.winZ0 = keepFrom;
    const size_t need = static_cast<size_t>(L.winCount + slices) * slice;
    if (L.winMu.size() < need) L.winMu.resize(need);
    if (sigma && L.winSigma.size() < need) L.winSigma.resize(need);
    const size_t at = static_cast<size_t>(L.winCount) * slice;
    return {L.winMu.data() + at, sigma ? L.winSigma.data() + at : nullptr};
}

Status Builder::pushLevel0(int64_t z0, int64_t nz) {
    Level& L = m_L[0];
    VS_CHECK_EQ(z0, L.winZ0 + L.winCount);
    const size_t count = static_cast<size_t>(nz * m_dims.sliceCount());
    float* s = L.winMu.data() + static_cast<size_t>(L.winCount * m_dims.sliceCount());
    // Branch-free: the common case (all finite, no background) costs one compare per sample.
    uint64_t nonFinite = 0, background = 0;
    const bool hasBg = m_opt.background && double(float(*m_opt.background)) == *m_opt.background;
    const float bg = hasBg ? float(*m_opt.background) : 0.0f;
    for (size_t i = 0; i < count; ++i) {
        uint32_t u;
        std::memcpy(&u, s + i, sizeof(u));
        const bool bad = (u & 0x7f800000u) == 0x7f800000u;
        const bool isBg = hasBg && !bad && s[i] == bg;
        nonFinite += bad;
        background += isBg;
        if (bad | isBg) s[i] = kNaNf;
    }
    m_nonFinite += nonFinite;
    m_background += background;
    L.winCount += nz;
    return pushSlab(0, z0, nz);
}

Status Builder::pushSlab(uint32_t n, int64_t z0, int64_t nz) {
    Level& L = m_L[n];
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const float* winMu = L.winMu.data();
    const float* winSigma = n > 0 ? L.winSigma.data() : nullptr;
    // The coarse slices whose taps are all present once this slab is in: one launch for all.
    int64_t first = L.nextCoarse, count = 0;
    if (n + 1 < m_levels) {
        const Dims3 c = io::hybonHalf(L.dims);
        const int64_t have = z0 + nz - 1;
        while (first + count < c.z &&
               std::min<int64_t>(2 * (first + count) + m_taps.first + m_taps.count - 1,
                                 L.dims.z - 1) <= have)
            ++count;
    }
    // The device reads the window in place (CL_MEM_USE_HOST_PTR: no copy on CPU devices); the
    // buffers are made for this push, after the host wrote the window, and dropped before the
    // host changes it again (the host only reads it meanwhile).
    ClBuffer inMu, inSigma;
    const size_t inBytes = static_cast<size_t>(L.winCount) * slice * sizeof(float);
    VS_ASSIGN_OR_RETURN(inMu, ClBuffer::wrapHost(m_ctx, winMu, inBytes));
    if (winSigma) {
        VS_ASSIGN_OR_RETURN(inSigma, ClBuffer::wrapHost(m_ctx, winSigma, inBytes));
    }
    const ClBuffer& sig = winSigma ? inSigma : inMu;

    // 1. Brick statistics of the new slices, first in the in-order queue.
    const size_t planes = static_cast<size_t>(L.grid.x * L.grid.y * nz);
    if (L.statsSlices < nz) {
        VS_ASSIGN_OR_RETURN(L.statsOut, ClBuffer::create(m_ctx, planes * sizeof(VsHybonPlaneStats),
                                                         BufferAccess::kWriteOnly));
        L.statsSlices = nz;
    }
    L.stats.resize(planes);
    VsHybonStatsParams sp{};
    sp.dimX = static_cast<vs_u32>(L.dims.x);
    sp.dimY = static_cast<vs_u32>(L.dims.y);
    sp.gridX = static_cast<vs_u32>(L.grid.x);
    sp.gridY = static_cast<vs_u32>(L.grid.y);
    sp.brick = m_opt.brickSize;
    sp.firstSlice = static_cast<vs_u32>(z0 - L.winZ0);
    sp.slices = static_cast<vs_u32>(nz);
    sp.hasSigma = n > 0 ? 1u : 0u;
    sp.codeSigmas = io::kHybonCodeSigmas;
    ClEvent statsReady;
    VS_RETURN_IF_ERROR(launch(m_ctx, KernelName{"hybon_stats", "vs_hybon_plane_stats"},
                              NDRange(size_t(L.grid.y), size_t(nz)), NDRange(1, 1), inMu, sig, sp,
                              L.statsOut));
    VS_RETURN_IF_ERROR(L.statsOut.downloadAsync(L.stats.data(), planes * sizeof(VsHybonPlaneStats),
                                                0, &statsReady));

    // 2. The coarse slices.
    ClEvent ready;
    if (count > 0) {
        Level& C = m_L[n + 1];
        const Dims3 c = io::hybonHalf(L.dims);
        const size_t cSlice = static_cast<size_t>(c.sliceCount());
        VS_CHECK_EQ(first, C.winZ0 + C.winCount);
        auto [dstMu, dstSigma] = room(C, count);
        VS_CHECK_EQ(C.winZ0 + C.winCount, first);
        if (L.outSlices < count) {
            const size_t bytes = cSlice * static_cast<size_t>(count) * sizeof(float);
            VS_ASSIGN_OR_RETURN(L.outMu, ClBuffer::create(m_ctx, bytes, BufferAccess::kWriteOnly));
            VS_ASSIGN_OR_RETURN(L.outSigma,
                                ClBuffer::create(m_ctx, bytes, BufferAccess::kWriteOnly));
            L.outSlices = count;
        }
        VsHybonDownParams p{};
        p.fineX = static_cast<vs_u32>(L.dims.x);
        p.fineY = static_cast<vs_u32>(L.dims.y);
        p.fineZ = static_cast<vs_u32>(L.dims.z);
        p.coarseX = static_cast<vs_u32>(c.x);
        p.coarseY = static_cast<vs_u32>(c.y);
        p.fineZ0 = static_cast<vs_u32>(L.winZ0);
        p.coarseZ0 = static_cast<vs_u32>(first);
        p.hasSigma = n > 0 ? 1u : 0u;
        p.filter = static_cast<vs_u32>(m_opt.filter);
        p.slices = static_cast<vs_u32>(count);
        const int64_t needFrom = std::max<int64_t>(0, 2 * first + m_taps.first);
        VS_CHECK_LE(L.winZ0, needFrom);
        // One fixed work-group shape for every level: PoCL vectorises along x and compiles one
        // work-group function per local size, so small levels reuse it (extra items exit).
        const size_t lx = kGroupX, ly = kGroupY;
        const size_t items = (static_cast<size_t>(c.x) + 7) / 8;  // 8 columns per work-item
        const size_t gx = (items + lx - 1) / lx * lx;
        const size_t rows = VS_HYBON_ROWS_PER_ITEM(static_cast<int>(m_opt.filter));
        const size_t gy = ((static_cast<size_t>(c.y) + rows - 1) / rows + ly - 1) / ly * ly;
        VS_RETURN_IF_ERROR(launch(m_ctx,
                                  KernelName{"hybon_downsample", "vs_hybon_downsample",
                                             kFilterOptions[static_cast<int>(m_opt.filter)]},
                                  NDRange(gx, gy), NDRange(lx, ly), inMu, sig, p, L.outMu,
                                  L.outSigma));
        const size_t outBytes = cSlice * static_cast<size_t>(count) * sizeof(float);
        VS_RETURN_IF_ERROR(L.outMu.downloadAsync(dstMu, outBytes));
        VS_RETURN_IF_ERROR(L.outSigma.downloadAsync(dstSigma, outBytes, 0, &ready));
    }
    auto wait = [&](ClEvent& e, const char* what) -> Status {
        cl_event ev = e.get();
        if (clWaitForEvents(1, &ev) != CL_SUCCESS)
            return internalError("hybon build: " + std::string(what) + " of level " +
                                 std::to_string(n) + " failed on the device");
        return Status::Ok();
    };
    // 3. Statistics into the bricks, then cut this level's bricks while the device downsamples.
    Status cut = wait(statsReady, "brick statistics");
    if (cut.ok()) mergePlaneStats(L, z0, nz);
    if (cut.ok() && m_layerMode) {
        const int64_t have = z0 + nz - 1, B = m_opt.brickSize;
        while (cut.ok() && L.nextLayer < L.grid.z &&
               std::min<int64_t>((L.nextLayer + 1) * B + normalHalo(m_opt), L.dims.z - 1) <= have)
            cut = cutLayer(L, L.nextLayer++);
    } else {
        for (int64_t z = z0; z < z0 + nz && cut.ok(); ++z) {
            const size_t at = static_cast<size_t>(z - L.winZ0) * slice;
            cut = cutSlice(L, z, winMu + at, winSigma ? winSigma + at : nullptr);
        }
    }
    if (count == 0) {
        // The in-order queue: nothing of this push is still running once the stats are in.
        VS_RETURN_IF_ERROR(cut);
        return m_ctx.profiler().collect(false);
    }
    // The last download done means the launch and the first download are.
    Status done = wait(ready, "downsampling");
    if (done.ok()) done = m_ctx.profiler().collect(false);
    VS_RETURN_IF_ERROR(cut);
    VS_RETURN_IF_ERROR(done);
    inMu = ClBuffer();
    inSigma = ClBuffer();
    m_L[n + 1].winCount += count;
    L.nextCoarse += count;
    return pushSlab(n + 1, first, count);
}

void Builder::mergePlaneStats(Level& L, int64_t z0, int64_t nz) {
    const int64_t B = m_opt.brickSize;
    const size_t perSlice = static_cast<size_t>(L.grid.x * L.grid.y);
    const bool level0 = L.index == 0;
    auto merge = [&](BrickInfo& info, const VsHybonPlaneStats& st, bool owned) {
        info.mn = std::min(info.mn, st.mn);
        info.mx = std::max(info.mx, st.mx);
        info.spanLo = std::min(info.spanLo, double(st.lo));
        info.spanHi = std::max(info.spanHi, double(st.hi));
        if (!owned || st.valid == 0) return;
        info.ownedValid += st.valid;
        if (!level0) return;
        Moments pl;
        pl.count = double(st.valid);
        pl.mean = double(st.mean);
        pl.m2 = double(st.sigma) * double(st.sigma) * pl.count;
        info.agg.merge(pl);
        info.aggMin = std::min(info.aggMin, double(st.mn));
        info.aggMax = std::max(info.aggMax, double(st.mx));
    };
    for (int64_t s = 0; s < nz; ++s) {
        const int64_t z = z0 + s, layer = z / B;
        const VsHybonPlaneStats* row = L.stats.data() + static_cast<size_t>(s) * perSlice;
        BrickInfo* own = L.bricks.data() + static_cast<size_t>(layer) * perSlice;
        // A slice that starts a layer is also the overlap plane of the layer below.
        BrickInfo* below = z % B == 0 && z > 0 ? own - perSlice : nullptr;
        for (size_t i = 0; i < perSlice; ++i) {
            merge(own[i], row[i], true);
            if (below) merge(below[i], row[i], false);
        }
    }
}

Status Builder::layerNormals(Level& L, int64_t layer) {
    const int64_t B = m_opt.brickSize;
    const int64_t z0 = layer * B, z1 = std::min<int64_t>((layer + 1) * B + 1, L.dims.z);
    VS_CHECK(L.winZ0 <= std::max<int64_t>(0, z0 - 1) &&
             L.winZ0 + L.winCount >= std::min<int64_t>(z1 + 1, L.dims.z));
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const size_t count = static_cast<size_t>(z1 - z0) * slice;
    m_normals.resize(count);
    if (m_normalsOut.size() < count * sizeof(uint16_t)) {
        VS_ASSIGN_OR_RETURN(m_normalsOut, ClBuffer::create(m_ctx, count * sizeof(uint16_t),
                                                           BufferAccess::kWriteOnly));
    }
    VS_ASSIGN_OR_RETURN(
        ClBuffer in, ClBuffer::wrapHost(m_ctx, L.winMu.data(),
                                        static_cast<size_t>(L.winCount) * slice * sizeof(float)));
    VsHybonNormalParams p{};
    p.dimX = static_cast<vs_u32>(L.dims.x);
    p.dimY = static_cast<vs_u32>(L.dims.y);
    p.dimZ = static_cast<vs_u32>(L.dims.z);
    p.winZ0 = static_cast<vs_u32>(L.winZ0);
    p.winCount = static_cast<vs_u32>(L.winCount);
    p.z0 = static_cast<vs_u32>(z0);
    p.slices = static_cast<vs_u32>(z1 - z0);
    p.invSpacingX = static_cast<float>(1.0 / m_opt.spacing[0]);
    p.invSpacingY = static_cast<float>(1.0 / m_opt.spacing[1]);
    p.invSpacingZ = static_cast<float>(1.0 / m_opt.spacing[2]);
    VS_RETURN_IF_ERROR(launch(m_ctx, KernelName{"hybon_normals", "vs_hybon_normals"},
                              NDRange(size_t(L.dims.x), size_t(L.dims.y), size_t(z1 - z0)),
                              NDRange(), in, p, m_normalsOut));
    // A blocking read: the in-order queue also finishes any downsampling launched before.
    return m_normalsOut.download(m_normals.data(), count * sizeof(uint16_t));
}

Status Builder::cutLayer(Level& L, int64_t layer) {
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const bool sigma = L.index > 0;
    const size_t n = static_cast<size_t>(L.grid.x * L.grid.y);
    BrickInfo* infos = L.bricks.data() + static_cast<size_t>(layer) * n;
    const int64_t winEnd = L.winZ0 + L.winCount;
    const bool normals = m_opt.normals;
    const int64_t layerZ0 = layer * int64_t(m_opt.brickSize);
    if (normals) VS_RETURN_IF_ERROR(layerNormals(L, layer));
    // Gather bricks in file order into one buffer, up to a chunk size, and write it at once.
    const size_t chunkCap = static_cast<size_t>(layerChunkBytes(m_opt));
    std::vector<size_t> idx, at;
    std::vector<std::vector<uint8_t>> enc;
    std::vector<Status> st;
    size_t i = 0;
    while (i < n) {
        idx.clear();
        at.clear();
        size_t bytes = 0;
        for (; i < n; ++i) {
            if (infos[i].ownedValid == 0) continue;  // a background leaf: nothing to store
            const int64_t bx = int64_t(i) % L.grid.x, by = int64_t(i) / L.grid.x;
            const size_t b = static_cast<size_t>(io::hybonPayloadBytes(
                io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize), L.index, normals));
            if (!idx.empty() && bytes + b > chunkCap) break;
            idx.push_back(i);
            at.push_back(bytes);
            bytes += b;
        }
        if (idx.empty()) break;
        // codec none: gathered straight into a buffer the writer thread takes over.
        std::vector<uint8_t> direct;
        uint8_t* chunk = nullptr;
        if (m_opt.codec == io::Codec::kNone) {
            direct = m_writer.queueBuffer(bytes);
            direct.resize(bytes);
            chunk = direct.data();
        } else {
            if (m_chunk.size() < bytes) m_chunk.resize(bytes);
            chunk = m_chunk.data();
        }
        enc.assign(m_opt.codec == io::Codec::kNone ? 0 : idx.size(), {});
        st.assign(idx.size(), Status::Ok());
        std::vector<uint64_t> sums(idx.size());
        auto work = [&](size_t t, size_t stride) {
            for (size_t j = t; j < idx.size(); j += stride) {
                const int64_t bx = int64_t(idx[j]) % L.grid.x, by = int64_t(idx[j]) / L.grid.x;
                const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
                VS_CHECK(box.lo.z >= L.winZ0 && box.hi.z <= winEnd);
                const size_t w = static_cast<size_t>(box.hi.x - box.lo.x);
                float* out = reinterpret_cast<float*>(chunk + at[j]);
                for (int64_t z = box.lo.z; z < box.hi.z; ++z) {
                    const size_t zs = static_cast<size_t>(z - L.winZ0) * slice;
                    for (int plane = 0; plane < (sigma ? 2 : 1); ++plane) {
                        const float* src = (plane ? L.winSigma.data() : L.winMu.data()) + zs;
                        for (int64_t y = box.lo.y; y < box.hi.y; ++y, out += w)
                            std::memcpy(out, src + size_t(y) * size_t(L.dims.x) + size_t(box.lo.x),
                                        w * sizeof(float));
                    }
                    if (normals) {
                        const uint16_t* src =
                            m_normals.data() + static_cast<size_t>(z - layerZ0) * slice;
                        auto* o16 = reinterpret_cast<uint16_t*>(out);
                        for (int64_t y = box.lo.y; y < box.hi.y; ++y, o16 += w)
                            std::memcpy(o16, src + size_t(y) * size_t(L.dims.x) + size_t(box.lo.x),
                                        w * sizeof(uint16_t));
                        out = reinterpret_cast<float*>(o16);
                    }
                }
                const size_t len = (j + 1 < idx.size() ? at[j + 1] : bytes) - at[j];
                if (m_opt.codec == io::Codec::kNone)
                    sums[j] = io::checksum64(chunk + at[j], len);
                else
                    st[j] = io::encodePayload(m_opt.codec, chunk + at[j], len, enc[j]);
            }
        };
        m_pool->run([&](unsigned t) { work(t, m_pool->size()); });
        if (m_opt.codec == io::Codec::kNone) {
            VS_ASSIGN_OR_RETURN(const uint64_t base, m_writer.appendQueued(std::move(direct)));
            for (size_t j = 0; j < idx.size(); ++j) {
                BrickInfo& info = infos[idx[j]];
                info.offset = base + at[j];
                info.stored = (j + 1 < idx.size() ? at[j + 1] : bytes) - at[j];
                info.checksum = sums[j];
                info.written = true;
            }
            continue;
        }
        for (size_t j = 0; j < idx.size(); ++j) {
            VS_RETURN_IF_ERROR(st[j]);
            BrickInfo& info = infos[idx[j]];
            const size_t rawBytes = (j + 1 < idx.size() ? at[j + 1] : bytes) - at[j];
            if (enc[j].size() >= rawBytes) {
                enc[j].assign(chunk + at[j], chunk + at[j] + rawBytes);
                info.raw = true;
            }
            info.stored = enc[j].size();
            info.checksum = io::checksum64(enc[j].data(), enc[j].size());
            VS_ASSIGN_OR_RETURN(info.offset, m_writer.appendQueued(std::move(enc[j])));
            info.written = true;
        }
    }
    return Status::Ok();
}

Status Builder::cutSlice(Level& L, int64_t z, const float* mu, const float* sigma) {
    const int64_t B = m_opt.brickSize;
    // Slice z belongs to layer z / B; when it starts a layer it is also the overlap slice of the
    // layer before, which it completes.
    const int64_t layer = z / B;
    if (z % B == 0 && z > 0) {
        VS_RETURN_IF_ERROR(addToLayer(L, layer - 1, z, mu, sigma));
        VS_RETURN_IF_ERROR(closeLayer(L));
    }
    if (L.layer != layer) VS_RETURN_IF_ERROR(openLayer(L, layer));
    VS_RETURN_IF_ERROR(addToLayer(L, layer, z, mu, sigma));
    if (z == L.dims.z - 1) VS_RETURN_IF_ERROR(closeLayer(L));
    return Status::Ok();
}

Status Builder::openLayer(Level& L, int64_t layer) {
    L.layer = layer;
    L.acc.assign(static_cast<size_t>(L.grid.x * L.grid.y), BrickAcc{});
    for (int64_t by = 0; by < L.grid.y; ++by)
        for (int64_t bx = 0; bx < L.grid.x; ++bx) {
            const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
            BrickAcc& a = L.acc[static_cast<size_t>(by * L.grid.x + bx)];
            const uint64_t bytes = io::hybonPayloadBytes(box, L.index, false);
            if (m_opt.codec == io::Codec::kNone)
                a.slot = m_writer.reserve(bytes);
            else
                a.staging.reserve(bytes / sizeof(float));
        }
    return Status::Ok();
}

Status Builder::addToLayer(Level& L, int64_t layer, int64_t z, const float* mu,
                           const float* sigma) {
    (void)z;  // the statistics came from the device (mergePlaneStats)
    for (int64_t by = 0; by < L.grid.y; ++by)
        for (int64_t bx = 0; bx < L.grid.x; ++bx) {
            const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
            const int64_t w = box.hi.x - box.lo.x, h = box.hi.y - box.lo.y;
            BrickAcc& a = L.acc[static_cast<size_t>(by * L.grid.x + bx)];
            float* pm = L.plane.data();
            float* ps = pm + w * h;
            for (int64_t y = 0; y < h; ++y) {
                const size_t src = static_cast<size_t>((box.lo.y + y) * L.dims.x + box.lo.x);
                std::memcpy(pm + y * w, mu + src, static_cast<size_t>(w) * sizeof(float));
                if (sigma)
                    std::memcpy(ps + y * w, sigma + src, static_cast<size_t>(w) * sizeof(float));
            }
            const size_t count = static_cast<size_t>(w * h) * (sigma ? 2 : 1);
            if (m_opt.codec == io::Codec::kNone)
                VS_RETURN_IF_ERROR(m_writer.writeNext(a.slot, pm, count * sizeof(float)));
            else
                a.staging.insert(a.staging.end(), pm, pm + count);
        }
    return Status::Ok();
}

Status Builder::closeLayer(Level& L) {
    if (L.layer < 0) return Status::Ok();
    const int64_t layer = L.layer;
    const size_t n = L.acc.size();
    auto infoOf = [&](size_t i) -> BrickInfo& {
        return L.bricks[static_cast<size_t>(layer * L.grid.y * L.grid.x) + i];
    };
    if (m_opt.codec == io::Codec::kNone) {
        for (size_t i = 0; i < n; ++i) {
            VS_ASSIGN_OR_RETURN(auto oc, m_writer.finishSlot(L.acc[i].slot));
            BrickInfo& info = infoOf(i);
            info.offset = oc.first;
            info.checksum = oc.second;
            const int64_t bx = int64_t(i) % L.grid.x, by = int64_t(i) / L.grid.x;
            info.stored = io::hybonPayloadBytes(
                io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize), L.index, false);
            info.written = true;
        }
    } else {
        // Compress in parallel; write in brick order.
        std::vector<std::vector<uint8_t>> enc(n);
        std::vector<Status> st(n);
        auto work = [&](size_t t) {
            for (size_t i = t; i < n; i += m_pool->size()) {
                if (infoOf(i).ownedValid == 0) continue;  // a background leaf: nothing to store
                const auto& s = L.acc[i].staging;
                st[i] = io::encodePayload(m_opt.codec, s.data(), s.size() * sizeof(float), enc[i]);
            }
        };
        m_pool->run([&](unsigned t) { work(t); });
        for (size_t i = 0; i < n; ++i) {
            VS_RETURN_IF_ERROR(st[i]);
            BrickInfo& info = infoOf(i);
            if (info.ownedValid == 0) continue;
            const auto& s = L.acc[i].staging;
            const size_t rawBytes = s.size() * sizeof(float);
            const void* data = enc[i].data();
            size_t bytes = enc[i].size();
            if (bytes >= rawBytes) {
                data = s.data();
                bytes = rawBytes;
                info.raw = true;
            }
            VS_ASSIGN_OR_RETURN(info.offset, m_writer.append(data, bytes));
            info.stored = bytes;
            info.checksum = io::checksum64(data, bytes);
            info.written = true;
        }
    }
    L.acc.clear();
    L.layer = -1;
    return Status::Ok();
}

void Builder::aggregateAndCollapse(std::vector<HybonRecord>& records, BuildSummary& s) {
    const int64_t B = m_opt.brickSize;
    auto brickAt = [&](uint32_t n, int64_t bx, int64_t by, int64_t bz) -> BrickInfo& {
        const Level& L = m_L[n];
        return m_L[n].bricks[static_cast<size_t>((bz * L.grid.y + by) * L.grid.x + bx)];
    };
    auto forChildren = [&](uint32_t n, int64_t bx, int64_t by, int64_t bz, auto&& f) {
        if (n == 0) return;
        if (n > m_root) {
            f(n - 1, 0, 0, 0);
            return;
        }
        const Dims3 g = m_L[n - 1].grid;
        for (int c = 0; c < 8; ++c) {
            const int64_t x = 2 * bx + (c & 1), y = 2 * by + ((c >> 1) & 1),
                          z = 2 * bz + ((c >> 2) & 1);
            if (x < g.x && y < g.y && z < g.z) f(n - 1, x, y, z);
        }
    };
    // Bottom-up: moments and level-0 span of every subtree.
    for (uint32_t n = 1; n < m_levels; ++n) {
        const Dims3 g = m_L[n].grid;
        for (int64_t bz = 0; bz < g.z; ++bz)
            for (int64_t by = 0; by < g.y; ++by)
                for (int64_t bx = 0; bx < g.x; ++bx) {
                    BrickInfo& info = brickAt(n, bx, by, bz);
                    forChildren(n, bx, by, bz, [&](uint32_t cn, int64_t x, int64_t y, int64_t z) {
                        const BrickInfo& ch = brickAt(cn, x, y, z);
                        info.agg.merge(ch.agg);
                        info.aggMin = std::min(info.aggMin, ch.aggMin);
                        info.aggMax = std::max(info.aggMax, ch.aggMax);
                    });
                }
    }
    // Top-down: the largest subtrees that are all background or uniform become leaves.
    auto extentVoxels = [&](uint32_t n, int64_t bx, int64_t by, int64_t bz) {
        const int64_t e = B << n;
        auto axis = [&](int64_t b, int64_t d) { return std::min(d, (b + 1) * e) - b * e; };
        return double(axis(bx, m_dims.x)) * double(axis(by, m_dims.y)) * double(axis(bz, m_dims.z));
    };
    auto visit = [&](auto&& self, uint32_t n, int64_t bx, int64_t by, int64_t bz) -> void {
        BrickInfo& info = brickAt(n, bx, by, bz);
        HybonRecord r;
        r.nodeIndex = io::hybonNodeIndex(n, m_root, bx, by, bz);
        r.level = static_cast<uint16_t>(n);
        r.mu = static_cast<float>(info.agg.mean);
        r.sigma = static_cast<float>(info.agg.sigma());
        bool leaf = false;
        if (info.ownedValid == 0) {
            r.flags = io::kHybonBackground;
            r.min = r.max = kNaNf;
            r.code = 0;
            ++s.backgroundLeaves;
            leaf = true;
        } else if (m_opt.epsilon > 0 && info.ownedValid == info.ownedTotal &&
                   info.agg.count == extentVoxels(n, bx, by, bz) &&
                   info.agg.sigma() < m_opt.epsilon) {
            r.flags = io::kHybonUniform;
            r.min = static_cast<float>(info.aggMin);
            r.max = static_cast<float>(info.aggMax);
            r.code = io::hybonHistogramCode(info.aggMin, info.aggMax, m_min, m_max);
            ++s.uniformLeaves;
            leaf = true;
        } else {
            r.offset = info.offset;
            r.storedBytes = info.stored;
            r.checksum = info.checksum;
            r.flags = info.raw ? io::kHybonRawPayload : 0;
            r.min = info.mn;
            r.max = info.mx;
            r.code = io::hybonHistogramCode(std::max(info.spanLo, m_min),
                                            std::min(info.spanHi, m_max), m_min, m_max);
            if (info.spanLo > m_max) r.code = 1u << 31;
            if (info.spanHi < m_min) r.code = 1u;
            ++s.payloadBricks;
        }
        records.push_back(r);
        if (!leaf)
            forChildren(n, bx, by, bz, [&](uint32_t cn, int64_t x, int64_t y, int64_t z) {
                self(self, cn, x, y, z);
            });
    };
    visit(visit, m_levels - 1, 0, 0, 0);
}

Result<BuildSummary> Builder::finish(const std::string& outPath) {
    (void)outPath;
    for (Level& L : m_L) VS_CHECK_LT(L.layer, 0);
    BuildSummary s;
    s.levels = m_levels;
    for (const BrickInfo& b : m_L[0].bricks) {
        m_min = std::min(m_min, double(b.mn));
        m_max = std::max(m_max, double(b.mx));
    }
    if (!(m_min <= m_max)) m_min = m_max = 0.0;  // no valid sample at all
    std::vector<HybonRecord> records;
    aggregateAndCollapse(records, s);
    io::HybonHeader h;
    h.dims = m_dims;
    h.levels = m_levels;
    h.brickSize = m_opt.brickSize;
    h.filter = m_opt.filter;
    h.codec = m_opt.codec;
    h.flags = (m_opt.background ? uint32_t(io::kHybonHasBackground) : 0u) |
              (m_opt.normals ? uint32_t(io::kHybonHasNormals) : 0u);
    h.valueMin = m_min;
    h.valueMax = m_max;
    h.background = m_opt.background.value_or(0.0);
    h.epsilon = m_opt.epsilon;
    h.nonFiniteSamples = m_nonFinite;
    h.backgroundSamples = m_background;
    h.spacing = m_opt.spacing;
    h.origin = m_opt.origin;
    uint64_t live = 0;
    for (const auto& r : records) live += r.hasPayload() ? r.storedBytes : 0;
    s.compacted = live != m_writer.payloadBytes();
    s.bricks = records.size();
    s.storeBytes = io::kHybonHeaderBytes + live + records.size() * io::kHybonRecordBytes;
    s.nonFiniteSamples = m_nonFinite;
    s.backgroundSamples = m_background;
    s.valueMin = m_min;
    s.valueMax = m_max;
    s.inputVoxels = static_cast<uint64_t>(m_dims.count());
    VS_RETURN_IF_ERROR(m_writer.finish(h, std::move(records)));
    return s;
}

int64_t slabSlices(const Dims3& dims, const BuildOptions& o) {
    const uint64_t slice = static_cast<uint64_t>(dims.sliceCount()) * sizeof(float);
    const uint64_t target = std::max<uint64_t>(o.memoryBudget / 16, uint64_t(4) << 20);
    const int64_t S =
        std::clamp<int64_t>(static_cast<int64_t>(target / std::max<uint64_t>(slice, 1)), 1,
                            std::min<int64_t>(dims.z, 64));
    // Whole brick layers per slab: with the first slab one slice longer (see buildHybon), every
    // slab ends on a layer's overlap slice, and level 0's window keeps almost nothing.
    return S >= int64_t(o.brickSize) ? S / o.brickSize * o.brickSize : S;
}

/// Layer mode gathers at most this many payload bytes before one write: about one MiB, which stays
/// in cache between the gather and the kernel's copy into the page cache (pwrite of 32 MiB pieces
/// ran at a third of the speed of 1 MiB pieces here).
uint64_t layerChunkBytes(const BuildOptions& o) {
    (void)o;
    return uint64_t(1) << 20;
}

/// The working memory of a build; `layers`: windows hold whole brick layers (layer mode).
uint64_t planMemory(const Dims3& dims, const BuildOptions& o, bool layers) {
    const FilterTaps t = filterTaps(o.filter);
    const uint32_t levels = io::hybonLevelCount(dims);
    const uint64_t B = o.brickSize;
    const double S = double(slabSlices(dims, o));
    double total = 0;
    double bricks = 0;
    for (uint32_t n = 0; n < levels; ++n) {
        const Dims3 d = io::hybonLevelDims(dims, n);
        const Dims3 g = io::hybonBrickGrid(dims, n, o.brickSize);
        const double per = n == 0 ? 4.0 : 8.0;
        bricks += double(g.count());
        // The host window: the slices a push brings plus the taps kept from the last one (and in
        // layer mode the layer being completed).
        const double incoming = std::ceil(S / double(uint64_t(1) << std::min(n, 62u))) + 2.0;
        const double halo = o.normals ? 2.0 : 0.0;
        const double kept =
            double(t.count) + (layers ? double(std::min<uint64_t>(B + 1, d.z)) + halo : 0);
        total += (incoming + kept) * double(d.sliceCount()) * per;
        total += incoming * double(g.x) * double(g.y) * sizeof(VsHybonPlaneStats) * 2.0;
        if (n + 1 < levels) {
            const Dims3 c = io::hybonHalf(d);
            total += (incoming / 2.0 + 1.0) * double(c.sliceCount()) * 8.0;  // device outputs
        }
        if (!layers && o.codec != io::Codec::kNone) {
            // One layer of staging plus its compressed copy.
            const double layer = double(g.x) * double(g.y) * double(B + 1) * double(B + 1) *
                                 double(std::min<uint64_t>(B + 1, uint64_t(d.z)));
            total += 2.0 * layer * per;
        }
    }
    // Layer mode: the gather chunk, and as much again for its compressed copy.
    if (layers && o.normals)  // one layer of level 0's normals, host and device
        total += 2.0 * double(std::min<uint64_t>(B + 1, uint64_t(dims.z))) *
                 double(dims.sliceCount()) * 2.0;
    if (layers) {
        const double chunk = std::max(double(layerChunkBytes(o)), std::pow(double(B + 1), 3) * 8.0);
        total += chunk * (o.codec != io::Codec::kNone ? 2.0 : 1.0);
    }
    total += bricks * (sizeof(BrickInfo) + 2.0 * sizeof(HybonRecord));
    return static_cast<uint64_t>(total);
}

bool layerModeFits(const Dims3& dims, const BuildOptions& o) {
    return !o.planeByPlane && planMemory(dims, o, true) <= o.memoryBudget;
}

}  // namespace

uint64_t plannedBuildMemory(const Dims3& dims, const BuildOptions& o) {
    return planMemory(dims, o, layerModeFits(dims, o));
}

Status validateBuildOptions(const Dims3& dims, const BuildOptions& o) {
    if (dims.empty()) return invalidArgument("hybon build: empty volume " + toString(dims));
    if (o.brickSize < 8 || o.brickSize > 128 || !isPow2(o.brickSize))
        return invalidArgument("hybon build: --brick must be a power of two from 8 to 128, not " +
                               std::to_string(o.brickSize));
    if (!(o.epsilon >= 0) || !std::isfinite(o.epsilon))
        return invalidArgument("hybon build: --epsilon must be a finite number >= 0");
    if (o.background && !std::isfinite(*o.background))
        return invalidArgument(
            "hybon build: --background must be finite (NaN/Inf are always "
            "background)");
    if (dims.x > (int64_t(1) << 31) || dims.y > (int64_t(1) << 31) || dims.z > (int64_t(1) << 31))
        return unsupported("hybon build: axes past 2^31 voxels are not supported: " +
                           toString(dims));
    if (io::hybonRootLevel(dims, o.brickSize) > 20)
        return unsupported("hybon build: the octree of " + toString(dims) +
                           " is deeper than 64-bit node indices allow");
    if (o.normals && !layerModeFits(dims, o))
        return resourceExhausted(
            "hybon build: --normals needs whole brick layers in memory: a " + toString(dims) +
            " volume with " + std::to_string(o.brickSize) + "-voxel bricks needs about " +
            std::to_string(planMemory(dims, o, true) >> 20) + " MiB, over the --memory-budget of " +
            std::to_string(o.memoryBudget >> 20) + " MiB (raise it or use a smaller --brick)");
    const uint64_t need = plannedBuildMemory(dims, o);
    if (need > o.memoryBudget)
        return resourceExhausted(
            "hybon build: a " + toString(dims) + " volume with " + std::to_string(o.brickSize) +
            "-voxel bricks and codec " + io::codecName(o.codec) + " needs about " +
            std::to_string(need >> 20) + " MiB of working memory, over the --memory-budget of " +
            std::to_string(o.memoryBudget >> 20) +
            " MiB (raise it, use a smaller --brick, or --codec none, which writes bricks "
            "plane by plane without staging)");
    return Status::Ok();
}

Result<BuildSummary> buildHybon(ClContext& ctx, const Dims3& dims, const SlabReader& read,
                                const std::string& outPath, const BuildOptions& options) {
    const auto t0 = std::chrono::steady_clock::now();
    VS_RETURN_IF_ERROR(validateBuildOptions(dims, options));
    VS_ASSIGN_OR_RETURN(auto writer, io::HybonWriter::create(outPath));
    Builder b(ctx, dims, options, *writer);
    VS_RETURN_IF_ERROR(b.init());
    const int64_t S = slabSlices(dims, options);
    for (int64_t z0 = 0; z0 < dims.z;) {
        const int64_t nz = std::min(z0 == 0 ? S + 1 : S, dims.z - z0);
        VS_RETURN_IF_ERROR(read(z0, nz, b.level0Room(nz)));
        VS_RETURN_IF_ERROR(b.pushLevel0(z0, nz));
        if (options.progress) options.progress(z0 + nz, dims.z);
        z0 += nz;
    }
    VS_ASSIGN_OR_RETURN(BuildSummary s, b.finish(outPath));
    s.plannedMemory = plannedBuildMemory(dims, options);
    s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return s;
}

Result<BuildSummary> buildHybon(ClContext& ctx, io::VolumeSource& source,
                                const std::string& outPath, BuildOptions options) {
    options.spacing = source.info().spacing;
    options.origin = source.info().origin;
    return buildHybon(
        ctx, source.info().dims,
        [&](int64_t z0, int64_t nz, float* out) { return source.readSlab(z0, nz, out); }, outPath,
        options);
}

}  // namespace vs::hybon
