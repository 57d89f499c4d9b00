// libFuzzer target: scene JSON and ParaView presets. An input is a scene, optionally followed by
// a NUL byte and a preset file's bytes (JSON has no raw NUL, so nothing is lost by the split);
// the preset is written as preset.json beside the scene, so {"paraview": "preset.json"} reads
// it. Whatever parses must hold the invariants the renderer relies on (traps otherwise).
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>

#include "volstream/render/scene.h"
#include "volstream/render/transfer_function.h"

namespace {

using vs::render::Rgba;
using vs::render::TransferFunction;

void check(bool ok) {
    if (!ok) __builtin_trap();
}

/// This process's scratch folder (created once, removed at exit) for preset.json. Never freed:
/// the exit handler that removes the folder runs after static destructors would have.
const std::string& scratchDir() {
    static const std::string* dir = [] {
        const char* t = std::getenv("TMPDIR");
        auto* d = new std::string(std::string(t && *t ? t : "/tmp") + "/volstream-fuzz-scene-" +
                                  std::to_string(::getpid()));
        ::mkdir(d->c_str(), 0700);
        std::atexit([] {
            std::remove((scratchDir() + "/preset.json").c_str());
            ::rmdir(scratchDir().c_str());
        });
        return d;
    }();
    return *dir;
}

void writeFile(const std::string& path, const uint8_t* data, size_t size) {
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();  // the harness is broken, not the parser
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
}

bool unit(const Rgba& c) {
    for (float v : c)
        if (!(v >= 0.0f && v <= 1.0f)) return false;
    return true;
}

void exercise(const TransferFunction& tf) {
    const auto& pts = tf.points();
    check(!pts.empty());
    for (size_t i = 0; i < pts.size(); ++i) {
        check(std::isfinite(pts[i].value) && unit(pts[i].rgba));
        if (i) check(pts[i - 1].value <= pts[i].value);
        // Exact at a control point (the last of equal values: evaluation is right-continuous).
        if (i + 1 == pts.size() || pts[i + 1].value > pts[i].value) {
            const Rgba c = tf.evaluate(pts[i].value);
            for (int k = 0; k < 4; ++k) check(c[k] == pts[i].rgba[k]);
        }
    }
    const double lo = pts.front().value, hi = pts.back().value;
    for (double x : {lo, hi, 0.5 * lo + 0.5 * hi, std::nextafter(lo, -INFINITY),
                     std::nextafter(hi, INFINITY), -1e308, 1e308})
        check(unit(tf.evaluate(x)));
    const auto table = tf.sample(17, lo, hi);
    check(table.size() == 17);
    for (const Rgba& c : table) check(unit(c));
    const Rgba first = tf.evaluate(lo), last = tf.evaluate(hi);
    for (int k = 0; k < 4; ++k) check(table.front()[k] == first[k] && table.back()[k] == last[k]);
    // Outside the visible range alpha is 0.
    const auto [vlo, vhi] = tf.visibleRange();
    if (vlo <= vhi) {
        if (std::isfinite(vlo)) check(tf.evaluate(std::nextafter(vlo, -INFINITY))[3] == 0.0f);
        if (std::isfinite(vhi)) check(tf.evaluate(std::nextafter(vhi, INFINITY))[3] == 0.0f);
    } else {
        for (const auto& p : pts) check(p.rgba[3] == 0.0f);
    }
    auto copy = TransferFunction::fromPoints(pts);
    check(copy.ok() && copy->hash() == tf.hash());
}

void exercise(const vs::render::Scene& s) {
    check(!s.data.path.empty());
    if (s.data.range) check((*s.data.range)[0] <= (*s.data.range)[1]);
    check(s.data.time >= 0);
    const auto& c = s.camera;
    if (!c.autoFit) {
        check(c.orthographic ? c.orthoHeight > 0 : (c.fovDegrees > 0 && c.fovDegrees < 180));
        check(c.eye != c.center);
    }
    check(s.image.width >= 1 && s.image.width <= 16384);
    check(s.image.height >= 1 && s.image.height <= 16384);
    check(unit(s.image.background));
    check(s.level.level >= 0 && s.level.budgetMs > 0);
    for (const auto& iso : s.isosurfaces) check(std::isfinite(iso.value) && unit(iso.color));
    check(s.shading.shininess > 0);
    exercise(s.transferFunction);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    size_t split = 0;
    while (split < size && data[split] != 0) ++split;
    const std::string presetPath = scratchDir() + "/preset.json";
    const size_t presetAt = split < size ? split + 1 : size;
    writeFile(presetPath, data + presetAt, size - presetAt);

    const std::string sceneText(reinterpret_cast<const char*>(data), split);
    auto scene = vs::render::parseScene(sceneText, scratchDir(), "fuzz");
    if (scene.ok()) exercise(*scene);
    check(scene.ok() || !scene.status().message().empty());

    auto preset = vs::render::loadParaViewPreset(presetPath);
    if (preset.ok()) exercise(*preset);
    return 0;
}
