// `volstream generate plumes -o DIR`: writes the project's own synthetic time series (the README's
// default dataset) as one NRRD per step, so the demo never depends on downloaded data.
#include <filesystem>
#include <memory>
#include <vector>

#include "cli_common.h"
#include "commands.h"
#include "volstream/io/volume_writer.h"
#include "volstream/synth/plume_series.h"

namespace vs::cli {

namespace {

struct GenerateArgs {
    std::string out, dims = "128,128,64";
    int steps = 48;
    uint64_t seed = 2005;
};

Status runGenerate(const GenerateArgs& args) {
    VS_ASSIGN_OR_RETURN(std::vector<double> d, parseNumberList(args.dims, "--dims"));
    if (d.size() != 3 || d[0] < 1 || d[1] < 1 || d[2] < 1)
        return invalidArgument("--dims needs three positive integers X,Y,Z");
    if (args.steps < 1) return invalidArgument("--steps must be at least 1");
    synth::PlumeSeriesParams p;
    p.dims = {static_cast<int64_t>(d[0]), static_cast<int64_t>(d[1]), static_cast<int64_t>(d[2])};
    p.steps = args.steps;
    p.seed = args.seed;
    if (p.dims.count() > (int64_t(1) << 31))
        return invalidArgument("--dims: at most 2^31 voxels per step for the generator");
    std::error_code ec;
    std::filesystem::create_directories(args.out, ec);
    if (ec) return ioError(args.out + ": cannot create directory: " + ec.message());
    std::vector<float> step(static_cast<size_t>(p.dims.count()));
    Progress progress("generate");
    for (int t = 0; t < p.steps; ++t) {
        synth::plumeStep(p, t, step.data());
        char name[64];
        std::snprintf(name, sizeof name, "plume_%03d.nrrd", t);
        io::NrrdWriteOptions w;
        w.comment = "volstream synthetic plume series, seed " + std::to_string(p.seed) + ", step " +
                    std::to_string(t);
        VS_RETURN_IF_ERROR(io::writeNrrd((std::filesystem::path(args.out) / name).string(), p.dims,
                                         step.data(), w));
        progress.update(t + 1, p.steps, "steps");
    }
    progress.finish();
    std::printf("wrote %d steps of %s float32 to %s\n", p.steps, toString(p.dims).c_str(),
                args.out.c_str());
    return Status::Ok();
}

}  // namespace

void addGenerateCommand(CLI::App& app, Action& action) {
    auto args = std::make_shared<GenerateArgs>();
    CLI::App* gen =
        app.add_subcommand("generate", "Write a synthetic dataset the project makes itself");
    gen->require_subcommand(1);
    CLI::App* cmd =
        gen->add_subcommand("plumes", "A time series of drifting plumes (one NRRD per step)");
    cmd->add_option("-o,--out", args->out, "output directory")->required();
    cmd->add_option("--dims", args->dims, "X,Y,Z")->capture_default_str();
    cmd->add_option("--steps", args->steps, "time steps")->capture_default_str();
    cmd->add_option("--seed", args->seed, "random seed")->capture_default_str();
    cmd->callback([args, &action] { action = [args] { return runGenerate(*args); }; });
}

}  // namespace vs::cli
