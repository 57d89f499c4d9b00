// Tile cache and tile storage recycling (see tile_cache.h).
#include "tile_cache.h"

#include <algorithm>

namespace vs::render {
namespace {
constexpr uint32_t kTileStoreId = 0x54494c45;  // "TILE": image tiles in the shared pool

BrickKey tileKey(uint32_t level, uint64_t identity) {
    return BrickKey{kTileStoreId, uint16_t(level), BrickKind::kImageTile, identity};
}
}  // namespace

std::shared_ptr<TileImage> TileRecycler::make(size_t floats) {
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

void TileRecycler::give(std::vector<float>&& v) {
    const size_t cap = v.capacity();
    if (cap == 0) return;
    std::lock_guard<std::mutex> lock(m_mutex);
    if (m_bytes + cap * sizeof(float) > m_maxBytes) return;  // freed by the caller's delete
    m_bytes += cap * sizeof(float);
    m_spare.emplace(cap, std::move(v));
}

size_t TileRecycler::bytes() const {
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_bytes;
}

void TileRecycler::setMaxBytes(size_t maxBytes) {
    std::multimap<size_t, std::vector<float>> freed;  // released outside the lock
    std::lock_guard<std::mutex> lock(m_mutex);
    m_maxBytes = maxBytes;
    while (m_bytes > m_maxBytes && !m_spare.empty()) {
        auto it = std::prev(m_spare.end());  // the largest first
        m_bytes -= it->first * sizeof(float);
        freed.insert(m_spare.extract(it));
    }
}

std::shared_ptr<const TileImage> TileCache::find(uint32_t level, uint64_t identity) const {
    if (auto hit = m_pool->find<CachedTile>(tileKey(level, identity));
        hit && hit->identity == identity)
        return hit->image;
    return nullptr;
}

void TileCache::insert(uint32_t level, uint64_t identity, std::shared_ptr<const TileImage> image) {
    auto cached = std::make_shared<CachedTile>();
    cached->identity = identity;
    const size_t bytes = image->rgba.capacity() * sizeof(float) + sizeof(TileImage);
    cached->image = std::move(image);
    const BrickKey k = tileKey(level, identity);
    if (m_pool->insert<CachedTile>(k, cached, bytes)) m_keys.push_back(k);
    // Keys of tiles the pool has since evicted are dropped now and then, so that the list stays
    // a few times what the pool holds over a long interactive session.
    if (m_keys.size() > std::max<size_t>(4096, 2 * m_keysKept)) {
        std::erase_if(m_keys, [&](const BrickKey& key) { return !m_pool->contains(key); });
        m_keysKept = m_keys.size();
    }
}

void TileCache::dropAll() {
    for (const BrickKey& k : m_keys) m_pool->erase(k);
    m_keys.clear();
    m_keysKept = 0;
}

}  // namespace vs::render
