// `volstream bench`'s DTHT knobs: error bound λ, bins, keyframe policy and leaf codec, each
// measured on a series by building the store and replaying it step by step.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <tuple>

#include "bench_common.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/codec.h"

namespace vs::cli::bench {

namespace {

namespace fs = std::filesystem;

/// What one DTHT configuration costs and how far its represented field is from the truth.
struct DthtRun {
    dtht::BuildSummary build;
    double buildRssAdded = kNaN;    ///< measured: the build's resident-set peak above its start
    double maxErr = 0, rmsErr = 0;  ///< |f_t − c_t| over every step and voxel, / range
    double outsideShare = 0;        ///< active voxels outside the query range (whole bins), mean
    dtht::QueryStats gradual, direct, abrupt;
    int64_t gradualSteps = 0, abruptJumps = 0;
};

/// Builds the store, plays every step forwards by differential updates over [qlo, qhi] checking
/// the represented field against the series, then reloads every step directly (the thesis'
/// direct loading) and, when asked, makes a few abrupt jumps.
Result<DthtRun> runDtht(const SeriesData& data, const dtht::BuildOptions& opt, double qlo,
                        double qhi, bool jumps, const std::string& work) {
    const std::string path = work + "/bench.dtht";
    auto source =
        dtht::functionSource(data.dims, int64_t(data.steps.size()), [&](int64_t t, float* out) {
            std::copy(data.steps[size_t(t)].begin(), data.steps[size_t(t)].end(), out);
            return Status::Ok();
        });
    DthtRun r;
    const RssPeak rss;
    VS_ASSIGN_OR_RETURN(r.build, dtht::buildDtht(*source, path, opt));
    r.buildRssAdded = rss.added();
    VS_ASSIGN_OR_RETURN(std::shared_ptr<io::DthtReader> reader, io::DthtReader::open(path));
    const double range = r.build.rangeMax - r.build.rangeMin;
    const bool everything = !std::isfinite(qlo);
    std::vector<float> c(static_cast<size_t>(data.dims.count()));
    double sumSq = 0, outside = 0;
    int64_t counted = 0;
    {
        dtht::ActiveSet set(reader);
        for (size_t t = 0; t < data.steps.size(); ++t) {
            Result<dtht::QueryStats> q =
                t == 0 ? set.reset(0, qlo, qhi) : set.setTime(static_cast<int64_t>(t));
            if (!q.ok()) return q.status();
            if (t > 0) r.gradual += *q, ++r.gradualSteps;
            set.materialize(c.data());
            const std::vector<float>& f = data.steps[t];
            int64_t active = 0, out = 0;
            for (size_t i = 0; i < c.size(); ++i) {
                if (std::isnan(c[i])) continue;
                ++active;
                if (everything) {
                    const double e = std::abs(double(f[i]) - double(c[i]));
                    r.maxErr = std::max(r.maxErr, e);
                    sumSq += e * e;
                    ++counted;
                } else if (c[i] < qlo || c[i] > qhi) {
                    ++out;
                }
            }
            if (!everything && active > 0) outside += double(out) / double(active);
        }
    }
    r.maxErr /= range;
    r.rmsErr = counted > 0 ? std::sqrt(sumSq / double(counted)) / range : 0.0;
    r.outsideShare = everything ? 0.0 : outside / double(data.steps.size());
    {
        dtht::ActiveSet set(reader);
        VS_RETURN_IF_ERROR(set.reset(0, qlo, qhi).status());
        for (size_t t = 1; t < data.steps.size(); ++t) {
            VS_ASSIGN_OR_RETURN(dtht::QueryStats q, set.reload(static_cast<int64_t>(t)));
            r.direct += q;
        }
    }
    if (jumps) {
        // Abrupt time changes (|Δt| > 1): far apart, so that keyframes matter.
        const int64_t n = int64_t(data.steps.size());
        dtht::ActiveSet set(reader);
        VS_RETURN_IF_ERROR(set.reset(0, qlo, qhi).status());
        for (int64_t t : {n - 1, n / 2, n / 4, (3 * n) / 4, n - 2}) {
            if (t == set.time() || std::abs(t - set.time()) < 2) continue;
            VS_ASSIGN_OR_RETURN(dtht::QueryStats q, set.setTime(t));
            r.abrupt += q;
            ++r.abruptJumps;
        }
    }
    std::error_code ec;
    fs::remove(path, ec);
    return r;
}

struct DthtKnobs {
    std::vector<double> lambdas;
    std::vector<int> bins;
    std::vector<std::string> keyframes;
    std::vector<std::string> codecs;
    int brick = 32;
};

std::string keyframeValue(int64_t k) {
    return k == 0 ? "first" : k == 1 ? "all" : std::to_string(k);
}

Row dthtRow(const std::string& knob, const std::string& value, const DthtRun& r) {
    Row row;
    row.knob = knob;
    row.value = value;
    row.buildS = r.build.scanSeconds + r.build.buildSeconds;
    row.storeBytes = double(r.build.fileBytes);
    row.peakBytes = double(r.build.peakBufferBytes);
    row.rssAddedBytes = r.buildRssAdded;
    const double n = double(std::max<int64_t>(1, r.gradualSteps));
    row.costMetric = "differential_step";
    row.costMs = r.gradual.ms / n;
    row.costBytes = double(r.gradual.bytesRead + r.gradual.bytesCached) / n;
    row.baselineMetric = "direct_step";
    row.baselineMs = r.direct.ms / n;
    row.baselineBytes = double(r.direct.bytesRead + r.direct.bytesCached) / n;
    return row;
}

/// Holds runs by configuration, so the base configuration measured once serves every knob.
class DthtStudy {
  public:
    DthtStudy(const SeriesData& data, std::string work) : m_data(data), m_work(std::move(work)) {}

