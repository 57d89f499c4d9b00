// volstream command-line tool: dispatches subcommands; the one place a Status becomes an exit code.
#include <cstdio>
#include <string>

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: volstream <info|analyze> ...\n");
        return 2;
    }
    std::fprintf(stderr, "volstream: unknown command '%s'\n", argv[1]);
    return 2;
}
