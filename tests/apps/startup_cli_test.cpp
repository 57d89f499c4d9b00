// Start-up of the volstream tool: OpenImageIO is not among the libraries it loads at start (only
// commands that read or write an image load it, through the image module), yet those still work.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "cli_runner.h"

namespace vs::test {
namespace {

// What the dynamic loader maps at start (LD_TRACE_LOADED_OBJECTS: ldd's own mechanism).
std::string loadedAtStart() {
    const std::string cmd = std::string("LD_TRACE_LOADED_OBJECTS=1 ") + VOLSTREAM_CLI;
    std::string out;
    FILE* p = ::popen(cmd.c_str(), "r");
    if (!p) return out;
    std::array<char, 4096> buf{};
    size_t n;
    while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
    ::pclose(p);
    return out;
}

TEST(Startup, OpenImageIoIsNotLoadedAtStart) {
    const std::string libs = loadedAtStart();
    ASSERT_NE(libs.find("libc.so"), std::string::npos) << libs;
    EXPECT_EQ(libs.find("OpenImageIO"), std::string::npos) << libs;
    EXPECT_EQ(libs.find("volstream_image"), std::string::npos) << libs;
}

// `volstream ARGS` with the image module override pointing nowhere.
RunResult runWithoutModule(const std::string& args, const TempDir& dir) {
    const std::string errFile = dir.file(".stderr.txt");
    const std::string cmd = "env VOLSTREAM_IMAGE_PLUGIN=/nonexistent/libvs_nope.so " +
                            std::string(VOLSTREAM_CLI) + " " + args + " > /dev/null 2>" + errFile;
    RunResult r;
    const int status = std::system(cmd.c_str());
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    r.err = readFile(errFile);
    std::filesystem::remove(errFile);
    return r;
}

TEST(Startup, OnlyImageCommandsNeedTheImageModule) {
    TempDir dir;
    RunResult g = runCli("generate plumes -o " + dir.file("p") + " --dims 8,8,8 --steps 3", dir);
    ASSERT_EQ(g.exitCode, 0) << g.err;
    RunResult h = runWithoutModule("--help", dir);
    EXPECT_EQ(h.exitCode, 0) << h.err;
    RunResult i = runWithoutModule("info " + dir.file("p/plume_000.nrrd"), dir);
    EXPECT_EQ(i.exitCode, 0) << i.err;
    // A figure is an image: the one-line error names the module it could not load and why.
    RunResult a = runWithoutModule(
        "analyze " + dir.file("p") + " --csv " + dir.file("a") + " --plot " + dir.file("a.png"),
        dir);
    expectOneLineError(a, "VOLSTREAM_IMAGE_PLUGIN=/nonexistent/libvs_nope.so");
    EXPECT_NE(a.err.find("No such file"), std::string::npos) << a.err;
    EXPECT_FALSE(std::filesystem::exists(dir.file("a.png")));
}

}  // namespace
}  // namespace vs::test
