// `volstream dtht build | extract | play`: build a DTHT store from a series, extract the
// represented field of one step, and replay a navigation reporting what each step read and changed.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_common.h"
#include "commands.h"
#include "volstream/async/cache_pool.h"
#include "volstream/async/executor.h"
#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"
#include "volstream/io/tolerance.h"
#include "volstream/io/volume_writer.h"
#if VOLSTREAM_MPI
#include "volstream/distributed/mpi.h"
#endif

namespace vs::cli {

namespace {

struct BuildArgs {
    std::string series, out, keyframes = "first", codec = "none", tolerance;
    double lambda = 0.01, listThreshold = -1;
    int bins = 100, brick = 32;
    bool strict = false;
    InputFlags input;
};

struct ExtractArgs {
    std::string store, range, out;
    int64_t time = 0;
};

struct PlayArgs {
    std::string store, range, steps, mode = "differential", csv;
    int64_t from = -1, to = -1;
    uint64_t prefetch = 0;
};

Result<std::pair<double, double>> parseRange(const std::string& text) {
    const size_t colon = text.find(':', 1);
    auto bad = [&] { return invalidArgument("--range '" + text + "': expected LO:HI (numbers)"); };
    if (colon == std::string::npos) return bad();
    try {
        size_t a = 0, b = 0;
        const double lo = std::stod(text.substr(0, colon), &a);
        const double hi = std::stod(text.substr(colon + 1), &b);
        if (a != colon || b != text.size() - colon - 1) return bad();
        return std::make_pair(lo, hi);
    } catch (const std::exception&) {
        return bad();
    }
}

Result<int64_t> parseKeyframes(const std::string& s) {
    if (s == "first") return int64_t(0);
    if (s == "all") return int64_t(1);
    try {
        size_t n = 0;
        const long long k = std::stoll(s, &n);
        if (n == s.size() && k >= 1) return static_cast<int64_t>(k);
    } catch (const std::exception&) {
    }
    return invalidArgument("--keyframes '" + s +
                           "': expected first, all or a step interval K >= 1");
}

std::string percent(double part, double whole) {
    char b[32];
    std::snprintf(b, sizeof b, "%.1f%%", whole > 0 ? 100.0 * part / whole : 0.0);
    return b;
}

Status runBuild(const BuildArgs& args) {
    VS_ASSIGN_OR_RETURN(io::OpenOptions options, args.input.toOptions());
    Result<io::Series> opened = io::Series::open(args.series, options);
#if VOLSTREAM_MPI
    // Every rank opens the series; under mpirun a failure names the rank, as later ones do.
    if (dist::active() && dist::size() > 1) VS_RETURN_IF_ERROR(dist::agree(opened.status()));
#endif
    VS_ASSIGN_OR_RETURN(io::Series series, std::move(opened));
    dtht::BuildOptions opt;
    opt.lambda = args.lambda;
    opt.bins = args.bins;
    opt.brick = args.brick;
    opt.strict = args.strict;
    opt.listThreshold = args.listThreshold;
    VS_ASSIGN_OR_RETURN(opt.keyframeInterval, parseKeyframes(args.keyframes));
    if (args.codec == "quantize") {
        // Error-bounded values coded per value, then the payload's default lossless codec.
        opt.quantize = true;
        opt.codec = io::defaultLosslessCodec();
    } else {
        VS_ASSIGN_OR_RETURN(opt.codec, io::parseCodec(args.codec));
        if (io::codecIsLossy(opt.codec))
            return invalidArgument(
                "dtht build: --codec " + args.codec +
                " decodes a value from its whole block, so a voxel would decode differently in "
                "an arrow and in an active set; for a bounded DTHT use --codec quantize");
    }
    if (!args.tolerance.empty()) {
        if (!opt.quantize)
            return invalidArgument("dtht build: --tolerance needs --codec quantize (codec " +
                                   args.codec + " is lossless)");
        VS_ASSIGN_OR_RETURN(io::Tolerance tol, io::parseTolerance(args.tolerance));
        opt.tolerance = tol;
    }
    Progress progress("dtht build");
    opt.progress = [&](const char* phase, int64_t step, int64_t steps) {
        progress.update(step, steps, std::string(phase) + " pass, steps");
    };
    auto source = dtht::seriesSource(std::move(series));
    dtht::BuildSummary s;
    std::string perRank;
#if VOLSTREAM_MPI
    if (dist::active() && dist::size() > 1) {
        opt.progress = {};  // one bar per rank would interleave
        VS_ASSIGN_OR_RETURN(s, buildDthtMpi(*source, args.out, opt, perRank));
        if (dist::rank() != 0) return Status::Ok();
    } else
#endif
    {
        VS_ASSIGN_OR_RETURN(s, dtht::buildDtht(*source, args.out, opt));
        progress.finish();
    }
    const double raw = static_cast<double>(s.rawBytes);
    std::printf(
        "wrote %s: %lld steps of %lld voxels, range [%.9g, %.9g], lambda %g (%.6g), %d bins, "
        "brick %d, keyframes %s, codec %s\n",
        args.out.c_str(), static_cast<long long>(s.steps), static_cast<long long>(s.voxelsPerStep),
        s.rangeMin, s.rangeMax, args.lambda, args.lambda * (s.rangeMax - s.rangeMin), args.bins,
        args.brick, args.keyframes.c_str(), args.codec.c_str());
    if (s.tolerance > 0)
        std::printf(
            "  quantized values: tolerance %.6g (%.4g%% of the range), temporal threshold %.6g; "
            "bound max of the two = %.6g; %llu values stored exactly\n",
            s.tolerance, 100.0 * s.tolerance / (s.rangeMax - s.rangeMin),
            args.lambda * (s.rangeMax - s.rangeMin),
            std::max(s.tolerance, args.lambda * (s.rangeMax - s.rangeMin)),
            static_cast<unsigned long long>(s.escapedValues));
    else if (opt.quantize)
        std::printf("  a constant series: values stored exactly, nothing to quantize\n");
    std::printf("  active sets    %12s  %7s of raw  (%llu voxels)\n",
                humanBytes(double(s.activeBytes)).c_str(),
                percent(double(s.activeBytes), raw).c_str(),
                static_cast<unsigned long long>(s.activeVoxels));
    std::printf("  differentials  %12s  %7s of raw  (%llu voxels, both directions)\n",
                humanBytes(double(s.differentialBytes())).c_str(),
                percent(double(s.differentialBytes()), raw).c_str(),
                static_cast<unsigned long long>(s.arrowVoxels));
    std::printf("  file           %12s  %7s of raw float32 (%s)\n",
                humanBytes(double(s.fileBytes)).c_str(), percent(double(s.fileBytes), raw).c_str(),
                humanBytes(raw).c_str());
    std::printf("  leaves: %llu list, %llu bitmask array, %llu dense; peak set buffer %s\n",
                static_cast<unsigned long long>(s.leavesList),
                static_cast<unsigned long long>(s.leavesBitmask),
                static_cast<unsigned long long>(s.leavesDense),
                humanBytes(double(s.peakBufferBytes)).c_str());
    if (s.nonFinite > 0)
        std::printf("  %lld non-finite samples stored as background\n",
                    static_cast<long long>(s.nonFinite));
    std::printf("  %.2f s range scan, %.2f s build\n", s.scanSeconds, s.buildSeconds);
    if (!perRank.empty())
        std::printf("  %s parts (the slowest rank's times above):\n%s", args.out.c_str(),
                    perRank.c_str());
    return Status::Ok();
}

Status runExtract(const ExtractArgs& args) {
    VS_ASSIGN_OR_RETURN(std::shared_ptr<io::DthtReader> reader, io::DthtReader::open(args.store));
    const io::DthtHeader& h = reader->header();
    double lo = -INFINITY, hi = INFINITY;
    if (!args.range.empty()) {
        VS_ASSIGN_OR_RETURN(auto r, parseRange(args.range));
        lo = r.first;
        hi = r.second;
    }
    dtht::ActiveSet set(reader);
    if (args.time < 0 || args.time >= h.steps)
        return outOfRange(args.store + ": --time " + std::to_string(args.time) + " outside 0.." +
                          std::to_string(h.steps - 1));
    VS_ASSIGN_OR_RETURN(dtht::QueryStats q, set.reset(args.time, lo, hi));
    std::vector<float> out(static_cast<size_t>(h.dims.count()));
    set.materialize(out.data());
    io::NrrdWriteOptions no;
    no.spacing = h.spacing;
    no.origin = h.origin;
    no.comment = "volstream dtht extract: c_t of step " + std::to_string(args.time) +
                 ", NaN outside the active bins";
    VS_RETURN_IF_ERROR(io::writeNrrd(args.out, h.dims, out.data(), no));
    std::printf("wrote %s: step %lld, %lld active voxels (bins %d..%d), %s read in %.1f ms\n",
                args.out.c_str(), static_cast<long long>(args.time),
                static_cast<long long>(set.voxelCount()), set.binFirst(), set.binLast() - 1,
                humanBytes(double(q.bytesRead)).c_str(), q.ms);
    return Status::Ok();
}

Status runPlay(const PlayArgs& args) {
    VS_ASSIGN_OR_RETURN(std::shared_ptr<io::DthtReader> reader, io::DthtReader::open(args.store));
    const io::DthtHeader& h = reader->header();
    VS_ASSIGN_OR_RETURN(auto range, parseRange(args.range));
    if (args.mode != "differential" && args.mode != "direct")
        return invalidArgument("--mode '" + args.mode + "': expected differential or direct");
    std::vector<int64_t> steps;
    if (!args.steps.empty()) {
        if (args.from >= 0 || args.to >= 0)
            return invalidArgument("give either --steps or --from/--to");
        VS_ASSIGN_OR_RETURN(std::vector<double> list, parseNumberList(args.steps, "--steps"));
        for (double v : list) {
            if (v != std::floor(v))
                return invalidArgument("--steps: " + std::to_string(v) + " is not a step number");
            steps.push_back(static_cast<int64_t>(v));
        }
    } else {
        const int64_t a = args.from >= 0 ? args.from : 0;
        const int64_t b = args.to >= 0 ? args.to : h.steps - 1;
        for (int64_t t = a; a <= b ? t <= b : t >= b; t += a <= b ? 1 : -1) steps.push_back(t);
    }
    for (int64_t t : steps)
        if (t < 0 || t >= h.steps)
            return outOfRange(args.store + ": step " + std::to_string(t) + " outside 0.." +
                              std::to_string(h.steps - 1));
    if (steps.empty()) return invalidArgument("no steps to play");

    std::unique_ptr<ThreadPoolExecutor> pool;
    dtht::ActiveSetOptions ao;
    if (args.prefetch > 0) {
        pool = std::make_unique<ThreadPoolExecutor>(2);
        ao.loader =
            std::make_shared<BrickLoader>(std::make_shared<dtht::DthtSetStore>(reader, 1),
                                          std::make_shared<CachePool>(args.prefetch * 2), *pool);
    }
    dtht::ActiveSet set(reader, ao);
    std::ofstream csv;
    if (!args.csv.empty()) {
        csv.open(args.csv);
        if (!csv) return ioError(args.csv + ": cannot create");
        csv << "step,bytes_read,voxels_added,voxels_removed,ms\n";
    }
    std::printf("%-8s %-10s %12s %12s %12s %10s %9s\n", "step", "kind", "bytes_read", "added",
                "removed", "bricks", "ms");
    dtht::QueryStats total, rest;
    for (size_t i = 0; i < steps.size(); ++i) {
        const int64_t t = steps[i];
        Result<dtht::QueryStats> q = i == 0 ? set.reset(t, range.first, range.second)
                                     : args.mode == "direct" ? set.reload(t)
                                                             : set.setTime(t);
        if (!q.ok()) return q.status();
        total += *q;
        if (i > 0) rest += *q;
        std::printf("%-8lld %-10s %12llu %12lld %12lld %10lld %9.3f\n", static_cast<long long>(t),
                    q->kind.c_str(), static_cast<unsigned long long>(q->bytesRead + q->bytesCached),
                    static_cast<long long>(q->added), static_cast<long long>(q->removed),
                    static_cast<long long>(q->bricksTouched), q->ms);
        if (csv) {
            char line[160];
            std::snprintf(
                line, sizeof line, "%lld,%llu,%lld,%lld,%.4f\n", static_cast<long long>(t),
                static_cast<unsigned long long>(q->bytesRead + q->bytesCached),
                static_cast<long long>(q->added), static_cast<long long>(q->removed), q->ms);
            csv << line;
        }
        if (args.prefetch > 0 && i + 1 < steps.size()) {
            const int64_t d = steps[i + 1] - t;
            if (d == 1 || d == -1) set.prefetch(static_cast<int>(d), args.prefetch);
        }
    }
    if (csv) {
        csv.close();
        if (!csv) return ioError(args.csv + ": write failed");
    }
    std::printf(
        "total (%zu steps, mode %s): %s read (%s from prefetch), %lld added, %lld removed, %.3f "
        "ms\n",
        steps.size(), args.mode.c_str(),
        humanBytes(double(total.bytesRead + total.bytesCached)).c_str(),
        humanBytes(double(total.bytesCached)).c_str(), static_cast<long long>(total.added),
        static_cast<long long>(total.removed), total.ms);
    if (steps.size() > 1)
        std::printf("after the first step: %s read, %.3f ms (%.3f ms per step)\n",
                    humanBytes(double(rest.bytesRead + rest.bytesCached)).c_str(), rest.ms,
                    rest.ms / static_cast<double>(steps.size() - 1));
    return Status::Ok();
}

}  // namespace

Status printDthtInfo(const std::string& path, bool json) {
    VS_ASSIGN_OR_RETURN(std::shared_ptr<io::DthtReader> r, io::DthtReader::open(path));
    const io::DthtHeader& h = r->header();
    std::array<uint64_t, io::kDthtSetKinds> bytes{}, voxels{}, sets{};
    std::vector<uint64_t> stepBytes(static_cast<size_t>(h.steps), 0);
    for (int kind = 0; kind < io::kDthtSetKinds; ++kind)
        for (int64_t t = 0; t < h.steps; ++t)
            for (int k = 0; k < h.bins; ++k) {
                const auto kd = static_cast<io::DthtSetKind>(kind);
                if (!r->validSet(kd, t, k)) continue;
                const auto& e = r->entry(kd, t, k);
                bytes[static_cast<size_t>(kind)] += e.bytes;
                stepBytes[static_cast<size_t>(t)] += e.bytes;
                voxels[static_cast<size_t>(kind)] += e.voxels;
                sets[static_cast<size_t>(kind)] += e.bytes > 0;
            }
    const double raw = static_cast<double>(h.dims.count()) * 4.0 * static_cast<double>(h.steps);
    const std::string kf = h.keyframeInterval == 0   ? "first"
                           : h.keyframeInterval == 1 ? "all"
                                                     : std::to_string(h.keyframeInterval);
    const bool quantized = h.valueCoding == io::DthtValueCoding::kQuantized;
    const uint32_t quantCodeBytes = quantized ? io::DthtQuantizer::fromHeader(h)->codeBytes() : 0;
    if (json) {
        nlohmann::json j;
        j["path"] = path;
        j["format"] = "dtht";
        j["dims"] = {h.dims.x, h.dims.y, h.dims.z};
        j["time_steps"] = h.steps;
        j["bins"] = h.bins;
        j["brick"] = h.brick;
        j["lambda"] = h.lambda;
        j["value_range"] = {h.rangeMin, h.rangeMax};
        j["keyframes"] = kf;
        j["version"] = h.version;
        const double range = h.rangeMax - h.rangeMin;
        if (quantized) {
            j["codec"] = "quantize";
            j["payload_codec"] = io::codecName(h.codec);
            j["lossy"] = true;
            j["tolerance"] = h.tolerance;
            j["tolerance_fraction"] = range > 0 ? h.tolerance / range : 0.0;
            j["sample_types"] = {{"values", "uint" + std::to_string(8 * quantCodeBytes) +
                                                " cell codes (+ float32 escapes)"},
                                 {"index", "uint16 | uint32 | bitmask"}};
        } else {
            j["codec"] = io::codecName(h.codec);
            j["payload_codec"] = io::codecName(h.codec);
            j["lossy"] = io::codecIsLossy(h.codec);
            j["tolerance"] = nullptr;  // exact values: the only error is the temporal λ
            j["tolerance_fraction"] = nullptr;
            j["sample_types"] = {{"values", "float32"}, {"index", "uint16 | uint32 | bitmask"}};
        }
        // The quantizer sits inside the temporal recurrence (the test compares f with ĉ), so
        // the bound is the larger share, not their sum.
        j["split"] = {
            {"temporal_threshold", h.lambda * range},
            {"temporal_fraction", h.lambda},
            {"codec_tolerance", h.tolerance},
            {"bound", std::max(h.lambda * range, h.tolerance)},
            {"bound_fraction", range > 0 ? std::max(h.lambda * range, h.tolerance) / range : 0.0}};
        j["spacing"] = h.spacing;
        j["origin"] = h.origin;
        j["non_finite"] = h.nonFinite;
        j["bytes"] = {{"file", r->fileBytes()},     {"raw_float32", raw},
                      {"active_sets", bytes[0]},    {"forward_arrows", bytes[1]},
                      {"reverse_arrows", bytes[2]}, {"per_step", stepBytes}};
        j["voxels"] = {{"active_sets", voxels[0]},
                       {"forward_arrows", voxels[1]},
                       {"reverse_arrows", voxels[2]}};
        // A store built by several processes: its part files, in step order.
        j["parts"] = nlohmann::json::array();
        for (const io::DthtPart& part : h.parts)
            j["parts"].push_back({{"file", part.name},
                                  {"first_step", part.firstStep},
                                  {"steps", part.steps},
                                  {"bytes", part.fileBytes}});
        std::printf("%s\n", j.dump(2).c_str());
        return Status::Ok();
    }
    std::printf(
        "%s: DTHT store, %s x %lld steps, %d bins over [%.9g, %.9g], lambda %g, brick %d, "
        "keyframes %s, codec %s\n",
        path.c_str(), toString(h.dims).c_str(), static_cast<long long>(h.steps), h.bins, h.rangeMin,
        h.rangeMax, h.lambda, h.brick, kf.c_str(),
        quantized ? ("quantize + " + std::string(io::codecName(h.codec))).c_str()
                  : io::codecName(h.codec));
    if (quantized)
        std::printf("  quantized values: tolerance %.6g (%.4g%% of the range), bound %.6g\n",
                    h.tolerance, 100.0 * h.tolerance / (h.rangeMax - h.rangeMin),
                    std::max(h.tolerance, h.lambda * (h.rangeMax - h.rangeMin)));
    const char* names[] = {"active sets", "forward arrows", "reverse arrows"};
    for (int k = 0; k < io::kDthtSetKinds; ++k)
        std::printf("  %-15s %8llu sets %14llu voxels %12s (%s of raw)\n", names[k],
                    static_cast<unsigned long long>(sets[static_cast<size_t>(k)]),
                    static_cast<unsigned long long>(voxels[static_cast<size_t>(k)]),
                    humanBytes(double(bytes[static_cast<size_t>(k)])).c_str(),
                    percent(double(bytes[static_cast<size_t>(k)]), raw).c_str());
    std::printf("  %s %s (%s of the float32 series)\n", h.parts.empty() ? "file" : "files",
                humanBytes(double(r->fileBytes())).c_str(),
                percent(double(r->fileBytes()), raw).c_str());
    for (const io::DthtPart& part : h.parts)
        std::printf("  part %s: steps %lld-%lld, %s\n", part.name.c_str(),
                    static_cast<long long>(part.firstStep),
                    static_cast<long long>(part.firstStep + part.steps - 1),
                    humanBytes(double(part.fileBytes)).c_str());
    return Status::Ok();
}

void addDthtCommand(CLI::App& app, Action& action) {
    CLI::App* dtht = app.add_subcommand("dtht", "Differential time-histogram table (thesis ch. 3)");
    dtht->require_subcommand(1);

    auto b = std::make_shared<BuildArgs>();
    CLI::App* build = dtht->add_subcommand("build", "Build a .dtht store from a time series");
    build->add_option("series", b->series, "4D file, directory, glob or list file")->required();
    build->add_option("-o,--out", b->out, "output .dtht")->required();
    build->add_option("--lambda", b->lambda, "error bound as a fraction of the value range")
        ->capture_default_str();
    build->add_option("--bins", b->bins, "equal-width value bins")->capture_default_str();
    build->add_option("--brick", b->brick, "leaf brick edge (power of two, 8..128)")
        ->capture_default_str();
    build
        ->add_option("--keyframes", b->keyframes,
                     "active sets stored at: first | all | every K steps")
        ->capture_default_str();
    build
        ->add_option("--codec", b->codec,
                     "leaf codec: none | zstd | lz4 | blosc-lz4 | blosc-zstd | quantize "
                     "(error-bounded values, then blosc-zstd)")
        ->capture_default_str();
    build->add_option("--tolerance", b->tolerance,
                      "quantize: the codec's share T of the bound, absolute or N% of the range "
                      "(below lambda x range; default half of it)");
    build
        ->add_option("--list-threshold", b->listThreshold,
                     "leaves with more than this fraction active are arrays")
        ->capture_default_str();
    build->add_flag("--strict", b->strict, "non-finite samples are an error instead of background");
    b->input.addTo(*build);
    build->callback([b, &action] { action = [b] { return runBuild(*b); }; });

    auto e = std::make_shared<ExtractArgs>();
    CLI::App* extract =
        dtht->add_subcommand("extract", "Write the represented field of one step as NRRD");
    extract->add_option("store", e->store, ".dtht store")->required();
    extract->add_option("--time", e->time, "step (from 0)")->required();
    extract->add_option("--range", e->range, "LO:HI value range (default: everything)");
    extract->add_option("-o,--out", e->out, "output .nrrd (float32, NaN outside the active bins)")
        ->required();
    extract->callback([e, &action] { action = [e] { return runExtract(*e); }; });

    auto p = std::make_shared<PlayArgs>();
    CLI::App* play =
        dtht->add_subcommand("play", "Replay a navigation through time and report the cost");
    play->add_option("store", p->store, ".dtht store")->required();
    play->add_option("--range", p->range, "LO:HI value range")->required();
    play->add_option("--from", p->from, "first step (default 0)");
    play->add_option("--to", p->to, "last step (default the last)");
    play->add_option("--steps", p->steps, "explicit list of steps, e.g. 0,1,2,10,9");
    play->add_option("--mode", p->mode, "differential | direct")->capture_default_str();
    play->add_option("--csv", p->csv,
                     "per-step CSV: step,bytes_read,voxels_added,voxels_removed,ms");
    play->add_option("--prefetch", p->prefetch, "prefetch byte budget for the next step (0 = off)");
    play->callback([p, &action] { action = [p] { return runPlay(*p); }; });
}

}  // namespace vs::cli
