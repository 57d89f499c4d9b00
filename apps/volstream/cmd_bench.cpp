// `volstream bench [--quick] [--out DIR] [--series S] [--volume V]`: the accuracy-versus-cost study
// (DESIGN §6). Every knob that trades accuracy for cost — DTHT λ, bins, keyframes, codec; HYBON
// level × distribution, filter, ε, brick, codec; rendered level × mode — is measured on both axes
// through the engine's own APIs, written as one CSV and one PNG (error against cost) per knob.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <tuple>

#include "cli_common.h"
#include "commands.h"
#include "volstream/cl/context.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/reference.h"
#include "volstream/hybon/store.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/plot.h"
#include "volstream/io/series.h"
#include "volstream/io/volume_writer.h"
#include "volstream/render/renderer.h"
#include "volstream/synth/plume_series.h"

namespace vs::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kHistBins = 256;  // the ground truth's bins (DESIGN §3 full-histogram mode)

double msSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct BenchArgs {
    std::string out = "bench-out", series, volume;
    bool quick = false;
    int crop = 0;  // 0: 32 quick, 96 full
};

/// One measured point: a knob at one value (and level/mode where the knob has them). Every CSV
/// has these columns; a cell that does not apply to a knob is empty, never a made-up number.
struct Row {
    std::string knob, value;
    int level = -1;
    std::string mode;
    std::string errorMetric;
    double error = kNaN;
    std::string error2Metric;
    double error2 = kNaN;
    double buildS = kNaN, storeBytes = kNaN, peakBytes = kNaN, rssAddedBytes = kNaN;
    std::string costMetric;
    double costMs = kNaN, costBytes = kNaN;
    std::string baselineMetric;
    double baselineMs = kNaN, baselineBytes = kNaN;
};

const char* kCsvHeader =
    "knob,value,level,mode,error_metric,error,error2_metric,error2,build_s,store_bytes,"
    "peak_bytes,rss_added_bytes,cost_metric,cost_ms,cost_bytes,baseline_metric,baseline_ms,"
    "baseline_bytes\n";

std::string cell(double v) {
    if (!std::isfinite(v)) return "";
    char b[40];
    std::snprintf(b, sizeof b, "%.9g", v);
    return b;
}

std::string csvText(const std::vector<Row>& rows) {
    std::string s = kCsvHeader;
    for (const Row& r : rows) {
        s += r.knob + "," + r.value + "," + (r.level >= 0 ? std::to_string(r.level) : "") + "," +
             r.mode + "," + r.errorMetric + "," + cell(r.error) + "," + r.error2Metric + "," +
             cell(r.error2) + "," + cell(r.buildS) + "," + cell(r.storeBytes) + "," +
             cell(r.peakBytes) + "," + cell(r.rssAddedBytes) + "," + r.costMetric + "," +
             cell(r.costMs) + "," + cell(r.costBytes) + "," + r.baselineMetric + "," +
             cell(r.baselineMs) + "," + cell(r.baselineBytes) + "\n";
    }
    return s;
}

// --- Plots ---------------------------------------------------------------------------------------

const io::Rgb kPalette[] = {{0.12f, 0.47f, 0.71f}, {1.0f, 0.5f, 0.05f},   {0.17f, 0.63f, 0.17f},
                            {0.84f, 0.15f, 0.16f}, {0.58f, 0.40f, 0.74f}, {0.55f, 0.34f, 0.29f},
                            {0.89f, 0.47f, 0.76f}, {0.5f, 0.5f, 0.5f}};

/// Which cost a panel puts on its x axis.
struct Axis {
    std::string label;
    std::function<double(const Row&)> of;
};

/// One PNG per knob: error against each cost, one series per mode (points joined in knob order)
/// and, for knobs without modes, one labelled point per value so a reader can tell them apart.
Status writeKnobFigure(const std::vector<Row>& rows, const std::string& title,
                       const std::vector<Axis>& axes, bool logError, const std::string& path) {
    io::Figure fig;
    fig.width = 1300;
    fig.height = 520 * static_cast<int>(axes.size());
    fig.title = title;
    std::vector<std::string> modes;
    for (const Row& r : rows)
        if (std::find(modes.begin(), modes.end(), r.mode) == modes.end()) modes.push_back(r.mode);
    const bool byMode = modes.size() > 1 || !modes[0].empty();
    for (const Axis& a : axes) {
        io::LinePanel p;
        p.title = rows.front().errorMetric + " against " + a.label;
        // Costs that span decades (a full histogram costs ~1000x a Gaussian summary) get a log
        // axis; within a decade a linear one reads better.
        double lo = INFINITY, hi = 0;
        for (const Row& r : rows)
            if (a.of(r) > 0) lo = std::min(lo, a.of(r)), hi = std::max(hi, a.of(r));
        p.logX = hi > 20 * lo;
        p.xLabel = a.label + (p.logX ? " (log)" : "");
        p.yLabel = rows.front().errorMetric + (logError ? " (log)" : "");
        p.logY = logError;
        size_t colour = 0;
        if (byMode) {
            for (const std::string& m : modes) {
                io::LineSeries s;
                s.label = m;
                s.color = kPalette[colour++ % 8];
                for (const Row& r : rows)
                    if (r.mode == m && std::isfinite(a.of(r)) && std::isfinite(r.error)) {
                        s.x.push_back(a.of(r));
                        s.y.push_back(r.error);
                    }
                p.series.push_back(std::move(s));
            }
        } else {
            io::LineSeries trend;  // unlabelled: joins the values in knob order
            trend.color = {0.75f, 0.75f, 0.75f};
            for (const Row& r : rows)
                if (std::isfinite(a.of(r)) && std::isfinite(r.error)) {
                    trend.x.push_back(a.of(r));
                    trend.y.push_back(r.error);
                }
            p.series.push_back(std::move(trend));
            for (const Row& r : rows) {
                if (!std::isfinite(a.of(r)) || !std::isfinite(r.error)) continue;
                io::LineSeries s;
                s.label = rows.front().knob + " = " + r.value;
                s.color = kPalette[colour++ % 8];
                s.x = {a.of(r)};
                s.y = {r.error};
                p.series.push_back(std::move(s));
            }
        }
        fig.panels.push_back(std::move(p));
    }
    return io::writeFigure(fig, path);
}

