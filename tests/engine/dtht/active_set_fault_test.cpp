// DTHT queries under injected read faults: a failed query leaves the active set exactly as it was,
// the error reaches the caller and the loader's futures, and a retry after the fault equals a
// fresh load of that step.
#include <gtest/gtest.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <ostream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "support/test_support.h"
#include "volstream/analysis/coherence.h"
#include "volstream/async/brick_loader.h"
#include "volstream/async/cache_pool.h"
#include "volstream/async/executor.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/dtht_format.h"
#include "volstream/synth/plume_series.h"

namespace vs::dtht {
namespace {

using io::DthtSetKind;
using namespace std::chrono_literals;

constexpr const char* kInjected = "injected read failure";

/// Forwards to a DthtSetStore and fails on demand: the nth read from now (once), or every read of
/// one key until heal(). Logs every key asked for, failed or not.
class FaultyStore final : public BrickStore {
  public:
    explicit FaultyStore(std::shared_ptr<DthtSetStore> inner) : m_inner(std::move(inner)) {}

    Result<Brick> read(const BrickKey& key) override {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            m_log.push_back(key);
            const bool nth = m_failAt != 0 && m_log.size() == m_failAt;
            if (nth || (m_failKey && *m_failKey == key)) {
                m_failed.push_back(key);
                return ioError(toString(key) + ": " + kInjected);
            }
        }
        return m_inner->read(key);
    }
    bool adjacent(const BrickKey& prev, const BrickKey& next) const override {
        return m_inner->adjacent(prev, next);
    }
    uint64_t byteSizeHint(const BrickKey& key) const override { return m_inner->byteSizeHint(key); }

    /// The nth read from now fails (1 = the next one).
    void failNthRead(size_t n) {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_failAt = m_log.size() + n;
    }
    void failKey(const BrickKey& key) {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_failKey = key;
    }
    void heal() {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_failAt = 0;
        m_failKey.reset();
    }
    std::vector<BrickKey> log() const {
        std::lock_guard<std::mutex> lock(m_mutex);
        return m_log;
    }
    std::vector<BrickKey> failed() const {
        std::lock_guard<std::mutex> lock(m_mutex);
        return m_failed;
    }

  private:
    std::shared_ptr<DthtSetStore> m_inner;
    mutable std::mutex m_mutex;
    std::vector<BrickKey> m_log;
    std::vector<BrickKey> m_failed;
    size_t m_failAt = 0;
    std::optional<BrickKey> m_failKey;
};

/// One small plume series stored once for the whole file: 16 steps, keyframes at 0, 5, 10, 15.
struct Store {
    test::TempDir dir;
    std::string path;
    std::shared_ptr<io::DthtReader> reader;

