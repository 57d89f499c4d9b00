// `volstream analyze SERIES --lambda L,... [--bins B] --csv PREFIX [--plot FILE.png]`: the thesis
// §3.2 case study — how many voxels change by more than λ per step, and the per-step histograms.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "cli_common.h"
#include "commands.h"
#include "volstream/analysis/coherence.h"
#include "volstream/plot/plot.h"

namespace vs::cli {

namespace {

struct AnalyzeArgs {
    std::string series, lambdas = "0.003,0.01,0.03", csv, plot;
    int bins = 100;
    InputFlags input;
};

const plot::Rgb kPalette[] = {{0.12f, 0.47f, 0.71f}, {1.0f, 0.5f, 0.05f},   {0.17f, 0.63f, 0.17f},
                              {0.84f, 0.15f, 0.16f}, {0.58f, 0.40f, 0.74f}, {0.55f, 0.34f, 0.29f}};

std::string lambdaLabel(double l) {
    char b[48];
    std::snprintf(b, sizeof b, "lambda = %g%%", l * 100);
    return b;
}

plot::Figure makeFigure(const analysis::CoherenceReport& r, const std::string& name) {
    plot::Figure fig;
    fig.width = 1400;
    fig.height = 1500;
    fig.title = "Temporal coherence and histogram distribution: " + name;
    const double total = static_cast<double>(r.voxelsPerStep);

    plot::LinePanel changed;
    changed.title =
        "Voxels changing by more than lambda x range from the previous step (thesis Fig. 3.1)";
    changed.xLabel = "time step";
    changed.yLabel = "changed voxels (%)";
    for (size_t l = 0; l < r.lambdas.size(); ++l) {
        plot::LineSeries s;
        s.label = lambdaLabel(r.lambdas[l]);
        s.color = kPalette[l % 6];
        for (int64_t t = 1; t < r.steps; ++t) {
            s.x.push_back(static_cast<double>(t));
            s.y.push_back(100.0 * static_cast<double>(r.changedAt(t, l)) / total);
        }
        changed.series.push_back(std::move(s));
    }
    fig.panels.push_back(changed);

    plot::HeatmapPanel hist;
    hist.title =
        "Histogram per time step (" + std::to_string(r.bins) + " equal bins; colour: log count)";
    hist.xLabel = "time step";
    hist.yLabel = "value";
    hist.valueLabel = "voxels in bin";
    hist.cols = static_cast<int>(r.steps);
    hist.rows = r.bins;
    hist.x0 = -0.5;
    hist.x1 = static_cast<double>(r.steps) - 0.5;
    hist.y0 = r.rangeMin;
    hist.y1 = r.rangeMax > r.rangeMin ? r.rangeMax : r.rangeMin + 1;
    hist.values.resize(static_cast<size_t>(hist.cols) * static_cast<size_t>(hist.rows));
    for (int64_t t = 0; t < r.steps; ++t)
        for (int k = 0; k < r.bins; ++k)
            hist.values[static_cast<size_t>(k) * static_cast<size_t>(hist.cols) +
                        static_cast<size_t>(t)] = static_cast<double>(r.histogramAt(t, k));
    fig.panels.push_back(hist);

    // Per bin, averaged over steps: the active-set size and the part of it an arrow must replace.
    plot::LinePanel perBin;
    perBin.title =
        "Per bin, mean over steps: active set and its voxels changing by more than lambda "
        "(thesis Fig. 3.2-3.5)";
    perBin.xLabel = "value";
    perBin.yLabel = "voxels (% of a step, log)";
    perBin.logY = true;
    const double binWidth = (r.rangeMax - r.rangeMin) / r.bins;
    auto centre = [&](int k) { return r.rangeMin + (k + 0.5) * binWidth; };
    plot::LineSeries active;
    active.label = "in bin (histogram)";
    active.color = {0.3f, 0.3f, 0.3f};
    for (int k = 0; k < r.bins; ++k) {
        double sum = 0;
        for (int64_t t = 0; t < r.steps; ++t) sum += static_cast<double>(r.histogramAt(t, k));
        active.x.push_back(centre(k));
        active.y.push_back(100.0 * sum / static_cast<double>(r.steps) / total);
    }
    perBin.series.push_back(active);
    for (size_t l = 0; l < r.lambdas.size() && r.steps > 1; ++l) {
        plot::LineSeries s;
        s.label = "changed, " + lambdaLabel(r.lambdas[l]);
        s.color = kPalette[l % 6];
        for (int k = 0; k < r.bins; ++k) {
            double sum = 0;
            for (int64_t t = 1; t < r.steps; ++t)
                sum += static_cast<double>(r.changedInBinAt(t, l, k));
            s.x.push_back(centre(k));
            s.y.push_back(100.0 * sum / static_cast<double>(r.steps - 1) / total);
        }
        perBin.series.push_back(std::move(s));
    }
    fig.panels.push_back(perBin);
    return fig;
}

void printSummary(const analysis::CoherenceReport& r) {
    std::printf("steps %lld, %lld voxels per step, range [%.9g, %.9g], %d bins\n",
                static_cast<long long>(r.steps), static_cast<long long>(r.voxelsPerStep),
                r.rangeMin, r.rangeMax, r.bins);
    if (r.steps < 2) {
        std::printf("a single step: no temporal coherence to measure\n");
        return;
    }
    std::printf(
        "\n%-10s %10s %10s %10s %10s   (share of voxels changing > lambda x range per step)\n",
        "lambda", "mean %", "median %", "min %", "max %");
    for (size_t l = 0; l < r.lambdas.size(); ++l) {
        std::vector<double> pct;
        for (int64_t t = 1; t < r.steps; ++t)
            pct.push_back(100.0 * static_cast<double>(r.changedAt(t, l)) / r.voxelsPerStep);
        std::vector<double> sorted = pct;
        std::sort(sorted.begin(), sorted.end());
        const size_t n = sorted.size();
        const double median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
        double mean = 0;
        for (double p : pct) mean += p;
        mean /= static_cast<double>(n);
        std::printf("%-10g %10.3f %10.3f %10.3f %10.3f\n", r.lambdas[l], mean, median,
                    sorted.front(), sorted.back());
    }
}

Status runAnalyze(const AnalyzeArgs& args) {
    VS_ASSIGN_OR_RETURN(std::vector<double> lambdas, parseNumberList(args.lambdas, "--lambda"));
    VS_ASSIGN_OR_RETURN(io::OpenOptions options, args.input.toOptions());
    VS_ASSIGN_OR_RETURN(io::Series series, io::Series::open(args.series, options));
    analysis::CoherenceOptions opts;
    opts.lambdas = lambdas;
    opts.bins = args.bins;
    Progress progress("analyze");
    opts.progress = [&](const char* phase, int64_t step, int64_t steps) {
        progress.update(step, steps, std::string(phase) + " pass, steps");
    };
    VS_ASSIGN_OR_RETURN(analysis::CoherenceReport report, analysis::analyzeCoherence(series, opts));
    progress.finish();

    const std::string coherencePath = args.csv + "_coherence.csv";
    const std::string histogramPath = args.csv + "_histogram.csv";
    VS_RETURN_IF_ERROR(analysis::writeCoherenceCsv(report, coherencePath));
    VS_RETURN_IF_ERROR(analysis::writeHistogramCsv(report, histogramPath));
    printSummary(report);
    const double seconds = report.rangeSeconds + report.passSeconds;
    std::printf(
        "\nread %s of samples in %.2f s (range scan %.2f s, coherence pass %.2f s): %.1f MB/s\n",
        humanBytes(static_cast<double>(report.bytesDecoded)).c_str(), seconds, report.rangeSeconds,
        report.passSeconds, seconds > 0 ? report.bytesDecoded / seconds / 1e6 : 0.0);
    std::printf("wrote %s\nwrote %s\n", coherencePath.c_str(), histogramPath.c_str());
    if (!args.plot.empty()) {
        const std::string name = std::filesystem::path(args.series).filename().string();
        VS_RETURN_IF_ERROR(
            plot::writeFigure(makeFigure(report, name.empty() ? args.series : name), args.plot));
        std::printf("wrote %s\n", args.plot.c_str());
    }
    return Status::Ok();
}

}  // namespace

void addAnalyzeCommand(CLI::App& app, Action& action) {
    auto args = std::make_shared<AnalyzeArgs>();
    CLI::App* cmd = app.add_subcommand(
        "analyze",
        "Temporal coherence and histograms of a series (thesis 3.2): will a DTHT pay off?");
    cmd->add_option("series", args->series, "a series: 4D file, directory, glob or list file")
        ->required();
    cmd->add_option("--lambda", args->lambdas,
                    "error bounds as fractions of the range, comma-separated")
        ->capture_default_str();
    cmd->add_option("--bins", args->bins, "equal-width histogram bins")
        ->capture_default_str()
        ->check(CLI::Range(1, 1 << 20));
    cmd->add_option("--csv", args->csv, "write PREFIX_coherence.csv and PREFIX_histogram.csv")
        ->required();
    cmd->add_option("--plot", args->plot, "write a figure (PNG)");
    args->input.addTo(*cmd);
    cmd->callback([args, &action] { action = [args] { return runAnalyze(*args); }; });
}

}  // namespace vs::cli
