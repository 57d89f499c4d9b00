// BrickKey (the POD key of everything the loader and the cache pool hold) and Brick (key +
// payload).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

namespace vs {

/// What a key names. One kind always maps to one cached value type (the pool checks it).
enum class BrickKind : uint16_t {
    kBrick = 0,             ///< a HYBON brick payload
    kDthtActiveSet = 1,     ///< a DTHT active-set leaf (t, bin)
    kDthtDifferential = 2,  ///< a DTHT temporal differential (arrow t -> t+1, bin)
    kImageTile = 3,         ///< a renderer image tile
    kBrickSummary = 4,      ///< a renderer's value ranges per cell of a brick
    kUser = 0x8000,         ///< first value free for embedding applications
};

const char* brickKindName(BrickKind kind);

/// Names one cacheable item. POD (trivial, standard layout, no padding) so it hashes and compares
/// as plain bytes' worth of fields; `index` is the store's own 64-bit numbering within a level.
struct BrickKey {
    uint32_t storeId;  ///< which open store (or tile cache) the item belongs to
    uint16_t level;    ///< octree level (0 = full resolution) or time step bucket
    BrickKind kind;
    uint64_t index;

    friend bool operator==(const BrickKey&, const BrickKey&) = default;
};
static_assert(std::is_trivial_v<BrickKey> && std::is_standard_layout_v<BrickKey>);

/// splitmix64's finaliser: full avalanche, so shards and buckets see well-mixed bits.
inline uint64_t mixBits64(uint64_t x) {
    x ^= x >> 30;
    x *= 0xbf58476d1ce4e5b9ull;
    x ^= x >> 27;
    x *= 0x94d049bb133111ebull;
    x ^= x >> 31;
    return x;
}

inline uint64_t hashBrickKey(const BrickKey& k) {
    // Adding a member to BrickKey changes its size and stops the build here until it is hashed
    // below and added to this sum (OpenImageIO's TileID check).
    static_assert(
        sizeof(BrickKey) == sizeof(k.storeId) + sizeof(k.level) + sizeof(k.kind) + sizeof(k.index),
        "BrickKey gained a member (or padding): hash it in hashBrickKey");
    const uint64_t head = (uint64_t(k.storeId) << 32) | (uint64_t(k.level) << 16) |
                          uint64_t(static_cast<uint16_t>(k.kind));
    return mixBits64(mixBits64(head) ^ (k.index + 0x9e3779b97f4a7c15ull));
}

struct BrickKeyHash {
    size_t operator()(const BrickKey& k) const { return static_cast<size_t>(hashBrickKey(k)); }
};

/// "store 1 level 2 brick #37" — for error messages and logs.
std::string toString(const BrickKey& key);

/// The bytes of one brick as read from a store (decoded or not: the store decides).
using BrickBytes = std::vector<std::byte>;

/// A key plus an immutable, shared payload. Copies are cheap; while any copy lives, the cache
/// pool entry holding the same payload is pinned (not evictable).
struct Brick {
    BrickKey key{};
    std::shared_ptr<const BrickBytes> payload;

    /// Wraps `bytes` (moved, not copied).
    static Brick make(const BrickKey& key, BrickBytes bytes) {
        return Brick{key, std::make_shared<const BrickBytes>(std::move(bytes))};
    }
    size_t size() const { return payload ? payload->size() : 0; }
    std::span<const std::byte> bytes() const {
        return payload ? std::span<const std::byte>(*payload) : std::span<const std::byte>();
    }
};

}  // namespace vs

template <>
struct std::hash<vs::BrickKey> {
    size_t operator()(const vs::BrickKey& k) const { return vs::BrickKeyHash()(k); }
};