// --- Inputs --------------------------------------------------------------------------------------

/// A series held in memory (every knob rebuilds from it, so it is read from disk once).
struct SeriesData {
    std::string name;
    Dims3 dims;
    std::vector<std::vector<float>> steps;
    double lo = 0, hi = 0;
    double readMsPerStep = 0;  ///< reading one step from its file (direct loading without DTHT)
};

Result<SeriesData> loadSeries(const std::string& spec) {
    VS_ASSIGN_OR_RETURN(io::Series series, io::Series::open(spec));
    SeriesData d;
    d.name = fs::path(spec).filename().string();
    d.dims = series.info().dims;
    const double bytes = 4.0 * double(d.dims.count()) * double(series.steps());
    if (bytes > 2.0 * (1u << 30))
        return resourceExhausted(
            spec + ": " + humanBytes(bytes) +
            " as float32; bench holds the series in memory and takes at most 2 "
            "GiB (pass fewer or smaller steps)");
    if (series.steps() < 2) return invalidArgument(spec + ": bench needs at least 2 time steps");
    d.lo = INFINITY, d.hi = -INFINITY;
    const auto t0 = Clock::now();
    for (int64_t t = 0; t < series.steps(); ++t) {
        VS_ASSIGN_OR_RETURN(auto src, series.openStep(t));
        if (!(src->info().dims == d.dims))
            return invalidArgument(series.stepPath(t) + ": shape differs from step 0");
        std::vector<float> v(static_cast<size_t>(d.dims.count()));
        VS_RETURN_IF_ERROR(src->readSlab(0, d.dims.z, v.data()));
        for (float f : v)
            if (std::isfinite(f))
                d.lo = std::min(d.lo, double(f)), d.hi = std::max(d.hi, double(f));
        d.steps.push_back(std::move(v));
    }
    d.readMsPerStep = msSince(t0) / double(series.steps());
    if (!(d.hi > d.lo)) return invalidArgument(spec + ": the series has no finite value range");
    return d;
}

/// A static volume, cropped to its central crop³ (the full-histogram ground truth is for <= 128³).
struct VolumeData {
    std::string name;
    Dims3 dims, fullDims;
    std::vector<float> v;  ///< NaN = non-finite input
    double lo = 0, hi = 0;
};

Result<VolumeData> loadVolume(const std::string& path, int crop) {
    VS_ASSIGN_OR_RETURN(auto src, io::openVolume(path));
    VolumeData d;
    d.name = fs::path(path).filename().string();
    d.fullDims = src->info().dims;
    Box3 box;
    const int64_t full[3] = {d.fullDims.x, d.fullDims.y, d.fullDims.z};
    int64_t lo[3], hi[3];
    for (int i = 0; i < 3; ++i) {
        const int64_t n = std::min<int64_t>(full[i], crop);
        lo[i] = (full[i] - n) / 2;
        hi[i] = lo[i] + n;
    }
    box.lo = {lo[0], lo[1], lo[2]};
    box.hi = {hi[0], hi[1], hi[2]};
    d.dims = box.size();
    d.v.resize(static_cast<size_t>(d.dims.count()));
    VS_RETURN_IF_ERROR(src->readBox(box, d.v.data()));
    return d;
}

void finishVolume(VolumeData& d) {
    d.lo = INFINITY, d.hi = -INFINITY;
    for (float& f : d.v) {
        if (!std::isfinite(f))
            f = NAN;
        else
            d.lo = std::min(d.lo, double(f)), d.hi = std::max(d.hi, double(f));
    }
}

// --- Memory -------------------------------------------------------------------------------------

/// The process' resident-set peak during a build, measured: Linux's high-water mark (VmHWM in
/// /proc/self/status) is reset by writing "5" to /proc/self/clear_refs at construction, so
/// added() is the peak since then above the resident set at that moment. NaN where /proc is
/// missing or refuses the reset (the planned figure in peak_bytes remains).
class RssPeak {
  public:
    RssPeak() : m_start(statusBytes("VmRSS:")) {
        std::FILE* f = std::fopen("/proc/self/clear_refs", "w");
        m_reset = f && std::fputs("5", f) >= 0;
        if (f) m_reset = (std::fclose(f) == 0) && m_reset;
    }
    double added() const {
        if (!m_reset) return kNaN;
        return std::max(0.0, statusBytes("VmHWM:") - m_start);
    }

  private:
    /// A "Name:   123 kB" line of /proc/self/status in bytes; NaN when absent.
    static double statusBytes(const char* name) {
        std::FILE* f = std::fopen("/proc/self/status", "r");
        if (!f) return kNaN;
        char line[256];
        double v = kNaN;
        const size_t n = std::strlen(name);
        while (std::fgets(line, sizeof line, f))
            if (std::strncmp(line, name, n) == 0) {
                v = std::strtod(line + n, nullptr) * 1024.0;
                break;
            }
        std::fclose(f);
        return v;
    }
    double m_start;
    bool m_reset = false;
};

// --- DTHT ----------------------------------------------------------------------------------------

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

// --- HYBON ---------------------------------------------------------------------------------------

