// Kernel sources: embedded table vs VOLSTREAM_KERNEL_DIR, and host-side #include resolution.
#include "volstream/cl/kernel_source.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "cl_test_env.h"
#include "support/test_support.h"
#include "volstream/analysis/brick_stats.h"
#include "volstream/kernels/embedded.h"

namespace vs {
namespace {

namespace fs = std::filesystem;

std::string kernelsDir() { return (test::sourceDir() / "kernels").string(); }

TEST(KernelSourceTest, EmbeddedTableHoldsTheKernels) {
    size_t n = 0;
    const kernels::EmbeddedFile* files = kernels::embeddedFiles(&n);
    ASSERT_GT(n, 0u);
    bool sawCl = false, sawShared = false;
    for (size_t i = 0; i < n; ++i) {
        sawCl |= files[i].name == "brick_stats.cl";
        sawShared |= files[i].name == "shared/brick_stats.h";
    }
    EXPECT_TRUE(sawCl);
    EXPECT_TRUE(sawShared);
    KernelSources embedded;
    EXPECT_FALSE(embedded.fromDisk());
    auto missing = embedded.readFile("no_such.cl");
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
    EXPECT_NE(missing.status().message().find("embedded"), std::string::npos);
}

TEST(KernelSourceTest, DiskAndEmbeddedAgree) {
    ASSERT_TRUE(fs::exists(kernelsDir() + "/brick_stats.cl")) << "VOLSTREAM_SOURCE_DIR unset?";
    KernelSources embedded;
    KernelSources disk(kernelsDir());
    EXPECT_TRUE(disk.fromDisk());
    for (const char* name : {"brick_stats.cl", "layout_check.cl", "shared/brick_stats.h"}) {
        auto a = embedded.load(name);
        auto b = disk.load(name);
        ASSERT_TRUE(a.ok()) << a.status().toString();
        ASSERT_TRUE(b.ok()) << b.status().toString();
        EXPECT_EQ(*a, *b) << name;
    }
    // The include was resolved: the struct is in the text, the directive is not.
    auto text = embedded.load("brick_stats.cl");
    EXPECT_NE(text->find("typedef struct VsBrickStatsParams"), std::string::npos);
    EXPECT_EQ(text->find("#include \"shared/brick_stats.h\""), std::string::npos);
    EXPECT_NE(text->find("#line 1 \"shared/brick_stats.h\""), std::string::npos);
}

TEST(KernelSourceTest, EnvironmentSelectsTheDirectory) {
    ::setenv("VOLSTREAM_KERNEL_DIR", kernelsDir().c_str(), 1);
    KernelSources fromEnv = KernelSources::fromEnvironment();
    ::setenv("VOLSTREAM_KERNEL_DIR", "", 1);
    KernelSources emptyEnv = KernelSources::fromEnvironment();
    ::unsetenv("VOLSTREAM_KERNEL_DIR");
    KernelSources unset = KernelSources::fromEnvironment();
    EXPECT_TRUE(fromEnv.fromDisk());
    EXPECT_EQ(fromEnv.dir(), kernelsDir());
    EXPECT_FALSE(emptyEnv.fromDisk());
    EXPECT_FALSE(unset.fromDisk());
}

TEST(KernelSourceTest, ResolvesIncludesOnceRelativeFirstWithLineMarkers) {
    test::TempDir dir;
    fs::create_directories(dir.path() / "shared");
    test::writeFile(dir.file("shared/a.h"), "#include \"b.h\"\nint a;\n");  // relative: shared/b.h
    test::writeFile(dir.file("shared/b.h"), "int b;\n");
    test::writeFile(dir.file("main.cl"),
                    "#include \"shared/a.h\"\n"
                    "  #  include \"shared/b.h\"\n"  // already in through a.h
                    "#include <opencl-c.h>\n"        // angle brackets: left to the compiler
                    "// #include \"shared/missing.h\" is a comment\n"
                    "int main_;\n");
    KernelSources src(dir.path().string());
    auto r = src.load("main.cl");
    ASSERT_TRUE(r.ok()) << r.status().toString();
    const std::string expected =
        "#line 1 \"main.cl\"\n"
        "#line 1 \"shared/a.h\"\n"
        "#line 1 \"shared/b.h\"\n"
        "int b;\n"
        "#line 2 \"shared/a.h\"\n"
        "int a;\n"
        "#line 2 \"main.cl\"\n"
        "/* #include \"shared/b.h\": already included */\n"
        "#line 3 \"main.cl\"\n"
        "#include <opencl-c.h>\n"
        "// #include \"shared/missing.h\" is a comment\n"
        "int main_;\n";
    EXPECT_EQ(*r, expected);

    // Cycles end: a.h includes b.h includes a.h.
    test::writeFile(dir.file("shared/b.h"), "#include \"a.h\"\nint b;\n");
    auto cyc = src.load("shared/a.h");
    ASSERT_TRUE(cyc.ok()) << cyc.status().toString();
    EXPECT_NE(cyc->find("already included"), std::string::npos);

    auto missing = src.load("nope.cl");
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.status().message().find("nope.cl"), std::string::npos);
}

TEST(KernelSourceTest, ContextWithKernelDirBuildsAndMatchesEmbedded) {
    VS_REQUIRE_CL(shared);
    ClContextOptions opt;
    opt.kernelDir = kernelsDir();
    auto disk = ClContext::create(opt);
    ASSERT_TRUE(disk.ok()) << disk.status().toString();
    EXPECT_TRUE((*disk)->sources().fromDisk());
    EXPECT_FALSE(shared.sources().fromDisk() && shared.sources().dir() == kernelsDir())
        << "the shared context should use the embedded table unless the environment says so";

    const Dims3 dims{20, 9, 11};
    std::vector<float> data = test::randomFloats(static_cast<size_t>(dims.count()), -1, 1, 77);
    BrickStatsParams p;
    p.brickSize = 8;
    p.bins = 16;
    p.lo = -0.5f;
    p.hi = 0.5f;
    auto a = computeBrickStats(**disk, data.data(), dims, p);
    auto b = computeBrickStats(shared, data.data(), dims, p);
    ASSERT_TRUE(a.ok()) << a.status().toString();
    ASSERT_TRUE(b.ok()) << b.status().toString();
    EXPECT_EQ(a->histograms, b->histograms);
    EXPECT_EQ((*disk)->programs().stats().builds, 1u);
}

}  // namespace
}  // namespace vs
