// The renderer: bricks of one level in visibility order, each splatted into its own image tile
// (cached in the shared pool while brick, transfer function and view stay the same), then the
// tiles composited; only the kernels and passes a scene needs are built and run.
#include "volstream/render/renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <glm/glm.hpp>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <numeric>
#include <set>
#include <sstream>
#include <unordered_map>

#include "volstream/kernels/shared/render.h"
#include "volstream/async/brick_loader.h"
#include "volstream/async/executor.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/launch.h"
#include "volstream/core/check.h"
#include "volstream/dtht/active_set.h"
#include "volstream/hybon/store.h"
#include "volstream/io/dtht_format.h"
#include "volstream/render/table_bound.h"

namespace vs::render {
namespace {

using Clock = std::chrono::steady_clock;
using Vec3 = glm::dvec3;

constexpr uint32_t kBrickStoreId = 1;
constexpr uint32_t kTileStoreId = 0x54494c45;     // "TILE": image tiles in the shared pool
constexpr uint32_t kSummaryStoreId = 0x53554d4d;  // "SUMM": per-brick value ranges
constexpr int kBlock = 16;                        // compositor screen blocks (kernel constant)

// An allocator whose resize() leaves new floats uninitialised: the staging buffers are filled
// right after they grow (brick payloads, kernel outputs), and zeroing them first cost as much as
// the copy (4 ms of a 50 ms frame at level 0).
template <typename T>
struct NoInitAllocator : std::allocator<T> {
    template <typename U>
    struct rebind {
        using other = NoInitAllocator<U>;
    };
    template <typename U>
    void construct(U* p) noexcept {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};
using StagingFloats = std::vector<float, NoInitAllocator<float>>;

double msSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Pixel storage for tile images, reused. Every frame that re-renders tiles (a camera move, a
// transfer-function change, `render --cold`) frees the old tiles and allocates new ones; a fresh
// vector of a large tile is a new mapping that page-faults once per 4 KiB as it is first written,
// which in a level-2 frame of 512x512 (eight tiles of about 1 MB) cost about 12 ms of 26. A tile
// made here hands its vector back when the last reference to it goes (from the pool, a frame or
// a caller), and the next tile of a similar size takes it. What is kept is bounded by maxBytes.
class TileRecycler : public std::enable_shared_from_this<TileRecycler> {
  public:
    explicit TileRecycler(size_t maxBytes) : m_maxBytes(maxBytes) {}

    // A tile image whose rgba vector has room for `floats` floats (empty, so that assign()
    // fills it without reallocating).
    std::shared_ptr<TileImage> make(size_t floats) {
        std::vector<float> v;
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            // The smallest spare that fits, unless it is much larger than asked for (the pool
            // charges a tile its capacity).
            auto it = m_spare.lower_bound(floats);
            if (it != m_spare.end() && it->first <= floats + floats / 4 + 1024) {
                v = std::move(it->second);
                m_bytes -= it->first * sizeof(float);
                m_spare.erase(it);
            }
        }
        v.clear();
        if (v.capacity() < floats) v.reserve(floats);
        std::weak_ptr<TileRecycler> self = weak_from_this();
        return std::shared_ptr<TileImage>(new TileImage{0, 0, 0, 0, std::move(v)},
                                          [self](TileImage* t) {
                                              if (auto r = self.lock()) r->give(std::move(t->rgba));
                                              delete t;
                                          });
    }

  private:
    void give(std::vector<float>&& v) {
        const size_t cap = v.capacity();
        if (cap == 0) return;
        std::lock_guard<std::mutex> lock(m_mutex);
        if (m_bytes + cap * sizeof(float) > m_maxBytes) return;  // freed by the caller's delete
        m_bytes += cap * sizeof(float);
        m_spare.emplace(cap, std::move(v));
    }

    const size_t m_maxBytes;
    mutable std::mutex m_mutex;
    std::multimap<size_t, std::vector<float>> m_spare;  // by capacity in floats
    size_t m_bytes = 0;
};

uint64_t hashMix(uint64_t h, uint64_t v) { return mixBits64(h ^ (v + 0x9e3779b97f4a7c15ull)); }
uint64_t hashDouble(uint64_t h, double v) {
    uint64_t bits;
    std::memcpy(&bits, &v, sizeof bits);
    return hashMix(h, bits);
}

Vec3 vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

/// The camera as an orthonormal frame plus its projection.
struct View {
    Vec3 eye, fwd, right, up;
    bool ortho = false;
    double tanX = 0, tanY = 0;    // perspective half-extent per unit depth
    double halfW = 0, halfH = 0;  // orthographic half-extent
    int width = 0, height = 0;

