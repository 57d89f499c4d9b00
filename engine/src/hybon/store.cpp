// HybonStore: the .hybon reader behind the BrickLoader, lookups and level extraction.
#include "volstream/hybon/store.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "volstream/async/brick_loader.h"
#include "volstream/async/cache_pool.h"
#include "volstream/async/executor.h"
#include "volstream/io/volume_source.h"

namespace vs::hybon {
namespace {
constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
}

Result<std::shared_ptr<HybonStore>> HybonStore::open(const std::string& path, uint32_t storeId) {
    std::shared_ptr<HybonStore> s(new HybonStore());
    VS_ASSIGN_OR_RETURN(s->m_file, io::HybonFile::open(path));
    s->m_storeId = storeId;
    return s;
}

Dims3 HybonStore::levelDims(uint32_t level) const {
    return io::hybonLevelDims(header().dims, level);
}
Dims3 HybonStore::brickGrid(uint32_t level) const {
    return io::hybonBrickGrid(header().dims, level, header().brickSize);
}

BrickKey HybonStore::key(uint32_t level, int64_t bx, int64_t by, int64_t bz) const {
    return BrickKey{m_storeId, static_cast<uint16_t>(level), BrickKind::kBrick,
                    io::hybonNodeIndex(level, m_file->rootLevel(), bx, by, bz)};
}

BrickLookup HybonStore::lookup(uint32_t level, int64_t bx, int64_t by, int64_t bz) const {
    const Dims3 g = brickGrid(level);
    if (level >= header().levels || bx < 0 || by < 0 || bz < 0 || bx >= g.x || by >= g.y ||
        bz >= g.z)
        return {};
    const uint32_t root = m_file->rootLevel();
    for (uint32_t n = level; n < header().levels; ++n) {
        const int64_t r = m_file->find(n, io::hybonNodeIndex(n, root, bx, by, bz));
        if (r >= 0) {
            const bool exact = n == level;
            if (exact || !m_file->records()[size_t(r)].hasPayload()) return {r, exact};
            return {};  // an ancestor with a payload but no child here: a damaged index
        }
        // The parent: parent = index / 8 in the node numbering, i.e. half the brick coordinates.
        if (n < root) bx >>= 1, by >>= 1, bz >>= 1;
    }
    return {};
}

std::vector<size_t> HybonStore::bricksMatching(uint32_t level, uint32_t visCode) const {
    std::vector<size_t> out;
    const auto& recs = m_file->records();
    auto it = std::lower_bound(recs.begin(), recs.end(), level,
                               [](const io::HybonRecord& r, uint32_t l) { return r.level < l; });
    for (; it != recs.end() && it->level == level; ++it)
        if (it->code & visCode) out.push_back(static_cast<size_t>(it - recs.begin()));
    return out;
}

uint32_t HybonStore::visualizationCode(double lo, double hi) const {
    return io::hybonHistogramCode(lo, hi, header().valueMin, header().valueMax);
}

Status HybonStore::unpack(const Brick& brick, const io::HybonHeader& h, HybonBrick& out) {
    const uint32_t level = brick.key.level;
    const uint32_t root = io::hybonRootLevel(h.dims, h.brickSize);
    int64_t bx, by, bz;
    if (!io::hybonNodeCoords(brick.key.index, level, root, &bx, &by, &bz))
        return invalidArgument("not a HYBON brick key: " + toString(brick.key));
    out.level = level;
    out.box = io::hybonBrickBox(io::hybonLevelDims(h.dims, level), bx, by, bz, h.brickSize);
    const size_t n = static_cast<size_t>(out.box.count());
    if (brick.size() != io::hybonPayloadBytes(out.box, level, h.hasNormals()))
        return corrupt("brick " + toString(brick.key) + " has the wrong payload size");
    out.mu.resize(n);
    out.sigma.assign(n, 0.0f);
    const Dims3 s = out.box.size();
    const size_t plane = static_cast<size_t>(s.x * s.y);
    const bool normals = h.hasNormals();
    if (normals)
        out.normals.resize(n);
    else
        out.normals.clear();
    const auto* src = reinterpret_cast<const uint8_t*>(brick.bytes().data());
    for (int64_t z = 0; z < s.z; ++z) {
        std::memcpy(out.mu.data() + size_t(z) * plane, src, plane * sizeof(float));
        src += plane * sizeof(float);
        if (level > 0) {
            std::memcpy(out.sigma.data() + size_t(z) * plane, src, plane * sizeof(float));
            src += plane * sizeof(float);
        }
        if (normals) {
            std::memcpy(out.normals.data() + size_t(z) * plane, src, plane * sizeof(uint16_t));
            src += plane * sizeof(uint16_t);
        }
    }
    if (level == 0)  // σ = 0, except that background is NaN in both
        for (size_t i = 0; i < n; ++i)
            if (std::isnan(out.mu[i])) out.sigma[i] = kNaNf;
    return Status::Ok();
}

Result<Brick> HybonStore::read(const BrickKey& key) {
    const int64_t r = m_file->find(key.level, key.index);
    if (r < 0 || key.kind != BrickKind::kBrick || key.storeId != m_storeId)
        return notFound(m_file->path() + ": no brick " + toString(key));
    const io::HybonRecord& rec = m_file->records()[size_t(r)];
    if (!rec.hasPayload())
        return notFound(m_file->path() + ": " + io::hybonBrickName(rec, m_file->rootLevel()) +
                        " is a collapsed leaf without payload");
    const uint64_t bytes = byteSizeHint(key);
    BrickBytes payload(bytes);
    VS_RETURN_IF_ERROR(m_file->readPayload(size_t(r), payload.data(), bytes));
    return Brick::make(key, std::move(payload));
}

uint64_t HybonStore::byteSizeHint(const BrickKey& key) const {
    int64_t bx, by, bz;
    if (key.level >= header().levels ||
        !io::hybonNodeCoords(key.index, key.level, m_file->rootLevel(), &bx, &by, &bz))
        return 0;
    return io::hybonPayloadBytes(
        io::hybonBrickBox(levelDims(key.level), bx, by, bz, header().brickSize), key.level,
        header().hasNormals());
}

Result<HybonBrick> HybonStore::readBrick(size_t i) const {
    const io::HybonRecord& rec = m_file->records().at(i);
    int64_t bx, by, bz;
    io::hybonNodeCoords(rec.nodeIndex, rec.level, m_file->rootLevel(), &bx, &by, &bz);
    Brick b;
    b.key = key(rec.level, bx, by, bz);
    BrickBytes payload(byteSizeHint(b.key));
    VS_RETURN_IF_ERROR(m_file->readPayload(i, payload.data(), payload.size()));
    b.payload = std::make_shared<const BrickBytes>(std::move(payload));
    HybonBrick out;
    VS_RETURN_IF_ERROR(unpack(b, header(), out));
    return out;
}

Result<ExtractedLevel> extractSlab(std::shared_ptr<HybonStore> store, uint32_t level, int64_t z0,
                                   int64_t nz, int threads, int64_t maxVoxels) {
    const io::HybonHeader& h = store->header();
    if (level >= h.levels)
        return outOfRange(store->file().path() + ": level " + std::to_string(level) +
                          " does not exist (the store has levels 0.." +
                          std::to_string(h.levels - 1) + ")");
    const Dims3 d = store->levelDims(level), g = store->brickGrid(level);
    if (z0 < 0 || nz <= 0 || z0 > d.z - nz)
        return outOfRange(store->file().path() + ": slab z=[" + std::to_string(z0) + ", " +
                          std::to_string(z0 + nz) + ") outside level " + std::to_string(level) +
                          "'s 0.." + std::to_string(d.z));
    ExtractedLevel out;
    out.dims = {d.x, d.y, nz};
    if (out.dims.count() > maxVoxels)
        return resourceExhausted("level " + std::to_string(level) + " slab of " +
                                 toString(out.dims) + " voxels is more than the extraction limit");
    const size_t n = static_cast<size_t>(out.dims.count());
    out.mu.assign(n, kNaNf);
    out.sigma.assign(n, kNaNf);
    const int64_t B = h.brickSize, z1 = z0 + nz;
    // The owned voxels of brick (bx, by, bz) that fall in [z0, z1), as output rows.
    auto forOwnedRows = [&](int64_t bx, int64_t by, int64_t bz, auto&& row) {
        const int64_t x0 = bx * B, w = std::min(d.x, x0 + B) - x0;
        for (int64_t z = std::max(z0, bz * B); z < std::min(z1, (bz + 1) * B); ++z)
            for (int64_t y = by * B; y < std::min(d.y, (by + 1) * B); ++y)
                row(z - bz * B, y - by * B, static_cast<size_t>(((z - z0) * d.y + y) * d.x + x0),
                    static_cast<size_t>(w));
    };
    auto cache = std::make_shared<CachePool>(uint64_t(256) << 20);
    ThreadPoolExecutor pool(static_cast<size_t>(std::max(1, threads)));
    BrickLoaderOptions lo;
    lo.queueCapacity = 1024;
    lo.maxConcurrentReads = static_cast<size_t>(std::max(1, threads));
    Status failure;
    {
        BrickLoader loader(store, cache, pool, lo);
        struct Pending {
            int64_t bx, by, bz;
            Future<Result<Brick>> f;
        };
        std::vector<Pending> pending;
        auto drain = [&]() -> Status {
            for (Pending& p : pending) {
                const Result<Brick>& r = p.f.get();
                if (!r.ok()) return r.status();
                HybonBrick hb;
                VS_RETURN_IF_ERROR(HybonStore::unpack(*r, h, hb));
                const Dims3 s = hb.box.size();
                // Owned voxels only: the overlap belongs to the neighbour (and is equal there).
                forOwnedRows(p.bx, p.by, p.bz, [&](int64_t z, int64_t y, size_t dst, size_t w) {
                    const size_t src = static_cast<size_t>((z * s.y + y) * s.x);
                    std::memcpy(out.mu.data() + dst, hb.mu.data() + src, w * 4);
                    std::memcpy(out.sigma.data() + dst, hb.sigma.data() + src, w * 4);
                });
                ++out.bricksRead;
                out.bytesRead += r->size();
            }
            pending.clear();
            return Status::Ok();
        };
        for (int64_t bz = z0 / B; bz <= (z1 - 1) / B && bz < g.z && failure.ok(); ++bz)
            for (int64_t by = 0; by < g.y && failure.ok(); ++by)
                for (int64_t bx = 0; bx < g.x; ++bx) {
                    const BrickLookup lk = store->lookup(level, bx, by, bz);
                    if (lk.record < 0) {
                        failure =
                            corrupt(store->file().path() + ": no record covers level " +
                                    std::to_string(level) + " brick (" + std::to_string(bx) + "," +
                                    std::to_string(by) + "," + std::to_string(bz) + ")");
                        break;
                    }
                    const io::HybonRecord& rec = store->file().records()[size_t(lk.record)];
                    if (rec.flags & io::kHybonBackground) continue;  // stays NaN
                    if (rec.flags & io::kHybonUniform) {
                        forOwnedRows(bx, by, bz, [&](int64_t, int64_t, size_t dst, size_t w) {
                            std::fill_n(out.mu.data() + dst, w, rec.mu);
                            std::fill_n(out.sigma.data() + dst, w, rec.sigma);
                        });
                        continue;
                    }
                    pending.push_back({bx, by, bz, loader.request(store->key(level, bx, by, bz))});
                    if (pending.size() >= 64) {
                        failure = drain();
                        if (!failure.ok()) break;
                    }
                }
        if (failure.ok()) failure = drain();
    }
    VS_RETURN_IF_ERROR(failure);
    return out;
}

Result<ExtractedLevel> extractLevel(std::shared_ptr<HybonStore> store, uint32_t level, int threads,
                                    int64_t maxVoxels) {
    if (level < store->header().levels && store->levelDims(level).count() > maxVoxels)
        return resourceExhausted("level " + std::to_string(level) + " has " +
                                 toString(store->levelDims(level)) +
                                 " voxels, more than the extraction limit");
    const int64_t nz = level < store->header().levels ? store->levelDims(level).z : 1;
    return extractSlab(std::move(store), level, 0, nz, threads, maxVoxels);
}

Result<NativeLevel0> extractLevel0Native(const HybonStore& store, int64_t maxVoxels) {
    const io::HybonHeader& h = store.header();
    const io::HybonFile& file = store.file();
    NativeLevel0 out;
    out.dims = h.dims;
    out.type = h.level0Type;
    if (h.dims.count() > maxVoxels)
        return resourceExhausted(file.path() + ": level 0 has " + toString(h.dims) +
                                 " voxels, more than the extraction limit");
    const size_t es = scalarSize(out.type);
    out.samples.resize(size_t(h.dims.count()) * es);
    // What a background leaf holds: the background's raw value, or NaN.
    std::vector<uint8_t> fill(es, 0);
    if (out.type == ScalarType::kFloat32) {
        const float nan = kNaNf;
        std::memcpy(fill.data(), &nan, 4);
    } else if (out.type == ScalarType::kFloat64) {
        const double nan = std::numeric_limits<double>::quiet_NaN();
        std::memcpy(fill.data(), &nan, 8);
    } else if (h.flags & io::kHybonHasBackground) {
        const double raw = std::round((h.background - h.level0Offset) / h.level0Scale);
        std::vector<float> back(1);
        // Only a raw value that converts back to the background stands for it.
        if (raw >= -0x1p63 && raw < 0x1p64) {
            // Little endian: the low bytes of the raw value are the sample.
            if (raw >= 0x1p63) {
                const uint64_t u = uint64_t(raw);
                std::memcpy(fill.data(), &u, es);
            } else {
                const int64_t r = int64_t(raw);
                std::memcpy(fill.data(), &r, es);
            }
            io::convertSamples(out.type, fill.data(), 1, h.level0Scale, h.level0Offset,
                               back.data());
        }
        if (!(back[0] == float(h.background)))
            return unsupported(file.path() + ": the background " + std::to_string(h.background) +
                               " is no raw " + scalarTypeName(out.type) + " value");
    }
    const Dims3 d = h.dims, g = store.brickGrid(0);
    const int64_t B = h.brickSize;
    std::vector<uint8_t> packed;
    const size_t planeExtra = h.hasNormals() ? 2 : 0;
    for (int64_t bz = 0; bz < g.z; ++bz)
        for (int64_t by = 0; by < g.y; ++by)
            for (int64_t bx = 0; bx < g.x; ++bx) {
                const BrickLookup lk = store.lookup(0, bx, by, bz);
                if (lk.record < 0)
                    return corrupt(file.path() + ": no record covers level 0 brick (" +
                                   std::to_string(bx) + "," + std::to_string(by) + "," +
                                   std::to_string(bz) + ")");
                const io::HybonRecord& rec = file.records()[size_t(lk.record)];
                const int64_t x0 = bx * B, x1 = std::min(d.x, x0 + B);
                const int64_t y1 = std::min(d.y, (by + 1) * B), z1 = std::min(d.z, (bz + 1) * B);
                if (rec.flags & io::kHybonUniform)
                    return unsupported(file.path() + ": level 0 brick (" + std::to_string(bx) +
                                       "," + std::to_string(by) + "," + std::to_string(bz) +
                                       ") is a uniform leaf (built with epsilon > 0) and has no "
                                       "native samples");
                if (rec.flags & io::kHybonBackground) {
                    for (int64_t z = bz * B; z < z1; ++z)
                        for (int64_t y = by * B; y < y1; ++y)
                            for (int64_t x = x0; x < x1; ++x)
                                std::memcpy(
                                    out.samples.data() + size_t((z * d.y + y) * d.x + x) * es,
                                    fill.data(), es);
                    continue;
                }
                VS_RETURN_IF_ERROR(file.readPacked(size_t(lk.record), packed));
                const Box3 box = io::hybonBrickBox(d, bx, by, bz, h.brickSize);
                const Dims3 s = box.size();
                const size_t n = size_t(s.x * s.y), plane = n * (es + planeExtra);
                if (packed.size() != plane * size_t(s.z))
                    return corrupt(file.path() + ": level 0 brick (" + std::to_string(bx) + "," +
                                   std::to_string(by) + "," + std::to_string(bz) +
                                   ") has a packed payload of the wrong size");
                for (int64_t z = bz * B; z < z1; ++z)
                    for (int64_t y = by * B; y < y1; ++y)
                        std::memcpy(out.samples.data() + size_t((z * d.y + y) * d.x + x0) * es,
                                    packed.data() + size_t(z - bz * B) * plane +
                                        size_t((y - by * B) * s.x) * es,
                                    size_t(x1 - x0) * es);
            }
    return out;
}

}  // namespace vs::hybon
