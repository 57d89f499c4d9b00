// `volstream bench [--quick] [--out DIR] [--series S] [--volume V]`: the accuracy-versus-cost study
// (DESIGN §6). Every knob that trades accuracy for cost — DTHT λ, bins, keyframes, codec; HYBON
// level × distribution, filter, ε, brick, codec; rendered level × mode — is measured on both axes
// through the engine's own APIs, written as one CSV and one PNG (error against cost) per knob.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "bench_common.h"
#include "cli_common.h"
#include "commands.h"
#include "volstream/io/volume_writer.h"
#include "volstream/synth/plume_series.h"

namespace vs::cli {

namespace bench {

namespace fs = std::filesystem;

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

    VS_RETURN_IF_ERROR(dthtKnobs(*this, series));
    VS_ASSIGN_OR_RETURN(auto ctx, ClContext::create());
    VS_RETURN_IF_ERROR(hybonKnobs(*this, *ctx, vol));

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

}  // namespace bench

void addBenchCommand(CLI::App& app, Action& action) {
    auto a = std::make_shared<bench::BenchArgs>();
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
    c->callback([a, &action] { action = [a] { return bench::Bench(*a).run(); }; });
}

}  // namespace vs::cli
