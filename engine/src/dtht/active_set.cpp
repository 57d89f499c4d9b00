// DTHT queries: gradual and abrupt time changes, range changes, prefetch of the next arrows.
#include "volstream/dtht/active_set.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "volstream/analysis/coherence.h"

namespace vs::dtht {

using io::DthtSetKind;

QueryStats& QueryStats::operator+=(const QueryStats& o) {
    added += o.added;
    removed += o.removed;
    bytesRead += o.bytesRead;
    bytesCached += o.bytesCached;
    setsRead += o.setsRead;
    bricksTouched += o.bricksTouched;
    ms += o.ms;
    return *this;
}

BrickKey dthtSetKey(uint32_t storeId, DthtSetKind kind, int64_t t, int bin, int bins) {
    return BrickKey{
        storeId, static_cast<uint16_t>(kind),
        kind == DthtSetKind::kActive ? BrickKind::kDthtActiveSet : BrickKind::kDthtDifferential,
        static_cast<uint64_t>(t) * static_cast<uint64_t>(bins) + static_cast<uint64_t>(bin)};
}

// ------------------------------------------------------------------------- DthtSetStore

Result<const io::DthtSetEntry*> DthtSetStore::entryOf(const BrickKey& key) const {
    const int bins = m_reader->header().bins;
    if (key.storeId != m_storeId || key.level > 2)
        return invalidArgument(m_reader->path() + ": " + toString(key) +
                               " is not a set of this store");
    const auto kind = static_cast<DthtSetKind>(key.level);
    const int64_t t = static_cast<int64_t>(key.index / static_cast<uint64_t>(bins));
    const int bin = static_cast<int>(key.index % static_cast<uint64_t>(bins));
    if (!m_reader->validSet(kind, t, bin))
        return outOfRange(m_reader->path() + ": " + toString(key) + " names no stored set");
    return &m_reader->entry(kind, t, bin);
}

Result<Brick> DthtSetStore::read(const BrickKey& key) {
    VS_ASSIGN_OR_RETURN(const io::DthtSetEntry* e, entryOf(key));
    const int bins = m_reader->header().bins;
    BrickBytes bytes(static_cast<size_t>(e->bytes));
    VS_RETURN_IF_ERROR(m_reader->readSetTo(
        static_cast<DthtSetKind>(key.level),
        static_cast<int64_t>(key.index / static_cast<uint64_t>(bins)),
        static_cast<int>(key.index % static_cast<uint64_t>(bins)), bytes.data()));
    return Brick::make(key, std::move(bytes));
}

bool DthtSetStore::adjacent(const BrickKey& prev, const BrickKey& next) const {
    auto a = entryOf(prev);
    auto b = entryOf(next);
    return a.ok() && b.ok() && (*a)->bytes > 0 && (*a)->offset + (*a)->bytes == (*b)->offset;
}

uint64_t DthtSetStore::byteSizeHint(const BrickKey& key) const {
    auto e = entryOf(key);
    return e.ok() ? (*e)->bytes : 0;
}

// ------------------------------------------------------------------------- ActiveSet

ActiveSet::ActiveSet(std::shared_ptr<const io::DthtReader> store, ActiveSetOptions options)
    : m_reader(std::move(store)),
      m_options(std::move(options)),
      m_binning(m_reader->header().rangeMin, m_reader->header().rangeMax, m_reader->header().bins) {
    const int64_t n = m_reader->header().brickCount();
    m_map.resize(static_cast<size_t>(n));
    m_saved.resize(static_cast<size_t>(n));
    m_changedGen.assign(static_cast<size_t>(n), 0);
    m_order = io::bonBrickOrder(m_reader->header().brickGrid());
    if (m_options.region) {
        const Dims3 g = m_reader->header().brickGrid();
        const auto& [lo, hi] = *m_options.region;
        m_keep.assign(static_cast<size_t>(n), 0);
        for (int64_t bz = std::max<int64_t>(0, lo[2]); bz < std::min(g.z, hi[2]); ++bz)
            for (int64_t by = std::max<int64_t>(0, lo[1]); by < std::min(g.y, hi[1]); ++by)
                for (int64_t bx = std::max<int64_t>(0, lo[0]); bx < std::min(g.x, hi[0]); ++bx)
                    m_keep[static_cast<size_t>((bz * g.y + by) * g.x + bx)] = 1;
    }
}

std::pair<int, int> ActiveSet::binsFor(double lo, double hi) const {
    const io::DthtHeader& h = header();
    if (!(lo <= hi) || hi < h.rangeMin || lo > h.rangeMax) return {0, 0};
    const analysis::EqualBins eb(h.rangeMin, h.rangeMax, h.bins);
    const int a = eb.binOf(std::max(lo, h.rangeMin));
    const int b = eb.binOf(std::min(hi, h.rangeMax));
    if (a < 0 || b < 0) return {0, 0};
    return {a, b + 1};
}

const ActiveBrick* ActiveSet::brick(int64_t index) const {
    if (index < 0 || index >= static_cast<int64_t>(m_map.size())) return nullptr;
    return m_map[static_cast<size_t>(index)].get();
}

std::vector<int64_t> ActiveSet::bricks() const {
    std::vector<int64_t> out;
    for (int64_t b : m_order)
        if (m_map[static_cast<size_t>(b)]) out.push_back(b);
    return out;
}

uint64_t ActiveSet::heldBytes() const {
    uint64_t bytes = m_map.capacity() * sizeof(m_map[0]) + m_arena.capacity() +
                     m_undoSets.capacity() * sizeof(UndoSet) +
                     m_undoValues.capacity() * sizeof(UndoValue) +
                     m_changedGen.capacity() * sizeof(uint64_t);
    for (const auto& b : m_map)
        if (b)
            bytes += sizeof(ActiveBrick) + b->value.capacity() * sizeof(float) +
                     b->bins.capacity() * sizeof(BrickBinCount);
    return bytes;
}

Status ActiveSet::checkBinRecord() const {
    int64_t total = 0;
    std::vector<BrickBinCount> want;
    for (size_t b = 0; b < m_map.size(); ++b) {
        const ActiveBrick* ab = m_map[b].get();
        if (!ab) continue;
        const std::string name = m_reader->path() + ": brick " + std::to_string(b) + ": ";
        want.clear();
        int64_t n = 0;
        for (float v : ab->value) {
            if (std::isnan(v)) continue;
            ++n;
            const int k = m_binning.binOf(v);
            auto it = std::lower_bound(want.begin(), want.end(), k,
                                       [](const BrickBinCount& c, int bin) { return c.bin < bin; });
            if (it == want.end() || it->bin != k) it = want.insert(it, {k, 0});
            ++it->count;
        }
        if (n != ab->count)
            return internalError(name + "count " + std::to_string(ab->count) + ", voxels " +
                                 std::to_string(n));
        if (n == 0) return internalError(name + "allocated without an active voxel");
        if (want.size() != ab->bins.size())
            return internalError(name + "record names " + std::to_string(ab->bins.size()) +
                                 " bins, voxels are in " + std::to_string(want.size()));
        for (size_t i = 0; i < want.size(); ++i)
            if (want[i].bin != ab->bins[i].bin || want[i].count != ab->bins[i].count)
                return internalError(name + "record says bin " + std::to_string(ab->bins[i].bin) +
                                     " holds " + std::to_string(ab->bins[i].count) +
                                     ", voxels say bin " + std::to_string(want[i].bin) + " holds " +
                                     std::to_string(want[i].count));
        total += n;
    }
    if (total != m_count)
        return internalError(m_reader->path() + ": voxelCount " + std::to_string(m_count) +
                             ", bricks hold " + std::to_string(total));
    return Status::Ok();
}

void ActiveSet::materialize(float* out) const {
    const io::DthtHeader& h = header();
    std::fill(out, out + h.dims.count(), std::numeric_limits<float>::quiet_NaN());
    for (size_t b = 0; b < m_map.size(); ++b) {
        const ActiveBrick* ab = m_map[b].get();
        if (!ab) continue;
        const Box3 box = h.brickBox(static_cast<int64_t>(b));
        size_t local = 0;
        for (int64_t z = box.lo.z; z < box.hi.z; ++z)
            for (int64_t y = box.lo.y; y < box.hi.y; ++y) {
                float* row = out + (z * h.dims.y + y) * h.dims.x;
                for (int64_t x = box.lo.x; x < box.hi.x; ++x, ++local) row[x] = ab->value[local];
            }
    }
}

// ------------------------------------------------------------------------- transactions

void ActiveSet::beginCall() {
    ++m_gen;
    m_arenaUsed = 0;
    m_pending.clear();
    m_undoSets.clear();
    m_undoValues.clear();
    m_cleared = false;
    m_countBefore = m_count;
}

void ActiveSet::markChanged(int64_t b) {
    uint64_t& gen = m_changedGen[static_cast<size_t>(b)];
    if (gen != m_gen) {
        gen = m_gen;
        m_pending.push_back(b);
    }
}

namespace {

/// Records a voxel whose old value an inverse set would not restore (only stores whose sets
/// disagree have any): out of line, so that the loops that call it stay tight.
template <typename Records>
[[gnu::noinline, gnu::cold]] void keepOld(Records& out, int64_t brick, uint32_t index, float old) {
    out.push_back({brick, index, old});
}

/// Adds `n` (possibly negative) voxels of `bin` to a brick's bin record, which stays ascending
/// and holds no zero counts. A brick's voxels span few bins, so a linear search is enough.
void addToBin(std::vector<BrickBinCount>& record, int bin, int64_t n) {
    if (n == 0) return;
    auto it = record.begin();
    while (it != record.end() && it->bin < bin) ++it;
    if (it == record.end() || it->bin != bin) {
        VS_DCHECK(n > 0);
        record.insert(it, {bin, static_cast<uint32_t>(n)});
        return;
    }
    VS_DCHECK(n > 0 || static_cast<int64_t>(it->count) >= -n);
    it->count = static_cast<uint32_t>(static_cast<int64_t>(it->count) + n);
    if (it->count == 0) record.erase(it);
}

/// Takes a present voxel whose bin the caller could not vouch for out of the record: out of
/// line, like keepOld(), since a consistent store never calls it.
[[gnu::noinline, gnu::cold]] void dropFromRecord(std::vector<BrickBinCount>& record,
                                                 const analysis::EqualBins& bins, float old) {
    addToBin(record, bins.binOf(old), -1);
}

/// The least float at or above the start of bin k (k == bins: above the range). binOf is
/// monotonic in v, so the floats whose bin is in [a, b) are exactly those in
/// [startOfBin(a), startOfBin(b)): a brick is filtered by two comparisons per voxel.
float startOfBin(const analysis::EqualBins& bins, int k) {
    const double lo = bins.edge(0), hi = bins.edge(bins.bins());
    auto atOrAbove = [&](float v) { return v > hi || (v >= lo && bins.binOf(v) >= k); };
    // Floats in order as integers: negative ones have their magnitude bits flipped.
    auto key = [](float v) {
        const auto i = std::bit_cast<int32_t>(v);
        return i < 0 ? i ^ 0x7fffffff : i;
    };
    auto value = [](int64_t o) {
        const auto i = static_cast<int32_t>(o);
        return std::bit_cast<float>(i < 0 ? i ^ 0x7fffffff : i);
    };
    int64_t below = key(-std::numeric_limits<float>::infinity());  // never at or above
    int64_t above = key(std::numeric_limits<float>::infinity());   // always
    while (above - below > 1) {
        const int64_t mid = below + (above - below) / 2;
        (atOrAbove(value(mid)) ? above : below) = mid;
    }
    return value(above);
}

/// Keeps the values in [lo, hi) and makes the others absent; absent ones (NaN) fail both
/// comparisons and stay absent. Four lanes at a time: the build's -O2 leaves the plain loop
/// scalar, and its unpredictable branch is what a mixed brick costs.
void keepWithin(float* v, size_t n, float lo, float hi) {
    using Lanes = float __attribute__((vector_size(16)));
    using Mask = int32_t __attribute__((vector_size(16)));
    const Lanes vlo = {lo, lo, lo, lo}, vhi = {hi, hi, hi, hi};
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const Mask absent = std::bit_cast<Mask>(Lanes{nan, nan, nan, nan});
    size_t i = 0;
    for (; i + 4 <= n; i += 4) {
        Lanes x;
        std::memcpy(&x, v + i, sizeof x);
        const Mask keep = (x >= vlo) & (x < vhi);
        const Mask out = (std::bit_cast<Mask>(x) & keep) | (absent & ~keep);
        std::memcpy(v + i, &out, sizeof out);
    }
    for (; i < n; ++i) v[i] = v[i] >= lo && v[i] < hi ? v[i] : nan;
}

/// Sets a voxel to `next` (NaN = absent), adjusting the brick's count and bin record.
void setVoxel(ActiveBrick& ab, uint32_t index, float next, const analysis::EqualBins& bins) {
    float& v = ab.value[index];
    if (!std::isnan(v)) {
        --ab.count;
        addToBin(ab.bins, bins.binOf(v), -1);
    }
    if (!std::isnan(next)) {
        ++ab.count;
        addToBin(ab.bins, bins.binOf(next), 1);
    }
    v = next;
}

}  // namespace

void ActiveSet::rollback() {
    if (m_cleared) {
        m_map.swap(m_saved);
        for (auto& slot : m_saved) slot.reset();
    } else {
        // Newest first. The leaves of one set are distinct bricks, so within a set the order
        // does not matter; its explicit records go after its inverse, which they correct.
        size_t end = m_undoValues.size();
        for (auto it = m_undoSets.rbegin(); it != m_undoSets.rend(); ++it) {
            const UndoSet& u = *it;
            uint32_t seen = 0;
            // Decoded before, so it decodes again, up to the leaf where it failed if it did.
            (void)m_reader->decodeSet(
                u.kind, u.t, u.bin, view(u.bytes), [&](const io::DthtLeaf& leaf) {
                    // Leaves outside the region were skipped, and not counted, when it was applied.
                    if (!holds(leaf.brick)) return;
                    if (seen++ >= u.leaves) return;
                    ActiveBrick& ab = *m_map[static_cast<size_t>(leaf.brick)];
                    const float absent = std::numeric_limits<float>::quiet_NaN();
                    for (size_t i = 0; i < leaf.index.size(); ++i)
                        setVoxel(ab, leaf.index[i], u.add ? absent : leaf.value[i], m_binning);
                });
            for (size_t i = u.valuesBegin; i < end; ++i) {
                const UndoValue& r = m_undoValues[i];
                setVoxel(*m_map[static_cast<size_t>(r.brick)], r.index, r.value, m_binning);
            }
            end = u.valuesBegin;
        }
        // Only bricks this call created end empty (and it marked each as changed).
        for (int64_t b : m_pending) {
            auto& slot = m_map[static_cast<size_t>(b)];
            if (slot && slot->count == 0) slot.reset();
        }
    }
    m_count = m_countBefore;
    m_pending.clear();
    m_undoSets.clear();
    m_undoValues.clear();
    m_cleared = false;
    m_ahead.clear();
    m_arenaUsed = 0;
}

Result<QueryStats> ActiveSet::endCall(const Status& s, QueryStats& q, Clock::time_point t0,
                                      int64_t t, int k0, int k1) {
    if (!s.ok()) {
        rollback();
        return s;
    }
    if (m_cleared) {
        for (auto& slot : m_saved) slot.reset();
    } else {
        // Undoable writes keep emptied bricks allocated (the undo needs them): free them now.
        for (int64_t b : m_pending) {
            auto& slot = m_map[static_cast<size_t>(b)];
            if (slot && slot->count == 0) slot.reset();
        }
    }
    m_undoSets.clear();
    m_undoValues.clear();
    m_cleared = false;
    m_ahead.clear();
    m_arenaUsed = 0;
    // One long jump should not pin its sets' bytes for the rest of the session.
    if (m_arena.size() > (size_t(64) << 20)) std::vector<std::byte>().swap(m_arena);
    m_t = t;
    m_k0 = k0;
    m_k1 = k1;
    std::sort(m_pending.begin(), m_pending.end());
    m_changed.swap(m_pending);
    m_pending.clear();
    dropStalePrefetch();
    q.bricksTouched = static_cast<int64_t>(m_changed.size());
    q.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return q;
}

void ActiveSet::clearUndoably(QueryStats& q) {
    VS_DCHECK(m_undoSets.empty() && !m_cleared);
    for (size_t b = 0; b < m_map.size(); ++b) {
        if (!m_map[b]) continue;
        q.removed += m_map[b]->count;
        markChanged(static_cast<int64_t>(b));
    }
    m_map.swap(m_saved);  // m_saved is all null between calls
    m_count = 0;
    m_cleared = true;
}

// ------------------------------------------------------------------------- reading sets

Status ActiveSet::nameSet(const Status& s, DthtSetKind kind, int64_t t, int bin) const {
    // The reader's own errors name the set already; a loader's (cancelled, queue full) or another
    // store's do not.
    const std::string name = m_reader->setName(kind, t, bin);
    if (s.message().find(name) != std::string::npos) return s;
    return Status(s.code(), m_reader->path() + ": " + name + ": " + s.message());
}

void ActiveSet::waitFor(const Future<Result<Brick>>& f) const {
    while (!f.ready()) {
        if (!m_options.runPending || !m_options.runPending()) {
            f.wait();
            return;
        }
    }
}

void ActiveSet::requestAhead(DthtSetKind kind, int64_t t, int k0, int k1) {
    if (!m_options.loader) return;
    const int bins = header().bins;
    for (int k = k0; k < k1; ++k) {
        if (m_reader->entry(kind, t, k).bytes == 0) continue;
        const BrickKey key = dthtSetKey(m_options.storeId, kind, t, k, bins);
        if (m_ahead.count(key)) continue;
        const bool cached = m_options.loader->residency(key) == Residency::kHost;
        m_ahead.emplace(
            key, AheadRead{m_options.loader->request(key, m_options.demandPriority), cached});
    }
}

void ActiveSet::requestStep(int64_t from, int64_t to, int k0, int k1) {
    const int64_t arrow = std::min(from, to);
    requestAhead(DthtSetKind::kForward, arrow, k0, k1);
    requestAhead(DthtSetKind::kReverse, arrow, k0, k1);
}

std::span<const uint8_t> ActiveSet::view(const SetBytes& b) const {
    const std::byte* p = b.payload ? b.payload->data() : m_arena.data() + b.offset;
    return {reinterpret_cast<const uint8_t*>(p), b.payload ? b.payload->size() : b.size};
}

Result<ActiveSet::SetBytes> ActiveSet::fetch(DthtSetKind kind, int64_t t, int bin, QueryStats& q,
                                             bool keep) {
    const io::DthtSetEntry& e = m_reader->entry(kind, t, bin);
    if (m_options.loader) {
        BrickLoader& loader = *m_options.loader;
        const BrickKey key = dthtSetKey(m_options.storeId, kind, t, bin, header().bins);
        AheadRead read;
        if (auto it = m_ahead.find(key); it != m_ahead.end()) {
            read = std::move(it->second);
            m_ahead.erase(it);
        } else {
            read.cached = loader.residency(key) == Residency::kHost;
            read.future = loader.request(key, m_options.demandPriority);
        }
        waitFor(read.future);
        if (read.future.get().status().code() == StatusCode::kResourceExhausted) {
            // Refused by a full load queue, which this call's own read-ahead may have filled:
            // ask once more, ahead of everything requested at the demand priority.
            read.cached = loader.residency(key) == Residency::kHost;
            read.future = loader.request(key, m_options.demandPriority + 1);
            waitFor(read.future);
        }
        const Result<Brick>& r = read.future.get();
        if (!r.ok()) return nameSet(r.status(), kind, t, bin);
        (read.cached ? q.bytesCached : q.bytesRead) += e.bytes;
        return SetBytes{r->payload, 0, 0};
    }
    const size_t at = m_arenaUsed;
    const auto n = static_cast<size_t>(e.bytes);
    if (m_arena.size() < at + n) m_arena.resize(at + n);
    VS_RETURN_IF_ERROR(m_reader->readSetTo(kind, t, bin, m_arena.data() + at));
    if (keep) m_arenaUsed += n;
    q.bytesRead += e.bytes;
    return SetBytes{nullptr, at, n};
}

// ------------------------------------------------------------------------- applying sets

Status ActiveSet::apply(Map& map, DthtSetKind kind, int64_t t, int bin, bool add, QueryStats& q,
                        bool live) {
    const io::DthtSetEntry& e = m_reader->entry(kind, t, bin);
    if (e.bytes == 0) return Status::Ok();
    // A cleared map is undone by swapping the old one back and a temporary map is dropped on
    // error: only sets applied to the resident map (time steps, range changes) are recorded.
    const bool undo = live && !m_cleared;
    VS_ASSIGN_OR_RETURN(const SetBytes bytes, fetch(kind, t, bin, q, undo));
    ++q.setsRead;
    const io::DthtHeader& h = header();
    const size_t undoIndex = m_undoSets.size();
    if (undo) m_undoSets.push_back({kind, t, bin, add, 0, m_undoValues.size(), bytes});
    const float absent = std::numeric_limits<float>::quiet_NaN();
    int64_t delta = 0;
    Status bad;  // a leaf this set must not apply: it and the leaves after it are skipped
    Status s = m_reader->decodeSet(kind, t, bin, view(bytes), [&](const io::DthtLeaf& leaf) {
        if (!bad.ok()) return;
        if (!holds(leaf.brick)) return;  // outside the region: not held here
        // Plain pointers: the rare keepOld() call must not make the compiler reload them.
        const uint32_t* idx = leaf.index.data();
        const float* src = leaf.value.data();
        const size_t m = leaf.index.size();
        // The set's values all lie in `bin` for every store the builder writes; binOf is
        // monotonic, so the extremes tell. Otherwise each voxel's bin is worked out on its own.
        float lo = src[0], hi = src[0];
        bool nan = false;
        for (size_t i = 0; i < m; ++i) {
            lo = std::min(lo, src[i]);
            hi = std::max(hi, src[i]);
            nan |= std::isnan(src[i]);
        }
        if (nan) [[unlikely]] {
            // NaN marks an absent voxel: a set that names one as present contradicts itself.
            bad = corrupt(m_reader->path() + ": " + m_reader->setName(kind, t, bin) + ": brick " +
                          std::to_string(leaf.brick) + ": a value is NaN");
            return;
        }
        const bool inBin = m_binning.binOf(lo) == bin && m_binning.binOf(hi) == bin;
        auto& slot = map[static_cast<size_t>(leaf.brick)];
        if (!slot) {
            // Removing from a brick with no active voxel only happens with sets that
            // disagree; an undoable call still makes the brick so the inverse has a target.
            if (!add && !undo) return;
            slot = std::make_unique<ActiveBrick>();
            slot->value.assign(static_cast<size_t>(h.brickBox(leaf.brick).count()), absent);
            if (live) markChanged(leaf.brick);
        }
        ActiveBrick& ab = *slot;
        std::vector<BrickBinCount>& record = ab.bins;
        float* dst = ab.value.data();
        int64_t n = 0;
        // Present voxels taken out of the record one by one (their bin is not vouched for).
        int64_t odd = 0;
        if (add && !undo) {
            for (size_t i = 0; i < m; ++i) {
                const float old = dst[idx[i]];
                if (std::isnan(old)) [[likely]]
                    ++n;
                else
                    dropFromRecord(record, m_binning, old);
                dst[idx[i]] = src[i];
            }
        } else if (add) {
            // The inverse (remove) restores absent voxels; a present one is kept explicitly.
            for (size_t i = 0; i < m; ++i) {
                const float old = dst[idx[i]];
                if (std::isnan(old)) [[likely]] {
                    ++n;
                } else {
                    keepOld(m_undoValues, leaf.brick, idx[i], old);
                    dropFromRecord(record, m_binning, old);
                }
                dst[idx[i]] = src[i];
            }
        } else if (!undo) {
            // A voxel equal to the set's own value is in `bin` when the set is.
            for (size_t i = 0; i < m; ++i) {
                const float old = dst[idx[i]];
                if (!std::isnan(old)) {
                    ++n;
                    if (!inBin || std::bit_cast<uint32_t>(old) != std::bit_cast<uint32_t>(src[i]))
                        [[unlikely]] {
                        dropFromRecord(record, m_binning, old);
                        ++odd;
                    }
                }
                dst[idx[i]] = absent;
            }
        } else {
            // The inverse (add) restores the set's own values; any other value (bit for bit)
            // is kept explicitly.
            for (size_t i = 0; i < m; ++i) {
                const float old = dst[idx[i]];
                n += !std::isnan(old);
                if (std::bit_cast<uint32_t>(old) != std::bit_cast<uint32_t>(src[i])) [[unlikely]] {
                    keepOld(m_undoValues, leaf.brick, idx[i], old);
                    if (!std::isnan(old)) {
                        dropFromRecord(record, m_binning, old);
                        ++odd;
                    }
                } else if (!inBin) [[unlikely]] {
                    dropFromRecord(record, m_binning, old);
                    ++odd;
                }
                dst[idx[i]] = absent;
            }
        }
        if (add) {
            // Every voxel of the leaf now holds its value (n of them were absent).
            if (inBin) {
                addToBin(record, bin, static_cast<int64_t>(m));
            } else {
                for (size_t i = 0; i < m; ++i) addToBin(record, m_binning.binOf(src[i]), 1);
            }
            ab.count += n;
            q.added += n;
            delta += n;
        } else {
            addToBin(record, bin, -(n - odd));
            ab.count -= n;
            q.removed += n;
            delta -= n;
        }
        if (live && n > 0) markChanged(leaf.brick);
        if (undo) ++m_undoSets[undoIndex].leaves;
        if (ab.count == 0 && !undo) slot.reset();
    });
    if (s.ok()) s = bad;
    // Counted even when decoding stopped halfway: the leaves before the error were applied (and
    // are undone together with the count).
    if (live) m_count += delta;
    return s;
}

Status ActiveSet::stepOnce(Map& map, int64_t from, int64_t to, int k0, int k1, QueryStats& q,
                           bool live) {
    requestStep(from, to, k0, k1);
    // Every removal before any addition: a voxel may leave one active bin and enter another.
    if (to == from + 1) {
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kReverse, from, k, false, q, live));
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kForward, from, k, true, q, live));
    } else {
        VS_CHECK_EQ(to, from - 1);
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kForward, to, k, false, q, live));
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kReverse, to, k, true, q, live));
    }
    return Status::Ok();
}

