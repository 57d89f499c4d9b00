// `volstream bench`'s HYBON knobs: level × distribution, filter, ε, brick size and payload codec,
// each against the full-histogram ground truth or the input, and the cost of extracting a level.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <tuple>

#include "bench_common.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/reference.h"
#include "volstream/hybon/store.h"
#include "volstream/io/codec.h"
#include "volstream/render/transfer_function.h"

namespace vs::cli::bench {

namespace {

namespace fs = std::filesystem;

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

}  // namespace

Status hybonKnobs(Bench& bench, ClContext& ctx, const VolumeData& vol) {
    HybonStudy study(ctx, vol, bench.work());
    const uint32_t levels = io::hybonLevelCount(vol.dims);
    const uint32_t maxLevel = std::min<uint32_t>(bench.args().quick ? 3 : 4, levels - 1);
    const uint32_t studyLevel = std::min<uint32_t>(2, levels - 1);
    const uint32_t baseBrick = bench.args().quick ? 16 : 32;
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
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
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
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    {
        // ε as a fraction of the range: σ below it collapses a subtree into one (μ, σ) leaf.
        const std::vector<double> eps = bench.args().quick
                                            ? std::vector<double>{0, 0.01, 0.05}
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
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    {
        // Brick size: overlap and index overhead against how tightly histogram codes cull.
        const double qlo = vol.lo + 0.45 * range, qhi = vol.lo + 0.55 * range;
        std::vector<uint32_t> bricks;
        for (uint32_t b : {8u, 16u, 32u, 64u})
            if (b <= std::max({vol.dims.x, vol.dims.y, vol.dims.z}) &&
                (!bench.args().quick || b <= 32))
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
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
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
        VS_RETURN_IF_ERROR(bench.finishKnob(std::move(k)));
    }
    return renderKnob(bench, ctx, vol, base->path, levels);
}

}  // namespace vs::cli::bench
