// Runs the volstream binary as a user would and checks the one-line error contract.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include "support/test_support.h"

namespace vs::test {

struct RunResult {
    int exitCode = -1;
    std::string out, err;
};

/// Runs the shell command `cmd`, capturing stdout and stderr; the scratch file for stderr lives
/// in `dir` and is removed again, so output-folder checks see only what the command wrote.
inline RunResult runShell(const std::string& cmd, const TempDir& dir) {
    const std::string errFile = dir.file(".stderr.txt");
    RunResult r;
    FILE* p = ::popen((cmd + " 2>" + errFile).c_str(), "r");
    if (!p) return r;
    std::array<char, 4096> buf{};
    size_t n;
    while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
    const int status = ::pclose(p);
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    r.err = readFile(errFile);
    std::filesystem::remove(errFile);
    return r;
}

/// Runs `volstream ARGS` (through the shell), as runShell.
inline RunResult runCli(const std::string& args, const TempDir& dir) {
    return runShell(std::string(VOLSTREAM_CLI) + " " + args, dir);
}

/// One line on stderr, starting with "volstream: error:", naming `what`; a non-zero exit, no crash.
inline void expectOneLineError(const RunResult& r, const std::string& what) {
    EXPECT_NE(r.exitCode, 0);
    EXPECT_LT(r.exitCode, 128) << "crashed: " << r.err;
    EXPECT_EQ(r.err.rfind("volstream: error:", 0), 0u) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << r.err;
}

}  // namespace vs::test
