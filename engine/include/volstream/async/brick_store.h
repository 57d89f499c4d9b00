// BrickStore: the read interface the loader calls on worker threads (HYBON, DTHT, mocks).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "volstream/async/brick.h"
#include "volstream/core/status.h"

namespace vs {

/// A source of bricks. Every method may be called from several worker threads at once.
class BrickStore {
  public:
    virtual ~BrickStore() = default;

    /// Reads one brick; may block on I/O. The returned Brick's key must equal `key`. Errors name
    /// the file and the brick (see toString(BrickKey)).
    virtual Result<Brick> read(const BrickKey& key) = 0;

    /// Reads several bricks the store reported as adjacent() in one go (one pread for a run of
    /// payloads in one file). Returns one Result per key, in order. The default reads one by one.
    virtual std::vector<Result<Brick>> readMany(std::span<const BrickKey> keys);

    /// True when `next` directly follows `prev` on disk so that readMany({prev, next}) is cheaper
    /// than two reads. The default says never. Called with the loader's lock held: it must be
    /// cheap and do no I/O.
    virtual bool adjacent(const BrickKey& prev, const BrickKey& next) const;

    /// Expected payload bytes of `key` (0 = unknown), used to bound the bytes of reads in flight.
    /// Called on the requesting thread for every new request: cheap, no I/O.
    virtual uint64_t byteSizeHint(const BrickKey& key) const;
};

}  // namespace vs