    /// Pixel coordinates (continuous; pixel centres at integers) and depth of a world point.
    glm::dvec3 project(const Vec3& w) const {
        const Vec3 r = w - eye;
        const double depth = glm::dot(r, fwd);
        double a, b;
        if (ortho) {
            a = glm::dot(r, right) / halfW;
            b = glm::dot(r, up) / halfH;
        } else {
            a = glm::dot(r, right) / (depth * tanX);
            b = glm::dot(r, up) / (depth * tanY);
        }
        return {(a + 1.0) * width / 2.0 - 0.5, (1.0 - b) * height / 2.0 - 0.5, depth};
    }
};

View makeView(const Camera& c, int width, int height) {
    View v;
    v.eye = vec(c.eye);
    v.fwd = glm::normalize(vec(c.center) - v.eye);
    v.right = glm::normalize(glm::cross(v.fwd, vec(c.up)));
    v.up = glm::cross(v.right, v.fwd);
    v.ortho = c.orthographic;
    v.width = width;
    v.height = height;
    const double aspect = double(width) / double(height);
    v.tanY = std::tan(c.fovDegrees * M_PI / 360.0);
    v.tanX = v.tanY * aspect;
    v.halfH = c.orthoHeight / 2.0;
    v.halfW = v.halfH * aspect;
    return v;
}

/// Level voxel space <-> world: voxel i of level l sits at level-0 index (i + 0.5) 2^l - 0.5.
struct LevelSpace {
    Vec3 spacing, origin;
    double scale = 1;  // 2^l
    Vec3 toWorld(const Vec3& v) const { return origin + spacing * ((v + 0.5) * scale - 0.5); }
    Vec3 toVoxel(const Vec3& w) const { return ((w - origin) / spacing + 0.5) / scale - 0.5; }
    Vec3 dirToVoxel(const Vec3& d) const { return d / (spacing * scale); }
};

/// One brick of the level that may be drawn.
struct BrickRef {
    int64_t b[3] = {0, 0, 0};
    int64_t linear = 0;
    Box3 box, own;
    bool uniform = false;
    float mu = 0, sigma = 0;  // uniform
    BrickKey key{};           // payload key (HYBON) or DTHT brick
    uint64_t version = 0;
    int rect[4] = {0, 0, 0, 0};
    uint64_t identity = 0;  // the tile's full cache identity
    std::shared_ptr<const TileImage> tile;
};

/// A cached tile: the image plus its identity, a 64-bit hash of everything the tile depends on
/// (also the key's index; a collision would reuse a wrong tile, at odds of about n^2 / 2^65).
struct CachedTile {
    uint64_t identity = 0;
    std::shared_ptr<const TileImage> image;
};

/// What a tile's brick can show, classified against the transfer function and the isovalues.
/// A value span [lo, hi] can show something when it meets the visible interval [vis0, vis1]
/// (widened by one table step, over which the sampled 1D table ramps to zero, and in Gaussian
/// mode by 3 max sigma, where the table's weight is not negligible), or holds an isovalue.
struct Classifier {
    double vis0 = 0, vis1 = -1;  // already widened
    bool gaussian = false;
    const VsRenderFrame* f = nullptr;
    // With an opacity floor in Gaussian mode: what the table can give at most must exceed it.
    const TableOpacityBound* alphaMax = nullptr;
    float floor = 0.0f;
    bool isoIn(float lo, float hi) const {
        for (uint32_t i = 0; i < f->isoCount; ++i)
            if (f->isoValue[i] >= lo && f->isoValue[i] <= hi) return true;
        return false;
    }
    bool visible(float lo, float hi, float sigma) const {
        if (!(lo <= hi)) return false;  // all background (NaN)
        const double w = gaussian ? 3.0 * double(sigma) : 0.0;
        bool shows = hi + w >= vis0 && lo - w <= vis1;
        // The kernel drops samples of table opacity <= floor; a blend of entries exceeds the
        // largest by at most rounding, hence the 1e-5 margin.
        if (shows && alphaMax) shows = alphaMax->query(lo, hi, sigma) * (1.0f + 1e-5f) >= floor;
        return shows || isoIn(lo, hi);
    }
};

/// What a brick holds, independent of the transfer function, so computed once per brick (and
/// kept in the pool next to it): per sheet of each axis the span of mu and the largest sigma,
/// and per cell (VS_RENDER_CELL = C voxels a side) of the owned voxels the same over every voxel
/// a sample owned by the cell can read — the bilinear + neighbours, and for isosurfaces the next
/// sheet, where an oblique ray has moved up to one voxel in-plane: voxels [Cc - 1, Cc + C + 2)
/// per axis, inside the union of the payload box's disjoint cells c - 1 .. c + 1 (C >= 2).
struct BrickSummary {
    uint64_t identity = 0;
    std::array<std::vector<float>, 3> sheetLo, sheetHi, sheetSigma;
    int64_t cells[3] = {0, 0, 0};  // owned cells per axis
    std::vector<float> cellLo, cellHi, cellSigma;
    size_t bytes() const {
        size_t n = cellLo.size() * 3;
        for (int a = 0; a < 3; ++a) n += sheetLo[a].size() * 3;
        return n * sizeof(float) + sizeof(*this);
    }
};

std::shared_ptr<BrickSummary> summarize(const BrickRef& r, const float* mu, bool hasSigma) {
    auto out = std::make_shared<BrickSummary>();
    const float inf = std::numeric_limits<float>::infinity();
    const Dims3 s = r.box.size();
    for (int a = 0; a < 3; ++a) {
        out->sheetLo[a].assign(size_t(s[a]), inf);
        out->sheetHi[a].assign(size_t(s[a]), -inf);
        out->sheetSigma[a].assign(size_t(s[a]), 0.0f);
    }
    // Disjoint cells of the payload box first, dilated below.
    constexpr int64_t C = VS_RENDER_CELL, S = VS_RENDER_CELL_LOG2;
    static_assert(C >= 2, "a cell's dilation by one cell must cover two voxels beyond it");
    const int64_t bx = (s.x + C - 1) / C, by = (s.y + C - 1) / C, bz = (s.z + C - 1) / C;
    std::vector<float> clo(size_t(bx * by * bz), inf), chi(clo.size(), -inf), csg(clo.size(), 0.0f);
    const int64_t pair = hasSigma ? 2 : 1;  // (mu, sigma) pairs above level 0
    for (int64_t z = 0; z < s.z; ++z)
        for (int64_t y = 0; y < s.y; ++y) {
            const float* row = mu + (z * s.y + y) * s.x * pair;
            const size_t crow = size_t(((z >> S) * by + (y >> S)) * bx);
            float rlo = inf, rhi = -inf, rsg = 0.0f;  // the row, for the y and z sheets
            for (int64_t x = 0; x < s.x; ++x) {
                const float v = row[x * pair];
                if (std::isnan(v)) continue;
                const float sig = hasSigma ? row[x * pair + 1] : 0.0f;
                rlo = std::min(rlo, v), rhi = std::max(rhi, v), rsg = std::max(rsg, sig);
                float& xl = out->sheetLo[0][size_t(x)];
                float& xh = out->sheetHi[0][size_t(x)];
                float& xs = out->sheetSigma[0][size_t(x)];
                xl = std::min(xl, v), xh = std::max(xh, v), xs = std::max(xs, sig);
                const size_t c = crow + size_t(x >> S);
                clo[c] = std::min(clo[c], v), chi[c] = std::max(chi[c], v);
                csg[c] = std::max(csg[c], sig);
            }
            for (int a = 1; a < 3; ++a) {
                const size_t k = size_t(a == 1 ? y : z);
                out->sheetLo[a][k] = std::min(out->sheetLo[a][k], rlo);
                out->sheetHi[a][k] = std::max(out->sheetHi[a][k], rhi);
                out->sheetSigma[a][k] = std::max(out->sheetSigma[a][k], rsg);
            }
        }
    const Dims3 os = r.own.size();
    const int64_t nx = (os.x + C - 1) / C, ny = (os.y + C - 1) / C, nz = (os.z + C - 1) / C;
    out->cells[0] = nx, out->cells[1] = ny, out->cells[2] = nz;
    out->cellLo.assign(size_t(nx * ny * nz), inf);
    out->cellHi.assign(out->cellLo.size(), -inf);
    out->cellSigma.assign(out->cellLo.size(), 0.0f);
    for (int64_t cz = 0; cz < nz; ++cz)
        for (int64_t cy = 0; cy < ny; ++cy)
            for (int64_t cx = 0; cx < nx; ++cx) {
                float l = inf, h = -inf, g = 0.0f;
                for (int64_t z = std::max<int64_t>(cz - 1, 0); z <= std::min(cz + 1, bz - 1); ++z)
                    for (int64_t y = std::max<int64_t>(cy - 1, 0); y <= std::min(cy + 1, by - 1);
                         ++y)
                        for (int64_t x = std::max<int64_t>(cx - 1, 0);
                             x <= std::min(cx + 1, bx - 1); ++x) {
                            const size_t c = size_t((z * by + y) * bx + x);
                            l = std::min(l, clo[c]), h = std::max(h, chi[c]);
                            g = std::max(g, csg[c]);
                        }
                const size_t c = size_t((cz * ny + cy) * nx + cx);
                out->cellLo[c] = l, out->cellHi[c] = h, out->cellSigma[c] = g;
            }
    return out;
}

/// Empty space inside a drawn brick, classified from its summary against one classifier: per
/// axis the sheet mask that axis' tiles use (sheet k kept when it or the cell to sheet k+1 can
/// show something), one bit per cell of the owned voxels, and the owned voxels of the kept
/// cells' bounding box (empty when no cell is kept). Independent of the view, so kept across
/// frames while the transfer function, mode and isovalues stay (a camera move re-renders every
/// tile but classifies nothing).
struct CellClasses {
    Box3 kept;
    uint32_t sheetMask[3][4] = {};
    std::vector<uint32_t> bits;
};

CellClasses classifyCells(const BrickRef& r, const BrickSummary& sum, const Classifier& cls) {
    CellClasses out;
    for (int m = 0; m < 3; ++m) {
        const int n = int(r.own.hi[m] - r.own.lo[m]);
        const std::vector<float>& lo = sum.sheetLo[size_t(m)];
        const std::vector<float>& hi = sum.sheetHi[size_t(m)];
        const std::vector<float>& sg = sum.sheetSigma[size_t(m)];
        for (int k = 0; k < n; ++k) {
            const size_t a = size_t(k);
            bool keep = cls.visible(lo[a], hi[a], sg[a]);
            if (!keep && a + 1 < lo.size() && lo[a + 1] <= hi[a + 1])
                // the cell from sheet k to k+1 holds crossings of the values between the two
                keep = cls.isoIn(std::min(lo[a], lo[a + 1]), std::max(hi[a], hi[a + 1]));
            if (keep) out.sheetMask[m][k >> 5] |= 1u << (k & 31);
        }
    }
    const int64_t nx = sum.cells[0], ny = sum.cells[1], nz = sum.cells[2];
    out.bits.assign(size_t((nx * ny * nz + 31) / 32), 0u);
    int64_t keptLo[3] = {r.own.hi.x, r.own.hi.y, r.own.hi.z},
            keptHi[3] = {r.own.lo.x, r.own.lo.y, r.own.lo.z};
    for (int64_t cz = 0; cz < nz; ++cz)
        for (int64_t cy = 0; cy < ny; ++cy)
            for (int64_t cx = 0; cx < nx; ++cx) {
                const size_t bit = size_t((cz * ny + cy) * nx + cx);
                if (!cls.visible(sum.cellLo[bit], sum.cellHi[bit], sum.cellSigma[bit])) continue;
                out.bits[bit / 32] |= 1u << (bit % 32);
                const int64_t c[3] = {cx, cy, cz};
                for (int a = 0; a < 3; ++a) {
                    constexpr int64_t C = VS_RENDER_CELL;
                    keptLo[a] = std::min(keptLo[a], r.own.lo[a] + C * c[a]);
                    keptHi[a] =
                        std::max(keptHi[a], std::min(r.own.hi[a], r.own.lo[a] + C * c[a] + C));
                }
            }
    if (!(keptLo[0] < keptHi[0]))
        out.kept = Box3{r.own.lo, r.own.lo};
    else
        out.kept = Box3{{keptLo[0], keptLo[1], keptLo[2]}, {keptHi[0], keptHi[1], keptHi[2]}};
    return out;
}

/// The tile's share of its brick's classes: the sheet mask of its major axis and its cell bits
/// (appended to `cellBits`; VS_TILE_CELLS). Returns the kept box (empty: nothing can show).
Box3 classifyBrick(const BrickRef& r, VsRenderTile& t, const CellClasses* classes,
                   const Classifier& cls, std::vector<uint32_t>& cellBits) {
    std::fill(std::begin(t.sheetMask), std::end(t.sheetMask), 0u);
    if (t.flags & VS_TILE_UNIFORM) {
        if (!cls.visible(r.mu, r.mu, r.sigma)) return Box3{r.own.lo, r.own.lo};
        const int n = int(r.own.hi[t.major] - r.own.lo[t.major]);
        for (int k = 0; k < n; ++k) t.sheetMask[k >> 5] |= 1u << (k & 31);
        return r.own;
    }
    std::copy(std::begin(classes->sheetMask[t.major]), std::end(classes->sheetMask[t.major]),
              std::begin(t.sheetMask));
    t.cellOffset = uint32_t(cellBits.size());
    t.flags |= VS_TILE_CELLS;
    cellBits.insert(cellBits.end(), classes->bits.begin(), classes->bits.end());
    return classes->kept;
}

}  // namespace

struct Renderer::Impl {
    RendererOptions opt;
    std::unique_ptr<ClContext> ownContext;
    ClContext* ctx = nullptr;
    std::shared_ptr<CachePool> pool;
    std::unique_ptr<ThreadPoolExecutor> executor;

    Scene scene;
    bool haveScene = false;

    // The open data.
    std::string openPath;
    SceneData::Kind openKind = SceneData::Kind::kHybon;
    std::shared_ptr<hybon::HybonStore> hybon;
    std::shared_ptr<BrickLoader> loader;
    std::shared_ptr<io::DthtReader> dthtReader;
    std::unique_ptr<dtht::ActiveSet> active;
    std::vector<uint64_t> brickVersion;  // DTHT: bumped when a step changes the brick
    uint64_t versionCounter = 1;
    std::vector<float> dthtField;  // the active set, materialised (NaN = not active)

    // Device tables.
    uint64_t tfUploaded = 0;
    bool tfValid = false;
    ClBuffer tf1d;
    uint64_t tableBuilt = 0;
    bool tableValid = false;
    ClBuffer table2d;
    TableOpacityBound alphaMax;  // of table2d, built while a scene has an opacity floor
    uint64_t alphaMaxFor = 0;    // the function hash alphaMax was built for
    ClBuffer frameBuf;
    ClBuffer dummy;

