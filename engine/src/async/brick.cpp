// BrickKey formatting and the BrickStore defaults.
#include "volstream/async/brick.h"

#include <string>

#include "volstream/async/brick_store.h"

namespace vs {

const char* brickKindName(BrickKind kind) {
    switch (kind) {
        case BrickKind::kBrick:
            return "brick";
        case BrickKind::kDthtActiveSet:
            return "active-set";
        case BrickKind::kDthtDifferential:
            return "differential";
        case BrickKind::kImageTile:
            return "tile";
        case BrickKind::kBrickSummary:
            return "summary";
        case BrickKind::kUser:
            return "user";
    }
    return "user";
}

std::string toString(const BrickKey& key) {
    std::string kind = brickKindName(key.kind);
    if (static_cast<uint16_t>(key.kind) > static_cast<uint16_t>(BrickKind::kUser)) {
        kind += std::to_string(static_cast<uint16_t>(key.kind) -
                               static_cast<uint16_t>(BrickKind::kUser));
    }
    return "store " + std::to_string(key.storeId) + " level " + std::to_string(key.level) + " " +
           kind + " #" + std::to_string(key.index);
}

std::vector<Result<Brick>> BrickStore::readMany(std::span<const BrickKey> keys) {
    std::vector<Result<Brick>> out;
    out.reserve(keys.size());
    for (const BrickKey& k : keys) out.push_back(read(k));
    return out;
}

bool BrickStore::adjacent(const BrickKey&, const BrickKey&) const { return false; }

uint64_t BrickStore::byteSizeHint(const BrickKey&) const { return 0; }

}  // namespace vs
