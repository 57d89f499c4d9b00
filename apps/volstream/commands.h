// Subcommand registration: each adds its CLI11 subcommand and the action run when it is chosen.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>

#include "volstream/core/status.h"
#include "volstream/dtht/builder.h"
#include "volstream/hybon/builder.h"
#include "volstream/io/tolerance.h"
#include "volstream/io/volume_source.h"

namespace vs {
class ClContext;
}

namespace vs::cli {

using Action = std::function<Status()>;

void addInfoCommand(CLI::App& app, Action& action);
void addAnalyzeCommand(CLI::App& app, Action& action);
void addGenerateCommand(CLI::App& app, Action& action);
void addHybonCommand(CLI::App& app, Action& action);
/// `volstream info STORE.hybon [--json]`: the store's structure, codec and sizes per level
/// (cmd_hybon.cpp).
Status printHybonInfo(const std::string& path, bool json);
void addDthtCommand(CLI::App& app, Action& action);
void addRenderCommand(CLI::App& app, Action& action);
/// What `render` passes on to the distributed render (cmd_render_mpi.cpp, VOLSTREAM_MPI builds
/// started by mpirun).
/// `--steps T0:T1` (or one step T): the first and last step, in either order.
Result<std::pair<int64_t, int64_t>> parseStepRange(const std::string& text);
/// "out.png" + step 7 -> "out_t0007.png": where `render --steps` writes each step's image.
std::string stepImagePath(const std::string& out, int64_t t);
struct MpiRenderArgs {
    std::string scene, out, exr, stats, memoryBudget;
    std::string steps;  ///< DTHT "T0:T1": a frame per step first, OUT_tNNNN.png
    int repeat = 1;
    bool cold = false;  ///< drop the image tiles before each repeat
};
/// `mpirun -n N volstream render SCENE.json -o OUT.png`: each rank draws its slab of bricks,
/// IceT blends the images in view order, rank 0 writes. Collective: every rank calls it.
Status runRenderMpi(const MpiRenderArgs& a);
/// `mpirun -n N volstream dtht build` (cmd_dtht_mpi.cpp, VOLSTREAM_MPI builds started by
/// mpirun with N > 1): every rank builds its time range as a part, rank 0 writes the index.
/// Collective. Returns the whole store's summary and, in `perRank`, one line per rank.
Result<dtht::BuildSummary> buildDthtMpi(dtht::StepSource& source, const std::string& out,
                                        const dtht::BuildOptions& opt, std::string& perRank);
/// `mpirun -n N volstream hybon build` (cmd_hybon_mpi.cpp, VOLSTREAM_MPI builds started by
/// mpirun with N > 1): every rank builds its slab of brick layers as a part, rank 0 the levels
/// above and the index. Collective; `tolerance` as given (an N% share is resolved over every
/// rank's slices). Returns the whole store's summary on rank 0 and, in `perRank`, a line per rank.
Result<hybon::BuildSummary> buildHybonMpi(ClContext& ctx, io::VolumeSource& source,
                                          const std::string& out, hybon::BuildOptions o,
                                          const std::optional<io::Tolerance>& tolerance,
                                          std::string& perRank);
/// `volstream bench`: the accuracy-versus-cost study (cmd_bench.cpp).
void addBenchCommand(CLI::App& app, Action& action);
/// `volstream export STORE.hybon -o OUT.zarr`: OME-Zarr export (cmd_export.cpp).
void addExportCommand(CLI::App& app, Action& action);
/// `volstream info STORE.dtht [--json]`: the store's parameters and sizes (cmd_dtht.cpp).
Status printDthtInfo(const std::string& path, bool json);

}  // namespace vs::cli
