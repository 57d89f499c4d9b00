// The tile cache: each drawn brick's image tile, kept in the shared pool under a 64-bit identity
// of everything it depends on, and recycled pixel storage for the tiles of the next frames.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "volstream/async/brick.h"
#include "volstream/async/cache_pool.h"

namespace vs::render {

/// A pixel rectangle of premultiplied RGBA.
struct TileImage {
    int x = 0, y = 0, w = 0, h = 0;
    std::vector<float> rgba;  ///< w * h * 4
};

/// A cached tile: the image plus its identity, a 64-bit hash of everything the tile depends on
/// (also the key's index; a collision would reuse a wrong tile, at odds of about n^2 / 2^65).
struct CachedTile {
    uint64_t identity = 0;
    std::shared_ptr<const TileImage> image;
};

/// Pixel storage for tile images, reused. Every frame that re-renders tiles (a camera move, a
/// transfer-function change, `render --cold`) frees the old tiles and allocates new ones; a fresh
/// vector of a large tile is a new mapping that page-faults once per 4 KiB as it is first
/// written. A tile made here hands its vector back when the last reference to it goes (from the
/// pool, a frame or a caller), and the next tile of a similar size takes it. What is kept is
/// bounded by maxBytes.
class TileRecycler : public std::enable_shared_from_this<TileRecycler> {
  public:
    explicit TileRecycler(size_t maxBytes) : m_maxBytes(maxBytes) {}
    /// A tile image whose rgba vector has room for `floats` floats (empty, so that assign()
    /// fills it without reallocating).
    std::shared_ptr<TileImage> make(size_t floats);
    /// Spare storage held now (counted against the renderer's memory budget).
    size_t bytes() const;
    /// Lowers or raises the bound; spares over a lower one are freed now.
    void setMaxBytes(size_t maxBytes);

  private:
    void give(std::vector<float>&& v);

    size_t m_maxBytes;
    mutable std::mutex m_mutex;
    std::multimap<size_t, std::vector<float>> m_spare;  // by capacity in floats
    size_t m_bytes = 0;
};

/// The renderer's tiles in the shared pool, and the keys it inserted (for dropAll).
class TileCache {
  public:
    TileCache(std::shared_ptr<CachePool> pool, size_t spareBytes)
        : m_pool(std::move(pool)), m_recycler(std::make_shared<TileRecycler>(spareBytes)) {}

    /// The tile of `identity` at `level`, or null.
    std::shared_ptr<const TileImage> find(uint32_t level, uint64_t identity) const;
    /// A new tile image with room for `floats` floats.
    std::shared_ptr<TileImage> make(size_t floats) { return m_recycler->make(floats); }
    /// Keeps `image` under (level, identity) while the pool has room.
    void insert(uint32_t level, uint64_t identity, std::shared_ptr<const TileImage> image);
    /// Forgets every tile this cache inserted (bricks stay).
    void dropAll();
    /// The recycled pixel storage not in use, and its bound.
    size_t spareBytes() const { return m_recycler->bytes(); }
    void setSpareLimit(size_t bytes) { m_recycler->setMaxBytes(bytes); }

  private:
    std::shared_ptr<CachePool> m_pool;
    std::shared_ptr<TileRecycler> m_recycler;
    std::vector<BrickKey> m_keys;  // tiles inserted, some maybe evicted since
    size_t m_keysKept = 0;         // m_keys.size() after its last pruning
};

}  // namespace vs::render
