// The builder's slab pipeline: level-0 slabs in; each level keeps a host window of consecutive
// z-slices that the device reads in place. Per slab, vs_hybon_plane_stats gives every brick
// plane's range, code span and moments, one vs_hybon_downsample launch produces every coarse
// slice the window allows, and the host cuts bricks (or captures the slices) meanwhile.
#include <algorithm>
#include <cstring>
#include <string>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "builder_impl.h"
#include "volstream/cl/context.h"
#include "volstream/cl/launch.h"

namespace vs::hybon::detail {
namespace {

constexpr size_t kGroupX = 8, kGroupY = 4;
/// The kernel is specialised per filter (constant tap counts unroll and vectorise).
constexpr const char* kFilterOptions[3] = {"-DVS_HYBON_FILTER=0", "-DVS_HYBON_FILTER=1",
                                           "-DVS_HYBON_FILTER=2"};

/// Non-finite samples and (where `hasBg`) samples equal to `bg` become NaN; adds their counts.
/// Branch-free, four samples at a time with SSE2 (x86-64's baseline): the common case (all
/// finite, no background) costs a few vector operations per four samples, not a loop of
/// compares the compiler leaves scalar at -O2.
void markBackground(float* s, size_t n, bool hasBg, float bg, uint64_t* nonFinite,
                    uint64_t* background) {
    size_t i = 0;
    uint64_t bad = 0, isBg = 0;
#if defined(__SSE2__)
    const __m128i expMask = _mm_set1_epi32(0x7f800000);
    const __m128 bgv = _mm_set1_ps(bg);
    const __m128 nan = _mm_set1_ps(kNaNf);
    for (; i + 4 <= n; i += 4) {
        const __m128 v = _mm_loadu_ps(s + i);
        const __m128i e = _mm_and_si128(_mm_castps_si128(v), expMask);
        const __m128 b = _mm_castsi128_ps(_mm_cmpeq_epi32(e, expMask));
        const __m128 g = hasBg ? _mm_andnot_ps(b, _mm_cmpeq_ps(v, bgv)) : _mm_setzero_ps();
        const int mb = _mm_movemask_ps(b), mg = _mm_movemask_ps(g);
        if ((mb | mg) == 0) continue;
        bad += uint64_t(__builtin_popcount(unsigned(mb)));
        isBg += uint64_t(__builtin_popcount(unsigned(mg)));
        const __m128 any = _mm_or_ps(b, g);
        _mm_storeu_ps(s + i, _mm_or_ps(_mm_and_ps(any, nan), _mm_andnot_ps(any, v)));
    }
#endif
    for (; i < n; ++i) {
        uint32_t u;
        std::memcpy(&u, s + i, sizeof(u));
        const bool b = (u & 0x7f800000u) == 0x7f800000u;
        const bool g = hasBg && !b && s[i] == bg;
        bad += b;
        isBg += g;
        if (b | g) s[i] = kNaNf;
    }
    *nonFinite += bad;
    *background += isBg;
}

Status waitFor(ClEvent& e, const char* what, uint32_t level) {
    cl_event ev = e.get();
    if (clWaitForEvents(1, &ev) != CL_SUCCESS)
        return internalError("hybon build: " + std::string(what) + " of level " +
                             std::to_string(level) + " failed on the device");
    return Status::Ok();
}

}  // namespace

Status Builder::init() {
    m_levels = io::hybonLevelCount(m_dims);
    m_root = io::hybonRootLevel(m_dims, m_opt.brickSize);
    m_first = std::min(m_share.firstLevel, m_levels - 1);
    m_last = std::clamp(m_share.lastLevel, m_first, m_levels - 1);
    m_layerMode = m_writer && layerModeFits(m_dims, m_opt);
    auto perLevel = [](const std::vector<int64_t>& v, uint32_t n, int64_t otherwise) {
        return n < v.size() ? v[n] : otherwise;
    };
    const bool cutsLevel0 =
        m_first == 0 && perLevel(m_share.layerLo, 0, 0) <
                            perLevel(m_share.layerHi, 0, std::numeric_limits<int64_t>::max());
    if (m_writer && m_writer->takesPacked() && m_writer->packing().level0Native() && cutsLevel0)
        m_nativeBytes = m_writer->packing().level0SampleBytes();
    m_pool = std::make_unique<WorkerPool>(workerCount(m_opt.threads));
    m_L.resize(m_levels);
    if (m_capture) m_capture->resize(m_levels);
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
                    brickAt(n, bx, by, bz).ownedTotal =
                        owned(bx, L.dims.x) * owned(by, L.dims.y) * owned(bz, L.dims.z);
        if (n < m_first || n > m_last) continue;  // another builder's levels: summaries only
        L.layerLo = std::max<int64_t>(0, perLevel(m_share.layerLo, n, 0));
        L.layerHi = std::min(L.grid.z, perLevel(m_share.layerHi, n, L.grid.z));
        L.nextLayer = L.layerLo;
        L.winZ0 = perLevel(m_share.firstSlice, n, 0);
        L.nextCoarse = n < m_last ? perLevel(m_share.firstSlice, n + 1, 0) : 0;
        const size_t B1 = m_opt.brickSize + 1;
        L.plane.resize(B1 * B1 * 2);
        if (m_writer) L.packedPlane.resize(size_t(m_writer->packing().planeBytes(B1 * B1, n)));
        // The window's largest extent (as plannedBuildMemory counts it), allocated once.
        const int64_t S = slabSlices(m_dims, m_opt) + 1;
        const int64_t incoming = (n < 62 ? (S + (int64_t(1) << n) - 1) >> n : 1) + 2;
        const int64_t kept = m_taps.count + (m_layerMode ? B + 1 + 2 * normalHalo(m_opt) : 0);
        const size_t slices = static_cast<size_t>(std::min(L.dims.z, incoming + kept));
        L.winMu.resize(slices * static_cast<size_t>(L.dims.sliceCount()));
        if (n > 0) L.winSigma.resize(slices * static_cast<size_t>(L.dims.sliceCount()));
        if (n == 0 && m_nativeBytes)
            L.winNative.resize(slices * static_cast<size_t>(L.dims.sliceCount()) * m_nativeBytes);
        if (m_capture) {
            LevelArrays& out = (*m_capture)[n];
            out.dims = L.dims;
            out.mu.resize(static_cast<size_t>(L.dims.count()));
            out.sigma.resize(static_cast<size_t>(L.dims.count()));
        }
    }
    return Status::Ok();
}