Status ActiveSet::rollFromKeyframe(Map& map, int64_t t, int k0, int k1, QueryStats& q, bool live) {
    const int64_t kf = header().keyframeAtOrBefore(t);
    requestAhead(DthtSetKind::kActive, kf, k0, k1);
    if (kf < t) requestStep(kf, kf + 1, k0, k1);
    for (int k = k0; k < k1; ++k)
        VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kActive, kf, k, true, q, live));
    for (int64_t s = kf; s < t; ++s) {
        // The next step's reads run while this one is applied.
        if (s + 1 < t) requestStep(s + 1, s + 2, k0, k1);
        VS_RETURN_IF_ERROR(stepOnce(map, s, s + 1, k0, k1, q, live));
    }
    return Status::Ok();
}

Status ActiveSet::checkStep(int64_t t) const {
    const int64_t steps = header().steps;
    if (t < 0 || t >= steps)
        return outOfRange(m_reader->path() + ": step " + std::to_string(t) + " outside 0.." +
                          std::to_string(steps - 1));
    return Status::Ok();
}

// ------------------------------------------------------------------------- queries

Status ActiveSet::timeBody(int64_t t, QueryStats& q) {
    const io::DthtHeader& h = header();
    const int64_t from = m_t;
    if (t == from) {
        q.kind = "none";
        return Status::Ok();
    }
    q.kind = "gradual";
    if (m_k0 == m_k1) return Status::Ok();  // nothing active: nothing to read
    if (std::abs(t - from) == 1) return stepOnce(m_map, from, t, m_k0, m_k1, q, true);
    const int64_t kf = h.keyframeAtOrBefore(t);
    const int64_t viaCurrent = std::abs(t - from);
    const int64_t viaKeyframe = (t - kf) + 1;  // one active set load counts as a step
    if (t != kf && viaCurrent < viaKeyframe) {
        q.kind = "abrupt";
        const int dir = t > from ? 1 : -1;
        for (int64_t s = from; s != t; s += dir) {
            if (s + dir != t) requestStep(s + dir, s + 2 * dir, m_k0, m_k1);
            VS_RETURN_IF_ERROR(stepOnce(m_map, s, s + dir, m_k0, m_k1, q, true));
        }
        return Status::Ok();
    }
    q.kind = t == kf ? "keyframe" : "abrupt";
    clearUndoably(q);
    return rollFromKeyframe(m_map, t, m_k0, m_k1, q, true);
}

