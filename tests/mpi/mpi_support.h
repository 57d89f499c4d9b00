// What the distributed-build tests share: the tool under mpirun, and killing one rank of a build
// while its parts are being written, then checking what a rerun leaves.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "apps/cli_runner.h"
#include "support/test_support.h"

namespace vs::test {

inline std::string cli() { return VOLSTREAM_CLI; }
inline std::string mpirun(int ranks) {
    return std::string(VOLSTREAM_MPIEXEC) + " --allow-run-as-root --oversubscribe -n " +
           std::to_string(ranks) + " ";
}

/// Runs `build` (a tool command line writing the store `out`) on 2 ranks in the background and,
/// once a part's temporary exists in `out`.d, SIGKILLs one rank: the newest process whose
/// command line starts with the build (not mpirun, not the shell). Up to 3 tries while the build
/// finishes before the kill. True when a try ended with a non-zero exit.
inline bool killARankMidBuild(const std::string& build, const std::string& out,
                              const TempDir& dir) {
    namespace fs = std::filesystem;
    for (int attempt = 0; attempt < 3; ++attempt) {
        fs::remove(dir.file("rc"));
        const std::string script =
            "(" + mpirun(2) + build + " > " + dir.file("run.log") + " 2>&1; echo $? > " +
            dir.file("rc") + ") & for i in $(seq 1 2000); do ls -a " + out +
            ".d 2>/dev/null | grep -q '^\\.part-.*\\.tmp-' && break; sleep 0.01; done; "
            "pkill -9 -f -n -- '^" +
            build + "'; wait";
        (void)runShell(script, dir);
        const std::string rc = fs::exists(dir.file("rc")) ? readFile(dir.file("rc")) : "";
        if (!rc.empty() && std::stoi(rc) != 0) return true;
        fs::remove(out);  // it finished before the kill: try again
    }
    return false;
}

/// After a killed build: no store under `out`; a rerun of `build` on 2 ranks succeeds and leaves
/// exactly its 2 parts (no temporaries) in `out`.d.
inline void expectTheRerunClearsTheKilledBuild(const std::string& build, const std::string& out,
                                               const TempDir& dir) {
    namespace fs = std::filesystem;
    EXPECT_FALSE(fs::exists(out)) << readFile(dir.file("run.log"));
    RunResult again = runShell(mpirun(2) + build, dir);
    ASSERT_EQ(again.exitCode, 0) << again.err;
    size_t files = 0;
    for (const auto& e : fs::directory_iterator(out + ".d")) {
        const std::string name = e.path().filename().string();
        EXPECT_EQ(name.find(".tmp-"), std::string::npos) << name;
        ++files;
    }
    EXPECT_EQ(files, 2u);
}

}  // namespace vs::test
