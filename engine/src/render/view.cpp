// The view phase of a frame: camera, level space, kernel frame parameters, screen rectangles and
// the bricks' visibility order (see view.h).
#include "view.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>

#include "volstream/async/brick.h"

namespace vs::render {

uint64_t hashMix(uint64_t h, uint64_t v) { return mixBits64(h ^ (v + 0x9e3779b97f4a7c15ull)); }
uint64_t hashDouble(uint64_t h, double v) {
    uint64_t bits;
    std::memcpy(&bits, &v, sizeof bits);
    return hashMix(h, bits);
}

glm::dvec3 View::project(const Vec3& w) const {
    const Vec3 r = w - eye;
    const double depth = glm::dot(r, fwd);
    double a, b;
    if (ortho) {
        a = glm::dot(r, right) / halfW;
        b = glm::dot(r, up) / halfH;
    } else {
        a = glm::dot(r, right) / (depth * tanX);
        b = glm::dot(r, up) / (depth * tanY);
    }
    return {(a + 1.0) * width / 2.0 - 0.5, (1.0 - b) * height / 2.0 - 0.5, depth};
}

View makeView(const Camera& c, int width, int height) {
    View v;
    v.eye = vec(c.eye);
    v.fwd = glm::normalize(vec(c.center) - v.eye);
    v.right = glm::normalize(glm::cross(v.fwd, vec(c.up)));
    v.up = glm::cross(v.right, v.fwd);
    v.ortho = c.orthographic;
    v.width = width;
    v.height = height;
    const double aspect = double(width) / double(height);
    v.tanY = std::tan(c.fovDegrees * M_PI / 360.0);
    v.tanX = v.tanY * aspect;
    v.halfH = c.orthoHeight / 2.0;
    v.halfW = v.halfH * aspect;
    return v;
}

bool screenRect(const View& view, const LevelSpace& space, const Vec3& lo, const Vec3& hi,
                int rect[4]) {
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    bool behind = false;
    for (int c = 0; c < 8; ++c) {
        const Vec3 p{(c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z};
        const glm::dvec3 q = view.project(space.toWorld(p));
        if (!view.ortho && q.z <= 1e-9) behind = true;
        x0 = std::min(x0, q.x), x1 = std::max(x1, q.x);
        y0 = std::min(y0, q.y), y1 = std::max(y1, q.y);
    }
    const int W = view.width, H = view.height;
    int rx0 = 0, ry0 = 0, rx1 = W, ry1 = H;
    if (!behind) {
        // Corners just in front of the eye project far outside the image: clamp before the
        // conversion to int, which would overflow.
        const auto px = [](double v, int size) { return std::clamp(v, -4.0, double(size) + 4.0); };
        rx0 = std::max(0, int(std::floor(px(x0, W))) - 1);
        ry0 = std::max(0, int(std::floor(px(y0, H))) - 1);
        rx1 = std::min(W, int(std::ceil(px(x1, W))) + 2);
        ry1 = std::min(H, int(std::ceil(px(y1, H))) + 2);
    }
    rect[0] = rx0, rect[1] = ry0, rect[2] = std::max(0, rx1 - rx0),
    rect[3] = std::max(0, ry1 - ry0);
    return rx1 > rx0 && ry1 > ry0;
}

Result<VsRenderFrame> frameParameters(const Scene& scene, const View& view, const LevelSpace& space,
                                      const Dims3& ld, std::pair<double, double> range,
                                      bool gaussian, bool occlusion, uint32_t tfSize,
                                      uint32_t muSize, uint32_t sigmaSize) {
    if (scene.isosurfaces.size() > VS_RENDER_MAX_ISO)
        return invalidArgument("render: at most " + std::to_string(VS_RENDER_MAX_ISO) +
                               " isosurfaces");
    const auto [vmin, vmax] = range;
    const double l0 = std::min({space.spacing.x, space.spacing.y, space.spacing.z});
    VsRenderFrame f{};
    auto put = [](float* dst, const Vec3& v) {
        dst[0] = float(v.x), dst[1] = float(v.y), dst[2] = float(v.z), dst[3] = 0.0f;
    };
    put(f.origin, space.toVoxel(view.eye));
    put(f.forward, space.dirToVoxel(view.fwd));
    f.worldPerT[0] = float(1.0 / (l0 * l0));
    if (view.ortho) {
        put(f.right, space.dirToVoxel(view.right * view.halfW));
        put(f.up, space.dirToVoxel(view.up * view.halfH));
        f.flags |= VS_RENDER_ORTHO;
    } else {
        put(f.right, space.dirToVoxel(view.right * view.tanX));
        put(f.up, space.dirToVoxel(view.up * view.tanY));
        f.worldPerT[1] = float(view.tanX * view.tanX / (l0 * l0));
        f.worldPerT[2] = float(view.tanY * view.tanY / (l0 * l0));
    }
    const Vec3 light = glm::normalize(space.dirToVoxel(-vec(scene.shading.lightDirection)));
    put(f.lightDir, light);
    f.dims[0] = int32_t(ld.x), f.dims[1] = int32_t(ld.y), f.dims[2] = int32_t(ld.z);
    f.width = uint32_t(view.width), f.height = uint32_t(view.height);
    if (gaussian) f.flags |= VS_RENDER_GAUSSIAN;
    if (occlusion) f.flags |= VS_RENDER_OCCLUSION;
    f.valueMin = float(vmin);
    f.valueMax = float(vmax > vmin ? vmax : vmin + 1.0);
    f.tfSize = tfSize;
    f.muSize = muSize;
    f.sigmaSize = sigmaSize;
    f.sigmaMax = float(vmax - vmin) / 2.0f;
    if (!(f.sigmaMax > 0.0f)) f.sigmaMax = 1.0f;
    f.ambient = scene.shading.ambient, f.diffuse = scene.shading.diffuse;
    f.specular = scene.shading.specular, f.shininess = scene.shading.shininess;
    f.opacityFloor = float(scene.opacityFloor);
    f.isoCount = uint32_t(scene.isosurfaces.size());
    for (size_t i = 0; i < scene.isosurfaces.size(); ++i) {
        const Isosurface& s = scene.isosurfaces[i];
        f.isoValue[i] = float(s.value);
        for (int c = 0; c < 3; ++c) f.isoColor[4 * i + c] = s.color[c] * s.color[3];
        f.isoColor[4 * i + 3] = s.color[3];
    }
    return f;
}

uint64_t viewIdentity(const Scene& scene, const VsRenderFrame& f, uint32_t level,
                      uint64_t tfIdentity) {
    const bool shade = scene.shading.enabled;
    uint64_t h = hashMix(0x5eed, level);
    for (const float* a : {f.origin, f.forward, f.right, f.up, f.worldPerT, f.lightDir})
        for (int i = 0; i < 3; ++i) h = hashDouble(h, a[i]);
    h = hashMix(hashMix(hashMix(h, uint64_t(f.width) << 32 | uint64_t(f.height)), f.flags),
                uint64_t(shade));
    h = hashDouble(hashMix(h, tfIdentity), f.opacityFloor);
    for (const Isosurface& s : scene.isosurfaces) {
        h = hashDouble(h, s.value);
        for (float c : s.color) h = hashDouble(h, c);
    }
    if (shade) {
        for (double c : scene.shading.lightDirection) h = hashDouble(h, c);
        for (float c : {f.ambient, f.diffuse, f.specular, f.shininess}) h = hashDouble(h, c);
    }
    return h;
}

std::vector<size_t> visibilityOrder(const View& view, const LevelSpace& space, uint32_t B,
                                    const std::vector<std::array<int64_t, 3>>& cells,
                                    std::vector<std::array<int64_t, 3>>& keys) {
    // Per axis, the slabs on the far side of the eye's slab first (lower ones ascending, upper
    // ones descending), the eye's own slab last; nested with the axis the view looks along most
    // outermost, then the other two (a kd-tree over the grid planes, each split valid in any
    // nesting).
    const Vec3 eyeVoxel = space.toVoxel(view.eye);
    const Vec3 fwdVoxel = space.dirToVoxel(view.fwd);
    auto axisKey = [&](int a, int64_t idx) -> int64_t {
        int64_t e;
        if (view.ortho)
            e = fwdVoxel[a] > 0 ? std::numeric_limits<int32_t>::min()
                                : std::numeric_limits<int32_t>::max();
        else
            e = int64_t(std::floor(eyeVoxel[a] / double(B)));
        if (idx < e) return idx;                       // ascending, first
        if (idx > e) return (int64_t(1) << 40) - idx;  // descending, after
        return int64_t(1) << 41;                       // the eye's slab last
    };
    const Vec3 af = glm::abs(fwdVoxel);
    const int outer = af.x >= af.y && af.x >= af.z ? 0 : (af.y >= af.z ? 1 : 2);
    const int mid = (outer + 1) % 3, inner = (outer + 2) % 3;
    std::vector<size_t> order(cells.size());
    std::iota(order.begin(), order.end(), size_t(0));
    keys.resize(cells.size());
    for (size_t i = 0; i < cells.size(); ++i)
        keys[i] = {axisKey(outer, cells[i][size_t(outer)]), axisKey(mid, cells[i][size_t(mid)]),
                   axisKey(inner, cells[i][size_t(inner)])};
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return keys[a] < keys[b]; });
    return order;
}

}  // namespace vs::render