    Store() {
        synth::PlumeSeriesParams p;
        p.dims = {24, 20, 16};
        p.steps = 16;
        p.plumes = 3;
        p.seed = 77;
        auto src = functionSource(p.dims, p.steps, [p](int64_t t, float* out) {
            synth::plumeStep(p, static_cast<int>(t), out);
            return Status::Ok();
        });
        BuildOptions opt;
        opt.lambda = 0.01;
        opt.bins = 12;
        opt.brick = 8;
        opt.keyframeInterval = 5;
        path = dir.file("plume.dtht");
        auto sum = buildDtht(*src, path, opt);
        EXPECT_TRUE(sum.ok()) << sum.status().toString();
        auto r = io::DthtReader::open(path);
        EXPECT_TRUE(r.ok()) << r.status().toString();
        if (r.ok()) reader = *r;
    }
    /// The value at `fraction` of the stored range.
    double at(double fraction) const {
        const io::DthtHeader& h = reader->header();
        return h.rangeMin + fraction * (h.rangeMax - h.rangeMin);
    }
};

const Store& store() {
    static const Store s;
    return s;
}

/// Everything observable about an active set.
struct State {
    int64_t t = 0;
    int k0 = 0, k1 = 0;
    int64_t count = 0;
    std::vector<float> voxels;
    std::vector<int64_t> changed, bricks;
};

State stateOf(const ActiveSet& s) {
    State st;
    st.t = s.time();
    st.k0 = s.binFirst();
    st.k1 = s.binLast();
    st.count = s.voxelCount();
    st.voxels.resize(static_cast<size_t>(s.header().dims.count()));
    s.materialize(st.voxels.data());
    st.changed = s.changedBricks();
    st.bricks = s.bricks();
    // Each brick's count matches its voxels, and the total matches the sum.
    int64_t total = 0;
    for (int64_t b : st.bricks) {
        const ActiveBrick* ab = s.brick(b);
        int64_t n = 0;
        for (float v : ab->value) n += !std::isnan(v);
        EXPECT_EQ(ab->count, n) << "brick " << b;
        EXPECT_GT(n, 0) << "empty brick " << b << " is still allocated";
        total += n;
    }
    EXPECT_EQ(total, st.count);
    // The bricks' bin records follow their voxels through every query and every undo.
    const Status record = s.checkBinRecord();
    EXPECT_TRUE(record.ok()) << record.toString();
    return st;
}

/// Voxels where a and b differ (NaN equals NaN), compared bit-exactly.
int64_t mismatches(const std::vector<float>& a, const std::vector<float>& b) {
    if (a.size() != b.size()) return -1;
    int64_t n = 0;
    for (size_t i = 0; i < a.size(); ++i)
        if (!(std::isnan(a[i]) && std::isnan(b[i])) && a[i] != b[i]) ++n;
    return n;
}

void expectSameState(const State& want, const State& got, bool withChanged = true) {
    EXPECT_EQ(got.t, want.t);
    EXPECT_EQ(got.k0, want.k0);
    EXPECT_EQ(got.k1, want.k1);
    EXPECT_EQ(got.count, want.count);
    EXPECT_EQ(mismatches(want.voxels, got.voxels), 0);
    EXPECT_EQ(got.bricks, want.bricks);
    if (withChanged) {
        EXPECT_EQ(got.changed, want.changed);
    }
}

/// A fresh set, without a loader, reset to step t with the bins [k0, k1).
State freshState(int64_t t, int k0, int k1) {
    const Store& s = store();
    const io::DthtHeader& h = s.reader->header();
    ActiveSet fresh(s.reader);
    // Bin centres select exactly those bins.
    auto centre = [&](int k) {
        return h.rangeMin + (k + 0.5) * (h.rangeMax - h.rangeMin) / h.bins;
    };
    auto q = k0 < k1 ? fresh.reset(t, centre(k0), centre(k1 - 1)) : fresh.reset(t, 1, 0);
    EXPECT_TRUE(q.ok()) << q.status().toString();
    EXPECT_EQ(fresh.binFirst(), k0);
    EXPECT_EQ(fresh.binLast(), k1);
    return stateOf(fresh);
}

/// "forward arrow 3->4 bin 7" for a loader key of the store.
std::string setNameOf(const BrickKey& key) {
    const io::DthtReader& r = *store().reader;
    const auto bins = static_cast<uint64_t>(r.header().bins);
    return r.setName(static_cast<DthtSetKind>(key.level), static_cast<int64_t>(key.index / bins),
                     static_cast<int>(key.index % bins));
}

void expectInjectedError(const Status& s, const BrickKey& key) {
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kIoError) << s.toString();
    EXPECT_NE(s.message().find(kInjected), std::string::npos) << s.message();
    EXPECT_NE(s.message().find(setNameOf(key)), std::string::npos) << s.message();
    EXPECT_NE(s.message().find(store().path), std::string::npos) << s.message();
}

enum class Exec { kManual, kPool };
// Names the parameter in test listings (ctest shows it next to each test).
void PrintTo(Exec e, std::ostream* os) {
    *os << (e == Exec::kManual ? "ManualExecutor" : "ThreadPoolExecutor");
}

/// An active set reading through a BrickLoader over a FaultyStore, on either executor. Members
/// are destroyed set first, executor last (the loader's tasks must not outlive it).
struct Rig {
    std::unique_ptr<ManualExecutor> manual;
    std::unique_ptr<ThreadPoolExecutor> pool;
    std::shared_ptr<FaultyStore> faulty;
    std::shared_ptr<CachePool> cache;
    std::shared_ptr<BrickLoader> loader;
    std::unique_ptr<ActiveSet> set;

    explicit Rig(Exec kind, BrickLoaderOptions lo = {}) {
        const Store& s = store();
        faulty = std::make_shared<FaultyStore>(std::make_shared<DthtSetStore>(s.reader, 1));
        cache = std::make_shared<CachePool>(64 << 20);
        ActiveSetOptions ao;
        if (kind == Exec::kManual) {
            manual = std::make_unique<ManualExecutor>();
            loader = std::make_shared<BrickLoader>(faulty, cache, *manual, lo);
            ao.runPending = [m = manual.get()] { return m->runOne(); };
        } else {
            pool = std::make_unique<ThreadPoolExecutor>(2);
            loader = std::make_shared<BrickLoader>(faulty, cache, *pool, lo);
        }
        ao.loader = loader;
        set = std::make_unique<ActiveSet>(s.reader, ao);
    }
    /// Until every queued read has run (a ManualExecutor runs them here).
    void drain() {
        if (manual) {
            manual->runAll();
            return;
        }
        for (int i = 0; i < 10000; ++i) {
            const BrickLoaderStats st = loader->stats();
            if (st.queued == 0 && st.inFlight == 0) return;
            std::this_thread::sleep_for(1ms);
        }
        ADD_FAILURE() << "loader did not drain: " << loader->stats().toString();
    }
};

