// Frame statistics: what a frame ran and cost, filled in as its last phase (the cache and memory
// after the frame let go of its tiles: Impl::render), and the --stats JSON.
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "renderer_impl.h"

namespace vs::render {

void Renderer::Impl::finishStats(const Frame& fr, FrameStats& st) {
    st.kernelsBuilt.assign(kernelsBuilt.begin(), kernelsBuilt.end());
    st.camera = fr.camera;
    st.time = source->time();
    st.updateMs = source->takeUpdateMs();
    st.frameMs = msSince(fr.start);
}

std::string FrameStats::toJson() const {
    nlohmann::ordered_json j;
    j["frame_ms"] = frameMs;
    j["level"] = level;
    j["level_choice"] = levelChoice;
    j["distribution"] = distribution;
    j["method"] = method;
    j["method_choice"] = methodChoice;
    j["method_cost_ns"] = {{"splat", methodCostNs[0]}, {"raymarch", methodCostNs[1]}};
    j["opacity_floor"] = opacityFloor;
    j["device"] = device;
    j["pocl_affinity"] =
        poclAffinity.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json(poclAffinity);
    j["passes"] = passes;
    j["pass_ms"] = passMs;
    j["kernels_built"] = kernelsBuilt;
    j["bricks_total"] = bricksTotal;
    j["bricks_visited"] = bricksVisited;
    j["bricks_skipped"] = bricksSkipped;
    j["bricks_empty"] = bricksEmpty;
    j["bricks_culled"] = bricksCulled;
    j["tiles_rendered"] = tilesRendered;
    j["tiles_reused"] = tilesReused;
    j["splats"] = splats;
    j["bytes_read"] = bytesRead;
    j["storage_bytes_read"] = storageBytesRead;
    j["tile_bytes"] = tileBytes;
    j["tile_bytes_held"] = tileBytesHeld;
    j["memory_peak"] = memoryPeak;
    j["time"] = time;
    j["update_ms"] = updateMs;
    if (rmseVsReference >= 0) j["rmse_vs_reference"] = rmseVsReference;
    if (processPeakRss > 0) j["process_peak_rss"] = processPeakRss;
    if (!frameMsEach.empty()) j["frame_ms_each"] = frameMsEach;
    nlohmann::ordered_json cam;
    cam["eye"] = camera.eye;
    cam["center"] = camera.center;
    cam["up"] = camera.up;
    if (camera.orthographic)
        cam["ortho_height"] = camera.orthoHeight;
    else
        cam["fov"] = camera.fovDegrees;
    j["camera"] = cam;
    j["cache"] = {{"hits", cache.hits},
                  {"misses", cache.misses},
                  {"evictions", cache.evictions},
                  {"resident_bytes", cache.residentBytes},
                  {"budget_bytes", cache.budgetBytes}};
    j["memory"] = {{"budget", memory.budget},          {"total", memory.total()},
                   {"pool_budget", memory.poolBudget}, {"pool", memory.pool},
                   {"spare_tiles", memory.spareTiles}, {"cell_classes", memory.cellClasses},
                   {"staging", memory.staging},        {"device", memory.device},
                   {"source", memory.source}};
    return j.dump(2) + "\n";
}

}  // namespace vs::render
