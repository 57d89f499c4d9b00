// Temporal-coherence analysis of a series: changed-voxel counts per λ and per-step histograms.
#include "volstream/analysis/coherence.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>

namespace vs::analysis {

namespace {

double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Status readStep(const io::Series& series, int64_t t, std::vector<double>& out, uint64_t& bytes) {
    VS_ASSIGN_OR_RETURN(std::unique_ptr<io::VolumeSource> src, series.openStep(t));
    const Dims3 dims = src->info().dims;
    out.resize(static_cast<size_t>(dims.count()));
    VS_RETURN_IF_ERROR(src->readSlab(0, dims.z, out.data()));
    bytes += src->info().rawBytes();
    return Status::Ok();
}

// Writes through a temporary name so a full disk never leaves a truncated CSV under the real name.
class AtomicTextFile {
  public:
    explicit AtomicTextFile(std::string path) : m_path(std::move(path)), m_tmp(m_path + ".tmp") {
        m_f = std::fopen(m_tmp.c_str(), "w");
    }
    ~AtomicTextFile() {
        if (m_f) {
            std::fclose(m_f);
            std::remove(m_tmp.c_str());
        }
    }
    FILE* get() const { return m_f; }
    Status open() const { return m_f ? Status::Ok() : ioError(m_path + ": cannot create file"); }
    Status commit() {
        const bool writeOk = std::ferror(m_f) == 0;
        const bool closeOk = std::fclose(m_f) == 0;
        m_f = nullptr;
        if (!writeOk || !closeOk) {
            std::remove(m_tmp.c_str());
            return ioError(m_path + ": write failed (disk full?)");
        }
        if (std::rename(m_tmp.c_str(), m_path.c_str()) != 0) {
            std::remove(m_tmp.c_str());
            return ioError(m_path + ": cannot rename the finished file into place");
        }
        return Status::Ok();
    }