    std::set<std::string> kernelsBuilt;
    std::vector<BrickKey> tileKeys;  // tiles inserted (for dropTiles), some maybe evicted since
    size_t tileKeysKept = 0;         // tileKeys.size() after its last pruning
    double lastUpdateMs = 0;         // DTHT query time since the last frame
    // Host staging kept across frames: fresh allocations cost a page fault per 4 KiB, which on
    // this kind of machine costs more than the copy itself.
    StagingFloats stageData, stageOut, stagePix, scratch;
    std::shared_ptr<TileRecycler> tileStore;
    std::vector<uint32_t> stageCells;
    // Cell classes per brick summary, for the classifier `cellClassesFor` only.
    std::unordered_map<uint64_t, CellClasses> cellClasses;
    uint64_t cellClassesFor = 0;
    // Device outputs kept across frames too, grown when a frame needs more.
    ClBuffer splatOut, priorDev, compositeOut;
    Result<ClBuffer*> grown(ClBuffer& b, size_t bytes) {
        if (!b.valid() || b.size() < bytes) {
            VS_ASSIGN_OR_RETURN(b, ClBuffer::create(*ctx, bytes));
        }
        return &b;
    }
    std::vector<float> stagePrior;
    double nsPerSample = 20.0;  // automatic level's cost model, refined by each frame

    Dims3 dims() const {
        if (hybon) return hybon->header().dims;
        if (dthtReader) return dthtReader->header().dims;
        return {};
    }
    uint32_t levels() const {
        if (hybon) return hybon->header().levels;
        return dthtReader ? 1u : 0u;
    }
    std::pair<double, double> range() const {
        if (hybon) return {hybon->header().valueMin, hybon->header().valueMax};
        if (dthtReader) return {dthtReader->header().rangeMin, dthtReader->header().rangeMax};
        return {0, 1};
    }
    std::array<double, 3> spacing() const {
        if (hybon) return hybon->header().spacing;
        if (dthtReader) return dthtReader->header().spacing;
        return {1, 1, 1};
    }
    std::array<double, 3> origin() const {
        if (hybon) return hybon->header().origin;
        if (dthtReader) return dthtReader->header().origin;
        return {0, 0, 0};
    }
    uint32_t brickSize() const {
        if (hybon) return hybon->header().brickSize;
        return dthtReader ? uint32_t(dthtReader->header().brick) : 32u;
    }