std::pair<float*, float*> Builder::room(Level& L, int64_t slices) {
    // Keep only the slices the next coarse slice's taps still reach.
    int64_t keepFrom = L.index < m_last ? std::max<int64_t>(0, 2 * L.nextCoarse + m_taps.first)
                                        : L.winZ0 + L.winCount;
    // Layer mode also keeps the brick layer being completed (its first slice on).
    if (m_layerMode && L.nextLayer < L.layerHi)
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
        if (L.index == 0 && m_nativeBytes)
            std::memmove(L.winNative.data(), L.winNative.data() + from * m_nativeBytes,
                         keep * m_nativeBytes);
        L.winZ0 += drop;
        L.winCount -= drop;
    }
    const size_t need = static_cast<size_t>(L.winCount + slices) * slice;
    // Exactly what is needed (reserve before resize): the plan counts no geometric slack.
    auto grow = [need](HostBuffer<float>& w) {
        if (w.size() >= need) return;
        w.reserve(need);
        w.resize(need);
    };
    grow(L.winMu);
    if (sigma) grow(L.winSigma);
    if (L.index == 0 && m_nativeBytes && L.winNative.size() < need * m_nativeBytes) {
        L.winNative.reserve(need * m_nativeBytes);
        L.winNative.resize(need * m_nativeBytes);
    }
    const size_t at = static_cast<size_t>(L.winCount) * slice;
    return {L.winMu.data() + at, sigma ? L.winSigma.data() + at : nullptr};
}