using Query = std::function<Result<QueryStats>(ActiveSet&)>;

/// A query with the state it starts from.
struct Scenario {
    const char* name;
    Query setup;
    Query call;
};

std::vector<Scenario> scenarios() {
    const Store& s = store();
    const double lo = s.at(0.2), hi = s.at(0.6);
    const double lowLo = s.at(0.02), lowHi = s.at(0.4);   // bins enter below, leave above
    const double wideLo = s.at(0.0), wideHi = s.at(1.0);  // bins enter on both sides
    auto at = [=](int64_t t) { return [=](ActiveSet& a) { return a.reset(t, lo, hi); }; };
    return {
        {"gradual step forward", at(2), [](ActiveSet& a) { return a.setTime(3); }},
        {"gradual step back", at(7), [](ActiveSet& a) { return a.setTime(6); }},
        {"abrupt jump through steps", at(6), [](ActiveSet& a) { return a.setTime(9); }},
        {"abrupt jump back through steps", at(9), [](ActiveSet& a) { return a.setTime(6); }},
        {"abrupt jump via a keyframe", at(3), [](ActiveSet& a) { return a.setTime(13); }},
        {"reload", at(3), [](ActiveSet& a) { return a.reload(8); }},
        {"reset", at(4), [=](ActiveSet& a) { return a.reset(12, lowLo, lowHi); }},
        {"range change rolled from a keyframe", at(7),
         [=](ActiveSet& a) { return a.setRange(lowLo, lowHi); }},
        {"range change on both sides, rolled", at(8),
         [=](ActiveSet& a) { return a.setRange(wideLo, wideHi); }},
        {"range change at a keyframe", at(10),
         [=](ActiveSet& a) { return a.setRange(wideLo, wideHi); }},
    };
}

/// Runs the scenario's setup, then forgets what the loader cached (the setup reads sets the call
/// needs too), so that every set the call applies is a read that can fail.
void prepare(Rig& rig, const Scenario& sc) {
    auto a = sc.setup(*rig.set);
    ASSERT_TRUE(a.ok()) << a.status().toString();
    rig.drain();
    rig.cache->clear();
}

/// What a successful call does from its setup: the state after it and the keys it reads (on a
/// fresh cache, in read order).
struct DryRun {
    State after;
    std::vector<BrickKey> reads;
};

DryRun dryRun(const Scenario& sc, Exec kind) {
    Rig rig(kind);
    prepare(rig, sc);
    const size_t n0 = rig.faulty->log().size();
    auto q = sc.call(*rig.set);
    EXPECT_TRUE(q.ok()) << q.status().toString();
    DryRun d;
    d.after = stateOf(*rig.set);
    const auto log = rig.faulty->log();
    d.reads.assign(log.begin() + static_cast<ptrdiff_t>(n0), log.end());
    return d;
}

/// After a failed call: the set is as before; a retry without the fault succeeds and equals both
/// the dry run and a fresh reset to that step.
void expectRetryMatches(Rig& rig, const Scenario& sc, const DryRun& want) {
    rig.faulty->heal();
    auto q = sc.call(*rig.set);
    ASSERT_TRUE(q.ok()) << q.status().toString();
    const State got = stateOf(*rig.set);
    expectSameState(want.after, got, /*withChanged=*/false);
    expectSameState(freshState(got.t, got.k0, got.k1), got, /*withChanged=*/false);
}

class DthtFaultTest : public ::testing::TestWithParam<Exec> {};

TEST_P(DthtFaultTest, AFailingSetLeavesTheActiveSetAsItWasAndReachesEveryWaiter) {
    ASSERT_TRUE(store().reader);
    for (const Scenario& sc : scenarios()) {
        SCOPED_TRACE(sc.name);
        const DryRun dry = dryRun(sc, GetParam());
        ASSERT_GE(dry.reads.size(), 2u) << "the scenario reads too little to fail midway";
        // A set in the middle and the last one read: either way some sets were applied first.
        for (size_t pick : {dry.reads.size() / 2, dry.reads.size() - 1}) {
            const BrickKey key = dry.reads[pick];
            SCOPED_TRACE(setNameOf(key));
            Rig rig(GetParam());
            prepare(rig, sc);
            const State before = stateOf(*rig.set);
            rig.faulty->failKey(key);
            // Someone else (a renderer, say) waits for the same set.
            Future<Result<Brick>> watcher = rig.loader->request(key, 0);
            auto q = sc.call(*rig.set);
            expectInjectedError(q.status(), key);
            rig.drain();
            ASSERT_TRUE(watcher.waitFor(10s));
            ASSERT_FALSE(watcher.get().ok());
            EXPECT_NE(watcher.get().status().message().find(kInjected), std::string::npos);
            EXPECT_EQ(rig.loader->residency(key), Residency::kFailed);
            expectSameState(before, stateOf(*rig.set));
            // Failing again changes nothing either.
            expectInjectedError(sc.call(*rig.set).status(), key);
            expectSameState(before, stateOf(*rig.set));
            expectRetryMatches(rig, sc, dry);
        }
    }
}