Status ActiveSet::loadBody(int64_t t, int k0, int k1, QueryStats& q) {
    q.kind = "direct";
    clearUndoably(q);
    return rollFromKeyframe(m_map, t, k0, k1, q, true);
}

Result<QueryStats> ActiveSet::setTime(int64_t t) {
    VS_RETURN_IF_ERROR(checkStep(t));
    const auto t0 = Clock::now();
    beginCall();
    QueryStats q;
    const Status s = timeBody(t, q);
    return endCall(s, q, t0, t, m_k0, m_k1);
}

Result<QueryStats> ActiveSet::reload(int64_t t) {
    VS_RETURN_IF_ERROR(checkStep(t));
    const auto t0 = Clock::now();
    beginCall();
    QueryStats q;
    const Status s = loadBody(t, m_k0, m_k1, q);
    return endCall(s, q, t0, t, m_k0, m_k1);
}

Result<QueryStats> ActiveSet::reset(int64_t t, double lo, double hi) {
    VS_RETURN_IF_ERROR(checkStep(t));
    const auto [a, b] = binsFor(lo, hi);
    const int k0 = a < b ? a : 0;
    const int k1 = a < b ? b : 0;
    const auto t0 = Clock::now();
    beginCall();
    QueryStats q;
    const Status s = loadBody(t, k0, k1, q);
    return endCall(s, q, t0, t, k0, k1);
}

