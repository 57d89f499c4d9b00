// DTHT queries: gradual and abrupt time changes, range changes, prefetch of the next arrows.
#include "volstream/dtht/active_set.h"

#include <algorithm>
#include <cmath>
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
    : m_reader(std::move(store)), m_options(std::move(options)) {
    const int64_t n = m_reader->header().brickCount();
    m_map.resize(static_cast<size_t>(n));
    m_changedFlag.assign(static_cast<size_t>(n), 0);
    m_order = io::bonBrickOrder(m_reader->header().brickGrid());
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

void ActiveSet::beginCall() {
    for (int64_t b : m_changed) m_changedFlag[static_cast<size_t>(b)] = 0;
    m_changed.clear();
}

void ActiveSet::markChanged(int64_t b) {
    if (!m_changedFlag[static_cast<size_t>(b)]) {
        m_changedFlag[static_cast<size_t>(b)] = 1;
        m_changed.push_back(b);
    }
}

void ActiveSet::endCall(QueryStats& q, std::chrono::steady_clock::time_point t0) {
    std::sort(m_changed.begin(), m_changed.end());
    q.bricksTouched = static_cast<int64_t>(m_changed.size());
    q.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

Result<std::shared_ptr<const BrickBytes>> ActiveSet::fetch(DthtSetKind kind, int64_t t, int bin,
                                                           QueryStats& q) {
    const io::DthtSetEntry& e = m_reader->entry(kind, t, bin);
    if (m_options.loader) {
        const BrickKey key = dthtSetKey(m_options.storeId, kind, t, bin, header().bins);
        // Only a resident set is taken from the loader: waiting on a queued prefetch could wait
        // for an executor the caller itself drives (ManualExecutor), so a miss reads directly.
        if (m_options.loader->residency(key) == Residency::kHost) {
            Future<Result<Brick>> f = m_options.loader->request(key, m_options.demandPriority);
            if (f.ready() && f.get().ok()) {
                q.bytesCached += e.bytes;
                return f.get()->payload;
            }
        }
    }
    BrickBytes bytes(static_cast<size_t>(e.bytes));
    VS_RETURN_IF_ERROR(m_reader->readSetTo(kind, t, bin, bytes.data()));
    q.bytesRead += e.bytes;
    return std::make_shared<const BrickBytes>(std::move(bytes));
}

Status ActiveSet::apply(Map& map, DthtSetKind kind, int64_t t, int bin, bool add, QueryStats& q,
                        bool track) {
    const io::DthtSetEntry& e = m_reader->entry(kind, t, bin);
    if (e.bytes == 0) return Status::Ok();
    VS_ASSIGN_OR_RETURN(std::shared_ptr<const BrickBytes> bytes, fetch(kind, t, bin, q));
    ++q.setsRead;
    const io::DthtHeader& h = header();
    int64_t delta = 0;
    Status s = m_reader->decodeSet(
        kind, t, bin,
        std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(bytes->data()), bytes->size()),
        [&](const io::DthtLeaf& leaf) {
            auto& slot = map[static_cast<size_t>(leaf.brick)];
            if (!slot) {
                if (!add) return;
                slot = std::make_unique<ActiveBrick>();
                slot->value.assign(static_cast<size_t>(h.brickBox(leaf.brick).count()),
                                   std::numeric_limits<float>::quiet_NaN());
            }
            ActiveBrick& ab = *slot;
            int64_t n = 0;
            if (add) {
                for (size_t i = 0; i < leaf.index.size(); ++i) {
                    float& v = ab.value[leaf.index[i]];
                    n += std::isnan(v);
                    v = leaf.value[i];
                }
                ab.count += n;
                q.added += n;
                delta += n;
            } else {
                for (uint32_t i : leaf.index) {
                    float& v = ab.value[i];
                    n += !std::isnan(v);
                    v = std::numeric_limits<float>::quiet_NaN();
                }
                ab.count -= n;
                q.removed += n;
                delta -= n;
            }
            if (track && n > 0) markChanged(leaf.brick);
            if (ab.count == 0) slot.reset();
        });
    if (&map == &m_map) m_count += delta;
    return s;
}

Status ActiveSet::stepOnce(Map& map, int64_t from, int64_t to, int k0, int k1, QueryStats& q,
                           bool track) {
    // Every removal before any addition: a voxel may leave one active bin and enter another.
    if (to == from + 1) {
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kReverse, from, k, false, q, track));
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kForward, from, k, true, q, track));
    } else {
        VS_CHECK_EQ(to, from - 1);
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kForward, to, k, false, q, track));
        for (int k = k0; k < k1; ++k)
            VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kReverse, to, k, true, q, track));
    }
    return Status::Ok();
}

Status ActiveSet::rollFromKeyframe(Map& map, int64_t t, int k0, int k1, QueryStats& q, bool track) {
    const int64_t kf = header().keyframeAtOrBefore(t);
    for (int k = k0; k < k1; ++k)
        VS_RETURN_IF_ERROR(apply(map, DthtSetKind::kActive, kf, k, true, q, track));
    for (int64_t s = kf; s < t; ++s) VS_RETURN_IF_ERROR(stepOnce(map, s, s + 1, k0, k1, q, track));
    return Status::Ok();
}

void ActiveSet::clear(QueryStats& q) {
    for (size_t b = 0; b < m_map.size(); ++b) {
        if (!m_map[b]) continue;
        q.removed += m_map[b]->count;
        markChanged(static_cast<int64_t>(b));
        m_map[b].reset();
    }
    m_count = 0;
}