Status Builder::pushLevel0(int64_t z0, int64_t nz) {
    Level& L = m_L[0];
    VS_CHECK_EQ(z0, L.winZ0 + L.winCount);
    const size_t count = static_cast<size_t>(nz * m_dims.sliceCount());
    float* s = L.winMu.data() + static_cast<size_t>(L.winCount * m_dims.sliceCount());
    uint64_t nonFinite = 0, background = 0;
    const bool hasBg = m_opt.background && double(float(*m_opt.background)) == *m_opt.background;
    const float bg = hasBg ? float(*m_opt.background) : 0.0f;
    // Counted only in this builder's own slices (a build in parts also pushes its halos).
    const int64_t slice = m_dims.sliceCount();
    const size_t countFrom = size_t(std::clamp<int64_t>(m_share.countLo - z0, 0, nz) * slice);
    const size_t countTo = size_t(std::clamp<int64_t>(m_share.countHi - z0, 0, nz) * slice);
    uint64_t ignored[2] = {0, 0};
    markBackground(s, countFrom, hasBg, bg, &ignored[0], &ignored[1]);
    markBackground(s + countFrom, countTo - countFrom, hasBg, bg, &nonFinite, &background);
    markBackground(s + countTo, count - countTo, hasBg, bg, &ignored[0], &ignored[1]);
    m_nonFinite += nonFinite;
    m_background += background;
    L.winCount += nz;
    return pushSlab(0, z0, nz);
}

int64_t Builder::coarseSlicesReady(const Level& L, int64_t have) const {
    if (L.index >= m_last) return 0;
    const Dims3 c = io::hybonHalf(L.dims);
    int64_t k = L.nextCoarse;
    while (k < c.z &&
           std::min<int64_t>(2 * k + m_taps.first + m_taps.count - 1, L.dims.z - 1) <= have)
        ++k;
    return k - L.nextCoarse;
}

Status Builder::pushSlab(uint32_t n, int64_t z0, int64_t nz) {
    Level& L = m_L[n];
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    // The coarse slices whose taps are all present once this slab is in: one launch for all.
    const int64_t first = L.nextCoarse, count = coarseSlicesReady(L, z0 + nz - 1);
    // The device reads the window in place (CL_MEM_USE_HOST_PTR: no copy on CPU devices); the
    // buffers are made for this push, after the host wrote the window, and dropped before the
    // host changes it again (the host only reads it meanwhile).
    ClBuffer inMu, inSigma;
    const size_t inBytes = static_cast<size_t>(L.winCount) * slice * sizeof(float);
    VS_ASSIGN_OR_RETURN(inMu, ClBuffer::wrapHost(m_ctx, L.winMu.data(), inBytes));
    if (n > 0) {
        VS_ASSIGN_OR_RETURN(inSigma, ClBuffer::wrapHost(m_ctx, L.winSigma.data(), inBytes));
    }
    const ClBuffer& sig = n > 0 ? inSigma : inMu;
    // Brick statistics first in the in-order queue (a capture has no bricks), then the coarse
    // slices; the host cuts this level's bricks while the device downsamples.
    ClEvent statsReady, ready;
    const bool cuts = m_writer && L.cuts();
    if (cuts) VS_RETURN_IF_ERROR(launchPlaneStats(L, inMu, sig, z0, nz, &statsReady));
    if (count > 0) VS_RETURN_IF_ERROR(launchDownsample(L, inMu, sig, first, count, &ready));
    if (n == m_last && m_share.exportLast) exportSlices(L, z0, nz);
    Status cut = Status::Ok();
    if (cuts) {
        cut = waitFor(statsReady, "brick statistics", n);
        if (cut.ok()) mergePlaneStats(L, z0, nz);
        if (cut.ok()) cut = cutSlices(L, z0, nz);
    } else if (m_capture) {
        captureSlices(L, z0, nz);
    }
    if (count == 0) {
        // The in-order queue: nothing of this push is still running once the stats are in.
        VS_RETURN_IF_ERROR(cut);
        return m_ctx.profiler().collect(false);
    }
    // The last download done means the launch and the first download are.
    Status done = waitFor(ready, "downsampling", n);
    if (done.ok()) done = m_ctx.profiler().collect(false);
    VS_RETURN_IF_ERROR(cut);
    VS_RETURN_IF_ERROR(done);
    inMu = ClBuffer();
    inSigma = ClBuffer();
    m_L[n + 1].winCount += count;
    L.nextCoarse += count;
    return pushSlab(n + 1, first, count);
}