TEST_P(DthtFaultTest, AFailedPrefetchIsReadAgainByTheStepThatNeedsIt) {
    ASSERT_TRUE(store().reader);
    const Store& s = store();
    const int64_t t = 3;
    for (bool persistent : {true, false}) {
        SCOPED_TRACE(persistent ? "fault persists" : "fault is gone by the step");
        Rig rig(GetParam());
        ASSERT_TRUE(rig.set->reset(t, s.at(0.2), s.at(0.6)).ok());
        rig.drain();
        // The arrows 3->4 of the active bins, as prefetch(+1) requests them.
        std::vector<BrickKey> wanted;
        for (DthtSetKind kind : {DthtSetKind::kReverse, DthtSetKind::kForward})
            for (int k = rig.set->binFirst(); k < rig.set->binLast(); ++k)
                if (s.reader->entry(kind, t, k).bytes > 0)
                    wanted.push_back(dthtSetKey(1, kind, t, k, s.reader->header().bins));
        ASSERT_GE(wanted.size(), 2u);
        const BrickKey key = wanted[wanted.size() / 2];
        const State before = stateOf(*rig.set);
        rig.faulty->failKey(key);
        const PrefetchStats ps = rig.set->prefetch(+1, uint64_t(1) << 30);
        EXPECT_EQ(ps.requested, static_cast<int64_t>(wanted.size()));
        Future<Result<Brick>> watcher = rig.loader->request(key, 0);  // joins the prefetch
        rig.drain();
        ASSERT_TRUE(watcher.waitFor(10s));
        ASSERT_FALSE(watcher.get().ok());
        EXPECT_NE(watcher.get().status().message().find(kInjected), std::string::npos);
        EXPECT_EQ(rig.loader->residency(key), Residency::kFailed);
        expectSameState(before, stateOf(*rig.set));  // a prefetch never touches the set

        if (persistent) {
            auto q = rig.set->setTime(t + 1);
            expectInjectedError(q.status(), key);
            expectSameState(before, stateOf(*rig.set));
            rig.faulty->heal();
        } else {
            rig.faulty->heal();
        }
        const size_t readsBefore = rig.faulty->log().size();
        auto q = rig.set->setTime(t + 1);
        ASSERT_TRUE(q.ok()) << q.status().toString();
        const auto log = rig.faulty->log();
        // Only the failed set is read again; the others come from the prefetch.
        ASSERT_EQ(log.size(), readsBefore + 1);
        EXPECT_EQ(log.back(), key);
        EXPECT_GT(q->bytesCached, 0u);
        const int bins = s.reader->header().bins;
        EXPECT_EQ(q->bytesRead,
                  s.reader
                      ->entry(static_cast<DthtSetKind>(key.level), t,
                              static_cast<int>(key.index % static_cast<uint64_t>(bins)))
                      .bytes);
        const State got = stateOf(*rig.set);
        expectSameState(freshState(t + 1, got.k0, got.k1), got, /*withChanged=*/false);
    }
}

TEST_P(DthtFaultTest, AFullLoadQueueDelaysReadsButFailsNothing) {
    ASSERT_TRUE(store().reader);
    // Two waiting reads at most: a query's own read-ahead overflows the queue, and the refused
    // requests are asked for again when their turn comes.
    BrickLoaderOptions lo;
    lo.queueCapacity = 2;
    lo.maxConcurrentReads = 1;
    for (const Scenario& sc : scenarios()) {
        SCOPED_TRACE(sc.name);
        const DryRun dry = dryRun(sc, GetParam());
        Rig rig(GetParam(), lo);
        prepare(rig, sc);
        auto q = sc.call(*rig.set);
        ASSERT_TRUE(q.ok()) << q.status().toString();
        expectSameState(dry.after, stateOf(*rig.set));
    }
}

INSTANTIATE_TEST_SUITE_P(Executors, DthtFaultTest, ::testing::Values(Exec::kManual, Exec::kPool),
                         [](const ::testing::TestParamInfo<Exec>& p) {
                             return p.param == Exec::kManual ? "ManualExecutor"
                                                             : "ThreadPoolExecutor";
                         });

