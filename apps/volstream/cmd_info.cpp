// `volstream info PATH [--json]`: shape, type, spacing, steps, value range, non-finite counts,
// bytes; for a HYBON or DTHT store, its structure, codec and bytes.
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli_common.h"
#include "commands.h"
#include "volstream/analysis/value_stats.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/series.h"

namespace vs::cli {

namespace {

struct InfoArgs {
    std::string path;
    bool json = false;
    InputFlags input;
};

/// The first 8 bytes of a file as a little-endian u64; 0 when it has fewer or cannot be read.
uint64_t fileMagic(const std::string& path) {
    uint64_t magic = 0;
    if (FILE* f = std::fopen(path.c_str(), "rb")) {
        if (std::fread(&magic, sizeof magic, 1, f) != 1) magic = 0;
        std::fclose(f);
    }
    return magic;
}

nlohmann::json numberOrNull(double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

Status runInfo(const InfoArgs& args) {
    // Stores are told by their magic (any name), then by their extension (for the error of a
    // store too short to hold one).
    const uint64_t magic = fileMagic(args.path);
    if (magic == io::kHybonMagic || (args.path.size() > 6 && args.path.ends_with(".hybon")))
        return printHybonInfo(args.path, args.json);
    if (magic == io::kDthtMagic || args.path.ends_with(".dtht"))
        return printDthtInfo(args.path, args.json);
    VS_ASSIGN_OR_RETURN(io::OpenOptions options, args.input.toOptions());
    VS_ASSIGN_OR_RETURN(io::Series series, io::Series::open(args.path, options));
    const VolumeInfo& info = series.info();
    const int64_t steps = series.steps();

    std::vector<analysis::ValueStats> stats(static_cast<size_t>(steps));
    std::vector<uint64_t> stored(static_cast<size_t>(steps));
    analysis::ValueStats all;
    Progress progress("scanning");
    for (int64_t t = 0; t < steps; ++t) {
        VS_ASSIGN_OR_RETURN(std::unique_ptr<io::VolumeSource> src, series.openStep(t));
        VS_ASSIGN_OR_RETURN(stats[static_cast<size_t>(t)],
                            analysis::scanVolume(*src, [&](int64_t z, int64_t nz) {
                                progress.update(t * nz + z, steps * nz, "slices");
                            }));
        stored[static_cast<size_t>(t)] = src->info().storedBytes;
        all.merge(stats[static_cast<size_t>(t)]);
    }
    progress.finish();
    uint64_t storedTotal = 0;
    // A 4D file holds every step once: count its bytes once.
    if (steps > 1 && series.stepPath(0) == series.stepPath(steps - 1))
        storedTotal = stored[0];
    else
        for (uint64_t b : stored) storedTotal += b;
    const uint64_t rawTotal = info.rawBytes() * static_cast<uint64_t>(steps);

    if (args.json) {
        nlohmann::json j;
        j["path"] = args.path;
        j["format"] = info.format;
        j["encoding"] = info.encoding;
        if (!info.arrayName.empty()) j["array"] = info.arrayName;
        j["dims"] = {info.dims.x, info.dims.y, info.dims.z};
        j["type"] = scalarTypeName(info.type);
        j["spacing"] = info.spacing;
        j["origin"] = info.origin;
        j["direction"] = info.direction;
        if (info.hasScaling()) j["scaling"] = {{"slope", info.scale}, {"intercept", info.offset}};
        j["time_steps"] = steps;
        j["voxels_per_step"] = info.dims.count();
        j["value_range"] = {numberOrNull(all.min), numberOrNull(all.max)};
        j["mean"] = numberOrNull(all.mean());
        j["finite"] = all.finite;
        j["nan"] = all.nan;
        j["pos_inf"] = all.posInf;
        j["neg_inf"] = all.negInf;
        j["bytes"] = {{"raw", rawTotal}, {"stored", storedTotal}};
        if (steps > 1) {
            nlohmann::json per = nlohmann::json::array();
            for (int64_t t = 0; t < steps; ++t) {
                const auto& s = stats[static_cast<size_t>(t)];
                per.push_back({{"step", t},
                               {"path", series.stepPath(t)},
                               {"min", numberOrNull(s.min)},
                               {"max", numberOrNull(s.max)},
                               {"mean", numberOrNull(s.mean())},
                               {"nan", s.nan},
                               {"inf", s.posInf + s.negInf}});
            }
            j["steps"] = per;
        }
        std::printf("%s\n", j.dump(2).c_str());
        return Status::Ok();
    }

    std::printf("path        %s\n", args.path.c_str());
    std::printf("format      %s (%s)%s%s\n", info.format.c_str(), info.encoding.c_str(),
                info.arrayName.empty() ? "" : ", array ", info.arrayName.c_str());
    std::printf("dims        %lld x %lld x %lld  (%lld voxels per step)\n",
                static_cast<long long>(info.dims.x), static_cast<long long>(info.dims.y),
                static_cast<long long>(info.dims.z), static_cast<long long>(info.dims.count()));
    std::printf("type        %s%s\n", scalarTypeName(info.type), info.hasScaling() ? "" : "");
    if (info.hasScaling())
        std::printf("scaling     value = raw * %.9g + %.9g\n", info.scale, info.offset);
    std::printf("spacing     %g %g %g\n", info.spacing[0], info.spacing[1], info.spacing[2]);
    std::printf("origin      %g %g %g\n", info.origin[0], info.origin[1], info.origin[2]);
    std::printf("time steps  %lld\n", static_cast<long long>(steps));
    if (all.hasFinite())
        std::printf("value range [%.9g, %.9g]  mean %.9g\n", all.min, all.max, all.mean());
    else
        std::printf("value range none (no finite samples)\n");
    std::printf("non-finite  %lld NaN, %lld +Inf, %lld -Inf\n", static_cast<long long>(all.nan),
                static_cast<long long>(all.posInf), static_cast<long long>(all.negInf));
    std::printf("bytes       %s raw (%llu), %s stored (%llu)\n",
                humanBytes(double(rawTotal)).c_str(), static_cast<unsigned long long>(rawTotal),
                humanBytes(double(storedTotal)).c_str(),
                static_cast<unsigned long long>(storedTotal));
    if (steps > 1) {
        std::printf("\n%5s  %14s  %14s  %14s  %10s  %s\n", "step", "min", "max", "mean",
                    "non-finite", "file");
        for (int64_t t = 0; t < steps; ++t) {
            const auto& s = stats[static_cast<size_t>(t)];
            std::printf("%5lld  %14.7g  %14.7g  %14.7g  %10lld  %s\n", static_cast<long long>(t),
                        s.min, s.max, s.mean(), static_cast<long long>(s.nonFinite()),
                        series.stepPath(t).c_str());
        }
    }
    return Status::Ok();
}

}  // namespace

void addInfoCommand(CLI::App& app, Action& action) {
    auto args = std::make_shared<InfoArgs>();
    CLI::App* cmd = app.add_subcommand(
        "info",
        "Print dimensions, type, spacing, time steps, value range, NaN/Inf counts and bytes");
    cmd->add_option("path", args->path,
                    "a volume (.nrrd .nhdr .nii .nii.gz .vti .mha .mhd .vtk .slc .bov .h5 .nc "
                    ".zarr .tif, a folder of 2D slices, raw with --dims/--type), a series "
                    "(4D file, directory, glob, list file) or a store (.hybon, .dtht)")
        ->required();
    cmd->add_flag("--json", args->json, "print JSON instead of text");
    args->input.addTo(*cmd);
    cmd->callback([args, &action] { action = [args] { return runInfo(*args); }; });
}

}  // namespace vs::cli