Status Builder::launchPlaneStats(Level& L, const ClBuffer& mu, const ClBuffer& sigma, int64_t z0,
                                 int64_t nz, ClEvent* ready) {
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
    sp.hasSigma = L.index > 0 ? 1u : 0u;
    sp.codeSigmas = io::kHybonCodeSigmas;
    VS_RETURN_IF_ERROR(launch(m_ctx, KernelName{"hybon_stats", "vs_hybon_plane_stats"},
                              NDRange(size_t(L.grid.y), size_t(nz)), NDRange(1, 1), mu, sigma, sp,
                              L.statsOut));
    return L.statsOut.downloadAsync(L.stats.data(), planes * sizeof(VsHybonPlaneStats), 0, ready);
}

Status Builder::launchDownsample(Level& L, const ClBuffer& mu, const ClBuffer& sigma, int64_t first,
                                 int64_t count, ClEvent* ready) {
    Level& C = m_L[L.index + 1];
    const Dims3 c = io::hybonHalf(L.dims);
    const size_t cSlice = static_cast<size_t>(c.sliceCount());
    VS_CHECK_EQ(first, C.winZ0 + C.winCount);
    auto [dstMu, dstSigma] = room(C, count);
    VS_CHECK_EQ(C.winZ0 + C.winCount, first);
    const size_t outBytes = cSlice * static_cast<size_t>(count) * sizeof(float);
    if (L.outSlices < count) {
        VS_ASSIGN_OR_RETURN(L.outMu, ClBuffer::create(m_ctx, outBytes, BufferAccess::kWriteOnly));
        VS_ASSIGN_OR_RETURN(L.outSigma,
                            ClBuffer::create(m_ctx, outBytes, BufferAccess::kWriteOnly));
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
    p.hasSigma = L.index > 0 ? 1u : 0u;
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
                              NDRange(gx, gy), NDRange(lx, ly), mu, sigma, p, L.outMu, L.outSigma));
    VS_RETURN_IF_ERROR(L.outMu.downloadAsync(dstMu, outBytes));
    return L.outSigma.downloadAsync(dstSigma, outBytes, 0, ready);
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

void Builder::exportSlices(const Level& L, int64_t z0, int64_t nz) {
    const int64_t from = std::max(z0, m_share.exportLo), to = std::min(z0 + nz, m_share.exportHi);
    if (from >= to) return;
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const size_t at = static_cast<size_t>(from - L.winZ0) * slice;
    const size_t count = static_cast<size_t>(to - from) * slice;
    m_exportMu.insert(m_exportMu.end(), L.winMu.data() + at, L.winMu.data() + at + count);
    if (L.index > 0)
        m_exportSigma.insert(m_exportSigma.end(), L.winSigma.data() + at,
                             L.winSigma.data() + at + count);
}

void Builder::captureSlices(const Level& L, int64_t z0, int64_t nz) {
    LevelArrays& out = (*m_capture)[L.index];
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const size_t from = static_cast<size_t>(z0 - L.winZ0) * slice;
    const size_t to = static_cast<size_t>(z0) * slice, count = static_cast<size_t>(nz) * slice;
    std::memcpy(out.mu.data() + to, L.winMu.data() + from, count * sizeof(float));
    if (L.index > 0) {
        std::memcpy(out.sigma.data() + to, L.winSigma.data() + from, count * sizeof(float));
        return;
    }
    // Level 0: σ = 0, except that background is NaN in both (as an extracted store gives it).
    const float* mu = out.mu.data() + to;
    float* sigma = out.sigma.data() + to;
    for (size_t i = 0; i < count; ++i) sigma[i] = std::isnan(mu[i]) ? kNaNf : 0.0f;
}

}  // namespace vs::hybon::detail