/// The bin of v under fullHistograms' rule (so σ = 0 summaries put their mass where it does).
size_t binOf(double v, double lo, double hi, int bins) {
    const double u = hi > lo ? (v - lo) / (hi - lo) * bins : 0.0;
    return static_cast<size_t>(std::clamp(std::floor(u), 0.0, double(bins - 1)));
}

/// N(μ, σ) integrated over each bin and renormalised over [lo, hi] (the renderer renormalises
/// its table the same way); σ = 0: all mass in μ's bin, exactly the mean summary.
void gaussianWeights(double mu, double sigma, double lo, double hi, std::vector<double>& w) {
    std::fill(w.begin(), w.end(), 0.0);
    const int bins = int(w.size());
    if (!(sigma > 0)) {
        w[binOf(mu, lo, hi, bins)] = 1.0;
        return;
    }
    const double inv = 1.0 / (sigma * std::sqrt(2.0));
    double prev = 0.5 * std::erfc(-(lo - mu) * inv), total = 0;
    for (int b = 0; b < bins; ++b) {
        const double edge = lo + (b + 1) * (hi - lo) / bins;
        const double cdf = 0.5 * std::erfc(-(edge - mu) * inv);
        w[size_t(b)] = cdf - prev;
        total += w[size_t(b)];
        prev = cdf;
    }
    if (total > 0)
        for (double& x : w) x /= total;
    else
        w[binOf(mu, lo, hi, bins)] = 1.0;  // all mass outside the range: the nearest bin
}

/// A transfer function of five narrow spikes (2% of the range wide, as thesis Fig. 4.7): the
/// case where a coarse level's mean is wrong and its Gaussian is not.
render::TransferFunction spikyTransferFunction(double lo, double hi) {
    const double r = hi - lo;
    std::vector<render::TfPoint> pts{{lo, {0, 0, 0, 0}}};
    const render::Rgba cols[3] = {
        {1, 0.3f, 0.1f, 0.5f}, {0.2f, 0.9f, 0.3f, 0.5f}, {0.2f, 0.4f, 1.0f, 0.5f}};
    const double centres[5] = {0.15, 0.3, 0.45, 0.6, 0.75};
    for (int k = 0; k < 5; ++k) {
        render::Rgba c = cols[k % 3], z = c;
        z[3] = 0;
        pts.push_back({lo + (centres[k] - 0.01) * r, z});
        pts.push_back({lo + centres[k] * r, c});
        pts.push_back({lo + (centres[k] + 0.01) * r, z});
    }
    pts.push_back({hi, {0, 0, 0, 0}});
    return *render::TransferFunction::fromPoints(pts);
}

/// A smooth ramp over the range (what the demo's renders use).
render::TransferFunction smoothTransferFunction(double lo, double hi) {
    const double r = hi - lo;
    return *render::TransferFunction::fromPoints({{lo, {0.1f, 0.2f, 1.0f, 0.0f}},
                                                  {lo + 0.3 * r, {0.2f, 0.8f, 0.5f, 0.02f}},
                                                  {lo + 0.6 * r, {1.0f, 0.8f, 0.2f, 0.08f}},
                                                  {hi, {1.0f, 0.3f, 0.1f, 0.3f}}});
}

std::array<double, 4> premultiplied(const render::Rgba& c) {
    return {double(c[0]) * c[3], double(c[1]) * c[3], double(c[2]) * c[3], double(c[3])};
}

/// Errors of one level's summaries against the ground truth.
struct SummaryError {
    double meanDist = 0, gaussDist = 0;      ///< RMSE over voxels and bins of the distributions
    double meanColour = 0, gaussColour = 0;  ///< RMSE of premultiplied RGBA, spiky TF
    double histColour = 0;                   ///< the ground truth's own colour quantisation: 0
    int64_t voxels = 0;
};

/// Compares μ/σ of a level with its full histograms (hist: kHistBins per voxel). The colour of a
/// mean summary is V(μ); of a Gaussian, Σ_j N_j V(c_j) (σ = 0: V(μ), as the renderer's table
/// T(μ, 0) = V(μ)); of the ground truth, Σ_j H_j V(c_j) with c_j the bin centres.
SummaryError compareSummary(const std::vector<float>& mu, const std::vector<float>& sigma,
                            const std::vector<float>& hist, double lo, double hi,
                            const render::TransferFunction& tf) {
    SummaryError e;
    std::vector<std::array<double, 4>> table(kHistBins);
    for (int j = 0; j < kHistBins; ++j)
        table[size_t(j)] = premultiplied(tf.evaluate(lo + (j + 0.5) * (hi - lo) / kHistBins));
    std::vector<double> w(kHistBins);
    double md = 0, gd = 0, mc = 0, gc = 0;
    for (size_t i = 0; i < mu.size(); ++i) {
        const float* h = hist.data() + i * kHistBins;
        double total = 0;
        for (int j = 0; j < kHistBins; ++j) total += h[j];
        if (!std::isfinite(mu[i]) || total <= 0) continue;
        ++e.voxels;
        const size_t mb = binOf(mu[i], lo, hi, kHistBins);
        const double s = std::isfinite(sigma[i]) ? sigma[i] : 0.0;
        gaussianWeights(mu[i], s, lo, hi, w);
        std::array<double, 4> truth{}, gauss{};
        for (int j = 0; j < kHistBins; ++j) {
            const double p = h[j] / total;
            const double dm = (size_t(j) == mb ? 1.0 : 0.0) - p;
            const double dg = w[size_t(j)] - p;
            md += dm * dm;
            gd += dg * dg;
            for (int k = 0; k < 4; ++k) {
                truth[size_t(k)] += p * table[size_t(j)][size_t(k)];
                gauss[size_t(k)] += w[size_t(j)] * table[size_t(j)][size_t(k)];
            }
        }
        const std::array<double, 4> mean = premultiplied(tf.evaluate(mu[i]));
        if (!(s > 0)) gauss = mean;
        for (int k = 0; k < 4; ++k) {
            mc += (mean[size_t(k)] - truth[size_t(k)]) * (mean[size_t(k)] - truth[size_t(k)]);
            gc += (gauss[size_t(k)] - truth[size_t(k)]) * (gauss[size_t(k)] - truth[size_t(k)]);
        }
    }
    const double n = double(std::max<int64_t>(1, e.voxels));
    e.meanDist = std::sqrt(md / (n * kHistBins));
    e.gaussDist = std::sqrt(gd / (n * kHistBins));
    e.meanColour = std::sqrt(mc / (n * 4));
    e.gaussColour = std::sqrt(gc / (n * 4));
    return e;
}

