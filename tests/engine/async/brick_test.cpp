// BrickKey hashing and equality, Brick payload sharing.
#include "volstream/async/brick.h"

#include <gtest/gtest.h>

#include <random>
#include <set>
#include <unordered_set>

namespace vs {
namespace {

TEST(BrickKey, EveryMemberTakesPartInEqualityAndHash) {
    const BrickKey base{7, 3, BrickKind::kBrick, 12345};
    BrickKey k[5] = {base, base, base, base, base};
    k[1].storeId = 8;
    k[2].level = 4;
    k[3].kind = BrickKind::kImageTile;
    k[4].index = 12346;
    for (int i = 1; i < 5; ++i) {
        EXPECT_FALSE(k[i] == base) << i;
        EXPECT_NE(hashBrickKey(k[i]), hashBrickKey(base)) << i;
    }
    EXPECT_EQ(hashBrickKey(BrickKey{7, 3, BrickKind::kBrick, 12345}), hashBrickKey(base));
}

TEST(BrickKey, HashSpreadsOverShardsAndBuckets) {
    // Sequential indices (the common case) must not pile into a few shards.
    std::vector<int> shards(16, 0);
    std::unordered_set<uint64_t> hashes;
    std::mt19937_64 rng(42);
    for (uint64_t i = 0; i < 4096; ++i) {
        BrickKey key{1, static_cast<uint16_t>(i % 3), BrickKind::kDthtDifferential, i};
        const uint64_t h = hashBrickKey(key);
        hashes.insert(h);
        ++shards[(h >> 40) % 16];
    }
    EXPECT_EQ(hashes.size(), 4096u);
    for (int c : shards) {
        EXPECT_GT(c, 4096 / 16 / 2);
        EXPECT_LT(c, 4096 / 16 * 2);
    }
    std::unordered_set<BrickKey> set;  // std::hash specialisation
    set.insert(BrickKey{1, 0, BrickKind::kBrick, rng()});
    EXPECT_EQ(set.size(), 1u);
}

TEST(BrickKey, NamesItself) {
    EXPECT_EQ(toString(BrickKey{2, 1, BrickKind::kBrick, 37}), "store 2 level 1 brick #37");
    EXPECT_EQ(toString(BrickKey{0, 0, BrickKind::kImageTile, 5}), "store 0 level 0 tile #5");
    EXPECT_EQ(toString(BrickKey{0, 0, static_cast<BrickKind>(0x8003), 1}),
              "store 0 level 0 user3 #1");
}

TEST(Brick, SharesItsPayload) {
    BrickBytes bytes{std::byte{1}, std::byte{2}, std::byte{3}};
    const std::byte* data = bytes.data();
    Brick b = Brick::make(BrickKey{1, 0, BrickKind::kBrick, 9}, std::move(bytes));
    EXPECT_EQ(b.size(), 3u);
    EXPECT_EQ(b.bytes().data(), data);  // moved, not copied
    Brick c = b;
    EXPECT_EQ(c.payload.get(), b.payload.get());
    EXPECT_EQ(Brick().size(), 0u);
    EXPECT_TRUE(Brick().bytes().empty());
}

}  // namespace
}  // namespace vs