Result<QueryStats> ActiveSet::setRange(double lo, double hi) {
    const auto [a, b] = binsFor(lo, hi);
    const int k0 = a < b ? a : 0;
    const int k1 = a < b ? b : 0;
    const auto t0 = Clock::now();
    beginCall();
    QueryStats q;
    const Status s = rangeBody(k0, k1, q);
    return endCall(s, q, t0, m_t, k0, k1);
}

Status ActiveSet::rangeBody(int a, int b, QueryStats& q) {
    q.kind = "range";
    const io::DthtHeader& h = header();
    // Bins that entered: [a, b) minus the old [m_k0, m_k1).
    std::vector<std::pair<int, int>> entering;
    if (a < b) {
        if (m_k0 >= m_k1 || b <= m_k0 || a >= m_k1) {
            entering.push_back({a, b});
        } else {
            if (a < m_k0) entering.push_back({a, m_k0});
            if (b > m_k1) entering.push_back({m_k1, b});
        }
    }
    // Everything that can fail comes first. Entering voxels are disjoint from the resident bins'
    // at step t (each voxel is in one bin), so stored active sets go straight (undoably) into the
    // map; rolled bins need their own map (their arrows also name voxels now in other bins).
    // Each entering range rolls in a map of its own: at the steps in between, the arrows of one
    // range name voxels that end up in the other.
    std::vector<Map> rolled;
    if (!entering.empty()) {
        if (h.isKeyframe(m_t)) {
            for (const auto& [e0, e1] : entering) requestAhead(DthtSetKind::kActive, m_t, e0, e1);
            for (const auto& [e0, e1] : entering)
                for (int k = e0; k < e1; ++k)
                    VS_RETURN_IF_ERROR(apply(m_map, DthtSetKind::kActive, m_t, k, true, q, true));
        } else {
            QueryStats scratch;
            for (const auto& [e0, e1] : entering) {
                rolled.emplace_back(m_map.size());
                VS_RETURN_IF_ERROR(rollFromKeyframe(rolled.back(), m_t, e0, e1, scratch, false));
            }
            q.bytesRead += scratch.bytesRead;
            q.bytesCached += scratch.bytesCached;
            q.setsRead += scratch.setsRead;
        }
    }

    // Drop bins that left: no reads. The bricks' bin records name the bricks that hold one;
    // a brick holding nothing else is freed whole, only a mixed one has its voxels scanned.
    if (a >= b) {
        for (size_t i = 0; i < m_map.size(); ++i) {
            if (!m_map[i]) continue;
            q.removed += m_map[i]->count;
            markChanged(static_cast<int64_t>(i));
            m_map[i].reset();
        }
        m_count = 0;
    } else if (m_k0 < m_k1 && (m_k0 < a || m_k1 > b)) {
        auto leaves = [a, b](const BrickBinCount& c) { return c.bin < a || c.bin >= b; };
        const float keepLo = startOfBin(m_binning, a), keepHi = startOfBin(m_binning, b);
        for (size_t i = 0; i < m_map.size(); ++i) {
            ActiveBrick* ab = m_map[i].get();
            if (!ab) continue;
            int64_t n = 0;
            for (const BrickBinCount& c : ab->bins) n += leaves(c) ? c.count : 0;
            if (n == 0) continue;
            if (n < ab->count) {
                keepWithin(ab->value.data(), ab->value.size(), keepLo, keepHi);
                std::erase_if(ab->bins, leaves);
            }
            ab->count -= n;
            m_count -= n;
            q.removed += n;
            markChanged(static_cast<int64_t>(i));
            if (ab->count == 0) m_map[i].reset();
        }
    }

    // Merge rolled bins: a plain insert.
    for (Map& temp : rolled) {
        for (size_t i = 0; i < temp.size(); ++i) {
            if (!temp[i]) continue;
            auto& slot = m_map[i];
            if (!slot) {
                slot = std::move(temp[i]);
                m_count += slot->count;
                q.added += slot->count;
            } else {
                const ActiveBrick& src = *temp[i];
                for (size_t j = 0; j < src.value.size(); ++j) {
                    if (std::isnan(src.value[j])) continue;
                    VS_DCHECK(std::isnan(slot->value[j]));
                    slot->value[j] = src.value[j];
                }
                for (const BrickBinCount& c : src.bins) addToBin(slot->bins, c.bin, c.count);
                slot->count += src.count;
                m_count += src.count;
                q.added += src.count;
            }
            markChanged(static_cast<int64_t>(i));
        }
    }
    return Status::Ok();
}