struct HybonBuild {
    hybon::BuildSummary summary;
    double rssAdded = kNaN;  ///< measured: the build's resident-set peak above its start
    std::string path;
};

/// Builds and keeps HYBON stores by configuration, and the ground-truth histograms by
/// (filter, level), so that knobs sharing the base configuration build it once.
class HybonStudy {
  public:
    HybonStudy(ClContext& ctx, const VolumeData& vol, std::string work)
        : m_ctx(ctx), m_vol(vol), m_work(std::move(work)) {}

    /// Builds every filter once and forgets the stores, so kernel compilation is paid here.
    Status warmUp() {
        for (auto f : {io::HybonFilter::kBox, io::HybonFilter::kTent, io::HybonFilter::kCubic}) {
            VS_RETURN_IF_ERROR(build(f, 8, 0.0, io::Codec::kNone).status());
            std::error_code ec;
            fs::remove(m_builds.begin()->second.path, ec);
            m_builds.clear();
        }
        return Status::Ok();
    }

    Result<const HybonBuild*> build(io::HybonFilter filter, uint32_t brick, double epsilon,
                                    io::Codec codec) {
        const auto key = std::make_tuple(int(filter), brick, epsilon, int(codec));
        auto it = m_builds.find(key);
        if (it != m_builds.end()) return &it->second;
        hybon::BuildOptions o;
        o.filter = filter;
        o.brickSize = brick;
        o.epsilon = epsilon;
        o.codec = codec;
        o.threads = 2;
        VS_RETURN_IF_ERROR(hybon::validateBuildOptions(m_vol.dims, o));
        HybonBuild b;
        b.path = m_work + "/store" + std::to_string(m_builds.size()) + ".hybon";
        const Dims3 d = m_vol.dims;
        const SlabReader read = [&](int64_t z0, int64_t nz, float* out) {
            const size_t slice = size_t(d.sliceCount());
            std::copy(m_vol.v.begin() + std::ptrdiff_t(size_t(z0) * slice),
                      m_vol.v.begin() + std::ptrdiff_t(size_t(z0 + nz) * slice), out);
            return Status::Ok();
        };
        const RssPeak rss;
        VS_ASSIGN_OR_RETURN(b.summary, hybon::buildHybon(m_ctx, d, read, b.path, o));
        b.rssAdded = rss.added();
        return &m_builds.emplace(key, std::move(b)).first->second;
    }

    Result<const std::vector<float>*> histograms(io::HybonFilter filter, uint32_t level,
                                                 double* ms) {
        const auto key = std::make_pair(int(filter), level);
        auto it = m_hist.find(key);
        if (it == m_hist.end()) {
            const auto t0 = Clock::now();
            VS_ASSIGN_OR_RETURN(std::vector<float> h,
                                hybon::fullHistograms(m_vol.v, m_vol.dims, filter, level, kHistBins,
                                                      m_vol.lo, m_vol.hi));
            m_histMs[key] = msSince(t0);
            it = m_hist.emplace(key, std::move(h)).first;
        }
        if (ms) *ms = m_histMs[key];
        return &it->second;
    }

    const VolumeData& volume() const { return m_vol; }

  private:
    ClContext& m_ctx;
    const VolumeData& m_vol;
    std::string m_work;
    std::map<std::tuple<int, uint32_t, double, int>, HybonBuild> m_builds;
    std::map<std::pair<int, uint32_t>, std::vector<float>> m_hist;
    std::map<std::pair<int, uint32_t>, double> m_histMs;
};

struct Extracted {
    hybon::ExtractedLevel level;
    double ms = 0;
};

Result<Extracted> extract(const std::string& path, uint32_t level) {
    VS_ASSIGN_OR_RETURN(auto store, hybon::HybonStore::open(path));
    Extracted e;
    const auto t0 = Clock::now();
    VS_ASSIGN_OR_RETURN(e.level, hybon::extractLevel(store, level, 2));
    e.ms = msSince(t0);
    return e;
}

/// The columns every HYBON store row shares: its build, and (when given) what extracting the
/// studied level cost.
Row hybonRow(const std::string& knob, const std::string& value, uint32_t level, const HybonBuild& b,
             const Extracted* e) {
    Row row;
    row.knob = knob;
    row.value = value;
    row.level = int(level);
    row.buildS = b.summary.seconds;
    row.storeBytes = double(b.summary.storeBytes);
    row.peakBytes = double(b.summary.plannedMemory);
    row.rssAddedBytes = b.rssAdded;
    if (e) {
        row.costMetric = "extract_level";
        row.costMs = e->ms;
        row.costBytes = double(e->level.bytesRead);
    }
    return row;
}

