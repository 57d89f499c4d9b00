// The image module (OpenImageIO) loaded on first use: where it comes from, and the error when it
// cannot be loaded. Each case runs in a fresh process (the module is loaded once per process).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "support/test_support.h"
#include "volstream/io/canvas.h"
#include "volstream/io/image_io.h"

namespace vs::io {
namespace {

// Runs `body` in a re-executed copy of this binary, where nothing has loaded the module yet;
// the child prints its result and exits 0 when `body` returns true.
#define EXPECT_IN_FRESH_PROCESS(body, stderrPattern)                                         \
    do {                                                                                     \
        GTEST_FLAG_SET(death_test_style, "threadsafe");                                      \
        EXPECT_EXIT(std::exit((body) ? 0 : 1), ::testing::ExitedWithCode(0), stderrPattern); \
    } while (0)

bool reportAndCheck(const Status& s, StatusCode code) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    return s.code() == code;
}

TEST(ImageModuleDeathTest, LoadsTheBuildTreeModuleByDefault) {
    EXPECT_IN_FRESH_PROCESS(([] {
                                ::unsetenv("VOLSTREAM_IMAGE_PLUGIN");
                                Result<std::string> p = loadImageModule();
                                if (!p.ok()) return reportAndCheck(p.status(), StatusCode::kOk);
                                std::fprintf(stderr, "loaded %s\n", p->c_str());
                                return *p == VOLSTREAM_IMAGE_MODULE_FILE;
                            }()),
                            "loaded .*libvolstream_image");
}

// A copy of the build's module under another name, named by the override, is what gets loaded.
bool overrideIsLoaded() {
    const std::filesystem::path dir =
        std::filesystem::temp_directory_path() / ("vs_image_module_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const std::string copy = (dir / "libvs_copy.so").string();
    std::filesystem::copy_file(VOLSTREAM_IMAGE_MODULE_FILE, copy);
    ::setenv("VOLSTREAM_IMAGE_PLUGIN", copy.c_str(), 1);
    Result<std::string> p = loadImageModule();
    std::fprintf(stderr, "loaded %s\n", p.ok() ? p->c_str() : p.status().message().c_str());
    const float px[4] = {1, 1, 1, 1};
    const bool wrote = writeRgbaImage((dir / "x.png").string(), 1, 1, px).ok();
    std::filesystem::remove_all(dir);
    return p.ok() && *p == copy && wrote;
}

TEST(ImageModuleDeathTest, TheEnvironmentOverrideWins) {
    EXPECT_IN_FRESH_PROCESS(overrideIsLoaded(), "loaded .*libvs_copy.so");
}

TEST(ImageModuleDeathTest, AMissingOverrideIsAnErrorNamingItAndDlerror) {
    EXPECT_IN_FRESH_PROCESS(([] {
                                ::setenv("VOLSTREAM_IMAGE_PLUGIN", "/nonexistent/libvs_nope.so", 1);
                                const float px[4] = {1, 1, 1, 1};
                                return reportAndCheck(writeRgbaImage("/tmp/x.png", 1, 1, px),
                                                      StatusCode::kNotFound);
                            }()),
                            "VOLSTREAM_IMAGE_PLUGIN=/nonexistent/libvs_nope.so.*No such file");
}

TEST(ImageModuleDeathTest, ALibraryWithoutTheEntryPointIsRefused) {
    // A real shared library that is not an image module: dlopen succeeds, dlsym does not.
    const char* libz = "libz.so.1";
    EXPECT_IN_FRESH_PROCESS(
        ([&] {
            ::setenv("VOLSTREAM_IMAGE_PLUGIN", libz, 1);
            return reportAndCheck(readRgbaImage("/tmp/none.png").status(), StatusCode::kNotFound) &&
                   reportAndCheck(Canvas::create(8, 8).status(), StatusCode::kNotFound);
        }()),
        "libz.so.1.*vs_image_module");
}

TEST(ImageModuleTest, ImagesRoundTripThroughTheModule) {
    test::TempDir dir;
    const float px[2 * 4] = {1, 0, 0, 1, 0, 0.5f, 0, 0.5f};  // premultiplied
    ASSERT_TRUE(writeRgbaImage(dir.file("a.png"), 2, 1, px).ok());
    Result<RgbaImage> img = readRgbaImage(dir.file("a.png"));
    ASSERT_TRUE(img.ok()) << img.status().message();
    ASSERT_EQ(img->width, 2);
    ASSERT_EQ(img->height, 1);
    EXPECT_NEAR(img->rgba[0], 1.0f, 1e-6);
    EXPECT_NEAR(img->rgba[5], 0.5f, 1.0f / 255);
    EXPECT_NEAR(img->rgba[7], 0.5f, 1.0f / 255);
    EXPECT_EQ(readRgbaImage(dir.file("missing.png")).status().code(), StatusCode::kIoError);
    EXPECT_EQ(writeRgbaImage(dir.file("e.png"), 0, 1, px).code(), StatusCode::kInvalidArgument);
    EXPECT_FALSE(writeRgbaImage(dir.file("no/dir/a.png"), 2, 1, px).ok());
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                            std::filesystem::directory_iterator()),
              1);  // no temporary left
}

TEST(ImageModuleTest, ACanvasDrawsAndWrites) {
    test::TempDir dir;
    Result<Canvas> c = Canvas::create(40, 30);
    ASSERT_TRUE(c.ok()) << c.status().message();
    EXPECT_EQ(c->width(), 40);
    c->box(2, 2, 20, 20, {1.f, 0.f, 0.f}, true);
    c->line(0, 29, 39, 29, {0.f, 0.f, 1.f});
    const float green[3 * 2] = {0, 1, 0, 0, 1, 0};
    c->setPixels(30, 5, 2, 1, green);
    c->text(20, 15, "ok", 10, Canvas::AlignX::kCenter, Canvas::AlignY::kCenter);
    ASSERT_TRUE(c->write(dir.file("c.png")).ok());
    Result<RgbaImage> img = readRgbaImage(dir.file("c.png"));
    ASSERT_TRUE(img.ok()) << img.status().message();
    auto at = [&](int x, int y, int ch) { return img->rgba[size_t(4 * (y * 40 + x) + ch)]; };
    EXPECT_NEAR(at(5, 5, 0), 1.0f, 1e-6);  // inside the red box
    EXPECT_NEAR(at(5, 5, 1), 0.0f, 1e-6);
    EXPECT_NEAR(at(30, 5, 1), 1.0f, 1e-6);  // the copied pixels
    EXPECT_NEAR(at(31, 5, 0), 0.0f, 1e-6);
    EXPECT_NEAR(at(10, 29, 2), 1.0f, 1e-6);  // the blue line
    EXPECT_NEAR(at(35, 25, 0), 1.0f, 1e-6);  // white elsewhere
    EXPECT_EQ(Canvas::create(0, 5).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vs::io