TEST(DthtFaultSweep, EveryReadOfEveryQueryCanFail) {
    ASSERT_TRUE(store().reader);
    // Deterministic on a ManualExecutor: the nth read of the call is the same in every run.
    int64_t trials = 0;
    for (const Scenario& sc : scenarios()) {
        SCOPED_TRACE(sc.name);
        const DryRun dry = dryRun(sc, Exec::kManual);
        for (size_t n = 1; n <= dry.reads.size(); ++n) {
            SCOPED_TRACE("read " + std::to_string(n) + " of " + std::to_string(dry.reads.size()));
            Rig rig(Exec::kManual);
            prepare(rig, sc);
            const State before = stateOf(*rig.set);
            rig.faulty->failNthRead(n);
            auto q = sc.call(*rig.set);
            const auto failed = rig.faulty->failed();
            ASSERT_EQ(failed.size(), 1u);
            EXPECT_EQ(failed[0], dry.reads[n - 1]);
            expectInjectedError(q.status(), failed[0]);
            EXPECT_EQ(rig.loader->residency(failed[0]), Residency::kFailed);
            expectSameState(before, stateOf(*rig.set));
            expectRetryMatches(rig, sc, dry);
            ++trials;
        }
    }
    EXPECT_GT(trials, 50);
}

// ----------------------------------------------------------------------------- no loader

/// The sets a gradual step from -> to applies, in order, that are not empty.
std::vector<std::tuple<DthtSetKind, int64_t, int>> stepSets(const io::DthtReader& r, int64_t from,
                                                            int64_t to, int k0, int k1) {
    std::vector<std::tuple<DthtSetKind, int64_t, int>> out;
    const int64_t arrow = std::min(from, to);
    const DthtSetKind first = to > from ? DthtSetKind::kReverse : DthtSetKind::kForward;
    const DthtSetKind second = to > from ? DthtSetKind::kForward : DthtSetKind::kReverse;
    for (DthtSetKind kind : {first, second})
        for (int k = k0; k < k1; ++k)
            if (r.entry(kind, arrow, k).bytes > 0) out.emplace_back(kind, arrow, k);
    return out;
}

TEST(DthtFaultDirect, DamagedOrTruncatedFileMidPlaybackLeavesTheSetAsItWas) {
    ASSERT_TRUE(store().reader);
    test::TempDir dir;
    const std::string path = dir.file("copy.dtht");
    std::filesystem::copy_file(store().path, path);
    const std::string original = test::readFile(path);
    auto opened = io::DthtReader::open(path);
    ASSERT_TRUE(opened.ok()) << opened.status().toString();
    std::shared_ptr<io::DthtReader> reader = *opened;
    ActiveSet set(reader);  // reads the file directly, set by set, as it goes
    const int64_t t = 2;
    ASSERT_TRUE(set.reset(t, store().at(0.2), store().at(0.6)).ok());
    const auto sets = stepSets(*reader, t, t + 1, set.binFirst(), set.binLast());
    ASSERT_GE(sets.size(), 2u);
    // To damage: a set with more than one leaf if there is one, and in it the last byte of its
    // last frame (here one frame holds the set, so the damage is found before any of its leaves
    // is applied; SetsThatDisagreeWithEachOtherAreStillUndoneExactly damages a second frame,
    // after the first was applied). To cut off: the set stored last, so that every other set of
    // the step still reads.
    auto damaged = sets.back();
    auto last = sets.back();
    auto entryOf = [&](const auto& set3) -> const io::DthtSetEntry& {
        return reader->entry(std::get<0>(set3), std::get<1>(set3), std::get<2>(set3));
    };
    for (const auto& candidate : sets) {
        if (entryOf(candidate).leaves > 1) damaged = candidate;
        if (entryOf(candidate).offset > entryOf(last).offset) last = candidate;
    }
    // A step out of range changes nothing, not even changedBricks().
    {
        const State before = stateOf(set);
        EXPECT_EQ(set.setTime(reader->header().steps).status().code(), StatusCode::kOutOfRange);
        expectSameState(before, stateOf(set));
    }
    for (int mode = 0; mode < 2; ++mode) {
        SCOPED_TRACE(mode == 0 ? "flipped byte in the last leaf" : "truncated in the last set");
        const auto& target = mode == 0 ? damaged : last;
        const io::DthtSetEntry& e = entryOf(target);
        const std::string name =
            reader->setName(std::get<0>(target), std::get<1>(target), std::get<2>(target));
        const State before = stateOf(set);
        if (mode == 0) {
            std::string bytes = original;
            bytes[static_cast<size_t>(e.offset + (e.bytes - e.dirBytes) - 1)] ^= 0x5a;
            test::writeFile(path, bytes);  // same inode: the open reader sees it
        } else {
            std::filesystem::resize_file(path, e.offset + e.bytes / 2);
        }
        auto q = set.setTime(t + 1);
        ASSERT_FALSE(q.ok());
        EXPECT_EQ(q.status().code(), StatusCode::kCorrupt) << q.status().toString();
        EXPECT_NE(q.status().message().find(name), std::string::npos) << q.status().message();
        EXPECT_NE(q.status().message().find(path), std::string::npos) << q.status().message();
        EXPECT_NE(q.status().message().find(mode == 0 ? "brick" : "truncated"), std::string::npos)
            << q.status().message();
        expectSameState(before, stateOf(set));
        // A reload of the failing step fails just as cleanly (every set rolled from keyframe 0).
        EXPECT_FALSE(set.reload(t + 1).ok());
        expectSameState(before, stateOf(set));

        test::writeFile(path, original);
        ASSERT_TRUE(set.setTime(t + 1).ok());
        const State got = stateOf(set);
        expectSameState(freshState(t + 1, got.k0, got.k1), got, /*withChanged=*/false);
        ASSERT_TRUE(set.setTime(t).ok());  // back to the start for the next mode
    }
}