Status ActiveSet::checkStep(int64_t t) const {
    const int64_t steps = header().steps;
    if (t < 0 || t >= steps)
        return outOfRange(m_reader->path() + ": step " + std::to_string(t) + " outside 0.." +
                          std::to_string(steps - 1));
    return Status::Ok();
}

Result<QueryStats> ActiveSet::setTime(int64_t t) {
    const io::DthtHeader& h = header();
    VS_RETURN_IF_ERROR(checkStep(t));
    const auto t0 = std::chrono::steady_clock::now();
    beginCall();
    QueryStats q;
    const int64_t from = m_t;
    m_t = t;
    if (t == from) {
        q.kind = "none";
    } else if (m_k0 == m_k1) {
        q.kind = "gradual";  // nothing active: nothing to read
    } else if (std::abs(t - from) == 1) {
        q.kind = "gradual";
        VS_RETURN_IF_ERROR(stepOnce(m_map, from, t, m_k0, m_k1, q, true));
    } else {
        const int64_t kf = h.keyframeAtOrBefore(t);
        const int64_t viaCurrent = std::abs(t - from);
        const int64_t viaKeyframe = (t - kf) + 1;  // one active set load counts as a step
        if (t != kf && viaCurrent < viaKeyframe) {
            q.kind = "abrupt";
            const int dir = t > from ? 1 : -1;
            for (int64_t s = from; s != t; s += dir)
                VS_RETURN_IF_ERROR(stepOnce(m_map, s, s + dir, m_k0, m_k1, q, true));
        } else {
            q.kind = t == kf ? "keyframe" : "abrupt";
            clear(q);
            VS_RETURN_IF_ERROR(rollFromKeyframe(m_map, t, m_k0, m_k1, q, true));
        }
    }
    dropStalePrefetch();
    endCall(q, t0);
    return q;
}

Result<QueryStats> ActiveSet::reload(int64_t t) {
    VS_RETURN_IF_ERROR(checkStep(t));
    const auto t0 = std::chrono::steady_clock::now();
    beginCall();
    QueryStats q;
    q.kind = "direct";
    m_t = t;
    clear(q);
    VS_RETURN_IF_ERROR(rollFromKeyframe(m_map, t, m_k0, m_k1, q, true));
    dropStalePrefetch();
    endCall(q, t0);
    return q;
}

Result<QueryStats> ActiveSet::reset(int64_t t, double lo, double hi) {
    const auto [a, b] = binsFor(lo, hi);
    m_k0 = a < b ? a : 0;
    m_k1 = a < b ? b : 0;
    return reload(t);
}

Result<QueryStats> ActiveSet::setRange(double lo, double hi) {
    const auto t0 = std::chrono::steady_clock::now();
    beginCall();
    QueryStats q;
    q.kind = "range";
    const auto [a, b] = binsFor(lo, hi);
    const io::DthtHeader& h = header();
    // Drop bins that left: no reads, one pass over the resident voxels.
    if (a >= b) {
        clear(q);
    } else if (m_k0 < m_k1 && (m_k0 < a || m_k1 > b)) {
        const analysis::EqualBins eb(h.rangeMin, h.rangeMax, h.bins);
        for (size_t i = 0; i < m_map.size(); ++i) {
            ActiveBrick* ab = m_map[i].get();
            if (!ab) continue;
            int64_t n = 0;
            for (float& v : ab->value) {
                if (std::isnan(v)) continue;
                const int k = eb.binOf(v);
                if (k < a || k >= b) {
                    v = std::numeric_limits<float>::quiet_NaN();
                    ++n;
                }
            }
            if (n == 0) continue;
            ab->count -= n;
            m_count -= n;
            q.removed += n;
            markChanged(static_cast<int64_t>(i));
            if (ab->count == 0) m_map[i].reset();
        }
    }
    // Load bins that entered: [a, b) minus the old [m_k0, m_k1).
    std::vector<std::pair<int, int>> entering;
    if (a < b) {
        if (m_k0 >= m_k1 || b <= m_k0 || a >= m_k1) {
            entering.push_back({a, b});
        } else {
            if (a < m_k0) entering.push_back({a, m_k0});
            if (b > m_k1) entering.push_back({m_k1, b});
        }
    }
    m_k0 = a < b ? a : 0;
    m_k1 = a < b ? b : 0;
    for (const auto& [e0, e1] : entering) {
        if (h.isKeyframe(m_t)) {
            for (int k = e0; k < e1; ++k)
                VS_RETURN_IF_ERROR(apply(m_map, DthtSetKind::kActive, m_t, k, true, q, true));
            continue;
        }
        // Roll the entering bins alone, then merge: their voxels are disjoint from the resident
        // bins' at step t (each voxel is in one bin), so merging is a plain insert.
        Map temp(m_map.size());
        QueryStats scratch;
        VS_RETURN_IF_ERROR(rollFromKeyframe(temp, m_t, e0, e1, scratch, false));
        q.bytesRead += scratch.bytesRead;
        q.bytesCached += scratch.bytesCached;
        q.setsRead += scratch.setsRead;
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
                slot->count += src.count;
                m_count += src.count;
                q.added += src.count;
            }
            markChanged(static_cast<int64_t>(i));
        }
    }
    dropStalePrefetch();
    endCall(q, t0);
    return q;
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