    Result<const DthtRun*> run(const dtht::BuildOptions& o, double qlo, double qhi, bool jumps) {
        const auto key = std::make_tuple(o.lambda, o.bins, o.keyframeInterval, int(o.codec),
                                         o.brick, qlo, qhi, jumps);
        auto it = m_runs.find(key);
        if (it != m_runs.end()) return &it->second;
        VS_ASSIGN_OR_RETURN(DthtRun r, runDtht(m_data, o, qlo, qhi, jumps, m_work));
        return &m_runs.emplace(key, std::move(r)).first->second;
    }

  private:
    const SeriesData& m_data;
    std::string m_work;
    std::map<std::tuple<double, int, int64_t, int, int, double, double, bool>, DthtRun> m_runs;
};

}  // namespace

Status dthtKnobs(Bench& bench, const SeriesData& data) {
    DthtKnobs kn;
    if (bench.args().quick) {
        kn.lambdas = {0.003, 0.01, 0.03};
        kn.bins = {25, 100};
        kn.keyframes = {"first", "4", "all"};
        kn.codecs = {"none", "zstd", "lz4"};
        kn.brick = 16;
    } else {
        kn.lambdas = {0.001, 0.003, 0.01, 0.03};
        kn.bins = {25, 50, 100, 200};
        kn.keyframes = {"first", "8", "all"};
        kn.codecs = {"none", "zstd", "lz4"};
    }
    // The base configuration (the BENCHMARKS DTHT section's): λ 1%, 100 bins, every active set
    // stored (so direct loading reads stored sets, as the thesis' does), no codec.
    dtht::BuildOptions base;
    base.lambda = 0.01;
    base.bins = 100;
    base.brick = kn.brick;
    base.keyframeInterval = 1;
    const double range = data.hi - data.lo;
    DthtStudy study(data, bench.work());
    const double all = -INFINITY, allHi = INFINITY;

    auto errorRow = [&](Row row, const DthtRun& r) {
        row.errorMetric = "max_abs_error_over_range";
        row.error = r.maxErr;
        row.error2Metric = "rms_error_over_range";
        row.error2 = r.rmsErr;
        return row;
    };

    {
        Knob k{"dtht_lambda",
               "DTHT: error bound lambda (" + data.name + ")",
               {},
               {storeMiB(), costMs("differential step"), costMiB("differential step")}};
        for (double l : kn.lambdas) {
            dtht::BuildOptions o = base;
            o.lambda = l;
            VS_ASSIGN_OR_RETURN(const DthtRun* r, study.run(o, all, allHi, false));
            char v[32];
            std::snprintf(v, sizeof v, "%g", l);
            k.rows.push_back(errorRow(dthtRow(k.name, v, *r), *r));
        }
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    {
        // Bins trade the precision of a value-range query (whole bins are loaded) for table size.
        // Off the bin edges of every bin count, so that no count is favoured by alignment.
        const double qlo = data.lo + 0.33 * range, qhi = data.lo + 0.53 * range;
        Knob k{"dtht_bins",
               "DTHT: bins; query [33%, 53%] of the range: share of loaded voxels outside it (" +
                   data.name + ")",
               {},
               {storeMiB(), costMs("differential step"), costMiB("differential step")}};
        for (int b : kn.bins) {
            dtht::BuildOptions o = base;
            o.bins = b;
            VS_ASSIGN_OR_RETURN(const DthtRun* r, study.run(o, qlo, qhi, false));
            Row row = dthtRow(k.name, std::to_string(b), *r);
            row.errorMetric = "share_loaded_outside_range";
            row.error = r->outsideShare;
            k.rows.push_back(row);
        }
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    {
        Knob k{"dtht_keyframes",
               "DTHT: keyframe policy: store size against abrupt time changes (" + data.name + ")",
               {},
               {storeMiB(), costMs("abrupt jump")}};
        for (const std::string& kf : kn.keyframes) {
            dtht::BuildOptions o = base;
            o.keyframeInterval = kf == "first" ? 0 : kf == "all" ? 1 : std::stoll(kf);
            VS_ASSIGN_OR_RETURN(const DthtRun* r, study.run(o, all, allHi, true));
            Row row = errorRow(dthtRow(k.name, keyframeValue(o.keyframeInterval), *r), *r);
            // Keyframes change what a jump costs, not what a step represents.
            const double n = double(std::max<int64_t>(1, r->abruptJumps));
            row.costMetric = "abrupt_jump";
            row.costMs = r->abrupt.ms / n;
            row.costBytes = double(r->abrupt.bytesRead + r->abrupt.bytesCached) / n;
            k.rows.push_back(row);
        }
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    {
        Knob k{"dtht_codec",
               "DTHT: leaf codec (lossless) (" + data.name + ")",
               {},
               {storeMiB(), costMs("differential step")}};
        for (const std::string& c : kn.codecs) {
            dtht::BuildOptions o = base;
            VS_ASSIGN_OR_RETURN(o.codec, io::parseCodec(c));
            VS_ASSIGN_OR_RETURN(const DthtRun* r, study.run(o, all, allHi, false));
            k.rows.push_back(errorRow(dthtRow(k.name, c, *r), *r));
        }
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    return Status::Ok();
}

}  // namespace vs::cli::bench