    Status openData(const SceneData& d);
    /// DTHT: after a query, bump the versions of the bricks it changed and copy them into the
    /// materialised field.
    void updateActive();
    Result<ClKernel*> kernel(std::string_view program, std::string_view name,
                             std::string_view options);
    Status ensureTables(uint32_t level, bool gaussian, FrameStats& st);
    uint32_t chooseLevel(const View& view) const;
    Result<FrameStats> render(float* rgba);
};

// ----------------------------------------------------------------------------------------------

Status Renderer::Impl::openData(const SceneData& d) {
    if (d.path == openPath && d.kind == openKind && (hybon || dthtReader)) {
        if (d.kind == SceneData::Kind::kDtht && active) {
            const auto r =
                d.range ? *d.range : std::array<double, 2>{range().first, range().second};
            if (active->time() != d.time) {
                const auto t0 = Clock::now();
                auto q = active->setTime(d.time);
                if (!q.ok()) return q.status();
                updateActive();
                lastUpdateMs += msSince(t0);
            }
            if (active->binsFor(r[0], r[1]) !=
                std::make_pair(active->binFirst(), active->binLast())) {
                auto q = active->setRange(r[0], r[1]);
                if (!q.ok()) return q.status();
                updateActive();
            }
            return Status::Ok();
        }
        return Status::Ok();
    }
    // Drop everything of the previous data, tiles included (their keys would not say so).
    loader.reset();
    hybon.reset();
    active.reset();
    dthtReader.reset();
    pool->clear();
    openPath.clear();
    if (d.kind == SceneData::Kind::kHybon) {
        VS_ASSIGN_OR_RETURN(hybon, hybon::HybonStore::open(d.path, kBrickStoreId));
        BrickLoaderOptions lo;
        lo.queueCapacity = 1 << 16;
        lo.maxConcurrentReads = size_t(std::max(1, opt.ioThreads)) * 2;
        loader = std::make_shared<BrickLoader>(hybon, pool, *executor, lo);
    } else {
        VS_ASSIGN_OR_RETURN(dthtReader, io::DthtReader::open(d.path));
        active = std::make_unique<dtht::ActiveSet>(dthtReader);
        const auto& h = dthtReader->header();
        const auto r = d.range ? *d.range : std::array<double, 2>{h.rangeMin, h.rangeMax};
        auto q = active->reset(d.time, r[0], r[1]);
        if (!q.ok()) return q.status();
        brickVersion.assign(size_t(h.brickCount()), 0);
        dthtField.assign(size_t(h.dims.count()), std::numeric_limits<float>::quiet_NaN());
        for (auto& v : brickVersion) v = versionCounter++;
        active->materialize(dthtField.data());
    }
    openPath = d.path;
    openKind = d.kind;
    return Status::Ok();
}

void Renderer::Impl::updateActive() {
    const auto& h = dthtReader->header();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int64_t index : active->changedBricks()) {
        brickVersion[size_t(index)] = versionCounter++;
        const Box3 box = h.brickBox(index);
        const Dims3 s = box.size();
        const dtht::ActiveBrick* b = active->brick(index);
        for (int64_t z = 0; z < s.z; ++z)
            for (int64_t y = 0; y < s.y; ++y) {
                float* row =
                    dthtField.data() +
                    size_t(((box.lo.z + z) * h.dims.y + box.lo.y + y) * h.dims.x + box.lo.x);
                if (b)
                    std::memcpy(row, b->value.data() + size_t((z * s.y + y) * s.x),
                                size_t(s.x) * sizeof(float));
                else
                    std::fill(row, row + s.x, nan);
            }
    }
}

Result<ClKernel*> Renderer::Impl::kernel(std::string_view program, std::string_view name,
                                         std::string_view options) {
    VS_ASSIGN_OR_RETURN(ClKernel * k, ctx->programs().kernel(program, name, options));
    kernelsBuilt.insert(std::string(name));
    return k;
}

// The 1D table whenever the transfer function (or range) changed; the (mu, sigma) table only for
// Gaussian mode above level 0, built on the device from the function's control points.
Status Renderer::Impl::ensureTables(uint32_t level, bool gaussian, FrameStats& st) {
    const auto [lo, hi] = range();
    uint64_t h = scene.transferFunction.hash();
    h = hashDouble(hashDouble(h, lo), hi);
    if (!tfValid || tfUploaded != h) {
        const auto t0 = Clock::now();
        const std::vector<Rgba> samples = scene.transferFunction.sample(int(opt.tfSize), lo, hi);
        std::vector<float> premul(samples.size() * 4);
        for (size_t i = 0; i < samples.size(); ++i) {
            const Rgba& c = samples[i];
            premul[4 * i + 0] = c[0] * c[3];
            premul[4 * i + 1] = c[1] * c[3];
            premul[4 * i + 2] = c[2] * c[3];
            premul[4 * i + 3] = c[3];
        }
        VS_ASSIGN_OR_RETURN(tf1d, ClBuffer::fromVector(*ctx, premul, BufferAccess::kReadOnly));
        tfUploaded = h;
        tfValid = true;
        tableValid = false;
        st.passes.push_back("transfer_function");
        st.passMs["transfer_function"] = msSince(t0);
    }
    if (!gaussian || level == 0 ||
        (tableValid && tableBuilt == h &&
         (scene.opacityFloor <= 0.0 || !opt.floorCells || alphaMaxFor == h)))
        return Status::Ok();
    const auto t0 = Clock::now();
    // The function on [lo, hi] exactly: the end points evaluated there, the inner points as they
    // are (outside the control points V is constant, so the clamped ends are exact too).
    std::vector<float> pts;
    auto push = [&](double v, const Rgba& c) {
        pts.insert(pts.end(), {float(v), c[0], c[1], c[2], c[3]});
    };
    push(lo, scene.transferFunction.evaluate(lo));
    for (const TfPoint& p : scene.transferFunction.points())
        if (p.value > lo && p.value < hi) push(p.value, p.rgba);
    push(hi, scene.transferFunction.evaluate(hi));
    VS_ASSIGN_OR_RETURN(ClBuffer points, ClBuffer::fromVector(*ctx, pts, BufferAccess::kReadOnly));
    if (!table2d.valid()) {
        VS_ASSIGN_OR_RETURN(table2d,
                            ClBuffer::create(*ctx, size_t(opt.muSize) * opt.sigmaSize * 16));
    }
    VS_ASSIGN_OR_RETURN(ClKernel * k, kernel("render", "vs_render_gaussian_table", ""));
    const cl_uint n = cl_uint(pts.size() / 5);
    const float sigmaMax = float(hi - lo) / 2.0f;
    VS_RETURN_IF_ERROR(launch(*ctx, *k, NDRange(opt.muSize, opt.sigmaSize), NDRange(), points, n,
                              float(lo), float(hi), sigmaMax, cl_uint(opt.muSize),
                              cl_uint(opt.sigmaSize), table2d));
    if (scene.opacityFloor > 0.0 && opt.floorCells) {
        // The floor's classification reads the table's opacities on the host.
        std::vector<float> rgba(size_t(opt.muSize) * opt.sigmaSize * 4);
        VS_RETURN_IF_ERROR(table2d.download(rgba.data(), rgba.size() * sizeof(float)));
        alphaMax.build(rgba, opt.muSize, opt.sigmaSize, float(lo), float(hi), sigmaMax);
        alphaMaxFor = h;
    }
    VS_RETURN_IF_ERROR(ctx->finish());
    tableBuilt = h;
    tableValid = true;
    st.passes.push_back("gaussian_table");
    st.passMs["gaussian_table"] = msSince(t0);
    return Status::Ok();
}

// The finest level whose sample count, at the cost per sample the last frames measured, fits
// the budget: samples ~ pixels the volume covers x sheets along a ray.
uint32_t Renderer::Impl::chooseLevel(const View& view) const {
    const uint32_t n = levels();
    if (!scene.level.automatic) return std::min<uint32_t>(uint32_t(scene.level.level), n - 1);
    const Dims3 d = dims();
    for (uint32_t l = 0; l + 1 < n; ++l) {
        const double s = std::ldexp(1.0, -int(l));
        const double depth = std::max({d.x, d.y, d.z}) * s;
        const double samples = double(view.width) * view.height * depth;
        if (samples * nsPerSample * 1e-6 <= scene.level.budgetMs) return l;
    }
    return n - 1;
}

Result<FrameStats> Renderer::Impl::render(float* rgba) {
    if (!haveScene) return invalidArgument("render: no scene set");
    const auto frameStart = Clock::now();
    FrameStats st;
    const int W = scene.image.width, H = scene.image.height;
    const Camera cam = scene.camera.autoFit
                           ? fitCamera(dims(), spacing(), origin(), double(W) / double(H))
                           : scene.camera;
    const View view = makeView(cam, W, H);
    const uint32_t level = chooseLevel(view);
    const bool gaussian = scene.distribution == Distribution::kGaussian && level > 0;
    const bool iso = !scene.isosurfaces.empty();
    const bool shade = scene.shading.enabled;
    st.level = level;
    st.distribution = gaussian ? "gaussian" : "mean";
    st.opacityFloor = scene.opacityFloor;
    // What drew the frame, for comparing timings across runs and machines (PoCL's workers pinned
    // or not changes the frame-to-frame spread: docs/BENCHMARKS.md).
    st.device = ctx->info().deviceName;
    if (const char* pin = std::getenv("POCL_AFFINITY")) st.poclAffinity = pin;
    VS_RETURN_IF_ERROR(ensureTables(level, gaussian, st));

    // --- Frame parameters in the level's voxel space -------------------------------------------
    auto t0 = Clock::now();
    const auto [vmin, vmax] = range();
    LevelSpace space{vec(spacing()), vec(origin()), std::ldexp(1.0, int(level))};
    const Dims3 ld = hybon ? hybon->levelDims(level) : dims();
    const double l0 = std::min({space.spacing.x, space.spacing.y, space.spacing.z});
    VsRenderFrame f{};
    auto put = [](float* dst, const Vec3& v) {
        dst[0] = float(v.x), dst[1] = float(v.y), dst[2] = float(v.z), dst[3] = 0.0f;
    };
    if (view.ortho) {
        put(f.origin, space.toVoxel(view.eye));
        put(f.forward, space.dirToVoxel(view.fwd));
        put(f.right, space.dirToVoxel(view.right * view.halfW));
        put(f.up, space.dirToVoxel(view.up * view.halfH));
        f.worldPerT[0] = float(1.0 / (l0 * l0));
        f.flags |= VS_RENDER_ORTHO;
    } else {
        put(f.origin, space.toVoxel(view.eye));
        put(f.forward, space.dirToVoxel(view.fwd));
        put(f.right, space.dirToVoxel(view.right * view.tanX));
        put(f.up, space.dirToVoxel(view.up * view.tanY));
        f.worldPerT[0] = float(1.0 / (l0 * l0));
        f.worldPerT[1] = float(view.tanX * view.tanX / (l0 * l0));
        f.worldPerT[2] = float(view.tanY * view.tanY / (l0 * l0));
    }
    const Vec3 light = glm::normalize(space.dirToVoxel(-vec(scene.shading.lightDirection)));
    put(f.lightDir, light);
    f.dims[0] = int32_t(ld.x), f.dims[1] = int32_t(ld.y), f.dims[2] = int32_t(ld.z);
    f.width = uint32_t(W), f.height = uint32_t(H);
    if (gaussian) f.flags |= VS_RENDER_GAUSSIAN;
    const bool occlusion = opt.occlusion && hybon != nullptr;  // see "Tiles to render" below
    if (occlusion) f.flags |= VS_RENDER_OCCLUSION;
    f.valueMin = float(vmin);
    f.valueMax = float(vmax > vmin ? vmax : vmin + 1.0);
    f.tfSize = opt.tfSize;
    f.muSize = opt.muSize;
    f.sigmaSize = opt.sigmaSize;
    f.sigmaMax = float(vmax - vmin) / 2.0f;
    if (!(f.sigmaMax > 0.0f)) f.sigmaMax = 1.0f;
    f.ambient = scene.shading.ambient, f.diffuse = scene.shading.diffuse;
    f.specular = scene.shading.specular, f.shininess = scene.shading.shininess;
    if (scene.isosurfaces.size() > VS_RENDER_MAX_ISO)
        return invalidArgument("render: at most " + std::to_string(VS_RENDER_MAX_ISO) +
                               " isosurfaces");
    f.opacityFloor = float(scene.opacityFloor);
    f.isoCount = uint32_t(scene.isosurfaces.size());
    for (size_t i = 0; i < scene.isosurfaces.size(); ++i) {
        const Isosurface& s = scene.isosurfaces[i];
        f.isoValue[i] = float(s.value);
        for (int c = 0; c < 3; ++c) f.isoColor[4 * i + c] = s.color[c] * s.color[3];
        f.isoColor[4 * i + 3] = s.color[3];
    }

    // Everything a tile depends on besides its own brick.
    uint64_t viewHash = hashMix(0x5eed, level);
    for (const float* a : {f.origin, f.forward, f.right, f.up, f.worldPerT, f.lightDir})
        for (int i = 0; i < 3; ++i) viewHash = hashDouble(viewHash, a[i]);
    viewHash = hashMix(hashMix(hashMix(viewHash, uint64_t(W) << 32 | uint64_t(H)), f.flags),
                       uint64_t(shade));
    viewHash = hashDouble(hashMix(viewHash, tfUploaded), f.opacityFloor);
    for (const Isosurface& s : scene.isosurfaces) {
        viewHash = hashDouble(viewHash, s.value);
        for (float c : s.color) viewHash = hashDouble(viewHash, c);
    }
    if (shade) {
        for (double c : scene.shading.lightDirection) viewHash = hashDouble(viewHash, c);
        for (float c : {f.ambient, f.diffuse, f.specular, f.shininess})
            viewHash = hashDouble(viewHash, c);
    }

    // The visualization code: what the transfer function shows plus the isovalues.
    const auto [vis0, vis1] = scene.transferFunction.visibleRange();
    uint32_t vis = 0;
    if (vis0 <= vis1)
        vis |= io::hybonHistogramCode(std::max(vis0, vmin), std::min(vis1, vmax), vmin, vmax);
    for (const Isosurface& s : scene.isosurfaces)
        vis |= io::hybonHistogramCode(s.value, s.value, vmin, vmax);

    // The pixel rectangle a box of level voxel space [lo, hi] projects to, padded for rounding
    // (pixel centres at integers); the whole image when a corner lies behind the eye. False when
    // it misses the image.
    auto screenRect = [&](const Vec3& lo, const Vec3& hi, int rect[4]) {
        double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
        bool behind = false;
        for (int c = 0; c < 8; ++c) {
            const Vec3 p{(c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z};
            const glm::dvec3 q = view.project(space.toWorld(p));
            if (!view.ortho && q.z <= 1e-9) behind = true;
            x0 = std::min(x0, q.x), x1 = std::max(x1, q.x);
            y0 = std::min(y0, q.y), y1 = std::max(y1, q.y);
        }
        int rx0 = 0, ry0 = 0, rx1 = W, ry1 = H;
        if (!behind) {
            rx0 = std::max(0, int(std::floor(x0)) - 1);
            ry0 = std::max(0, int(std::floor(y0)) - 1);
            rx1 = std::min(W, int(std::ceil(x1)) + 2);
            ry1 = std::min(H, int(std::ceil(y1)) + 2);
        }
        rect[0] = rx0, rect[1] = ry0, rect[2] = std::max(0, rx1 - rx0),
        rect[3] = std::max(0, ry1 - ry0);
        return rx1 > rx0 && ry1 > ry0;
    };

    // --- The level's bricks: skip by code, cull by screen rectangle, look up tiles -------------
    const uint32_t B = brickSize();
    const Dims3 grid{(ld.x + B - 1) / B, (ld.y + B - 1) / B, (ld.z + B - 1) / B};
    std::vector<BrickRef> refs;
    st.bricksTotal = grid.count();
    for (int64_t bz = 0; bz < grid.z; ++bz)
        for (int64_t by = 0; by < grid.y; ++by)
            for (int64_t bx = 0; bx < grid.x; ++bx) {
                BrickRef r;
                r.b[0] = bx, r.b[1] = by, r.b[2] = bz;
                r.linear = (bz * grid.y + by) * grid.x + bx;
                r.own.lo = {bx * B, by * B, bz * B};
                r.own.hi = {std::min<int64_t>(ld.x, (bx + 1) * B),
                            std::min<int64_t>(ld.y, (by + 1) * B),
                            std::min<int64_t>(ld.z, (bz + 1) * B)};
                r.box.lo = r.own.lo;
                r.box.hi = {std::min(ld.x, r.own.hi.x + 1), std::min(ld.y, r.own.hi.y + 1),
                            std::min(ld.z, r.own.hi.z + 1)};
                if (hybon) {
                    const hybon::BrickLookup lk = hybon->lookup(level, bx, by, bz);
                    if (lk.record < 0) {
                        ++st.bricksEmpty;
                        continue;
                    }
                    const io::HybonRecord& rec = hybon->file().records()[size_t(lk.record)];
                    if (rec.flags & io::kHybonBackground) {
                        ++st.bricksEmpty;
                        continue;
                    }
                    if ((rec.code & vis) == 0) {
                        ++st.bricksSkipped;
                        continue;
                    }
                    if (!rec.hasPayload()) {
                        r.uniform = true;
                        r.mu = rec.mu;
                        r.sigma = rec.sigma;
                        r.version = uint64_t(lk.record) + 1;
                    } else {
                        r.key = hybon->key(level, bx, by, bz);
                    }
                } else {
                    if (!active->brick(r.linear)) {
                        ++st.bricksEmpty;
                        continue;
                    }
                    // The tile shows the brick and the overlap layer of its + neighbours.
                    uint64_t v = 0;
                    for (int c = 0; c < 8; ++c) {
                        const int64_t nx = bx + (c & 1), ny = by + ((c >> 1) & 1),
                                      nz = bz + (c >> 2);
                        if (nx < grid.x && ny < grid.y && nz < grid.z)
                            v = hashMix(v, brickVersion[size_t((nz * grid.y + ny) * grid.x + nx)]);
                    }
                    r.version = v;
                    r.key = BrickKey{kBrickStoreId, 0, BrickKind::kBrick, uint64_t(r.linear)};
                }
                // The screen rectangle of where the brick's samples can lie: a sample at
                // in-plane u belongs to voxel cell floor(u), so [lo, hi) on the in-plane axes
                // (from -0.5 at the volume's faces); the sheets run lo .. hi - 1 along the
                // major axis, which is chosen later, so take the union of both here.
                if (!screenRect(Vec3(r.own.lo.x - 0.5, r.own.lo.y - 0.5, r.own.lo.z - 0.5),
                                Vec3(r.own.hi.x, r.own.hi.y, r.own.hi.z), r.rect)) {
                    ++st.bricksCulled;
                    continue;
                }
                uint64_t id = hashMix(viewHash, uint64_t(r.linear));
                id = hashMix(id, r.uniform ? r.version : (r.key.index ^ (r.version << 1)));
                r.identity = id;
                refs.push_back(std::move(r));
            }
    st.bricksVisited = int64_t(refs.size());

    std::vector<size_t> missing;
    for (size_t i = 0; i < refs.size(); ++i) {
        BrickRef& r = refs[i];
        const BrickKey tk{kTileStoreId, uint16_t(level), BrickKind::kImageTile, r.identity};
        if (auto hit = pool->find<CachedTile>(tk); hit && hit->identity == r.identity) {
            r.tile = hit->image;
            ++st.tilesReused;
        } else {
            missing.push_back(i);
        }
    }
    st.passes.push_back("setup");
    st.passMs["setup"] = msSince(t0);

    // --- Visibility order --------------------------------------------------------------------
    t0 = Clock::now();
    // Bricks of a regular grid in back-to-front order for rays from the eye: per axis, the slabs
    // on the far side of the eye's slab first (lower ones ascending, upper ones descending), the
    // eye's own slab last; nested with the axis the view looks along most outermost, then the
    // other two (a kd-tree over the grid planes, each split valid in any nesting). The outer
    // slabs are the occlusion batches below.
    const Vec3 eyeVoxel = space.toVoxel(view.eye);
    const Vec3 fwdVoxel = space.dirToVoxel(view.fwd);
    auto axisKey = [&](int a, int64_t idx) -> int64_t {
        int64_t e;
        if (view.ortho)
            e = fwdVoxel[a] > 0 ? std::numeric_limits<int32_t>::min()
                                : std::numeric_limits<int32_t>::max();
        else
            e = int64_t(std::floor(eyeVoxel[a] / double(B)));
        if (idx < e) return idx;                       // ascending, first
        if (idx > e) return (int64_t(1) << 40) - idx;  // descending, after
        return int64_t(1) << 41;                       // the eye's slab last
    };
    const Vec3 af = glm::abs(fwdVoxel);
    const int outer = af.x >= af.y && af.x >= af.z ? 0 : (af.y >= af.z ? 1 : 2);
    const int mid = (outer + 1) % 3, inner = (outer + 2) % 3;
    std::vector<size_t> order(refs.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::vector<std::array<int64_t, 3>> keys(refs.size());
    for (size_t i = 0; i < refs.size(); ++i)
        keys[i] = {axisKey(outer, refs[i].b[outer]), axisKey(mid, refs[i].b[mid]),
                   axisKey(inner, refs[i].b[inner])};
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return keys[a] < keys[b]; });
    st.passes.push_back("sort");
    st.passMs["sort"] = msSince(t0);

    // --- Tiles to render, front to back in batches -------------------------------------------
    // Early termination across bricks: the bricks go front to back in batches (the outer slabs
    // of the visibility order); each batch's rays start from the opacity its pixels already have
    // from the batches in front (`prior`, cached tiles included) and stop as a ray inside a tile
    // does, when what is left behind would add under 1/4096. A tile rendered so is only valid
    // behind the same tiles in front of it: for a HYBON store those are fixed by what the tile
    // identity already holds (level, view, image, transfer function, mode, isosurfaces, shading
    // and the store, whose bricks never change while open; the batches follow from the view),
    // so the tile cache stays exact. DTHT bricks change independently from step to step, and a
    // tile must stay valid behind changed bricks for step reuse: there tiles are rendered
    // without occlusion, all in one batch. The flag is in the frame flags, so in the identity.
    std::vector<size_t> isMissing(refs.size(), SIZE_MAX);  // index into `missing`
    for (size_t m = 0; m < missing.size(); ++m) isMissing[missing[m]] = m;
    std::vector<Future<Result<Brick>>> futures(missing.size());
    if (hybon) {  // all requested together, read on the workers while batches render
        for (size_t i = order.size(); i-- > 0;) {
            const size_t m = isMissing[order[i]];
            if (m != SIZE_MAX && !refs[missing[m]].uniform)
                futures[m] = loader->request(refs[missing[m]].key);
        }
    }
    std::vector<float>& prior = stagePrior;
    prior.assign(size_t(W) * size_t(H), 0.0f);
    double loadMs = 0, splatMs = 0;
    const std::string pass =
        std::string("splat") + (iso ? "+isosurface" : "") + (shade ? "+shading" : "");
    for (size_t end = order.size(); end > 0;) {
        // The next batch, front to back: order[begin, end) shares its outer slab.
        size_t begin = end - 1;
        if (occlusion)
            while (begin > 0 && keys[order[begin - 1]][0] == keys[order[end - 1]][0]) --begin;
        else
            begin = 0;
        std::vector<size_t> batchMissing;  // indices into `missing`
        for (size_t i = end; i-- > begin;)
            if (isMissing[order[i]] != SIZE_MAX) batchMissing.push_back(isMissing[order[i]]);
        if (!batchMissing.empty()) {
            t0 = Clock::now();
            StagingFloats& data = stageData;
            data.clear();
            std::vector<VsRenderTile> tiles(batchMissing.size());
            std::vector<std::shared_ptr<const BrickSummary>> summaries(batchMissing.size());
            for (size_t m = 0; m < batchMissing.size(); ++m) {
                BrickRef& r = refs[missing[batchMissing[m]]];
                VsRenderTile& t = tiles[m];
                for (int c = 0; c < 4; ++c) t.rect[c] = r.rect[c];
                for (int a = 0; a < 3; ++a) {
                    t.boxLo[a] = int32_t(r.box.lo[a]), t.boxHi[a] = int32_t(r.box.hi[a]);
                    t.ownLo[a] = int32_t(r.own.lo[a]), t.ownHi[a] = int32_t(r.own.hi[a]);
                }
                // Sheets across the axis the view looks along most at this brick.
                Vec3 dir = view.ortho ? space.dirToVoxel(view.fwd)
                                      : Vec3(r.own.lo.x + r.own.hi.x, r.own.lo.y + r.own.hi.y,
                                             r.own.lo.z + r.own.hi.z) *
                                                0.5 -
                                            eyeVoxel;
                dir = glm::abs(dir);
                t.major = dir.x >= dir.y && dir.x >= dir.z ? 0 : (dir.y >= dir.z ? 1 : 2);
                if (r.uniform) {
                    t.flags = VS_TILE_UNIFORM;
                    t.uniformMu = r.mu;
                    t.uniformSigma = r.sigma;
                    continue;
                }
                const size_t at = data.size();
                if (at > std::numeric_limits<uint32_t>::max())
                    return resourceExhausted(
                        "render: more than 2^32 floats of bricks in one frame");
                t.dataOffset = uint32_t(at);
                if (hybon) {
                    const Result<Brick>& b = futures[batchMissing[m]].get();
                    if (!b.ok()) return b.status();
                    st.bytesRead += b.value().size();
                    const bool normals = hybon->header().hasNormals();
                    if (b.value().size() != io::hybonPayloadBytes(r.box, level, normals))
                        return corrupt(hybon->file().path() + ": brick " + toString(r.key) +
                                       " has the wrong payload size");
                    // Stored per z: a mu plane, then (above level 0) a sigma plane, then (with
                    // normals) a uint16 normal plane; drawn as mu alone or (mu, sigma) pairs, so
                    // that the kernel fetches both with one load. Copies go by bytes: a normal
                    // plane of odd size leaves the next plane unaligned.
                    const Dims3 bs = r.box.size();
                    const size_t plane = size_t(bs.x * bs.y);
                    const size_t zBytes = plane * (level > 0 ? 8 : 4) + (normals ? plane * 2 : 0);
                    const size_t floats = size_t(r.box.count()) * (level > 0 ? 2 : 1);
                    data.resize(at + floats);
                    const auto* src = reinterpret_cast<const uint8_t*>(b.value().bytes().data());
                    float* dst = data.data() + at;
                    if (level == 0) {
                        for (int64_t z = 0; z < bs.z; ++z)
                            std::memcpy(dst + size_t(z) * plane, src + size_t(z) * zBytes,
                                        plane * 4);
                    } else {
                        scratch.resize(2 * plane);
                        for (int64_t z = 0; z < bs.z; ++z, dst += 2 * plane) {
                            std::memcpy(scratch.data(), src + size_t(z) * zBytes, 2 * plane * 4);
                            for (size_t i = 0; i < plane; ++i) {
                                dst[2 * i] = scratch[i];
                                dst[2 * i + 1] = scratch[plane + i];
                            }
                        }
                        t.flags |= VS_TILE_SIGMA;
                    }
                } else {
                    const Dims3 s = r.box.size();
                    const Dims3& d = dthtReader->header().dims;
                    data.resize(at + size_t(s.count()));
                    float* dst = data.data() + at;
                    for (int64_t z = 0; z < s.z; ++z)
                        for (int64_t y = 0; y < s.y; ++y, dst += s.x)
                            std::memcpy(dst,
                                        dthtField.data() +
                                            size_t(((r.box.lo.z + z) * d.y + r.box.lo.y + y) * d.x +
                                                   r.box.lo.x),
                                        size_t(s.x) * sizeof(float));
                }
                // The brick's value ranges, once per brick (its payload is what the key and version
                // name; the identity inside guards against a hash collision as for tiles).
                const uint64_t sid = hashMix(hashMix(hashMix(0x5553, level), uint64_t(r.linear)),
                                             r.key.index ^ (r.version << 1));
                const BrickKey sk{kSummaryStoreId, uint16_t(level), BrickKind::kBrickSummary, sid};
                if (auto hit = pool->find<BrickSummary>(sk); hit && hit->identity == sid) {
                    summaries[m] = hit;
                } else {
                    auto sum = summarize(r, data.data() + at, level > 0);
                    sum->identity = sid;
                    pool->insert<BrickSummary>(sk, sum, sum->bytes());
                    summaries[m] = std::move(sum);
                }
            }
            // Empty space inside the drawn bricks: sheets and cells where nothing can show are
            // skipped, and each tile shrinks to the screen rectangle of its kept cells (a brick
            // whose code admitted it but whose voxels show nothing gets an empty tile).
            Classifier cls;
            {
                // The sampled tables ramp to zero over one step beyond the function's visible
                // interval; a sample there still has a (small) opacity.
                const double step = (vmax - vmin) / double(std::min(opt.tfSize, opt.muSize) - 1);
                cls.vis0 = vis0 - step, cls.vis1 = vis1 + step;
            }
            cls.gaussian = gaussian;
            cls.f = &f;
            cls.floor = f.opacityFloor;
            if (gaussian && f.opacityFloor > 0.0f && opt.floorCells) cls.alphaMax = &alphaMax;
            {
                uint64_t h = hashDouble(hashDouble(hashMix(0xc1a55, gaussian), cls.vis0), cls.vis1);
                // With the floor in Gaussian mode the classes follow the table, not just the
                // visible interval.
                if (cls.alphaMax) h = hashDouble(hashMix(h, tableBuilt), cls.floor);
                for (uint32_t i = 0; i < f.isoCount; ++i) h = hashDouble(h, f.isoValue[i]);
                if (h != cellClassesFor || cellClasses.size() > (size_t(1) << 16)) {
                    cellClasses.clear();
                    cellClassesFor = h;
                }
            }
            std::vector<uint32_t>& cellBits = stageCells;
            cellBits.clear();
            // Work-items: each tile's pixels (or runs of eight pixels of a row, for the lane
            // kernel) padded to whole work-groups, so that a group belongs to one tile
            // (groupTile) and no work-item searches for its tile.
            const bool lanes = opt.splatLanes;
            const uint32_t kGroup = lanes ? 16 : 64;
            std::vector<uint32_t> itemStart;  // of the non-empty tiles, in `launchTiles` order
            std::vector<uint32_t> groupTile;
            std::vector<VsRenderTile> launchTiles;
            std::vector<size_t> launchOf(batchMissing.size(), SIZE_MAX);
            uint64_t pixels = 0;
            for (size_t m = 0; m < batchMissing.size(); ++m) {
                BrickRef& r = refs[missing[batchMissing[m]]];
                VsRenderTile& t = tiles[m];
                const CellClasses* classes = nullptr;
                if (!(t.flags & VS_TILE_UNIFORM)) {
                    const BrickSummary& sum = *summaries[m];
                    auto it = cellClasses.find(sum.identity);
                    if (it == cellClasses.end())
                        it = cellClasses.emplace(sum.identity, classifyCells(r, sum, cls)).first;
                    classes = &it->second;
                }
                const Box3 kept = classifyBrick(r, t, classes, cls, cellBits);
                const int mj = t.major;
                Vec3 lo, hi;
                for (int a = 0; a < 3; ++a) {
                    if (a == mj) {
                        lo[a] = double(kept.lo[a]), hi[a] = double(kept.hi[a] - 1);
                    } else {
                        lo[a] = kept.lo[a] == 0 ? -0.5 : double(kept.lo[a]);
                        hi[a] = kept.hi[a] == ld[a] ? double(ld[a]) - 0.5 : double(kept.hi[a]);
                    }
                }
                if (kept.empty() || !screenRect(lo, hi, r.rect)) {
                    r.rect[2] = r.rect[3] = 0;
                    continue;
                }
                for (int c = 0; c < 4; ++c) t.rect[c] = r.rect[c];
                for (int a = 0; a < 3; ++a)
                    t.clipLo[a] = int32_t(kept.lo[a]), t.clipHi[a] = int32_t(kept.hi[a]);
                t.pixelOffset = uint32_t(pixels);
                const uint64_t n = (lanes ? uint64_t(r.rect[2] + 7) / 8 : uint64_t(r.rect[2])) *
                                   uint64_t(r.rect[3]);
                itemStart.push_back(uint32_t(groupTile.size() * kGroup));
                groupTile.insert(groupTile.end(), size_t((n + kGroup - 1) / kGroup),
                                 uint32_t(launchTiles.size()));
                launchOf[m] = launchTiles.size();
                launchTiles.push_back(t);
                pixels += uint64_t(r.rect[2]) * uint64_t(r.rect[3]);
            }
            if (groupTile.empty()) groupTile.push_back(0), itemStart.push_back(0);
            if (uint64_t(groupTile.size()) * kGroup > std::numeric_limits<uint32_t>::max())
                return resourceExhausted("render: more than 2^32 tile pixels in one frame");
            if (cellBits.empty()) cellBits.push_back(0u);
            if (launchTiles.empty()) launchTiles.resize(1);  // a buffer needs bytes; pixels == 0
            if (data.empty()) data.push_back(0.0f);
            loadMs += msSince(t0);

            t0 = Clock::now();
            std::string options;
            std::string name = lanes ? "vs_render_splat_x8" : "vs_render_splat";
            if (iso) options += " -DVS_RENDER_ISO", name += "_iso";
            if (shade) options += " -DVS_RENDER_SHADE", name += "_shade";
            VS_ASSIGN_OR_RETURN(ClKernel * k, kernel("render", name, options));
            VS_ASSIGN_OR_RETURN(ClBuffer dataBuf,
                                ClBuffer::wrapHost(*ctx, data.data(), data.size() * sizeof(float)));
            VS_ASSIGN_OR_RETURN(ClBuffer tileBuf,
                                ClBuffer::fromVector(*ctx, launchTiles, BufferAccess::kReadOnly));
            VS_ASSIGN_OR_RETURN(ClBuffer cellBuf,
                                ClBuffer::fromVector(*ctx, cellBits, BufferAccess::kReadOnly));
            VS_ASSIGN_OR_RETURN(ClBuffer startBuf,
                                ClBuffer::fromVector(*ctx, itemStart, BufferAccess::kReadOnly));
            VS_ASSIGN_OR_RETURN(ClBuffer groupBuf,
                                ClBuffer::fromVector(*ctx, groupTile, BufferAccess::kReadOnly));
            VS_ASSIGN_OR_RETURN(ClBuffer frame,
                                ClBuffer::fromHost(*ctx, &f, sizeof f, BufferAccess::kReadOnly));
            VS_ASSIGN_OR_RETURN(ClBuffer * outBufP,
                                grown(splatOut, std::max<uint64_t>(pixels, 1) * 16));
            ClBuffer& outBuf = *outBufP;
            VS_ASSIGN_OR_RETURN(ClBuffer * priorBufP,
                                grown(priorDev, prior.size() * sizeof(float)));
            ClBuffer& priorBuf = *priorBufP;
            if (occlusion)
                VS_RETURN_IF_ERROR(priorBuf.upload(prior.data(), prior.size() * sizeof(float)));
            uint32_t zero = 0;
            VS_ASSIGN_OR_RETURN(ClBuffer countBuf, ClBuffer::fromHost(*ctx, &zero, sizeof zero));
            if (!dummy.valid()) {  // mean mode reads no table, but the argument must be a buffer
                VS_ASSIGN_OR_RETURN(dummy, ClBuffer::create(*ctx, 16));
            }
            const ClBuffer& tableArg = gaussian ? table2d : dummy;
            if (pixels > 0)
                VS_RETURN_IF_ERROR(launch(*ctx, *k, NDRange(groupTile.size() * kGroup),
                                          NDRange(kGroup), tileBuf, startBuf, groupBuf, dataBuf,
                                          tf1d, tableArg, frame, outBuf, countBuf, cellBuf,
                                          priorBuf));
            StagingFloats& out = stageOut;
            out.resize(pixels * 4);
            if (pixels) VS_RETURN_IF_ERROR(outBuf.download(out.data(), pixels * 16));
            VS_RETURN_IF_ERROR(countBuf.download(&zero, sizeof zero));
            st.splats += zero;
            st.tilesRendered += int64_t(batchMissing.size());
            splatMs += msSince(t0);
            for (size_t m = 0; m < batchMissing.size(); ++m) {
                BrickRef& r = refs[missing[batchMissing[m]]];
                const size_t n =
                    launchOf[m] != SIZE_MAX ? size_t(r.rect[2]) * size_t(r.rect[3]) * 4 : 0;
                std::shared_ptr<TileImage> img = tileStore->make(n);
                img->x = r.rect[0], img->y = r.rect[1], img->w = r.rect[2], img->h = r.rect[3];
                if (launchOf[m] != SIZE_MAX) {
                    const ptrdiff_t from = ptrdiff_t(launchTiles[launchOf[m]].pixelOffset) * 4;
                    img->rgba.assign(out.begin() + from, out.begin() + from + ptrdiff_t(n));
                }
                r.tile = img;
                auto cached = std::make_shared<CachedTile>();
                cached->identity = r.identity;
                cached->image = img;
                const BrickKey tk{kTileStoreId, uint16_t(level), BrickKind::kImageTile, r.identity};
                if (pool->insert<CachedTile>(
                        tk, cached, img->rgba.capacity() * sizeof(float) + sizeof(TileImage)))
                    tileKeys.push_back(tk);
            }
            // Keys of tiles the pool has since evicted are dropped now and then, so that the
            // list stays a few times what the pool holds over a long interactive session.
            if (tileKeys.size() > std::max<size_t>(4096, 2 * tileKeysKept)) {
                std::erase_if(tileKeys, [&](const BrickKey& key) { return !pool->contains(key); });
                tileKeysKept = tileKeys.size();
            }
        }
        // The opacity in front of the next batch: this batch's tiles under what was there (the
        // order inside a batch does not matter for alpha alone).
        if (occlusion && begin > 0) {
            for (size_t i = begin; i < end; ++i) {
                const TileImage& t = *refs[order[i]].tile;
                for (int y = 0; y < t.h; ++y) {
                    float* row = prior.data() + size_t(t.y + y) * size_t(W) + size_t(t.x);
                    const float* a = t.rgba.data() + size_t(y) * size_t(t.w) * 4 + 3;
                    for (int x = 0; x < t.w; ++x) row[x] += (1.0f - row[x]) * a[4 * x];
                }
            }
        }
        end = begin;
    }
    if (!missing.empty()) {
        st.passes.push_back("load");
        st.passMs["load"] = loadMs;
        st.passes.push_back(pass);
        st.passMs[pass] = splatMs;
        if (st.splats > 0) {
            // Refine the automatic level's cost model: ms per composited sample.
            nsPerSample = 0.5 * nsPerSample + 0.5 * (splatMs * 1e6 / double(st.splats));
        }
    }

    std::vector<std::shared_ptr<const TileImage>> sorted;
    sorted.reserve(order.size());
    for (size_t i : order)
        if (refs[i].tile->w > 0 && refs[i].tile->h > 0) sorted.push_back(refs[i].tile);

    t0 = Clock::now();
    {
        // Pack the tiles (back to front) and the per-block lists (front to back).
        std::vector<VsRenderTile> desc(sorted.size());
        uint64_t total = 0;
        for (size_t i = 0; i < sorted.size(); ++i) {
            const TileImage& t = *sorted[i];
            desc[i].rect[0] = t.x, desc[i].rect[1] = t.y, desc[i].rect[2] = t.w,
            desc[i].rect[3] = t.h;
            desc[i].pixelOffset = uint32_t(total);
            total += uint64_t(t.w) * uint64_t(t.h);
        }
        if (total > std::numeric_limits<uint32_t>::max())
            return resourceExhausted("render: more than 2^32 tile pixels in one frame");
        StagingFloats& pix = stagePix;
        pix.resize(std::max<uint64_t>(total, 1) * 4);
        for (size_t i = 0; i < sorted.size(); ++i)
            std::memcpy(pix.data() + size_t(desc[i].pixelOffset) * 4, sorted[i]->rgba.data(),
                        sorted[i]->rgba.size() * sizeof(float));
        st.tileBytes = total * 16;
        const int bx = (W + kBlock - 1) / kBlock, by = (H + kBlock - 1) / kBlock;
        std::vector<uint32_t> count(size_t(bx) * by + 1, 0);
        for (const VsRenderTile& t : desc)
            for (int y = t.rect[1] / kBlock; y <= (t.rect[1] + t.rect[3] - 1) / kBlock; ++y)
                for (int x = t.rect[0] / kBlock; x <= (t.rect[0] + t.rect[2] - 1) / kBlock; ++x)
                    ++count[size_t(y) * bx + x + 1];
        std::partial_sum(count.begin(), count.end(), count.begin());
        std::vector<uint32_t> list(std::max<uint32_t>(count.back(), 1));
        std::vector<uint32_t> fill(count.begin(), count.end() - 1);
        for (size_t ii = sorted.size(); ii-- > 0;) {  // front to back
            const VsRenderTile& t = desc[ii];
            for (int y = t.rect[1] / kBlock; y <= (t.rect[1] + t.rect[3] - 1) / kBlock; ++y)
                for (int x = t.rect[0] / kBlock; x <= (t.rect[0] + t.rect[2] - 1) / kBlock; ++x)
                    list[fill[size_t(y) * bx + x]++] = uint32_t(ii);
        }
        if (desc.empty()) desc.resize(1);
        VS_ASSIGN_OR_RETURN(ClKernel * k, kernel("render", "vs_render_composite", ""));
        VS_ASSIGN_OR_RETURN(ClBuffer pixBuf,
                            ClBuffer::wrapHost(*ctx, pix.data(), pix.size() * sizeof(float)));
        VS_ASSIGN_OR_RETURN(ClBuffer descBuf,
                            ClBuffer::fromVector(*ctx, desc, BufferAccess::kReadOnly));
        VS_ASSIGN_OR_RETURN(ClBuffer startBuf,
                            ClBuffer::fromVector(*ctx, count, BufferAccess::kReadOnly));
        VS_ASSIGN_OR_RETURN(ClBuffer listBuf,
                            ClBuffer::fromVector(*ctx, list, BufferAccess::kReadOnly));
        VS_ASSIGN_OR_RETURN(ClBuffer * outBufP, grown(compositeOut, size_t(W) * H * 16));
        ClBuffer& outBuf = *outBufP;
        const auto& bg = scene.image.background;
        const cl_float4 bgp = {{bg[0] * bg[3], bg[1] * bg[3], bg[2] * bg[3], bg[3]}};
        VS_RETURN_IF_ERROR(launch(*ctx, *k, NDRange(size_t(bx) * kBlock, size_t(by) * kBlock),
                                  NDRange(kBlock, kBlock), pixBuf, descBuf, startBuf, listBuf,
                                  cl_uint(bx), cl_uint(W), cl_uint(H), bgp, outBuf));
        VS_RETURN_IF_ERROR(outBuf.download(rgba, size_t(W) * H * 16));
    }
    st.passes.push_back("composite");
    st.passMs["composite"] = msSince(t0);
    st.kernelsBuilt.assign(kernelsBuilt.begin(), kernelsBuilt.end());
    st.cache = pool->stats();
    st.camera = cam;
    st.time = active ? active->time() : -1;
    st.updateMs = lastUpdateMs;
    lastUpdateMs = 0;
    st.frameMs = msSince(frameStart);
    return st;
}

// --- Public -------------------------------------------------------------------------------------

Renderer::Renderer() : m_impl(std::make_unique<Impl>()) {}
Renderer::~Renderer() {
    if (m_impl) {
        m_impl->loader.reset();  // cancels reads before the executor goes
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
    m.pool = std::make_shared<CachePool>(options.cacheBytes);
    // Spare tile storage up to 1/16 of the budget (64 MiB of the default 1 GiB): several
    // frames' worth of tiles at 512x512 (10 MB at level 0).
    m.tileStore = std::make_shared<TileRecycler>(size_t(options.cacheBytes / 16));
    m.executor = std::make_unique<ThreadPoolExecutor>(size_t(std::max(1, options.ioThreads)));
    return r;
}

Status Renderer::setScene(const Scene& scene) {
    VS_RETURN_IF_ERROR(m_impl->openData(scene.data));
    m_impl->scene = scene;
    m_impl->haveScene = true;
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
Status Renderer::setTime(int64_t t) {
    if (!m_impl->active) return invalidArgument("renderer: setTime needs a DTHT scene");
    SceneData d = m_impl->scene.data;
    d.time = t;
    VS_RETURN_IF_ERROR(m_impl->openData(d));
    m_impl->scene.data.time = t;
    return Status::Ok();
}
Status Renderer::setRange(double lo, double hi) {
    if (!m_impl->active) return invalidArgument("renderer: setRange needs a DTHT scene");
    SceneData d = m_impl->scene.data;
    d.range = std::array<double, 2>{lo, hi};
    VS_RETURN_IF_ERROR(m_impl->openData(d));
    m_impl->scene.data.range = d.range;
    return Status::Ok();
}

const Scene& Renderer::scene() const { return m_impl->scene; }
Dims3 Renderer::dims() const { return m_impl->dims(); }
uint32_t Renderer::levels() const { return m_impl->levels(); }
std::pair<double, double> Renderer::valueRange() const { return m_impl->range(); }
void Renderer::dropTiles() {
    for (const BrickKey& k : m_impl->tileKeys) m_impl->pool->erase(k);
    m_impl->tileKeys.clear();
    m_impl->tileKeysKept = 0;
}
ClContext& Renderer::context() { return *m_impl->ctx; }
CachePool& Renderer::cache() { return *m_impl->pool; }

Result<FrameStats> Renderer::render(float* rgba) { return m_impl->render(rgba); }

Result<FrameStats> Renderer::renderRgba8(uint8_t* rgba) {
    const size_t n = size_t(m_impl->scene.image.width) * size_t(m_impl->scene.image.height);
    std::vector<float> f(n * 4);
    VS_ASSIGN_OR_RETURN(FrameStats st, render(f.data()));
    for (size_t i = 0; i < n; ++i) {
        const float a = f[4 * i + 3];
        for (int c = 0; c < 3; ++c) {
            const float v = a > 0.0f ? f[4 * i + c] / a : 0.0f;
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

namespace {
// A string as the inside of a JSON string literal.
std::string jsonEscaped(const std::string& in) {
    std::string out;
    for (const char c : in) {
        if (c == '"' || c == '\\') {
            out += '\\';
            out += c;
        } else if (static_cast<unsigned char>(c) < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", c);
            out += buf;
        } else {
            out += c;
        }
    }
    return out;
}
}  // namespace

std::string FrameStats::toJson() const {
    std::ostringstream o;
    o.precision(6);
    o << "{\n  \"frame_ms\": " << frameMs << ",\n  \"level\": " << level
      << ",\n  \"distribution\": \"" << distribution << "\",\n  \"opacity_floor\": " << opacityFloor
      << ",\n  \"device\": \"" << jsonEscaped(device) << "\",\n  \"pocl_affinity\": "
      << (poclAffinity.empty() ? std::string("null") : '"' + jsonEscaped(poclAffinity) + '"')
      << ",\n  \"passes\": [";
    for (size_t i = 0; i < passes.size(); ++i) o << (i ? ", " : "") << '"' << passes[i] << '"';
    o << "],\n  \"pass_ms\": {";
    size_t i = 0;
    for (const auto& [k, v] : passMs) o << (i++ ? ", " : "") << '"' << k << "\": " << v;
    o << "},\n  \"kernels_built\": [";
    for (size_t j = 0; j < kernelsBuilt.size(); ++j)
        o << (j ? ", " : "") << '"' << kernelsBuilt[j] << '"';
    o << "],\n  \"bricks_total\": " << bricksTotal << ",\n  \"bricks_visited\": " << bricksVisited
      << ",\n  \"bricks_skipped\": " << bricksSkipped << ",\n  \"bricks_empty\": " << bricksEmpty
      << ",\n  \"bricks_culled\": " << bricksCulled << ",\n  \"tiles_rendered\": " << tilesRendered
      << ",\n  \"tiles_reused\": " << tilesReused << ",\n  \"splats\": " << splats
      << ",\n  \"bytes_read\": " << bytesRead << ",\n  \"tile_bytes\": " << tileBytes
      << ",\n  \"time\": " << time << ",\n  \"update_ms\": " << updateMs;
    if (rmseVsReference >= 0) o << ",\n  \"rmse_vs_reference\": " << rmseVsReference;
    if (!frameMsEach.empty()) {
        o << ",\n  \"frame_ms_each\": [";
        for (size_t j = 0; j < frameMsEach.size(); ++j) o << (j ? ", " : "") << frameMsEach[j];
        o << "]";
    }
    o << ",\n  \"camera\": {\"eye\": [" << camera.eye[0] << ", " << camera.eye[1] << ", "
      << camera.eye[2] << "], \"center\": [" << camera.center[0] << ", " << camera.center[1] << ", "
      << camera.center[2] << "], \"up\": [" << camera.up[0] << ", " << camera.up[1] << ", "
      << camera.up[2] << "], "
      << (camera.orthographic ? "\"ortho_height\": " + std::to_string(camera.orthoHeight)
                              : "\"fov\": " + std::to_string(camera.fovDegrees))
      << "}"
      << ",\n  \"cache\": {\"hits\": " << cache.hits << ", \"misses\": " << cache.misses
      << ", \"evictions\": " << cache.evictions << ", \"resident_bytes\": " << cache.residentBytes
      << ", \"budget_bytes\": " << cache.budgetBytes << "}\n}\n";
    return o.str();
}

// --- References ---------------------------------------------------------------------------------

std::array<double, 4> gaussianTableReference(const TransferFunction& tf, double lo, double hi,
                                             double mu, double sigma) {
    auto premul = [&](double v) {
        const Rgba c = tf.evaluate(v);
        return std::array<double, 4>{double(c[0]) * c[3], double(c[1]) * c[3], double(c[2]) * c[3],
                                     double(c[3])};
    };
    if (!(sigma > 0)) return premul(mu);
    // Midpoint rule on a grid fine against both sigma and the range.
    const int n = 200000;
    std::array<double, 4> acc{0, 0, 0, 0};
    double mass = 0;
    const double h = (hi - lo) / n;
    for (int i = 0; i < n; ++i) {
        const double s = lo + (i + 0.5) * h;
        const double z = (s - mu) / sigma;
        const double w = std::exp(-0.5 * z * z);
        if (w == 0) continue;
        const auto c = premul(s);
        for (int k = 0; k < 4; ++k) acc[k] += w * c[k];
        mass += w;
    }
    if (mass > 0)
        for (double& v : acc) v /= mass;
    return acc;
}

std::vector<float> compositeReference(const std::vector<TileImage>& tiles, int width, int height,
                                      const std::array<float, 4>& bg) {
    std::vector<double> acc(size_t(width) * height * 4);
    const double b[4] = {double(bg[0]) * bg[3], double(bg[1]) * bg[3], double(bg[2]) * bg[3],
                         double(bg[3])};
    for (size_t p = 0; p < size_t(width) * height; ++p)
        for (int c = 0; c < 4; ++c) acc[4 * p + c] = b[c];
    for (const TileImage& t : tiles)  // back to front: over
        for (int y = 0; y < t.h; ++y)
            for (int x = 0; x < t.w; ++x) {
                const int X = t.x + x, Y = t.y + y;
                if (X < 0 || Y < 0 || X >= width || Y >= height) continue;
                const float* s = t.rgba.data() + 4 * (size_t(y) * t.w + x);
                double* d = acc.data() + 4 * (size_t(Y) * width + X);
                for (int c = 0; c < 4; ++c) d[c] = s[c] + (1.0 - s[3]) * d[c];
            }
    return std::vector<float>(acc.begin(), acc.end());
}

Result<std::vector<float>> compositeOnDevice(ClContext& ctx, const std::vector<TileImage>& tiles,
                                             int width, int height,
                                             const std::array<float, 4>& bg) {
    // Mirrors the compositing pass of Renderer::Impl::render with given tiles.
    std::vector<VsRenderTile> desc(std::max<size_t>(tiles.size(), 1));
    uint64_t total = 0;
    for (size_t i = 0; i < tiles.size(); ++i) {
        const TileImage& t = tiles[i];
        if (t.x < 0 || t.y < 0 || t.w <= 0 || t.h <= 0 || t.x + t.w > width || t.y + t.h > height ||
            t.rgba.size() != size_t(t.w) * t.h * 4)
            return invalidArgument("compositeOnDevice: tile " + std::to_string(i) +
                                   " is not a rectangle inside the image");
        desc[i].rect[0] = t.x, desc[i].rect[1] = t.y, desc[i].rect[2] = t.w, desc[i].rect[3] = t.h;
        desc[i].pixelOffset = uint32_t(total);
        total += uint64_t(t.w) * t.h;
    }
    std::vector<float> pix(std::max<uint64_t>(total, 1) * 4);
    for (size_t i = 0; i < tiles.size(); ++i)
        std::memcpy(pix.data() + size_t(desc[i].pixelOffset) * 4, tiles[i].rgba.data(),
                    tiles[i].rgba.size() * sizeof(float));
    const int bx = (width + kBlock - 1) / kBlock, by = (height + kBlock - 1) / kBlock;
    std::vector<uint32_t> start(size_t(bx) * by + 1, 0);
    std::vector<std::vector<uint32_t>> per(size_t(bx) * by);
    for (size_t ii = tiles.size(); ii-- > 0;) {
        const VsRenderTile& t = desc[ii];
        for (int y = t.rect[1] / kBlock; y <= (t.rect[1] + t.rect[3] - 1) / kBlock; ++y)
            for (int x = t.rect[0] / kBlock; x <= (t.rect[0] + t.rect[2] - 1) / kBlock; ++x)
                per[size_t(y) * bx + x].push_back(uint32_t(ii));
    }
    std::vector<uint32_t> list;
    for (size_t b = 0; b < per.size(); ++b) {
        list.insert(list.end(), per[b].begin(), per[b].end());
        start[b + 1] = uint32_t(list.size());
    }
    if (list.empty()) list.push_back(0);
    VS_ASSIGN_OR_RETURN(ClKernel * k, ctx.programs().kernel("render", "vs_render_composite"));
    VS_ASSIGN_OR_RETURN(ClBuffer pixBuf, ClBuffer::fromVector(ctx, pix, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer descBuf, ClBuffer::fromVector(ctx, desc, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer startBuf,
                        ClBuffer::fromVector(ctx, start, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer listBuf, ClBuffer::fromVector(ctx, list, BufferAccess::kReadOnly));
    VS_ASSIGN_OR_RETURN(ClBuffer outBuf, ClBuffer::create(ctx, size_t(width) * height * 16));
    const cl_float4 bgp = {{bg[0] * bg[3], bg[1] * bg[3], bg[2] * bg[3], bg[3]}};
    VS_RETURN_IF_ERROR(launch(ctx, *k, NDRange(size_t(bx) * kBlock, size_t(by) * kBlock),
                              NDRange(kBlock, kBlock), pixBuf, descBuf, startBuf, listBuf,
                              cl_uint(bx), cl_uint(width), cl_uint(height), bgp, outBuf));
    std::vector<float> out(size_t(width) * height * 4);
    VS_RETURN_IF_ERROR(outBuf.download(out.data(), out.size() * sizeof(float)));
    return out;
}

}  // namespace vs::render