// ------------------------------------------------------------------------- prefetch

void ActiveSet::dropStalePrefetch() {
    // Anything that is not an arrow adjacent to the current step for an active bin is stale.
    const int bins = header().bins;
    for (auto it = m_prefetch.begin(); it != m_prefetch.end();) {
        const int64_t t = static_cast<int64_t>(it->first.index / static_cast<uint64_t>(bins));
        const int k = static_cast<int>(it->first.index % static_cast<uint64_t>(bins));
        const bool adjacent = t == m_t || t == m_t - 1;
        if (it->second.ready() || !adjacent || k < m_k0 || k >= m_k1) {
            it->second.cancel();
            it = m_prefetch.erase(it);
        } else {
            ++it;
        }
    }
}

int64_t ActiveSet::cancelPrefetch() {
    int64_t n = 0;
    for (auto& [key, f] : m_prefetch) n += f.cancel() ? 1 : 0;
    m_prefetch.clear();
    return n;
}

PrefetchStats ActiveSet::prefetch(int direction, uint64_t byteBudget) {
    PrefetchStats ps;
    if (!m_options.loader || (direction != 1 && direction != -1)) return ps;
    const io::DthtHeader& h = header();
    const int64_t next = m_t + direction;
    // Wanted: the arrow between m_t and next, both directions, for the active bins.
    std::vector<BrickKey> wanted;
    if (next >= 0 && next < h.steps && m_k0 < m_k1) {
        const int64_t arrow = std::min(m_t, next);
        // Removals first (they are applied first), bins in order: deterministic request order.
        const DthtSetKind first = direction > 0 ? DthtSetKind::kReverse : DthtSetKind::kForward;
        const DthtSetKind second = direction > 0 ? DthtSetKind::kForward : DthtSetKind::kReverse;
        for (DthtSetKind kind : {first, second}) {
            for (int k = m_k0; k < m_k1; ++k) {
                if (m_reader->entry(kind, arrow, k).bytes == 0) continue;
                wanted.push_back(dthtSetKey(m_options.storeId, kind, arrow, k, h.bins));
            }
        }
    }
    std::unordered_map<BrickKey, bool, BrickKeyHash> keep;
    uint64_t bytes = 0;
    for (const BrickKey& key : wanted) {
        const auto kind = static_cast<DthtSetKind>(key.level);
        const uint64_t b =
            m_reader
                ->entry(kind, static_cast<int64_t>(key.index / static_cast<uint64_t>(h.bins)),
                        static_cast<int>(key.index % static_cast<uint64_t>(h.bins)))
                .bytes;
        if (bytes + b > byteBudget) {
            ++ps.skippedForBudget;
            continue;
        }
        bytes += b;
        keep[key] = true;
    }
    for (auto it = m_prefetch.begin(); it != m_prefetch.end();) {
        if (keep.count(it->first)) {
            ++ps.kept;
            ++it;
        } else {
            ps.cancelled += it->second.cancel() ? 1 : 0;
            it = m_prefetch.erase(it);
        }
    }
    int priority = static_cast<int>(wanted.size());
    for (const BrickKey& key : wanted) {
        --priority;
        if (!keep.count(key) || m_prefetch.count(key)) continue;
        if (m_options.loader->residency(key) == Residency::kHost) continue;
        m_prefetch.emplace(key, m_options.loader->request(key, priority));
        ++ps.requested;
    }
    ps.bytes = bytes;
    return ps;
}

}  // namespace vs::dtht