/// Level 0 of a store against the input: RMSE and max |μ − f| over the range (ε's error; 0 for a
/// lossless store).
std::pair<double, double> level0Error(const std::vector<float>& mu, const VolumeData& vol) {
    double sum = 0, mx = 0;
    int64_t n = 0;
    for (size_t i = 0; i < mu.size(); ++i) {
        if (std::isnan(vol.v[i])) continue;
        const double e =
            std::isfinite(mu[i]) ? std::abs(double(mu[i]) - vol.v[i]) : vol.hi - vol.lo;
        sum += e * e;
        mx = std::max(mx, e);
        ++n;
    }
    const double r = vol.hi - vol.lo;
    return {n ? std::sqrt(sum / double(n)) / r : 0.0, mx / r};
}

/// Share of the level-0 voxels in bricks a narrow value range makes the reader load (their
/// histogram code meets the range's visualization code) that are not in the range: what a brick
/// size costs the histogram-code culling. Also returns the payload bytes of those bricks.
std::tuple<double, double, double> cullingWaste(const std::string& path, const VolumeData& vol,
                                                double lo, double hi) {
    auto opened = hybon::HybonStore::open(path);
    if (!opened.ok()) return {kNaN, kNaN, kNaN};
    auto store = *opened;
    const uint32_t vis = store->visualizationCode(lo, hi);
    const Dims3 grid = store->brickGrid(0);
    const int64_t B = store->header().brickSize;
    const Dims3 d = vol.dims;
    double loaded = 0, inRange = 0, bytes = 0, allBytes = 0;
    std::vector<char> counted(store->file().records().size(), 0);
    for (int64_t bz = 0; bz < grid.z; ++bz)
        for (int64_t by = 0; by < grid.y; ++by)
            for (int64_t bx = 0; bx < grid.x; ++bx) {
                const hybon::BrickLookup l = store->lookup(0, bx, by, bz);
                if (l.record < 0) continue;
                const io::HybonRecord& rec = store->file().records()[size_t(l.record)];
                const bool payload = rec.hasPayload();
                if (payload && !counted[size_t(l.record)]) allBytes += double(rec.storedBytes);
                if ((rec.code & vis) == 0) {
                    counted[size_t(l.record)] = 1;
                    continue;
                }
                if (payload && !counted[size_t(l.record)]) bytes += double(rec.storedBytes);
                counted[size_t(l.record)] = 1;
                for (int64_t z = bz * B; z < std::min(d.z, (bz + 1) * B); ++z)
                    for (int64_t y = by * B; y < std::min(d.y, (by + 1) * B); ++y)
                        for (int64_t x = bx * B; x < std::min(d.x, (bx + 1) * B); ++x) {
                            const float v = vol.v[size_t((z * d.y + y) * d.x + x)];
                            loaded += 1;
                            inRange += v >= lo && v <= hi;
                        }
            }
    return {loaded > 0 ? 1.0 - inRange / loaded : 0.0, bytes, allBytes};
}

// --- The study -----------------------------------------------------------------------------------

struct Knob {
    std::string name, title;
    std::vector<Row> rows;
    std::vector<Axis> axes;
    bool logError = false;
};

Axis storeMiB() {
    return {"store MiB", [](const Row& r) { return r.storeBytes / 1048576.0; }};
}
Axis costMs(const std::string& what) {
    return {what + " ms", [](const Row& r) { return r.costMs; }};
}
Axis costMiB(const std::string& what) {
    return {what + " MiB", [](const Row& r) { return r.costBytes / 1048576.0; }};
}
Axis buildSeconds() {
    return {"build s", [](const Row& r) { return r.buildS; }};
}
/// Not a cost but the thesis' x axis (Fig. 4.26-4.28): error per level of coarsening.
Axis level() {
    return {"level", [](const Row& r) { return double(r.level); }};
}

class Bench {
  public:
    explicit Bench(const BenchArgs& a) : m_args(a) {}
    Status run();

  private:
    Status prepareOutput();
    Status dthtKnobs(const SeriesData& data);
    Status hybonKnobs(ClContext& ctx, const VolumeData& vol);
    Status renderKnob(ClContext& ctx, HybonStudy& study, const std::string& storePath,
                      uint32_t levels);
    Status finishKnob(Knob k);
    void log(const std::string& line) {
        std::printf("[bench %6.1fs] %s\n", msSince(m_t0) / 1000.0, line.c_str());
        std::fflush(stdout);
    }

    BenchArgs m_args;
    std::string m_work;
    std::vector<Knob> m_done;
    Clock::time_point m_t0 = Clock::now();
};

Status Bench::prepareOutput() {
    std::error_code ec;
    fs::create_directories(m_args.out, ec);
    if (ec) return ioError(m_args.out + ": cannot create the output folder: " + ec.message());
    // Fail now, not after minutes of work, when the folder exists but cannot be written.
    VS_RETURN_IF_ERROR(io::writeTextFile(m_args.out + "/.bench-write-check", ""));
    fs::remove(m_args.out + "/.bench-write-check", ec);
    m_work = (fs::path(m_args.out) / ".bench-work").string();
    fs::create_directories(m_work, ec);
    if (ec) return ioError(m_work + ": cannot create: " + ec.message());
    return Status::Ok();
}

Status Bench::finishKnob(Knob k) {
    const std::string csv = m_args.out + "/" + k.name + ".csv";
    const std::string png = m_args.out + "/" + k.name + ".png";
    VS_RETURN_IF_ERROR(io::writeTextFile(csv, csvText(k.rows)));
    VS_RETURN_IF_ERROR(writeKnobFigure(k.rows, k.title, k.axes, k.logError, png));
    log(k.name + ": " + std::to_string(k.rows.size()) + " rows -> " + csv + ", " + png);
    m_done.push_back(std::move(k));
    return Status::Ok();
}

Status Bench::dthtKnobs(const SeriesData& data) {
    DthtKnobs kn;
    if (m_args.quick) {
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
    DthtStudy study(data, m_work);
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
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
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
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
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
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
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
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
    }
    return Status::Ok();
}

