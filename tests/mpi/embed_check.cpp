// The C++ embedding API with the application's own communicator (issue 19), run under mpirun by
// ctest -L mpi (tests/mpi/CMakeLists.txt): the application initialises MPI itself and splits
// MPI_COMM_WORLD in two; each half draws the same scene distributed over its own communicator
// (dist::Comm::fromMpi, dist::DistributedRender), and its rank 0 compares the image with one
// process' (RMSE below 1e-3). A rank whose scene differs makes every rank of its half refuse the
// frame, naming it. Exits non-zero on any failure, on every rank.
#include <mpi.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "volstream/cl/context.h"
#include "volstream/distributed/mpi.h"
#include "volstream/distributed/render.h"
#include "volstream/hybon/builder.h"
#include "volstream/render/renderer.h"

namespace {

bool allOk(bool ok, MPI_Comm comm) {
    int mine = ok ? 1 : 0, all = 0;
    MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, comm);
    return all == 1;
}

int finish(int rc) {
    MPI_Finalize();
    return rc;
}

}  // namespace

int main(int argc, char** argv) {
    int provided = 0;
    MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
    int worldRank = 0, worldSize = 1;
    MPI_Comm_rank(MPI_COMM_WORLD, &worldRank);
    MPI_Comm_size(MPI_COMM_WORLD, &worldSize);
    auto fail = [&](const std::string& what) {
        std::fprintf(stderr, "embed_check: world rank %d: %s\n", worldRank, what.c_str());
        return false;
    };
    const std::string dir = argc > 1 ? argv[1] : "/tmp";
    const std::string store = dir + "/embed_check_" + std::to_string(worldSize) + ".hybon";

    auto ctx = vs::ClContext::create();
    bool ok = ctx.ok() || fail(ctx.status().toString());
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);
    // World rank 0 builds the store the others then open.
    if (worldRank == 0) {
        const vs::Dims3 d{48, 40, 36};
        std::vector<float> v(size_t(d.count()));
        for (int64_t z = 0; z < d.z; ++z)
            for (int64_t y = 0; y < d.y; ++y)
                for (int64_t x = 0; x < d.x; ++x)
                    v[size_t((z * d.y + y) * d.x + x)] =
                        float(std::exp(-((x - 20.0) * (x - 20.0) + (y - 22.0) * (y - 22.0) +
                                         (z - 17.0) * (z - 17.0)) /
                                       180.0) +
                              0.1 * std::sin(0.4 * x) * std::cos(0.3 * y));
        vs::hybon::BuildOptions o;
        o.brickSize = 8;
        auto built = vs::hybon::buildHybon(
            **ctx, d,
            [&](int64_t z0, int64_t nz, float* out) {
                std::memcpy(out, v.data() + size_t(z0 * d.sliceCount()),
                            size_t(nz * d.sliceCount()) * sizeof(float));
                return vs::Status::Ok();
            },
            store, o);
        ok = built.ok() || fail(built.status().toString());
    }
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);

    // The application's own communicator: the world in two halves (even and odd ranks).
    MPI_Comm half;
    MPI_Comm_split(MPI_COMM_WORLD, worldRank % 2, worldRank, &half);
    auto comm = vs::dist::Comm::fromMpi(&half);
    ok = comm.ok() || fail(comm.status().toString());
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);

    vs::render::Scene scene;
    scene.data.path = store;
    scene.camera.autoFit = true;
    scene.image.width = 64;
    scene.image.height = 48;
    scene.image.background = {0.1f, 0.1f, 0.2f, 1.0f};
    scene.transferFunction = *vs::render::TransferFunction::fromPoints(
        {{0.0, {0, 0, 1, 0}}, {0.4, {0, 1, 0, 0.05f}}, {1.1, {1, 0, 0, 0.4f}}});
    scene.isosurfaces = {{0.6, {1, 1, 1, 0.4f}}};
    scene.level.level = 1;
    auto single = vs::render::Renderer::create(**ctx);
    auto mine = vs::render::Renderer::create(**ctx);
    ok = (single.ok() && mine.ok() && (*single)->setScene(scene).ok() &&
          (*mine)->setScene(scene).ok()) ||
         fail("opening the scene");
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);
    auto d = vs::dist::DistributedRender::attach(*comm, **mine);
    ok = d.ok() || fail(d.status().toString());
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);

    const size_t n = size_t(scene.image.width) * scene.image.height * 4;
    std::vector<float> want(n), got(n, -1.0f);
    auto st = (*d)->render(got.data(), vs::render::Renderer::Alpha::kPremultiplied);
    ok = st.ok() || fail(st.status().toString());
    if (ok && comm->rank() == 0) {
        ok = (*single)->render(want.data()).ok() || fail("the single-process frame");
        double sum = 0;
        for (size_t i = 0; i < n; ++i) sum += (got[i] - want[i]) * (got[i] - want[i]);
        const double rmse = std::sqrt(sum / double(n));
        ok = ok && (rmse < 1e-3 || fail("RMSE " + std::to_string(rmse) + " against one process"));
        ok = ok && (st->ranks == comm->size() || fail("stats name another rank count"));
    }
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);

    // A half's last rank draws another camera: its half refuses the frame, naming that rank.
    if (comm->size() > 1) {
        if (comm->rank() == comm->size() - 1) {
            vs::render::Camera c = (*mine)->scene().camera;
            c.autoFit = false;
            c.eye = {-80, 20, 18};
            c.center = {24, 20, 18};
            ok = (*mine)->setCamera(c).ok() || fail("setCamera");
        }
        auto refused = (*d)->render(got.data(), vs::render::Renderer::Alpha::kPremultiplied);
        const std::string want = "rank " + std::to_string(comm->size() - 1) + " has another scene";
        ok = ok && ((!refused.ok() && refused.status().message().find(want) != std::string::npos) ||
                    fail("expected a refusal naming the rank, got " +
                         (refused.ok() ? std::string("a frame") : refused.status().toString())));
    }
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);

    // A scene set on the renderer after attach(), with its own background: taken over at the
    // next frame, the image still equals one process' (the background laid under it once).
    {
        vs::render::Scene s2 = scene;
        s2.image.background = {0.3f, 0.2f, 0.1f, 1.0f};
        ok = (*mine)->setScene(s2).ok() && (*single)->setScene(s2).ok();
        auto again = (*d)->render(got.data(), vs::render::Renderer::Alpha::kPremultiplied);
        ok = ok && (again.ok() || fail(again.status().toString()));
        if (ok && comm->rank() == 0) {
            ok = (*single)->render(want.data()).ok();
            double sum = 0;
            for (size_t i = 0; i < n; ++i) sum += (got[i] - want[i]) * (got[i] - want[i]);
            const double rmse = std::sqrt(sum / double(n));
            ok = ok && (rmse < 1e-3 || fail("after setScene: RMSE " + std::to_string(rmse)));
        }
    }
    if (!allOk(ok, MPI_COMM_WORLD)) return finish(1);
    d->reset();
    MPI_Comm_free(&half);
    if (worldRank == 0) std::printf("embed_check: ok on %d ranks (two halves)\n", worldSize);
    return finish(0);
}