TEST(DthtFaultDirect, SetsThatDisagreeWithEachOtherAreStillUndoneExactly) {
    // A hand-written store whose arrows disagree with its active sets: a removal names a voxel
    // with another value and one that is absent, additions land on present voxels. Undoing a
    // step by applying its sets the other way is not enough here; the result must still be
    // exactly the set before the call.
    test::TempDir dir;
    const std::string path = dir.file("odd.dtht");
    io::DthtHeader h;
    h.dims = {16, 8, 8};  // two bricks
    h.brick = 8;
    h.bins = 2;
    h.steps = 2;
    h.rangeMin = 0;
    h.rangeMax = 2;
    h.keyframeInterval = 0;
    h.listThreshold = 1.0 / 16;
    {
        auto w = io::DthtWriter::create(path, h);
        ASSERT_TRUE(w.ok()) << w.status().toString();
        // A frame per leaf, so that damage in a set's second leaf is found after its first
        // leaf was handed out and applied (with one frame a set it would be found before).
        (*w)->setFrameTarget(1);
        auto leaf = [&](DthtSetKind kind, int bin, int64_t brick, std::vector<uint32_t> idx,
                        std::vector<float> val) {
            ASSERT_TRUE((*w)->addLeaf(kind, 0, bin, brick, idx, val).ok());
        };
        std::vector<uint32_t> a0(10), a1(10);
        for (uint32_t i = 0; i < 10; ++i) a0[i] = i, a1[i] = 10 + i;
        leaf(DthtSetKind::kActive, 0, 0, a0, std::vector<float>(10, 0.5f));
        leaf(DthtSetKind::kActive, 0, 1, {0, 1, 2, 3, 4}, std::vector<float>(5, 0.5f));
        leaf(DthtSetKind::kActive, 1, 0, a1, std::vector<float>(10, 1.5f));
        leaf(DthtSetKind::kReverse, 0, 0, {0, 1, 30}, {0.25f, 0.5f, 0.5f});
        leaf(DthtSetKind::kReverse, 1, 0, {12}, {1.5f});
        leaf(DthtSetKind::kForward, 0, 0, {0, 10, 40}, {0.75f, 0.6f, 0.7f});
        leaf(DthtSetKind::kForward, 1, 0, {11, 50}, {1.9f, 1.2f});
        leaf(DthtSetKind::kForward, 1, 1, {5}, {1.3f});
        ASSERT_TRUE((*w)->commit().ok());
    }
    const std::string original = test::readFile(path);
    auto opened = io::DthtReader::open(path);
    ASSERT_TRUE(opened.ok()) << opened.status().toString();
    std::shared_ptr<io::DthtReader> reader = *opened;
    ActiveSet set(reader);
    ASSERT_TRUE(set.reset(0, 0, 2).ok());
    ASSERT_EQ(set.voxelCount(), 25);
    const State before = stateOf(set);

    // The last set the step applies fails in its second leaf, after its first was applied.
    const io::DthtSetEntry& e = reader->entry(DthtSetKind::kForward, 0, 1);
    ASSERT_EQ(e.leaves, 2u);
    std::string damaged = original;
    damaged[static_cast<size_t>(e.offset + (e.bytes - e.dirBytes) - 1)] ^= 0x5a;
    test::writeFile(path, damaged);
    auto q = set.setTime(1);
    ASSERT_FALSE(q.ok());
    EXPECT_NE(q.status().message().find("brick 1"), std::string::npos) << q.status().message();
    expectSameState(before, stateOf(set));

    // Undamaged, the step gives its (odd) answer: voxels 0, 1 and 12 leave, 0, 40, 50 and brick
    // 1's voxel 5 come, 10 and 11 change value.
    test::writeFile(path, original);
    ASSERT_TRUE(set.setTime(1).ok());
    EXPECT_EQ(set.voxelCount(), 25 - 3 + 4);
}