Status Bench::hybonKnobs(ClContext& ctx, const VolumeData& vol) {
    HybonStudy study(ctx, vol, m_work);
    const uint32_t levels = io::hybonLevelCount(vol.dims);
    const uint32_t maxLevel = std::min<uint32_t>(m_args.quick ? 3 : 4, levels - 1);
    const uint32_t studyLevel = std::min<uint32_t>(2, levels - 1);
    const uint32_t baseBrick = m_args.quick ? 16 : 32;
    const io::HybonFilter baseFilter = io::HybonFilter::kTent;
    const render::TransferFunction spiky = spikyTransferFunction(vol.lo, vol.hi);
    const double range = vol.hi - vol.lo;

    // A first build compiles the OpenCL kernels (seconds on PoCL): not a cost of any knob.
    VS_RETURN_IF_ERROR(study.warmUp());
    VS_ASSIGN_OR_RETURN(const HybonBuild* base,
                        study.build(baseFilter, baseBrick, 0.0, io::Codec::kNone));
    {
        // Levels × distributions: mean (μ), Gaussian (μ, σ) and the full histogram itself.
        Knob k{"hybon_level",
               "HYBON: level x distribution against the full histogram (tent filter, " + vol.name +
                   ")",
               {},
               {level(), costMs("producing the level"), costMiB("level")}};
        k.logError = false;
        for (uint32_t l = 0; l <= maxLevel; ++l) {
            VS_ASSIGN_OR_RETURN(Extracted e, extract(base->path, l));
            double histMs = 0;
            VS_ASSIGN_OR_RETURN(const std::vector<float>* hist,
                                study.histograms(baseFilter, l, &histMs));
            const SummaryError se =
                compareSummary(e.level.mu, e.level.sigma, *hist, vol.lo, vol.hi, spiky);
            for (const char* mode : {"mean", "gaussian", "histogram"}) {
                Row row = hybonRow(k.name, std::to_string(l), l, *base, nullptr);
                row.mode = mode;
                row.errorMetric = "distribution_rmse";
                row.error2Metric = "rgba_rmse_spiky_tf";
                const std::string m = mode;
                if (m == "histogram") {
                    // The ground truth against itself; its cost is what makes it a reference only.
                    row.error = 0;
                    row.error2 = se.histColour;
                    row.costMetric = "compute_full_histograms";
                    row.costMs = histMs;
                    row.costBytes = double(se.voxels) * kHistBins * 4.0;
                } else {
                    row.error = m == "mean" ? se.meanDist : se.gaussDist;
                    row.error2 = m == "mean" ? se.meanColour : se.gaussColour;
                    row.costMetric = "extract_level";
                    row.costMs = e.ms;
                    // The bytes a renderer holds for the level: μ, or μ and σ.
                    row.costBytes = double(se.voxels) * (m == "mean" ? 4.0 : 8.0);
                }
                row.baselineMetric = "store_bytes_read";
                row.baselineBytes = double(e.level.bytesRead);
                k.rows.push_back(row);
            }
        }
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
    }
    {
        Knob k{"hybon_filter",
               "HYBON: filter, Gaussian summary at level " + std::to_string(studyLevel) + " (" +
                   vol.name + ")",
               {},
               {buildSeconds(), costMs("extract level")}};
        for (const char* f : {"box", "tent", "cubic"}) {
            VS_ASSIGN_OR_RETURN(io::HybonFilter filter, io::parseHybonFilter(f));
            VS_ASSIGN_OR_RETURN(const HybonBuild* b,
                                study.build(filter, baseBrick, 0.0, io::Codec::kNone));
            VS_ASSIGN_OR_RETURN(Extracted e, extract(b->path, studyLevel));
            VS_ASSIGN_OR_RETURN(const std::vector<float>* hist,
                                study.histograms(filter, studyLevel, nullptr));
            const SummaryError se =
                compareSummary(e.level.mu, e.level.sigma, *hist, vol.lo, vol.hi, spiky);
            Row row = hybonRow(k.name, f, studyLevel, *b, &e);
            row.errorMetric = "gaussian_distribution_rmse";
            row.error = se.gaussDist;
            row.error2Metric = "mean_distribution_rmse";
            row.error2 = se.meanDist;
            k.rows.push_back(row);
        }
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
    }
    {
        // ε as a fraction of the range: σ below it collapses a subtree into one (μ, σ) leaf.
        const std::vector<double> eps = m_args.quick ? std::vector<double>{0, 0.01, 0.05}
                                                     : std::vector<double>{0, 0.002, 0.01, 0.05};
        Knob k{"hybon_epsilon",
               "HYBON: uniform-compression threshold epsilon (fraction of the range), level 0 (" +
                   vol.name + ")",
               {},
               {storeMiB(), costMs("extract level 0")}};
        VS_ASSIGN_OR_RETURN(const std::vector<float>* hist0,
                            study.histograms(baseFilter, 0, nullptr));
        for (double f : eps) {
            VS_ASSIGN_OR_RETURN(const HybonBuild* b,
                                study.build(baseFilter, baseBrick, f * range, io::Codec::kNone));
            VS_ASSIGN_OR_RETURN(Extracted e, extract(b->path, 0));
            const double rmse = level0Error(e.level.mu, vol).first;
            const SummaryError se =
                compareSummary(e.level.mu, e.level.sigma, *hist0, vol.lo, vol.hi, spiky);
            char v[32];
            std::snprintf(v, sizeof v, "%g", f);
            Row row = hybonRow(k.name, v, 0, *b, &e);
            row.errorMetric = "level0_rmse_over_range";
            row.error = rmse;
            row.error2Metric = "level0_gaussian_distribution_rmse";
            row.error2 = se.gaussDist;
            k.rows.push_back(row);
        }
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
    }
    {
        // Brick size: overlap and index overhead against how tightly histogram codes cull.
        const double qlo = vol.lo + 0.45 * range, qhi = vol.lo + 0.55 * range;
        std::vector<uint32_t> bricks;
        for (uint32_t b : {8u, 16u, 32u, 64u})
            if (b <= std::max({vol.dims.x, vol.dims.y, vol.dims.z}) && (!m_args.quick || b <= 32))
                bricks.push_back(b);
        Knob k{"hybon_brick",
               "HYBON: brick size; query [45%, 55%] of the range: share of loaded voxels outside "
               "it (" +
                   vol.name + ")",
               {},
               {storeMiB(), costMiB("bricks loaded for the query")}};
        for (uint32_t bs : bricks) {
            VS_ASSIGN_OR_RETURN(const HybonBuild* b,
                                study.build(baseFilter, bs, 0.0, io::Codec::kNone));
            VS_ASSIGN_OR_RETURN(Extracted e, extract(b->path, 0));
            const auto [waste, bytes, allBytes] = cullingWaste(b->path, vol, qlo, qhi);
            Row row = hybonRow(k.name, std::to_string(bs), 0, *b, nullptr);
            row.errorMetric = "share_loaded_outside_range";
            row.error = waste;
            row.costMetric = "bricks_matching_query";
            row.costBytes = bytes;
            row.baselineMetric = "extract_level0";
            row.baselineMs = e.ms;
            row.baselineBytes = allBytes;
            k.rows.push_back(row);
        }
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
    }
    {
        Knob k{"hybon_codec",
               "HYBON: payload codec (lossless) (" + vol.name + ")",
               {},
               {storeMiB(), costMs("extract level 0"), buildSeconds()}};
        for (const char* c : {"none", "zstd", "lz4"}) {
            VS_ASSIGN_OR_RETURN(io::Codec codec, io::parseCodec(c));
            VS_ASSIGN_OR_RETURN(const HybonBuild* b,
                                study.build(baseFilter, baseBrick, 0.0, codec));
            VS_ASSIGN_OR_RETURN(Extracted e, extract(b->path, 0));
            const auto [rmse, mx] = level0Error(e.level.mu, vol);
            Row row = hybonRow(k.name, c, 0, *b, &e);
            row.errorMetric = "level0_max_abs_error_over_range";
            row.error = mx;
            row.error2Metric = "level0_rmse_over_range";
            row.error2 = rmse;
            k.rows.push_back(row);
        }
        VS_RETURN_IF_ERROR(finishKnob(std::move(k)));
    }
    return renderKnob(ctx, study, base->path, levels);
}

