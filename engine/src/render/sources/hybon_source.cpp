// HYBON render source: record lookup (branch-on-need fallback to collapsed ancestors), histogram
// code skipping, and payload staging from the store's per-z (mu plane, sigma plane, normals).
#include "hybon_source.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "volstream/io/hybon_format.h"

namespace vs::render {
namespace {
// The store id of HYBON bricks in the renderer's pool (tiles and summaries use others).
constexpr uint32_t kHybonStoreId = 1;
}  // namespace

Result<std::shared_ptr<HybonSource>> HybonSource::open(const std::string& path,
                                                       const SourceResources& res) {
    std::shared_ptr<HybonSource> s(new HybonSource());
    VS_ASSIGN_OR_RETURN(s->m_store, hybon::HybonStore::open(path, kHybonStoreId));
    BrickLoaderOptions lo;
    lo.queueCapacity = 1 << 16;
    lo.maxConcurrentReads = size_t(std::max(1, res.ioThreads)) * 2;
    s->m_loader = std::make_shared<BrickLoader>(s->m_store, res.pool, *res.executor, lo);
    s->m_pool = res.pool;
    return s;
}

HybonSource::~HybonSource() {
    m_pending.clear();  // cancels the reads nobody waits for before the loader goes
    m_loader.reset();
}

Result<SourceBrick> HybonSource::classify(uint32_t level, int64_t bx, int64_t by, int64_t bz,
                                          uint32_t visCode) {
    SourceBrick out;
    const hybon::BrickLookup lk = m_store->lookup(level, bx, by, bz);
    if (lk.record < 0) return out;
    const io::HybonRecord& rec = m_store->file().records()[size_t(lk.record)];
    if (rec.flags & io::kHybonBackground) return out;
    if ((rec.code & visCode) == 0) {
        out.kind = BrickClass::kSkipped;
        return out;
    }
    if (!rec.hasPayload()) {
        out.kind = BrickClass::kUniform;
        out.mu = rec.mu;
        out.sigma = rec.sigma;
        out.version = uint64_t(lk.record) + 1;  // the store never changes while open
        return out;
    }
    out.kind = BrickClass::kPayload;
    out.key = m_store->key(level, bx, by, bz);
    // The record's span is of the exact values; a lossy brick decodes within the tolerance.
    const double tol = m_store->header().tolerance;
    out.lo = float(double(rec.min) - tol), out.hi = float(double(rec.max) + tol);
    if (tol > 0)
        out.lo = std::nextafter(out.lo, -INFINITY), out.hi = std::nextafter(out.hi, INFINITY);
    return out;
}

void HybonSource::prefetch(uint32_t level, const std::vector<BrickKey>& keys) {
    (void)level;
    m_pending.clear();  // cancels the reads nobody waits for any more
    m_pendingBytes = 0;
    m_staged.clear();
    m_ahead.assign(keys.begin(), keys.end());
    topUp();
}

RenderSource::AheadStats HybonSource::prefetchAhead(uint32_t level,
                                                    const std::vector<BrickKey>& keys,
                                                    uint64_t maxBytes) {
    (void)level;
    AheadStats st;
    m_loader->dropPrefetches();  // the previous view's, where they have not started
    for (const BrickKey& k : keys) {
        const uint64_t bytes = payloadBytes(k);
        if (st.bytes + bytes > maxBytes) break;
        // Below the frame's own requests (priority 0), which evict these from a full queue.
        const PrefetchResult r = m_loader->prefetch(k, -1);
        if (r == PrefetchResult::kResident) {
            ++st.resident;
        } else if (r == PrefetchResult::kRefused) {
            ++st.refused;
        } else {
            ++st.requested;
            st.bytes += bytes;
        }
    }
    return st;
}

uint64_t HybonSource::payloadBytes(const BrickKey& key) const {
    const Dims3 d = m_store->levelDims(key.level);
    const uint64_t B = m_store->header().brickSize + 1;  // with the overlap
    const uint64_t side =
        std::min<uint64_t>(B, uint64_t(std::max<int64_t>(1, std::max({d.x, d.y, d.z}))));
    return side * side * side * (key.level > 0 ? 8 : 4);
}

void HybonSource::topUp() {
    const uint64_t window = m_pool ? m_pool->budget() / 8 : 0;
    while (!m_ahead.empty() && (m_pending.empty() || m_pendingBytes < window)) {
        const BrickKey k = m_ahead.front();
        m_ahead.pop_front();
        if (m_pending.count(k) || m_staged.count(k)) continue;
        const uint64_t bytes = payloadBytes(k);
        m_pending.emplace(k, Pending{m_loader->request(k), bytes});
        m_pendingBytes += bytes;
    }
}

Result<uint64_t> HybonSource::stage(uint32_t level, const Box3& box, const SourceBrick& brick,
                                    float* out) {
    Future<Result<Brick>> f;
    if (auto it = m_pending.find(brick.key); it != m_pending.end()) {
        f = std::move(it->second.future);
        m_pendingBytes -= it->second.bytes;
        m_pending.erase(it);
    } else {
        f = m_loader->request(brick.key);
    }
    if (!m_ahead.empty()) m_staged.insert(brick.key);
    topUp();  // the next read starts before this one's samples are copied
    const Result<Brick>& b = f.get();
    if (!b.ok()) return b.status();
    const bool normals = m_store->header().hasNormals();
    if (b.value().size() != io::hybonPayloadBytes(box, level, normals))
        return corrupt(m_store->file().path() + ": brick " + toString(brick.key) +
                       " has the wrong payload size");
    // Stored per z: a mu plane, then (above level 0) a sigma plane, then (with normals) a uint16
    // normal plane; drawn as mu alone or (mu, sigma) pairs, so that the kernel fetches both with
    // one load. Copies go by bytes: a normal plane of odd size leaves the next plane unaligned.
    const Dims3 bs = box.size();
    const size_t plane = size_t(bs.x * bs.y);
    const size_t zBytes = plane * (level > 0 ? 8 : 4) + (normals ? plane * 2 : 0);
    const auto* src = reinterpret_cast<const uint8_t*>(b.value().bytes().data());
    float* dst = out;
    if (level == 0) {
        for (int64_t z = 0; z < bs.z; ++z)
            std::memcpy(dst + size_t(z) * plane, src + size_t(z) * zBytes, plane * 4);
    } else {
        m_scratch.resize(2 * plane);
        for (int64_t z = 0; z < bs.z; ++z, dst += 2 * plane) {
            std::memcpy(m_scratch.data(), src + size_t(z) * zBytes, 2 * plane * 4);
            for (size_t i = 0; i < plane; ++i) {
                dst[2 * i] = m_scratch[i];
                dst[2 * i + 1] = m_scratch[plane + i];
            }
        }
    }
    return uint64_t(b.value().size());
}

}  // namespace vs::render
