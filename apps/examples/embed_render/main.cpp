// Embedding volstream: build a small HYBON store from the application's own samples, then render
// it into the application's buffer while the camera orbits, the transfer function changes and the
// level drops for interaction — reading what each frame cost. Usage: embed_render [OUT_DIR]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "volstream/cl/context.h"
#include "volstream/hybon/builder.h"
#include "volstream/io/image_io.h"
#include "volstream/render/renderer.h"

namespace {

int fail(const vs::Status& s) {
    std::fprintf(stderr, "embed_render: %s\n", s.toString().c_str());
    return 1;
}

}  // namespace

int main(int argc, char** argv) {
    // Steadier frame times on PoCL's CPU device: pin its worker threads to cores, before the first
    // OpenCL call (the volstream tool does the same; docs/BENCHMARKS.md has the numbers).
    setenv("POCL_AFFINITY", "1", /*overwrite=*/0);
    const std::string dir = argc > 1 ? argv[1] : ".";
    // The application's data: two blobs in a 96 x 80 x 64 grid.
    const vs::Dims3 dims{96, 80, 64};
    std::vector<float> samples(size_t(dims.count()));
    for (int64_t z = 0; z < dims.z; ++z)
        for (int64_t y = 0; y < dims.y; ++y)
            for (int64_t x = 0; x < dims.x; ++x) {
                auto blob = [&](double cx, double cy, double cz, double r) {
                    const double d2 =
                        (x - cx) * (x - cx) + (y - cy) * (y - cy) + (z - cz) * (z - cz);
                    return std::exp(-d2 / (2 * r * r));
                };
                samples[size_t((z * dims.y + y) * dims.x + x)] =
                    float(blob(35, 40, 30, 14) + 0.7 * blob(65, 38, 34, 10));
            }

    auto ctx = vs::ClContext::create();
    if (!ctx.ok()) return fail(ctx.status());
    const std::string store = dir + "/embed_blobs.hybon";
    vs::SlabReader read = [&](int64_t z0, int64_t nz, float* out) {
        std::memcpy(out, samples.data() + size_t(z0 * dims.sliceCount()),
                    size_t(nz * dims.sliceCount()) * sizeof(float));
        return vs::Status::Ok();
    };
    auto built = vs::hybon::buildHybon(**ctx, dims, read, store, {});
    if (!built.ok()) return fail(built.status());

    auto renderer = vs::render::Renderer::create(**ctx);
    if (!renderer.ok()) return fail(renderer.status());
    vs::render::Renderer& r = **renderer;

    vs::render::Scene scene;
    scene.data.path = store;
    scene.image.width = 256;
    scene.image.height = 192;
    scene.image.background = {0.05f, 0.05f, 0.08f, 1.0f};
    auto tf = vs::render::TransferFunction::fromPoints({{0.05, {0.1f, 0.2f, 1.0f, 0.0f}},
                                                        {0.5, {0.2f, 0.9f, 0.4f, 0.03f}},
                                                        {1.0, {1.0f, 0.3f, 0.1f, 0.3f}}});
    if (!tf.ok()) return fail(tf.status());
    scene.transferFunction = *tf;
    scene.distribution = vs::render::Distribution::kGaussian;
    scene.isosurfaces = {{0.6, {1.0f, 1.0f, 1.0f, 0.35f}}};
    if (vs::Status s = r.setScene(scene); !s.ok()) return fail(s);

    std::vector<uint8_t> rgba(size_t(scene.image.width) * scene.image.height * 4);
    std::vector<float> linear(rgba.size());
    const vs::render::Camera home =
        vs::render::fitCamera(r.dims(), {1, 1, 1}, {0, 0, 0}, 256.0 / 192.0);
    for (int frame = 0; frame < 4; ++frame) {
        vs::render::Camera cam = home;
        const double a = frame * 0.4;  // orbit about z
        const double ex = cam.eye[0] - cam.center[0], ey = cam.eye[1] - cam.center[1];
        cam.eye[0] = cam.center[0] + ex * std::cos(a) - ey * std::sin(a);
        cam.eye[1] = cam.center[1] + ex * std::sin(a) + ey * std::cos(a);
        if (vs::Status s = r.setCamera(cam); !s.ok()) return fail(s);
        vs::render::LevelChoice level;
        level.level = frame == 3 ? 0 : 1;  // coarse while moving, fine when it stops
        if (vs::Status s = r.setLevel(level); !s.ok()) return fail(s);
        auto st = r.render(linear.data());
        if (!st.ok()) return fail(st.status());
        std::printf("frame %d: level %u %s, %.1f ms, %lld bricks, %lld splats, %lld tiles reused\n",
                    frame, st->level, st->distribution.c_str(), st->frameMs,
                    (long long)st->bricksVisited, (long long)st->splats,
                    (long long)st->tilesReused);
        const std::string png = dir + "/embed_frame" + std::to_string(frame) + ".png";
        if (vs::Status s =
                vs::io::writeRgbaImage(png, scene.image.width, scene.image.height, linear.data());
            !s.ok())
            return fail(s);
    }
    // Same view again: every tile comes from the cache.
    auto again = r.renderRgba8(rgba.data());
    if (!again.ok()) return fail(again.status());
    std::printf("repeat: %lld tiles reused of %lld, %.1f ms\n", (long long)again->tilesReused,
                (long long)again->bricksVisited, again->frameMs);
    return again->tilesReused == again->bricksVisited && again->bricksVisited > 0 ? 0 : 1;
}