  private:
    std::string m_path, m_tmp;
    FILE* m_f = nullptr;
};

}  // namespace

EqualBins::EqualBins(double lo, double hi, int bins) : m_lo(lo), m_hi(hi), m_bins(bins) {
    // numpy: a degenerate range [x, x] becomes [x − 0.5, x + 0.5].
    if (m_lo == m_hi) {
        m_lo -= 0.5;
        m_hi += 0.5;
    }
    m_norm = static_cast<double>(bins) / (m_hi - m_lo);
    // numpy.linspace(lo, hi, bins + 1): start + i * step, the last one set to stop exactly.
    const double step = (m_hi - m_lo) / static_cast<double>(bins);
    m_edges.resize(static_cast<size_t>(bins) + 1);
    for (int i = 0; i <= bins; ++i) m_edges[static_cast<size_t>(i)] = m_lo + i * step;
    m_edges.back() = m_hi;
}

int EqualBins::binOf(double v) const {
    if (!(v >= m_lo && v <= m_hi)) return -1;  // also rejects NaN
    // numpy: index from the scaled value, then corrected against the edges it reports.
    int k = static_cast<int>((v - m_lo) * m_norm);
    if (k >= m_bins) k = m_bins - 1;
    if (v < m_edges[static_cast<size_t>(k)])
        --k;
    else if (k != m_bins - 1 && v >= m_edges[static_cast<size_t>(k) + 1])
        ++k;
    return k;
}

Result<CoherenceReport> analyzeCoherence(const io::Series& series,
                                         const CoherenceOptions& options) {
    if (options.bins < 1) return invalidArgument("--bins must be at least 1");
    if (options.lambdas.empty()) return invalidArgument("--lambda needs at least one value");
    for (double l : options.lambdas)
        if (!(l >= 0) || !std::isfinite(l))
            return invalidArgument("--lambda values must be finite and >= 0");

    CoherenceReport report;
    report.steps = series.steps();
    report.voxelsPerStep = series.info().dims.count();
    report.lambdas = options.lambdas;
    report.bins = options.bins;
    const int64_t steps = report.steps;

    // Pass 1: the global range of finite samples.
    auto t0 = std::chrono::steady_clock::now();
    report.stepStats.resize(static_cast<size_t>(steps));
    ValueStats all;
    for (int64_t t = 0; t < steps; ++t) {
        VS_ASSIGN_OR_RETURN(std::unique_ptr<io::VolumeSource> src, series.openStep(t));
        VS_ASSIGN_OR_RETURN(report.stepStats[static_cast<size_t>(t)], scanVolume(*src));
        report.bytesDecoded += src->info().rawBytes();
        all.merge(report.stepStats[static_cast<size_t>(t)]);
        if (options.progress) options.progress("range", t + 1, steps);
    }
    report.rangeSeconds = secondsSince(t0);
    if (!all.hasFinite())
        return invalidArgument(series.stepPath(0) + ": series has no finite samples");
    report.rangeMin = all.min;
    report.rangeMax = all.max;

    // Pass 2: two steps in memory, previous and current.
    t0 = std::chrono::steady_clock::now();
    const double range = report.rangeMax - report.rangeMin;
    std::vector<double> thresholds;
    for (double l : options.lambdas) thresholds.push_back(l * range);
    const EqualBins binning(report.rangeMin, report.rangeMax, options.bins);
    report.changed.assign(static_cast<size_t>(std::max<int64_t>(0, steps - 1)) * thresholds.size(),
                          0);
    report.histogram.assign(static_cast<size_t>(steps) * static_cast<size_t>(options.bins), 0);
    report.changedInBin.assign(report.changed.size() * static_cast<size_t>(options.bins), 0);
    std::vector<double> prev, cur;
    std::vector<int32_t> binOfVoxel;
    const size_t nl = thresholds.size();
    for (int64_t t = 0; t < steps; ++t) {
        VS_RETURN_IF_ERROR(readStep(series, t, cur, report.bytesDecoded));
        const size_t n = cur.size();
        binOfVoxel.resize(n);
        int64_t* hist =
            &report.histogram[static_cast<size_t>(t) * static_cast<size_t>(options.bins)];
        for (size_t i = 0; i < n; ++i) {
            const int k = binning.binOf(cur[i]);
            binOfVoxel[i] = k;
            if (k >= 0) ++hist[k];
        }
        if (t > 0) {
            int64_t* counts = &report.changed[static_cast<size_t>(t - 1) * nl];
            for (size_t l = 0; l < nl; ++l) {
                const double thr = thresholds[l];
                int64_t* perBin = &report.changedInBin[(static_cast<size_t>(t - 1) * nl + l) *
                                                       static_cast<size_t>(options.bins)];
                int64_t c = 0;
                for (size_t i = 0; i < n; ++i) {
                    // IEEE semantics match numpy's |a − b| > thr: NaN never counts, Inf − x does.
                    if (std::fabs(cur[i] - prev[i]) > thr) {
                        ++c;
                        if (binOfVoxel[i] >= 0) ++perBin[binOfVoxel[i]];
                    }
                }
                counts[l] = c;
            }
        }
        std::swap(prev, cur);
        if (options.progress) options.progress("coherence", t + 1, steps);
    }
    report.passSeconds = secondsSince(t0);
    return report;
}

Status writeCoherenceCsv(const CoherenceReport& r, const std::string& path) {
    AtomicTextFile f(path);
    VS_RETURN_IF_ERROR(f.open());
    std::fprintf(f.get(), "t,lambda,changed_voxels,total_voxels\n");
    for (int64_t t = 1; t < r.steps; ++t)
        for (size_t l = 0; l < r.lambdas.size(); ++l)
            std::fprintf(f.get(), "%lld,%.15g,%lld,%lld\n", static_cast<long long>(t), r.lambdas[l],
                         static_cast<long long>(r.changedAt(t, l)),
                         static_cast<long long>(r.voxelsPerStep));
    return f.commit();
}

Status writeHistogramCsv(const CoherenceReport& r, const std::string& path) {
    AtomicTextFile f(path);
    VS_RETURN_IF_ERROR(f.open());
    std::fprintf(f.get(), "t,bin,count\n");
    for (int64_t t = 0; t < r.steps; ++t)
        for (int k = 0; k < r.bins; ++k)
            std::fprintf(f.get(), "%lld,%d,%lld\n", static_cast<long long>(t), k,
                         static_cast<long long>(r.histogramAt(t, k)));
    return f.commit();
}

}  // namespace vs::analysis
