// Plumbing every knob family of `volstream bench` shares: the measured row and its CSV, the
// per-knob figure and summary table, the inputs held in memory, the resident-set probe, and the
// running study the families report to (one file per family: bench_dtht, bench_hybon,
// bench_render).
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "volstream/cl/context.h"
#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::cli::bench {

using Clock = std::chrono::steady_clock;
inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
inline constexpr int kHistBins = 256;  // the ground truth's bins (DESIGN §3 full-histogram mode)

inline double msSince(Clock::time_point t0) {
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

/// The CSV of a knob's rows: one header line, then one line per row.
std::string csvText(const std::vector<Row>& rows);

/// Which cost a panel puts on its x axis.
struct Axis {
    std::string label;
    std::function<double(const Row&)> of;
};

Axis storeMiB();
Axis costMs(const std::string& what);
Axis costMiB(const std::string& what);
Axis buildSeconds();
/// Not a cost but the thesis' x axis (Fig. 4.26-4.28): error per level of coarsening.
Axis level();

struct Knob {
    std::string name, title;
    std::vector<Row> rows;
    std::vector<Axis> axes;
    bool logError = false;
};

/// One PNG per knob: error against each cost, one series per mode (points joined in knob order)
/// and, for knobs without modes, one labelled point per value so a reader can tell them apart.
Status writeKnobFigure(const std::vector<Row>& rows, const std::string& title,
                       const std::vector<Axis>& axes, bool logError, const std::string& path);

/// A number for the table, blank where the knob has none.
std::string num(double v);
/// The table of every finished knob's rows, printed at the end of the run.
void printSummary(const std::vector<Knob>& knobs);

/// A series held in memory (every knob rebuilds from it, so it is read from disk once).
struct SeriesData {
    std::string name;
    Dims3 dims;
    std::vector<std::vector<float>> steps;
    double lo = 0, hi = 0;
    double readMsPerStep = 0;  ///< reading one step from its file (direct loading without DTHT)
};

Result<SeriesData> loadSeries(const std::string& spec);

/// A static volume, cropped to its central crop³ (the full-histogram ground truth is for <= 128³).
struct VolumeData {
    std::string name;
    Dims3 dims, fullDims;
    std::vector<float> v;  ///< NaN = non-finite input
    double lo = 0, hi = 0;
};

Result<VolumeData> loadVolume(const std::string& path, int crop);
/// Non-finite voxels become NaN; lo/hi become the finite range.
void finishVolume(VolumeData& d);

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

/// The study as the knob families see it: the options, a scratch folder, the log, and where a
/// finished knob goes (its CSV and PNG written, its rows kept for the summary table).
class Bench {
  public:
    explicit Bench(const BenchArgs& a) : m_args(a) {}
    /// The whole study (cmd_bench.cpp).
    Status run();

    const BenchArgs& args() const { return m_args; }
    const std::string& work() const { return m_work; }
    Status finishKnob(Knob k);
    void log(const std::string& line) {
        std::printf("[bench %6.1fs] %s\n", msSince(m_t0) / 1000.0, line.c_str());
        std::fflush(stdout);
    }

  private:
    Status prepareOutput();

    BenchArgs m_args;
    std::string m_work;
    std::vector<Knob> m_done;
    Clock::time_point m_t0 = Clock::now();
};

/// DTHT λ, bins, keyframes and codec on a series (bench_dtht.cpp).
Status dthtKnobs(Bench& bench, const SeriesData& data);
/// HYBON level × distribution, filter, ε, brick and codec on a volume, then the rendered levels
/// of the base store (bench_hybon.cpp).
Status hybonKnobs(Bench& bench, ClContext& ctx, const VolumeData& vol);
/// Frames of a store per level and mode (bench_render.cpp).
Status renderKnob(Bench& bench, ClContext& ctx, const VolumeData& vol, const std::string& storePath,
                  uint32_t levels);

}  // namespace vs::cli::bench