/// Writes a one-step store of two 8³ bricks, bins [0, 1) and [1, 2], with the given leaves.
struct OddStore {
    test::TempDir dir;
    std::string path = dir.file("odd_bins.dtht");
    io::DthtHeader h;
    OddStore(const std::function<void(io::DthtWriter&)>& leaves) {
        h.dims = {16, 8, 8};
        h.brick = 8;
        h.bins = 2;
        h.steps = 2;
        h.rangeMin = 0;
        h.rangeMax = 2;
        h.keyframeInterval = 0;
        h.listThreshold = 1.0 / 16;
        auto w = io::DthtWriter::create(path, h);
        EXPECT_TRUE(w.ok()) << w.status().toString();
        if (!w.ok()) return;
        leaves(**w);
        EXPECT_TRUE((*w)->commit().ok());
    }
};

TEST(DthtBinRecord, SetValuesOutsideTheirBinAreRecordedByTheirOwnValue) {
    // Bin 0's active set holds values of bin 1 and one above the range: the record (and a drop)
    // goes by each voxel's value, as a scan of the values would.
    OddStore store([](io::DthtWriter& w) {
        auto leaf = [&](DthtSetKind kind, int bin, int64_t brick, std::vector<uint32_t> idx,
                        std::vector<float> val) {
            ASSERT_TRUE(w.addLeaf(kind, 0, bin, brick, idx, val).ok());
        };
        leaf(DthtSetKind::kActive, 0, 0, {0, 1, 2, 3}, {0.5f, 1.5f, 5.0f, 0.25f});
        leaf(DthtSetKind::kActive, 0, 1, {7}, {1.75f});
        leaf(DthtSetKind::kActive, 1, 1, {8, 9}, {1.25f, 1.5f});
        // The step's arrows move voxel 0 of brick 0 into bin 1 and add an out-of-range one.
        leaf(DthtSetKind::kReverse, 0, 0, {0}, {0.5f});
        leaf(DthtSetKind::kForward, 1, 0, {0, 4}, {1.5f, -1.0f});
    });
    auto opened = io::DthtReader::open(store.path);
    ASSERT_TRUE(opened.ok()) << opened.status().toString();
    ActiveSet set(*opened);
    ASSERT_TRUE(set.reset(0, 0, 2).ok());
    stateOf(set);  // checks the record
    ASSERT_EQ(set.voxelCount(), 7);
    const ActiveBrick* b0 = set.brick(0);
    ASSERT_NE(b0, nullptr);
    ASSERT_EQ(b0->bins.size(), 3u);
    EXPECT_EQ(b0->bins[0].bin, -1);  // 5.0, above the range
    EXPECT_EQ(b0->bins[0].count, 1u);
    EXPECT_EQ(b0->bins[1].bin, 0);
    EXPECT_EQ(b0->bins[1].count, 2u);
    EXPECT_EQ(b0->bins[2].bin, 1);
    EXPECT_EQ(b0->bins[2].count, 1u);

    // Keeping bin 0 drops 1.5 and 5.0 from brick 0 and all of brick 1.
    auto q = set.setRange(0, 0.9);
    ASSERT_TRUE(q.ok()) << q.status().toString();
    EXPECT_EQ(q->removed, 2 + 3);
    EXPECT_EQ(set.voxelCount(), 2);
    EXPECT_EQ(set.brick(1), nullptr);
    EXPECT_EQ(set.changedBricks(), (std::vector<int64_t>{0, 1}));
    stateOf(set);

    // Back to everything (bin 1 enters through its own active set only, so the two odd voxels
    // of bin 0's set stay out), then the odd step forward and back: the record stays exact.
    ASSERT_TRUE(set.setRange(0, 2).ok());
    EXPECT_EQ(set.voxelCount(), 4);
    ASSERT_TRUE(set.setTime(1).ok());
    stateOf(set);
    ASSERT_TRUE(set.setTime(0).ok());
    stateOf(set);
    ASSERT_TRUE(set.setRange(1, 2).ok());
    stateOf(set);
}