/// Frames of the base store per level and mode: frame time against the image's RMSE from the
/// level-0 image (straight-alpha RGBA in [0, 1], as `render --compare` measures it).
Status Bench::renderKnob(ClContext& ctx, HybonStudy& study, const std::string& storePath,
                         uint32_t levels) {
    const VolumeData& vol = study.volume();
    const int size = m_args.quick ? 128 : 256;
    render::Scene scene;
    scene.data.kind = render::SceneData::Kind::kHybon;
    scene.data.path = fs::absolute(storePath).string();
    scene.camera.autoFit = true;
    scene.image.width = scene.image.height = size;
    scene.image.background = {0.02f, 0.02f, 0.05f, 1.0f};
    scene.transferFunction = smoothTransferFunction(vol.lo, vol.hi);
    VS_ASSIGN_OR_RETURN(std::unique_ptr<render::Renderer> r, render::Renderer::create(ctx));
    const uint32_t maxLevel = std::min<uint32_t>(3, levels - 1);
    std::vector<uint8_t> ref(size_t(size) * size * 4), img(ref.size());
    Knob k{"render_level",
           "Rendered level x mode: image RMSE against level 0 (" + std::to_string(size) + "^2, " +
               vol.name + ")",
           {},
           {level(), costMs("frame")}};
    for (uint32_t l = 0; l <= maxLevel; ++l)
        for (render::Distribution d :
             {render::Distribution::kMean, render::Distribution::kGaussian}) {
            scene.level.level = int(l);
            scene.distribution = d;
            VS_RETURN_IF_ERROR(r->setScene(scene));
            // Median of three cold frames (tiles dropped): every brick splatted each time.
            std::vector<double> ms;
            render::FrameStats st;
            for (int i = 0; i < 3; ++i) {
                r->dropTiles();
                VS_ASSIGN_OR_RETURN(st, r->renderRgba8(img.data()));
                ms.push_back(st.frameMs);
            }
            std::sort(ms.begin(), ms.end());
            if (l == 0 && d == render::Distribution::kMean) ref = img;
            double sum = 0;
            for (size_t i = 0; i < img.size(); ++i) {
                const double e = (double(img[i]) - double(ref[i])) / 255.0;
                sum += e * e;
            }
            Row row;
            row.knob = k.name;
            row.value = std::to_string(l);
            row.level = int(l);
            row.mode = render::distributionName(d);
            row.errorMetric = "image_rmse_vs_level0";
            row.error = std::sqrt(sum / double(img.size()));
            row.costMetric = "frame";
            row.costMs = ms[1];
            row.costBytes = double(st.tileBytes);
            k.rows.push_back(row);
        }
    return finishKnob(std::move(k));
}

/// A number for the table, blank where the knob has none.
std::string num(double v) {
    if (!std::isfinite(v)) return "";
    char b[32];
    std::snprintf(b, sizeof b, "%.4g", v);
    return b;
}

