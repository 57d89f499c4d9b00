// A distributed frame (issue 19): every rank of a communicator draws its slab of the level's
// bricks with its own render::Renderer over a transparent background, IceT blends the images in
// view order, and rank 0 gets the image over the scene's background. The CLI's `mpirun volstream
// render` and the embedding APIs (C++, and Python with an mpi4py communicator) draw through it.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/distributed/mpi.h"
#include "volstream/render/renderer.h"

namespace vs::dist {

/// One distributed frame: rank 0's stats with the drawing counts summed over the ranks, and
/// what each rank did.
struct DistributedFrameStats {
    render::FrameStats stats;  ///< rank 0's, bricks / splats / tiles / bytes summed over ranks
    int ranks = 1;
    int splitAxis = 2;       ///< the brick-grid axis the slabs split (0 x, 1 y, 2 z)
    std::string composite;   ///< IceT's strategy names
    double compositeMs = 0;  ///< this rank's icetCompositeImage
    std::vector<double> rankRenderMs, rankCompositeMs;
    std::vector<uint64_t> rankBricksVisited, rankSplats, rankBytesRead;
    std::vector<uint64_t> rankSourceBytes;  ///< what each rank's source holds (a DTHT field)
    std::vector<std::array<int64_t, 2>> rankBrickLayers;  ///< [lo, hi) along splitAxis
    /// The stats JSON (FrameStats::toJson) with an "mpi" object of the per-rank numbers.
    std::string toJson() const;
};

/// Draws frames of `renderer` across the ranks of `comm`. Every rank makes the same calls in
/// the same order (collective); the scenes must agree (data, camera, image, transfer function,
/// level, mode), which every frame checks before drawing. The scene's level must be fixed.
class DistributedRender {
  public:
    /// Collective. Takes over the renderer's image background: the ranks draw over a
    /// transparent one, and rank 0 lays the scene's under the blended image (a scene set on the
    /// renderer later is taken over the same way at the next frame). `renderer` must outlive
    /// this.
    static Result<std::unique_ptr<DistributedRender>> attach(const Comm& comm,
                                                             render::Renderer& renderer);
    ~DistributedRender();

    /// Collective: one frame. On rank 0, `rgba` (width * height * 4 floats) gets the blended
    /// image over the background, premultiplied or straight; on the others it is left as it
    /// was. Errors are the same on every rank, naming the rank that failed first.
    Result<DistributedFrameStats> render(float* rgba, render::Renderer::Alpha alpha);
    /// Forgets every rank's cached tiles (render --cold).
    void dropTiles();

    const Comm& comm() const { return m_comm; }
    /// The background the scene asked for (the renderer's own is transparent while attached).
    const std::array<float, 4>& background() const { return m_background; }

  private:
    DistributedRender(const Comm& comm, render::Renderer& renderer)
        : m_comm(comm), m_renderer(renderer) {}
    Comm m_comm;
    render::Renderer& m_renderer;
    std::array<float, 4> m_background{0, 0, 0, 0};
    std::vector<float> m_mine, m_blended;
};

/// A digest of what a scene draws (data path, camera, image, transfer function, level, mode,
/// isosurfaces, shading, floor, DTHT step and range): ranks whose digests differ disagree.
uint64_t sceneDigest(const render::Scene& scene);

}  // namespace vs::dist
