// The CSV, figure and table of `volstream bench`'s rows, its inputs, and the finished-knob sink.
#include "bench_common.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "cli_common.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/series.h"
#include "volstream/io/volume_source.h"
#include "volstream/plot/plot.h"

namespace vs::cli::bench {

namespace fs = std::filesystem;

namespace {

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

const plot::Rgb kPalette[] = {{0.12f, 0.47f, 0.71f}, {1.0f, 0.5f, 0.05f},   {0.17f, 0.63f, 0.17f},
                              {0.84f, 0.15f, 0.16f}, {0.58f, 0.40f, 0.74f}, {0.55f, 0.34f, 0.29f},
                              {0.89f, 0.47f, 0.76f}, {0.5f, 0.5f, 0.5f}};

}  // namespace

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

Status writeKnobFigure(const std::vector<Row>& rows, const std::string& title,
                       const std::vector<Axis>& axes, bool logError, const std::string& path) {
    plot::Figure fig;
    fig.width = 1300;
    fig.height = 520 * static_cast<int>(axes.size());
    fig.title = title;
    std::vector<std::string> modes;
    for (const Row& r : rows)
        if (std::find(modes.begin(), modes.end(), r.mode) == modes.end()) modes.push_back(r.mode);
    const bool byMode = modes.size() > 1 || !modes[0].empty();
    for (const Axis& a : axes) {
        plot::LinePanel p;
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
                plot::LineSeries s;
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
            plot::LineSeries trend;  // unlabelled: joins the values in knob order
            trend.color = {0.75f, 0.75f, 0.75f};
            for (const Row& r : rows)
                if (std::isfinite(a.of(r)) && std::isfinite(r.error)) {
                    trend.x.push_back(a.of(r));
                    trend.y.push_back(r.error);
                }
            p.series.push_back(std::move(trend));
            for (const Row& r : rows) {
                if (!std::isfinite(a.of(r)) || !std::isfinite(r.error)) continue;
                plot::LineSeries s;
                s.label = rows.front().knob + " = " + r.value;
                s.color = kPalette[colour++ % 8];
                s.x = {a.of(r)};
                s.y = {r.error};
                p.series.push_back(std::move(s));
            }
        }
        fig.panels.push_back(std::move(p));
    }
    return plot::writeFigure(fig, path);
}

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
Axis level() {
    return {"level", [](const Row& r) { return double(r.level); }};
}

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

}  // namespace vs::cli::bench