void printSummary(const std::vector<Knob>& knobs) {
    std::printf("\n%-15s %-6s %-5s %-9s %-33s %10s %9s %11s %-22s %9s %11s\n", "knob", "value",
                "level", "mode", "error metric", "error", "build s", "store", "cost", "ms",
                "bytes");
    for (const Knob& k : knobs)
        for (const Row& r : k.rows)
            std::printf("%-15s %-6s %-5s %-9s %-33s %10s %9s %11s %-22s %9s %11s\n", r.knob.c_str(),
                        r.value.c_str(), r.level >= 0 ? std::to_string(r.level).c_str() : "",
                        r.mode.c_str(), r.errorMetric.c_str(), num(r.error).c_str(),
                        num(r.buildS).c_str(),
                        std::isfinite(r.storeBytes) ? humanBytes(r.storeBytes).c_str() : "",
                        r.costMetric.c_str(), num(r.costMs).c_str(),
                        std::isfinite(r.costBytes) ? humanBytes(r.costBytes).c_str() : "");
}

Status Bench::run() {
    if (m_args.crop < 0 || m_args.crop > 128)
        return invalidArgument(
            "--crop must be between 1 and 128 (the full-histogram ground truth "
            "is for volumes up to 128^3)");
    const int crop = m_args.crop > 0 ? m_args.crop : (m_args.quick ? 48 : 96);
    // Inputs first: a bad path fails before anything is built.
    SeriesData series;
    std::string seriesSpec = m_args.series;
    VolumeData vol;
    if (!m_args.volume.empty()) {
        VS_ASSIGN_OR_RETURN(vol, loadVolume(m_args.volume, crop));
        finishVolume(vol);
        if (!(vol.hi > vol.lo))
            return invalidArgument(m_args.volume + ": no finite value range in the central " +
                                   toString(vol.dims) +
                                   " (a constant volume has nothing to study)");
    }
    if (!seriesSpec.empty()) {
        VS_ASSIGN_OR_RETURN(series, loadSeries(seriesSpec));
    }
    VS_RETURN_IF_ERROR(prepareOutput());
    if (seriesSpec.empty()) {
        // The project's own plume series, written as NRRD like `volstream generate plumes`, so
        // the default input goes through the same reader as a user's.
        synth::PlumeSeriesParams p;
        p.dims = m_args.quick ? Dims3{64, 64, 32} : Dims3{128, 128, 64};
        p.steps = m_args.quick ? 16 : 48;
        seriesSpec = m_args.out + "/data/plumes";
        std::error_code ec;
        fs::create_directories(seriesSpec, ec);
        if (ec) return ioError(seriesSpec + ": cannot create: " + ec.message());
        std::vector<float> step(static_cast<size_t>(p.dims.count()));
        for (int t = 0; t < p.steps; ++t) {
            char name[64];
            std::snprintf(name, sizeof name, "/plume_%03d.nrrd", t);
            if (fs::exists(seriesSpec + name)) continue;
            synth::plumeStep(p, t, step.data());
            VS_RETURN_IF_ERROR(io::writeNrrd(seriesSpec + name, p.dims, step.data()));
        }
        log("generated the plume series: " + std::to_string(p.steps) + " steps of " +
            toString(p.dims) + " float32 in " + seriesSpec);
        VS_ASSIGN_OR_RETURN(series, loadSeries(seriesSpec));
    }
    log("series " + seriesSpec + ": " + std::to_string(series.steps.size()) + " steps of " +
        toString(series.dims) + "; reading one step from its file (direct loading without a " +
        "DTHT): " + num(series.readMsPerStep) + " ms, " +
        humanBytes(4.0 * double(series.dims.count())) + " as float32");
    if (m_args.volume.empty()) {
        synth::PlumeSeriesParams p;
        p.dims = {crop, crop, crop};
        vol.name = "plume step 0 (" + toString(p.dims) + ")";
        vol.dims = vol.fullDims = p.dims;
        vol.v.resize(size_t(p.dims.count()));
        synth::plumeStep(p, 0, vol.v.data());
        finishVolume(vol);
    }
    log("volume " + vol.name + ": " + toString(vol.dims) +
        (vol.dims == vol.fullDims ? "" : " (central crop of " + toString(vol.fullDims) + ")"));

    VS_RETURN_IF_ERROR(dthtKnobs(series));
    VS_ASSIGN_OR_RETURN(auto ctx, ClContext::create());
    VS_RETURN_IF_ERROR(hybonKnobs(*ctx, vol));

    std::error_code ec;
    fs::remove_all(m_work, ec);
    printSummary(m_done);
    std::printf("\nbench finished in %.1f s; outputs in %s: one CSV and one PNG per knob (",
                msSince(m_t0) / 1000.0, m_args.out.c_str());
    for (size_t i = 0; i < m_done.size(); ++i)
        std::printf("%s%s", i ? ", " : "", m_done[i].name.c_str());
    std::printf(")\n");
    return Status::Ok();
}

}  // namespace

void addBenchCommand(CLI::App& app, Action& action) {
    auto a = std::make_shared<BenchArgs>();
    CLI::App* c = app.add_subcommand(
        "bench", "Accuracy versus cost: every knob measured on both axes (CSV + PNG per knob)");
    c->add_flag("--quick", a->quick, "small inputs and few values per knob (CI: well under 2 min)");
    c->add_option("--out", a->out, "output folder")->capture_default_str();
    c->add_option("--series", a->series,
                  "time series for the DTHT knobs (default: the generated plume series)");
    c->add_option("--volume", a->volume,
                  "static volume for the HYBON knobs, cropped to its central CROP^3 (default: a "
                  "generated plume step)");
    c->add_option("--crop", a->crop, "HYBON crop edge, at most 128 (default 96, --quick 48)");
    c->callback([a, &action] { action = [a] { return Bench(*a).run(); }; });
}

}  // namespace vs::cli
