// volstream command-line tool: dispatches subcommands; the one place a Status becomes an exit code.
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "commands.h"
#if VOLSTREAM_MPI
#include "volstream/distributed/mpi.h"
#endif

namespace {
int run(int argc, char** argv);
}  // namespace

int main(int argc, char** argv) {
#if VOLSTREAM_MPI
    // Under mpirun only (a singleton MPI_Init costs time and needs the launcher's daemon); the
    // cores are shared out before PoCL or any thread exists.
    if (vs::dist::startedByMpirun()) {
        vs::dist::shareCoresForPocl();
        if (const vs::Status s = vs::dist::start(&argc, &argv); !s.ok()) {
            std::fprintf(stderr, "volstream: error: %s\n", s.message().c_str());
            return 1;
        }
    }
    const int rc = run(argc, argv);
    vs::dist::stop();
    return rc;
#else
    return run(argc, argv);
#endif
}

namespace {
int run(int argc, char** argv) {
    // A file-size limit must surface as an EFBIG write error with a message, not a kill.
    std::signal(SIGXFSZ, SIG_IGN);
    // PoCL's CPU device runs a kernel on one worker thread per core, and leaves the threads
    // unpinned. Between launches the host thread works alone; at the next launch the scheduler
    // sometimes wakes both workers on one core and leaves them there, so identical frames vary
    // widely unpinned (docs/BENCHMARKS.md has the spread). POCL_AFFINITY=1 pins worker i to core
    // i. Set here, before any thread or OpenCL call exists; a value the user set
    // (POCL_AFFINITY=0 to unpin) wins.
    setenv("POCL_AFFINITY", "1", /*overwrite=*/0);
    CLI::App app{"volstream: out-of-core exploration of large and time-varying volumes"};
    app.require_subcommand(1);
    vs::cli::Action action;
    vs::cli::addInfoCommand(app, action);
    vs::cli::addAnalyzeCommand(app, action);
    vs::cli::addGenerateCommand(app, action);
    vs::cli::addHybonCommand(app, action);
    vs::cli::addDthtCommand(app, action);
    vs::cli::addRenderCommand(app, action);
    vs::cli::addBenchCommand(app, action);
    vs::cli::addExportCommand(app, action);
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e);
    }
    if (!action) return 2;
#if VOLSTREAM_MPI
    // Under mpirun with several ranks only the distributed commands run; any other would run N
    // times over the same files.
    if (vs::dist::active() && vs::dist::size() > 1) {
        std::string path;
        for (const CLI::App* c = &app; !c->get_subcommands().empty();) {
            c = c->get_subcommands().front();
            path += (path.empty() ? "" : " ") + c->get_name();
        }
        if (path != "render" && path != "dtht build" && path != "hybon build") {
            if (vs::dist::rank() == 0)
                std::fprintf(
                    stderr,
                    "volstream: error: `%s` does not run distributed; under mpirun with "
                    "more than one rank only `render`, `dtht build` and `hybon build` do (run it "
                    "without mpirun)\n",
                    path.c_str());
            return 1;
        }
    }
#endif
    const vs::Status status = action();
    if (!status.ok()) {
        std::fprintf(stderr, "volstream: error: %s\n", status.message().c_str());
        return 1;
    }
    return 0;
}
}  // namespace