TEST(DthtBinRecord, DropsSplitAtTheBinEdgesExactlyAsBinOfDoes) {
    // Values on, just below and just above every bin edge (edges a float cannot hold exactly),
    // and outside the range, in one brick: each drop keeps exactly the voxels whose binOf is
    // still in range.
    test::TempDir dir;
    const std::string path = dir.file("edges.dtht");
    io::DthtHeader h;
    h.dims = {8, 8, 8};
    h.brick = 8;
    h.bins = 10;
    h.steps = 1;
    h.rangeMin = -0.3;
    h.rangeMax = 0.7;
    h.listThreshold = 1.0 / 16;
    std::vector<float> values;
    const analysis::EqualBins eb(h.rangeMin, h.rangeMax, h.bins);
    for (int i = 0; i <= h.bins; ++i) {
        const auto e = static_cast<float>(eb.edge(i));
        for (float v : {std::nextafter(e, -1.f), e, std::nextafter(e, 1.f)}) values.push_back(v);
    }
    for (float v : {-0.0f, 0.0f, -5.0f, 5.0f}) values.push_back(v);
    {
        auto w = io::DthtWriter::create(path, h);
        ASSERT_TRUE(w.ok()) << w.status().toString();
        std::vector<uint32_t> idx(values.size());
        for (uint32_t i = 0; i < idx.size(); ++i) idx[i] = 3 * i;
        ASSERT_TRUE((*w)->addLeaf(DthtSetKind::kActive, 0, 0, 0, idx, values).ok());
        ASSERT_TRUE((*w)->commit().ok());
    }
    auto opened = io::DthtReader::open(path);
    ASSERT_TRUE(opened.ok()) << opened.status().toString();
    auto centre = [&](int k) {
        return h.rangeMin + (k + 0.5) * (h.rangeMax - h.rangeMin) / h.bins;
    };
    for (int a = 0; a < h.bins; ++a)
        for (int b = a + 1; b <= h.bins; ++b) {
            if (a == 0 && b == h.bins) continue;  // nothing leaves
            ActiveSet set(*opened);
            ASSERT_TRUE(set.reset(0, h.rangeMin, h.rangeMax).ok());
            ASSERT_EQ(set.voxelCount(), static_cast<int64_t>(values.size()));
            auto q = set.setRange(centre(a), centre(b - 1));
            ASSERT_TRUE(q.ok()) << q.status().toString();
            int64_t kept = 0;
            const ActiveBrick* ab = set.brick(0);
            for (size_t i = 0; i < values.size(); ++i) {
                const int k = eb.binOf(values[i]);
                const bool in = k >= a && k < b;
                kept += in;
                const float got = ab ? ab->value[3 * i] : NAN;
                if (in) {
                    EXPECT_EQ(std::bit_cast<uint32_t>(got), std::bit_cast<uint32_t>(values[i]))
                        << "bins " << a << ".." << b << " value " << values[i];
                } else {
                    EXPECT_TRUE(std::isnan(got))
                        << "bins " << a << ".." << b << " value " << values[i];
                }
            }
            EXPECT_EQ(set.voxelCount(), kept);
            EXPECT_EQ(q->removed, static_cast<int64_t>(values.size()) - kept);
            stateOf(set);
        }
}

TEST(DthtBinRecord, ANaNValueInASetIsCorruptAndChangesNothing) {
    OddStore store([](io::DthtWriter& w) {
        auto leaf = [&](DthtSetKind kind, int bin, int64_t brick, std::vector<uint32_t> idx,
                        std::vector<float> val) {
            ASSERT_TRUE(w.addLeaf(kind, 0, bin, brick, idx, val).ok());
        };
        leaf(DthtSetKind::kActive, 0, 0, {0, 1}, {0.5f, 0.25f});
        leaf(DthtSetKind::kActive, 1, 0, {2}, {1.5f});
        leaf(DthtSetKind::kForward, 1, 0, {3}, {1.5f});
        leaf(DthtSetKind::kForward, 1, 1, {3}, {NAN});
    });
    auto opened = io::DthtReader::open(store.path);
    ASSERT_TRUE(opened.ok()) << opened.status().toString();
    ActiveSet set(*opened);
    ASSERT_TRUE(set.reset(0, 0, 2).ok());
    const State before = stateOf(set);
    auto q = set.setTime(1);
    ASSERT_FALSE(q.ok());
    EXPECT_EQ(q.status().code(), StatusCode::kCorrupt);
    EXPECT_NE(q.status().message().find("brick 1"), std::string::npos) << q.status().message();
    EXPECT_NE(q.status().message().find("NaN"), std::string::npos) << q.status().message();
    EXPECT_NE(q.status().message().find(store.path), std::string::npos) << q.status().message();
    expectSameState(before, stateOf(set));
}

}  // namespace
}  // namespace vs::dtht
