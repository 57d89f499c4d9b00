// Temporal coherence and per-step histograms of a series (thesis §3.2): the numbers that say
// whether a DTHT will pay off on a dataset before anyone builds one.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "volstream/analysis/value_stats.h"
#include "volstream/io/series.h"

namespace vs::analysis {

struct CoherenceOptions {
    std::vector<double> lambdas{0.003, 0.01, 0.03};  ///< thresholds as fractions of the range
    int bins = 100;                                  ///< equal-width histogram bins
    /// Called as work progresses: phase is "range" (the min/max scan) or "coherence".
    std::function<void(const char* phase, int64_t step, int64_t steps)> progress;
};

/// Result of analyzeCoherence(). Steps are numbered from 0.
struct CoherenceReport {
    int64_t steps = 0;
    int64_t voxelsPerStep = 0;
    double rangeMin = 0, rangeMax = 0;  ///< over all steps' finite samples
    std::vector<double> lambdas;
    int bins = 0;
    std::vector<ValueStats> stepStats;  ///< per step
    /// changed[(t - 1) * lambdas.size() + l]: voxels with |f_t − f_{t−1}| > λ_l·(max − min), t ≥ 1.
    std::vector<int64_t> changed;
    /// histogram[t * bins + k]: finite voxels of step t in bin k of [rangeMin, rangeMax].
    std::vector<int64_t> histogram;
    /// changedInBin[((t − 1) * lambdas.size() + l) * bins + k]: of the voxels in bin k at step t,
    /// those that changed by more than λ_l (thesis Fig. 3.2–3.5: what a DTHT arrow must carry).
    std::vector<int64_t> changedInBin;
    double rangeSeconds = 0, passSeconds = 0;
    uint64_t bytesDecoded = 0;  ///< native sample bytes decoded in both passes

    int64_t changedAt(int64_t t, size_t l) const {
        return changed[static_cast<size_t>(t - 1) * lambdas.size() + l];
    }
    int64_t changedInBinAt(int64_t t, size_t l, int k) const {
        return changedInBin[(static_cast<size_t>(t - 1) * lambdas.size() + l) *
                                static_cast<size_t>(bins) +
                            static_cast<size_t>(k)];
    }
    int64_t histogramAt(int64_t t, int k) const {
        return histogram[static_cast<size_t>(t) * static_cast<size_t>(bins) +
                         static_cast<size_t>(k)];
    }
};

/// Equal-width binning of [lo, hi] into `bins` bins exactly as numpy.histogram does it (edges
/// lo + i·(hi − lo)/bins, the last edge exactly hi, the last bin closed), so that counts agree
/// with an independent numpy count to the voxel.
class EqualBins {
  public:
    EqualBins(double lo, double hi, int bins);
    /// Bin of a finite v in [lo, hi]; -1 for values outside or non-finite.
    int binOf(double v) const;
    double edge(int i) const { return m_edges[static_cast<size_t>(i)]; }
    int bins() const { return m_bins; }

  private:
    double m_lo, m_hi, m_norm;
    int m_bins;
    std::vector<double> m_edges;
};

/// Two reads of the series: a min/max scan (the bounds need the global range first), then one
/// pass holding at most two steps that counts changed voxels and bins every step.
Result<CoherenceReport> analyzeCoherence(const io::Series& series, const CoherenceOptions& options);

/// PREFIX_coherence.csv: `t,lambda,changed_voxels,total_voxels` for t = 1..τ−1.
Status writeCoherenceCsv(const CoherenceReport& report, const std::string& path);
/// PREFIX_histogram.csv: `t,bin,count` for every step and bin.
Status writeHistogramCsv(const CoherenceReport& report, const std::string& path);

}  // namespace vs::analysis
