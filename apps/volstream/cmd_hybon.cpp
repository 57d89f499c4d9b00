// `volstream hybon build | extract`: the HYBON store (DESIGN §3) — build from a volume, export a
// level as μ/σ NRRDs or its full histograms; plus printHybonInfo for `volstream info X.hybon`.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include "volstream/cl/context.h"
#include "volstream/core/byte_size.h"
#include "volstream/hybon/builder.h"
#include "volstream/hybon/reference.h"
#include "volstream/hybon/store.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/tolerance.h"
#include "volstream/io/volume_writer.h"
#if VOLSTREAM_MPI
#include "volstream/distributed/mpi.h"
#endif

namespace vs::cli {
namespace {

struct BuildArgs {
    std::string input, out, filter = "box", codec = io::codecName(io::defaultLosslessCodec()),
                            budget = "1GiB", tolerance;
    uint32_t brick = 32;
    double epsilon = 0.0;
    std::optional<double> background;
    int threads = 0;
    bool normals = false;
    InputFlags flags;
};

struct ExtractArgs {
    std::string store, prefix;
    uint32_t level = 0;
    bool histogram = false;
    bool native = false;  // level 0 in its stored sample type
    int threads = 2;
};

Status printBuildSummary(const hybon::BuildSummary& s, io::VolumeSource& source, const BuildArgs& a,
                         const std::optional<io::Tolerance>& tolerance,
                         const hybon::BuildOptions& o);

Status runBuild(const BuildArgs& a) {
    hybon::BuildOptions o;
    VS_ASSIGN_OR_RETURN(o.filter, io::parseHybonFilter(a.filter));
    VS_ASSIGN_OR_RETURN(o.codec, io::parseCodec(a.codec));
    std::optional<io::Tolerance> tolerance;
    if (!a.tolerance.empty()) {
        VS_ASSIGN_OR_RETURN(tolerance, io::parseTolerance(a.tolerance));
        if (!io::codecIsLossy(o.codec))
            return invalidArgument("hybon build: --tolerance needs a lossy codec (--codec zfp); " +
                                   a.codec + " is lossless");
    } else if (io::codecIsLossy(o.codec)) {
        return invalidArgument("hybon build: --codec " + a.codec +
                               " needs --tolerance T (data units) or N% (of the value range)");
    }
    VS_ASSIGN_OR_RETURN(o.memoryBudget, parseByteSize(a.budget, "--memory-budget"));
    o.brickSize = a.brick;
    o.epsilon = a.epsilon;
    o.background = a.background;
    o.threads = a.threads;
    o.normals = a.normals;
    VS_ASSIGN_OR_RETURN(io::OpenOptions options, a.flags.toOptions());
#if VOLSTREAM_MPI
    if (dist::active() && dist::size() > 1) {
        // Every rank opens the input; a failure names the rank, as later ones do.
        Result<std::unique_ptr<io::VolumeSource>> opened = io::openVolume(a.input, options);
        VS_RETURN_IF_ERROR(dist::agree(opened.status()));
        if (tolerance && !tolerance->percent) o.tolerance = tolerance->value;
        Result<std::unique_ptr<ClContext>> ctx = ClContext::create();
        VS_RETURN_IF_ERROR(dist::agree(ctx.status()));
        std::string perRank;
        VS_ASSIGN_OR_RETURN(hybon::BuildSummary s,
                            buildHybonMpi(**ctx, **opened, a.out, o, tolerance, perRank));
        if (dist::rank() != 0) return Status::Ok();
        if (tolerance) {  // an N% share was resolved over every rank's slices: the store says
            VS_ASSIGN_OR_RETURN(auto built, io::HybonFile::open(a.out));
            o.tolerance = built->header().tolerance;
        }
        std::printf("wrote %s in %d parts (%s.d/)\n%s", a.out.c_str(), dist::size(), a.out.c_str(),
                    perRank.c_str());
        return printBuildSummary(s, **opened, a, tolerance, o);
    }
#endif
    VS_ASSIGN_OR_RETURN(auto source, io::openVolume(a.input, options));
    if (tolerance) {
        const auto readSlab = [&](int64_t z0, int64_t nz, float* dst) {
            return source->readSlab(z0, nz, dst);
        };
        VS_ASSIGN_OR_RETURN(
            o.tolerance,
            hybon::resolveBuildTolerance(*tolerance, source->info().dims, readSlab, o.background));
        // The range pass read the source to its end; a streamed (gzip) file starts over.
        if (tolerance->percent) {
            VS_ASSIGN_OR_RETURN(source, io::openVolume(a.input, options));
        }
    }
    VS_RETURN_IF_ERROR(hybon::validateBuildOptions(source->info().dims, o));
    VS_ASSIGN_OR_RETURN(auto ctx, ClContext::create());
    Progress progress("hybon build");
    o.progress = [&](int64_t done, int64_t total) { progress.update(done, total, "slices"); };
    VS_ASSIGN_OR_RETURN(hybon::BuildSummary s, hybon::buildHybon(*ctx, *source, a.out, o));
    progress.finish();
    std::printf("wrote %s\n", a.out.c_str());
    return printBuildSummary(s, *source, a, tolerance, o);
}

Status printBuildSummary(const hybon::BuildSummary& s, io::VolumeSource& source, const BuildArgs& a,
                         const std::optional<io::Tolerance>& tolerance,
                         const hybon::BuildOptions& o) {
    std::printf("input       %s, %s, %llu voxels\n", toString(source.info().dims).c_str(),
                scalarTypeName(source.info().type), static_cast<unsigned long long>(s.inputVoxels));
    std::printf("levels      %u (filter %s, brick %u, codec %s, epsilon %g)\n", s.levels,
                a.filter.c_str(), a.brick, a.codec.c_str(), a.epsilon);
    if (tolerance)
        std::printf("tolerance   %.9g (%s), bricks it cannot bound kept with %s\n", o.tolerance,
                    tolerance->toString().c_str(), io::codecName(o.losslessCodec));
    std::printf(
        "bricks      %llu in the index: %llu with payload, %llu uniform leaves, %llu "
        "background leaves\n",
        static_cast<unsigned long long>(s.bricks), static_cast<unsigned long long>(s.payloadBricks),
        static_cast<unsigned long long>(s.uniformLeaves),
        static_cast<unsigned long long>(s.backgroundLeaves));
    std::printf("range       [%.9g, %.9g], %llu non-finite and %llu background samples\n",
                s.valueMin, s.valueMax, static_cast<unsigned long long>(s.nonFiniteSamples),
                static_cast<unsigned long long>(s.backgroundSamples));
    std::printf("bytes       %s store (%.1f%% of the float32 input)%s; working memory ~%s\n",
                humanBytes(double(s.storeBytes)).c_str(),
                100.0 * double(s.storeBytes) / (4.0 * double(s.inputVoxels)),
                s.compacted ? ", compacted" : "", humanBytes(double(s.plannedMemory)).c_str());
    std::printf("time        %.3f s, %.3g input voxels/s\n", s.seconds, s.voxelsPerSecond());
    return Status::Ok();
}

Status runExtract(const ExtractArgs& a) {
    VS_ASSIGN_OR_RETURN(auto store, hybon::HybonStore::open(a.store));
    const io::HybonHeader& h = store->header();
    if (a.histogram) {
        VS_ASSIGN_OR_RETURN(hybon::ExtractedLevel l0, hybon::extractLevel(store, 0, a.threads));
        VS_ASSIGN_OR_RETURN(auto hist, hybon::fullHistograms(l0.mu, l0.dims, h.filter, a.level, 256,
                                                             h.valueMin, h.valueMax));
        const std::string path = a.prefix + "_hist.nrrd";
        VS_RETURN_IF_ERROR(
            io::writeHistogramNrrd(path, 256, store->levelDims(a.level), hist.data()));
        std::printf("wrote %s (256 bins over [%.9g, %.9g] per voxel of level %u, %s)\n",
                    path.c_str(), h.valueMin, h.valueMax, a.level,
                    toString(store->levelDims(a.level)).c_str());
        return Status::Ok();
    }
    if (a.native) {
        // Level 0 exactly as stored: the input's own integers or doubles, no σ.
        if (a.level != 0)
            return invalidArgument("hybon extract: --native is level 0's samples; use --level 0");
        if (h.level0Scale != 1.0 || h.level0Offset != 0.0)
            return unsupported(
                "hybon extract: --native: level 0 keeps raw samples with a scale of " +
                std::to_string(h.level0Scale) + " and an offset of " +
                std::to_string(h.level0Offset) + ", which NRRD cannot carry");
        VS_ASSIGN_OR_RETURN(hybon::NativeLevel0 n, hybon::extractLevel0Native(*store));
        io::NrrdWriteOptions w;
        w.spacing = h.spacing;
        w.origin = h.origin;
        w.comment = "volstream hybon level 0 (native samples) of " + a.store;
        const std::string path = a.prefix + "_mu.nrrd";
        VS_RETURN_IF_ERROR(io::writeNrrd(path, n.dims, n.type, n.samples.data(), w));
        std::printf("wrote %s (level 0 as stored: %s, %s)\n", path.c_str(), scalarTypeName(n.type),
                    toString(n.dims).c_str());
        return Status::Ok();
    }
    VS_ASSIGN_OR_RETURN(hybon::ExtractedLevel l, hybon::extractLevel(store, a.level, a.threads));
    io::NrrdWriteOptions w;
    const double scale = std::ldexp(1.0, static_cast<int>(a.level));
    for (int i = 0; i < 3; ++i) {
        w.spacing[i] = h.spacing[i] * scale;
        w.origin[i] = h.origin[i] + 0.5 * (scale - 1.0) * h.spacing[i];
    }
    w.comment = "volstream hybon level " + std::to_string(a.level) + " of " + a.store;
    VS_RETURN_IF_ERROR(io::writeNrrd(a.prefix + "_mu.nrrd", l.dims, l.mu.data(), w));
    VS_RETURN_IF_ERROR(io::writeNrrd(a.prefix + "_sigma.nrrd", l.dims, l.sigma.data(), w));
    std::printf("wrote %s_mu.nrrd and %s_sigma.nrrd (level %u, %s; %llu bricks, %s read)\n",
                a.prefix.c_str(), a.prefix.c_str(), a.level, toString(l.dims).c_str(),
                static_cast<unsigned long long>(l.bricksRead),
                humanBytes(double(l.bytesRead)).c_str());
    return Status::Ok();
}

}  // namespace

Status printHybonInfo(const std::string& path, bool json) {
    VS_ASSIGN_OR_RETURN(auto file, io::HybonFile::open(path));
    const io::HybonHeader& h = file->header();
    struct LevelBytes {
        uint64_t records = 0, uniform = 0, background = 0, payloads = 0, bytes = 0, raw = 0,
                 lossless = 0, decoded = 0;
    };
    std::vector<LevelBytes> per(h.levels);
    uint64_t payloadTotal = 0;
    for (const io::HybonRecord& r : file->records()) {
        LevelBytes& l = per[r.level];
        ++l.records;
        l.uniform += (r.flags & io::kHybonUniform) ? 1 : 0;
        l.background += (r.flags & io::kHybonBackground) ? 1 : 0;
        if (!r.hasPayload()) continue;
        int64_t bx = 0, by = 0, bz = 0;
        io::hybonNodeCoords(r.nodeIndex, r.level, file->rootLevel(), &bx, &by, &bz);
        ++l.payloads;
        l.bytes += r.storedBytes;
        l.raw += (r.flags & io::kHybonRawPayload) ? 1 : 0;
        l.lossless += (r.flags & io::kHybonLosslessPayload) ? 1 : 0;
        l.decoded += io::hybonPayloadBytes(
            io::hybonBrickBox(io::hybonLevelDims(h.dims, r.level), bx, by, bz, h.brickSize),
            r.level, h.hasNormals());
        payloadTotal += r.storedBytes;
    }
    const double inputF32 = 4.0 * double(h.dims.count());
    // The input's bytes in level 0's own sample type (the input's type wherever it was kept).
    const double inputOwn = double(scalarSize(h.level0Type)) * double(h.dims.count());
    const bool lossy = io::codecIsLossy(h.codec);
    if (json) {
        nlohmann::json j;
        j["path"] = path;
        j["format"] = "hybon";
        j["version"] = h.version;
        j["dims"] = {h.dims.x, h.dims.y, h.dims.z};
        j["levels"] = h.levels;
        j["brick"] = h.brickSize;
        j["root_level"] = file->rootLevel();
        j["filter"] = io::hybonFilterName(h.filter);
        j["codec"] = io::codecName(h.codec);
        j["lossy"] = lossy;
        j["tolerance"] = lossy ? nlohmann::json(h.tolerance) : nlohmann::json(nullptr);
        j["lossless_codec"] =
            lossy ? nlohmann::json(io::codecName(h.losslessCodec)) : nlohmann::json(nullptr);
        // Level 0's μ in its stored type; coarse μ float32; σ as stored above level 0.
        const bool sigmaCodes = h.sigmaForm == io::HybonSigmaForm::kU16PerPlane;
        nlohmann::json types = {{"level0", scalarTypeName(h.level0Type)},
                                {"mu", "float32"},
                                {"sigma", sigmaCodes ? "uint16" : "float32"}};
        if (h.level0Scale != 1.0 || h.level0Offset != 0.0) {
            types["level0_scale"] = h.level0Scale;
            types["level0_offset"] = h.level0Offset;
        }
        if (h.hasNormals()) types["normals"] = "uint16";
        j["sample_types"] = types;
        j["epsilon"] = h.epsilon;
        j["value_range"] = {h.valueMin, h.valueMax};
        j["background"] = (h.flags & io::kHybonHasBackground) ? nlohmann::json(h.background)
                                                              : nlohmann::json(nullptr);
        j["non_finite"] = h.nonFiniteSamples;
        j["background_samples"] = h.backgroundSamples;
        j["spacing"] = h.spacing;
        j["origin"] = h.origin;
        nlohmann::json levels = nlohmann::json::array();
        for (uint32_t l = 0; l < h.levels; ++l) {
            const Dims3 d = io::hybonLevelDims(h.dims, l);
            const LevelBytes& b = per[l];
            levels.push_back({{"level", l},
                              {"dims", {d.x, d.y, d.z}},
                              {"grid", io::hybonBrickGrid(h.dims, l, h.brickSize).count()},
                              {"records", b.records},
                              {"payload_bricks", b.payloads},
                              {"uniform_leaves", b.uniform},
                              {"background_leaves", b.background},
                              {"raw_bricks", b.raw},
                              {"lossless_bricks", b.lossless},
                              {"bytes", b.bytes},
                              {"decoded_bytes", b.decoded}});
        }
        j["per_level"] = levels;
        // A store in parts: each part file and its bytes (file bytes above count them all).
        nlohmann::json parts = nlohmann::json::array();
        for (const io::HybonPart& p : file->parts())
            parts.push_back({{"name", p.name}, {"bytes", p.fileBytes}});
        j["parts"] = parts;
        j["bytes"] = {{"file", file->fileBytes()},
                      {"payload", payloadTotal},
                      {"index", h.recordCount * io::kHybonRecordBytes},
                      {"input_float32", inputF32},
                      {"input_level0_type", inputOwn}};
        std::printf("%s\n", j.dump(2).c_str());
        return Status::Ok();
    }
    std::printf("path        %s\n", path.c_str());
    std::printf("format      hybon v%u, %s (%.1f%% of the float32 input", h.version,
                humanBytes(double(file->fileBytes())).c_str(),
                100.0 * double(file->fileBytes()) / inputF32);
    if (h.level0Type != ScalarType::kFloat32)
        std::printf(", %.1f%% of its %s samples", 100.0 * double(file->fileBytes()) / inputOwn,
                    scalarTypeName(h.level0Type));
    std::printf(")\n");
    if (!file->parts().empty()) {
        uint64_t largest = 0;
        for (const io::HybonPart& p : file->parts()) largest = std::max(largest, p.fileBytes);
        std::printf("parts       %zu files in %s (largest %s), the index names them\n",
                    file->parts().size(),
                    std::filesystem::path(file->parts()[0].name).parent_path().c_str(),
                    humanBytes(double(largest)).c_str());
    }
    std::printf("dims        %s, %u levels, brick %u, root level %u\n", toString(h.dims).c_str(),
                h.levels, h.brickSize, file->rootLevel());
    const bool scaled = h.level0Scale != 1.0 || h.level0Offset != 0.0;
    std::printf("samples     level 0 %s%s, coarse mu float32, sigma %s\n",
                scalarTypeName(h.level0Type),
                scaled ? (" (raw * " + std::to_string(h.level0Scale) + " + " +
                          std::to_string(h.level0Offset) + ")")
                             .c_str()
                       : "",
                h.sigmaForm == io::HybonSigmaForm::kU16PerPlane ? "16-bit codes (step per plane)"
                                                                : "float32");
    std::printf("filter      %s, codec %s, epsilon %g%s\n", io::hybonFilterName(h.filter),
                io::codecName(h.codec), h.epsilon, h.hasNormals() ? ", normals" : "");
    if (lossy)
        std::printf("tolerance   %.9g on every mu and sigma; unbounded bricks kept with %s\n",
                    h.tolerance, io::codecName(h.losslessCodec));
    std::printf("range       [%.9g, %.9g]; %llu non-finite, %llu background samples\n", h.valueMin,
                h.valueMax, static_cast<unsigned long long>(h.nonFiniteSamples),
                static_cast<unsigned long long>(h.backgroundSamples));
    std::printf("\n%5s %-16s %9s %9s %8s %8s %12s %8s\n", "level", "dims", "grid", "records",
                "uniform", "backgr.", "payload", "ratio");
    for (uint32_t l = 0; l < h.levels; ++l) {
        const LevelBytes& b = per[l];
        std::printf(
            "%5u %-16s %9lld %9llu %8llu %8llu %12s %7.1f%%\n", l,
            toString(io::hybonLevelDims(h.dims, l)).c_str(),
            static_cast<long long>(io::hybonBrickGrid(h.dims, l, h.brickSize).count()),
            static_cast<unsigned long long>(b.records), static_cast<unsigned long long>(b.uniform),
            static_cast<unsigned long long>(b.background), humanBytes(double(b.bytes)).c_str(),
            b.decoded ? 100.0 * double(b.bytes) / double(b.decoded) : 0.0);
    }
    return Status::Ok();
}

void addHybonCommand(CLI::App& app, Action& action) {
    CLI::App* hy = app.add_subcommand("hybon", "HYBON multi-resolution store (Gaussian summaries)");
    hy->require_subcommand(1);

    auto b = std::make_shared<BuildArgs>();
    CLI::App* build = hy->add_subcommand("build", "Build a .hybon store from a volume, streaming");
    build->add_option("input", b->input, "input volume")->required();
    build->add_option("-o,--out", b->out, "output .hybon")->required();
    build->add_option("--filter", b->filter, "box, tent or cubic")->capture_default_str();
    build->add_option("--brick", b->brick, "brick size (power of two, 8..128)")
        ->capture_default_str();
    build->add_option("--epsilon", b->epsilon, "uniform compression threshold on sigma")
        ->capture_default_str();
    build->add_option("--background", b->background, "samples equal to this are background");
    build->add_option("--memory-budget", b->budget, "working memory limit (e.g. 512M, 1G)")
        ->capture_default_str();
    build->add_option("--threads", b->threads, "compression threads (0 = all cores)");
    build->add_flag("--normals", b->normals,
                    "store quantized normals per voxel (8-bit polar angles)");
    build
        ->add_option("--codec", b->codec,
                     "none, zstd, lz4, blosc-lz4, blosc-zstd (lossless) or zfp (lossy, with "
                     "--tolerance)")
        ->capture_default_str();
    build->add_option("--tolerance", b->tolerance,
                      "zfp: bound on every decoded mu and sigma, in data units or N% of the range");
    b->flags.addTo(*build);
    build->callback([b, &action] { action = [b] { return runBuild(*b); }; });

    auto e = std::make_shared<ExtractArgs>();
    CLI::App* ex =
        hy->add_subcommand("extract", "Write one level as PREFIX_mu.nrrd / PREFIX_sigma.nrrd");
    ex->add_option("store", e->store, "a .hybon store")->required();
    ex->add_option("--level", e->level, "level (0 = full resolution)")->capture_default_str();
    ex->add_option("-o,--out", e->prefix, "output prefix")->required();
    ex->add_flag("--histogram", e->histogram,
                 "write PREFIX_hist.nrrd: 256-bin filter-weighted histograms (inputs up to 128^3)");
    ex->add_option("--threads", e->threads, "reader threads")->capture_default_str();
    ex->add_flag("--native", e->native,
                 "level 0 only: write PREFIX_mu.nrrd in the store's own level-0 sample type "
                 "(the input's integers or doubles, exactly), without sigma");
    ex->callback([e, &action] { action = [e] { return runExtract(*e); }; });
}

}  // namespace vs::cli
