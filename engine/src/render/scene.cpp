// Scene JSON (docs/SCENE.md) and ParaView colormap presets: one strict JSON reader (duplicate
// keys, deep nesting and overflowing numbers refused, errors with byte positions) and the
// validation of every key, with messages that name the key at fault.
#include "volstream/render/scene.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <memory>
#include <new>
#include <nlohmann/json.hpp>
#include <string_view>
#include <unordered_set>
#include <utility>

#include "volstream/core/byte_size.h"

namespace vs::render {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr size_t kMaxFileBytes = size_t(16) << 20;
// Scenes and presets are a few levels deep; the limit keeps hostile input from building deep
// trees (each level costs a frame here and in nlohmann's destructor).
constexpr size_t kMaxDepth = 32;
constexpr int kMaxImageSize = 16384;
constexpr int64_t kMaxLevel = 63;  // levels halve an int64 extent until it is 1
constexpr double kInf = std::numeric_limits<double>::infinity();

/// `s` fit for a one-line message: control bytes (and with `ascii`, bytes >= 0x80, which a
/// parse error may quote from invalid UTF-8) as \xNN, at most `limit` characters.
std::string printable(std::string_view s, bool ascii = false, size_t limit = 80) {
    std::string out;
    for (unsigned char ch : s) {
        if (out.size() >= limit) {
            out += "...";
            break;
        }
        if (ch < 0x20 || ch == 0x7f || (ascii && ch >= 0x80)) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\x%02x", ch);
            out += buf;
        } else {
            out += char(ch);
        }
    }
    return out;
}

std::string formatNumber(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", v);
    return buf;
}

// --- Strict JSON reader ---------------------------------------------------------------------

/// Builds the document like nlohmann's own DOM parser, but refuses duplicate keys (nlohmann
/// keeps the last silently, so a repeated "fov" would pass unnoticed) and nesting deeper than
/// kMaxDepth, and keeps the first error's message instead of throwing.
class StrictSax final : public nlohmann::json_sax<json> {
  public:
    json& root() { return m_root; }
    /// The first problem, empty while there is none.
    const std::string& error() const { return m_error; }

    bool null() override { return add(json(nullptr)); }
    bool boolean(bool v) override { return add(json(v)); }
    bool number_integer(number_integer_t v) override { return add(json(v)); }
    bool number_unsigned(number_unsigned_t v) override { return add(json(v)); }
    bool number_float(number_float_t v, const string_t&) override { return add(json(v)); }
    bool string(string_t& v) override { return add(json(std::move(v))); }
    bool binary(binary_t& v) override { return add(json::binary(v)); }
    bool start_object(std::size_t) override { return open(json::object()); }
    bool start_array(std::size_t) override { return open(json::array()); }
    bool end_object() override { return close(); }
    bool end_array() override { return close(); }
    bool key(string_t& k) override {
        Frame& f = m_frames.back();
        if (!f.keys.insert(k).second) {
            const std::string p = path();
            m_error = "key '" + printable(p.empty() ? k : p + "." + k) + "': duplicate key";
            return false;
        }
        f.key = std::move(k);
        return true;
    }
    bool parse_error(std::size_t position, const std::string&,
                     const nlohmann::detail::exception& ex) override {
        // "[json.exception.parse_error.101] parse error at line 1, column 9: syntax error ..."
        std::string m = ex.what();
        if (!m.empty() && m[0] == '[') {
            const size_t end = m.find("] ");
            if (end != std::string::npos) m.erase(0, end + 2);
        }
        const std::string_view prefix = "parse error at ";
        std::string where = "invalid JSON at byte " + std::to_string(position);
        if (m.compare(0, prefix.size(), prefix) == 0)
            m_error = where + ", " + printable(m.substr(prefix.size()), true, 200);
        else
            m_error = where + ": " + printable(m, true, 200);
        return false;
    }

  private:
    struct Frame {
        json* value;
        std::string key;   ///< objects: the key of the value being read
        size_t count = 0;  ///< arrays: elements so far
        std::unordered_set<std::string> keys;
    };

    /// The path of the value being read, "camera.eye[2]" style.
    std::string path() const {
        std::string p;
        for (size_t i = 0; i + 1 < m_frames.size(); ++i) {
            const Frame& f = m_frames[i];
            if (f.value->is_array())
                p += "[" + std::to_string(f.count - 1) + "]";
            else
                p += (p.empty() ? "" : ".") + f.key;
        }
        return p;
    }

    json* place(json&& v) {
        if (m_frames.empty()) {
            m_root = std::move(v);
            return &m_root;
        }
        Frame& f = m_frames.back();
        if (f.value->is_array()) {
            f.value->push_back(std::move(v));
            ++f.count;
            return &f.value->back();
        }
        json& slot = (*f.value)[f.key];
        slot = std::move(v);
        return &slot;
    }
    bool add(json&& v) {
        place(std::move(v));
        return true;
    }
    bool open(json&& v) {
        if (m_frames.size() >= kMaxDepth) {
            m_error = "JSON nested deeper than " + std::to_string(kMaxDepth) + " levels";
            return false;
        }
        // Pointers into the parent stay valid: a container only grows while it is the top.
        m_frames.push_back(Frame{place(std::move(v))});
        return true;
    }
    bool close() {
        m_frames.pop_back();
        return true;
    }

    json m_root;
    std::string m_error;
    std::vector<Frame> m_frames;
};

Result<json> parseJson(const std::string& text, const std::string& what) {
    StrictSax sax;
    const bool ok = json::sax_parse(text.begin(), text.end(), &sax);
    if (!ok || !sax.error().empty())
        return invalidArgument(what + ": " + (sax.error().empty() ? "invalid JSON" : sax.error()));
    return std::move(sax.root());
}

/// Reads a whole text file of at most kMaxFileBytes; reads bounded, so a file that grows while
/// it is read is still refused rather than read to any size.
Result<std::string> readTextFile(const std::string& path, const char* kind) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (ec || !fs::exists(st)) return notFound(path + ": no such " + kind + " file");
    if (fs::is_directory(st)) return invalidArgument(path + ": is a directory, not a " + kind);
    std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
    if (!f) return ioError(path + ": cannot open: " + std::strerror(errno));
    std::string text;
    char buf[1 << 16];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f.get())) > 0) {
        if (text.size() + n > kMaxFileBytes)
            return resourceExhausted(path + ": larger than 16 MiB: refused as a " + kind);
        text.append(buf, n);
    }
    if (std::ferror(f.get())) return ioError(path + ": read failed: " + std::strerror(errno));
    return text;
}

// --- Typed access with key paths ------------------------------------------------------------

std::string child(const std::string& parent, const std::string& key) {
    return parent.empty() ? key : parent + "." + key;
}
std::string element(const std::string& parent, size_t i) {
    return parent + "[" + std::to_string(i) + "]";
}

/// An interval of allowed numbers, said the way messages say it.
struct Range {
    double lo = -kInf, hi = kInf;
    bool loOpen = false, hiOpen = false;

    bool contains(double v) const {
        return std::isfinite(v) && (loOpen ? v > lo : v >= lo) && (hiOpen ? v < hi : v <= hi);
    }
    std::string describe() const {
        if (lo == -kInf && hi == kInf) return "a finite number";
        if (hi == kInf)
            return std::string("a number ") + (loOpen ? "> " : ">= ") + formatNumber(lo);
        if (lo == -kInf)
            return std::string("a number ") + (hiOpen ? "< " : "<= ") + formatNumber(hi);
        return std::string("a number in ") + (loOpen ? "(" : "[") + formatNumber(lo) + ", " +
               formatNumber(hi) + (hiOpen ? ")" : "]");
    }
};
constexpr Range kFinite{};
constexpr Range kUnit{0.0, 1.0};
constexpr Range kPositive{0.0, kInf, true, false};

class Reader {
  public:
    Reader(std::string what, std::string baseDir)
        : m_what(std::move(what)), m_baseDir(std::move(baseDir)) {}

    const std::string& what() const { return m_what; }

    Status fail(const std::string& key, const std::string& problem,
                StatusCode code = StatusCode::kInvalidArgument) const {
        return Status(code, m_what + ": key '" + printable(key) + "': " + problem);
    }

    /// Every key of `obj` must be one of `allowed`: a typo is an error, not a silent default.
    Status checkKeys(const json& obj, const std::string& key,
                     std::initializer_list<std::string_view> allowed) const {
        for (const auto& item : obj.items()) {
            if (std::find(allowed.begin(), allowed.end(), item.key()) != allowed.end()) continue;
            std::string list;
            for (std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
            return fail(child(key, item.key()),
                        "unknown key; " + (key.empty() ? std::string("a scene") : "'" + key + "'") +
                            " takes " + list);
        }
        return Status::Ok();
    }

    Status requireObject(const json& j, const std::string& key) const {
        if (!j.is_object()) return fail(key, "must be an object");
        return Status::Ok();
    }

    Result<double> number(const json& j, const std::string& key, const Range& r) const {
        if (!j.is_number() || !r.contains(j.get<double>()))
            return fail(key, "must be " + r.describe());
        return j.get<double>();
    }

    /// Integers; a float with an integral value (512.0, as some writers print) passes too.
    Result<int64_t> integer(const json& j, const std::string& key, int64_t lo, int64_t hi) const {
        const std::string want =
            hi == std::numeric_limits<int64_t>::max()
                ? "an integer >= " + std::to_string(lo)
                : "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
        int64_t v = 0;
        if (j.is_number_unsigned()) {
            const uint64_t u = j.get<uint64_t>();
            if (u > uint64_t(std::numeric_limits<int64_t>::max()))
                return fail(key, "must be " + want);
            v = int64_t(u);
        } else if (j.is_number_integer()) {
            v = j.get<int64_t>();
        } else if (j.is_number_float()) {
            const double d = j.get<double>();
            // 2^63 is the first double past int64; below it the cast is exact for integers.
            if (!(std::isfinite(d) && std::trunc(d) == d && d >= -9.2233720368547758e18 &&
                  d < 9.2233720368547758e18))
                return fail(key, "must be " + want);
            v = int64_t(d);
        } else {
            return fail(key, "must be " + want);
        }
        if (v < lo || v > hi) return fail(key, "must be " + want);
        return v;
    }

    template <size_t N>
    Result<std::array<double, N>> numbers(const json& j, const std::string& key, const Range& r,
                                          const char* shape) const {
        if (!j.is_array() || j.size() != N) return fail(key, std::string("must be ") + shape);
        std::array<double, N> out{};
        for (size_t i = 0; i < N; ++i) {
            VS_ASSIGN_OR_RETURN(out[i], number(j[i], element(key, i), r));
        }
        return out;
    }

    Result<Rgba> color(const json& j, const std::string& key) const {
        VS_ASSIGN_OR_RETURN(auto c,
                            (numbers<4>(j, key, kUnit, "[r, g, b, a] with each in [0, 1]")));
        return Rgba{float(c[0]), float(c[1]), float(c[2]), float(c[3])};
    }

    Result<bool> boolean(const json& j, const std::string& key) const {
        if (!j.is_boolean()) return fail(key, "must be true or false");
        return j.get<bool>();
    }

    Result<std::string> text(const json& j, const std::string& key) const {
        if (!j.is_string()) return fail(key, "must be a string");
        return j.get<std::string>();
    }

    /// A non-empty path string, resolved against the scene's folder when relative.
    Result<std::string> path(const json& j, const std::string& key) const {
        VS_ASSIGN_OR_RETURN(std::string p, text(j, key));
        if (p.empty()) return fail(key, "must be a non-empty path");
        if (p.find('\0') != std::string::npos) return fail(key, "must not contain a NUL character");
        const fs::path fp(p);
        if (fp.is_absolute() || m_baseDir.empty()) return p;
        return (fs::path(m_baseDir) / fp).string();
    }

  private:
    std::string m_what;
    std::string m_baseDir;
};

/// Unit vector of `v` (scaled by its largest component first, so huge coordinates do not
/// overflow); false when v is zero or not finite.
bool normalized(const std::array<double, 3>& v, std::array<double, 3>* out) {
    double m = 0.0;
    for (double c : v) m = std::max(m, std::fabs(c));
    if (!(m > 0.0) || !std::isfinite(m)) return false;
    double len2 = 0.0;
    for (size_t i = 0; i < 3; ++i) {
        (*out)[i] = v[i] / m;
        len2 += (*out)[i] * (*out)[i];
    }
    const double len = std::sqrt(len2);
    for (double& c : *out) c /= len;
    return true;
}

// --- Sections -------------------------------------------------------------------------------

Result<SceneData> parseData(const Reader& r, const json& j) {
    SceneData d;
    const std::string key = "data";
    if (j.is_string()) {
        VS_ASSIGN_OR_RETURN(d.path, r.path(j, key));
        const std::string_view p = d.path;
        if (p.size() >= 5 && p.substr(p.size() - 5) == ".dtht")
            return r.fail(key, "a .dtht store is named as {\"dtht\": path, \"time\": t}");
        d.kind = SceneData::Kind::kHybon;
        return d;
    }
    if (!j.is_object())
        return r.fail(key,
                      "must be a path (a .hybon store) or {\"dtht\": path, \"time\": t, "
                      "\"range\": [lo, hi]}");
    VS_RETURN_IF_ERROR(r.checkKeys(j, key, {"dtht", "time", "range"}));
    if (!j.contains("dtht")) return r.fail(child(key, "dtht"), "is required (the .dtht store)");
    d.kind = SceneData::Kind::kDtht;
    VS_ASSIGN_OR_RETURN(d.path, r.path(j["dtht"], child(key, "dtht")));
    if (j.contains("time")) {
        VS_ASSIGN_OR_RETURN(d.time, r.integer(j["time"], child(key, "time"), 0,
                                              std::numeric_limits<int64_t>::max()));
    }
    if (j.contains("range")) {
        const std::string rk = child(key, "range");
        VS_ASSIGN_OR_RETURN(auto range, (r.numbers<2>(j["range"], rk, kFinite, "[lo, hi]")));
        if (!(range[0] <= range[1])) return r.fail(rk, "must be [lo, hi] with lo <= hi");
        d.range = range;
    }
    return d;
}

Result<Camera> parseCamera(const Reader& r, const json& j) {
    const std::string key = "camera";
    VS_RETURN_IF_ERROR(r.requireObject(j, key));
    VS_RETURN_IF_ERROR(r.checkKeys(j, key, {"eye", "center", "up", "fov", "ortho_height"}));
    Camera c;
    // A camera is placed by eye and center; only a scene without "camera" is framed
    // automatically (the renderer's fit picks its own projection, so a lone "fov" would be lost).
    for (const char* k : {"eye", "center"})
        if (!j.contains(k))
            return r.fail(child(key, k),
                          "is required (leave out 'camera' to frame the volume automatically)");
    if (j.contains("fov") && j.contains("ortho_height"))
        return r.fail(child(key, "ortho_height"),
                      "give either 'camera.fov' (perspective) or 'camera.ortho_height' "
                      "(orthographic), not both");
    if (j.contains("fov")) {
        VS_ASSIGN_OR_RETURN(c.fovDegrees,
                            r.number(j["fov"], child(key, "fov"), Range{0.0, 180.0, true, true}));
    }
    if (j.contains("ortho_height")) {
        c.orthographic = true;
        VS_ASSIGN_OR_RETURN(c.orthoHeight,
                            r.number(j["ortho_height"], child(key, "ortho_height"), kPositive));
    }
    VS_ASSIGN_OR_RETURN(c.eye, (r.numbers<3>(j["eye"], child(key, "eye"), kFinite, "[x, y, z]")));
    VS_ASSIGN_OR_RETURN(c.center,
                        (r.numbers<3>(j["center"], child(key, "center"), kFinite, "[x, y, z]")));
    if (j.contains("up")) {
        VS_ASSIGN_OR_RETURN(c.up, (r.numbers<3>(j["up"], child(key, "up"), kFinite, "[x, y, z]")));
    }
    std::array<double, 3> view{}, dir{}, up{};
    for (size_t i = 0; i < 3; ++i) view[i] = c.center[i] - c.eye[i];
    if (view == std::array<double, 3>{0, 0, 0})
        return r.fail(child(key, "center"), "must differ from 'camera.eye'");
    if (!normalized(view, &dir))
        return r.fail(child(key, "center"),
                      "is too far from 'camera.eye' (the distance overflows)");
    if (!normalized(c.up, &up)) return r.fail(child(key, "up"), "must not be zero");
    const std::array<double, 3> cross{dir[1] * up[2] - dir[2] * up[1],
                                      dir[2] * up[0] - dir[0] * up[2],
                                      dir[0] * up[1] - dir[1] * up[0]};
    // sin(angle) below 1e-6 leaves no usable right vector in the kernels' float arithmetic.
    if (std::sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]) < 1e-6)
        return r.fail(child(key, "up"),
                      "must not be parallel to the view direction (camera.center - camera.eye)");
    return c;
}

Result<ImageSpec> parseImage(const Reader& r, const json& j) {
    const std::string key = "image";
    VS_RETURN_IF_ERROR(r.requireObject(j, key));
    VS_RETURN_IF_ERROR(r.checkKeys(j, key, {"width", "height", "background"}));
    ImageSpec im;
    if (j.contains("width")) {
        VS_ASSIGN_OR_RETURN(im.width, r.integer(j["width"], child(key, "width"), 1, kMaxImageSize));
    }
    if (j.contains("height")) {
        VS_ASSIGN_OR_RETURN(im.height,
                            r.integer(j["height"], child(key, "height"), 1, kMaxImageSize));
    }
    if (j.contains("background")) {
        VS_ASSIGN_OR_RETURN(im.background, r.color(j["background"], child(key, "background")));
    }
    return im;
}

/// Moves the points' values linearly so that the first lands on lo and the last on hi.
Result<TransferFunction> rescale(const TransferFunction& tf, double lo, double hi) {
    std::vector<TfPoint> pts = tf.points();
    const double a = pts.front().value, b = pts.back().value;
    for (TfPoint& p : pts) {
        double t = 0.0;
        if (b > a) {
            // Halves when b - a overflows (points may span -1e308 .. 1e308).
            const double d = b - a;
            t = std::isfinite(d) ? (p.value - a) / d
                                 : (p.value * 0.5 - a * 0.5) / (b * 0.5 - a * 0.5);
            t = std::clamp(t, 0.0, 1.0);
        }
        p.value = std::lerp(lo, hi, t);  // exact at both ends
    }
    return TransferFunction::fromPoints(std::move(pts));
}

Result<TransferFunction> parseTransferFunction(const Reader& r, const json& j) {
    const std::string key = "transfer_function";
    VS_RETURN_IF_ERROR(r.requireObject(j, key));
    VS_RETURN_IF_ERROR(r.checkKeys(j, key, {"points", "paraview", "name", "range"}));
    const bool hasPoints = j.contains("points"), hasPreset = j.contains("paraview");
    if (hasPoints && hasPreset)
        return r.fail(child(key, "paraview"), "give either 'points' or 'paraview', not both");
    if (!hasPoints && !hasPreset)
        return r.fail(key,
                      "needs 'points' ([[value, r, g, b, a], ...]) or 'paraview' (a preset "
                      "file)");
    if (hasPoints) {
        for (const char* k : {"name", "range"})
            if (j.contains(k))
                return r.fail(child(key, k), "applies to a ParaView preset ('paraview') only");
        const std::string pk = child(key, "points");
        const json& arr = j["points"];
        if (!arr.is_array() || arr.empty())
            return r.fail(pk, "must be a non-empty list of [value, r, g, b, a]");
        std::vector<TfPoint> pts;
        pts.reserve(arr.size());
        for (size_t i = 0; i < arr.size(); ++i) {
            const std::string ek = element(pk, i);
            const json& e = arr[i];
            if (!e.is_array() || e.size() != 5)
                return r.fail(ek, "must be [value, r, g, b, a] (colour and opacity in [0, 1])");
            TfPoint p;
            VS_ASSIGN_OR_RETURN(p.value, r.number(e[0], element(ek, 0), kFinite));
            for (size_t k = 0; k < 4; ++k) {
                VS_ASSIGN_OR_RETURN(const double c, r.number(e[k + 1], element(ek, k + 1), kUnit));
                p.rgba[k] = float(c);
            }
            pts.push_back(p);
        }
        auto tf = TransferFunction::fromPoints(std::move(pts));
        if (!tf.ok()) return r.fail(pk, tf.status().message());
        return tf;
    }
    const std::string vk = child(key, "paraview");
    VS_ASSIGN_OR_RETURN(const std::string file, r.path(j["paraview"], vk));
    std::string name;
    if (j.contains("name")) {
        VS_ASSIGN_OR_RETURN(name, r.text(j["name"], child(key, "name")));
    }
    auto tf = loadParaViewPreset(file, name);
    if (!tf.ok()) return r.fail(vk, tf.status().message(), tf.status().code());
    if (!j.contains("range")) return tf;
    const std::string rk = child(key, "range");
    VS_ASSIGN_OR_RETURN(auto range, (r.numbers<2>(j["range"], rk, kFinite, "[lo, hi]")));
    if (!(range[0] < range[1])) return r.fail(rk, "must be [lo, hi] with lo < hi");
    return rescale(*tf, range[0], range[1]);
}

Result<Distribution> parseDistribution(const Reader& r, const json& j) {
    if (j.is_string()) {
        const std::string& s = j.get_ref<const std::string&>();
        if (s == "mean") return Distribution::kMean;
        if (s == "gaussian") return Distribution::kGaussian;
    }
    return r.fail("distribution", "must be \"mean\" or \"gaussian\"");
}

Result<RenderMethod> parseMethod(const Reader& r, const json& j) {
    if (j.is_string()) {
        const std::string& s = j.get_ref<const std::string&>();
        if (s == "splat") return RenderMethod::kSplat;
        if (s == "raymarch") return RenderMethod::kRaymarch;
        if (s == "auto") return RenderMethod::kAuto;
    }
    return r.fail("method", "must be \"splat\", \"raymarch\" or \"auto\"");
}

Result<LevelChoice> parseLevel(const Reader& r, const json& j) {
    const std::string key = "level";
    LevelChoice l;
    if (j.is_number()) {
        VS_ASSIGN_OR_RETURN(const int64_t v, r.integer(j, key, 0, kMaxLevel));
        l.level = int(v);
        return l;
    }
    if (j.is_string() && j.get_ref<const std::string&>() == "auto") {
        l.automatic = true;
        return l;
    }
    if (!j.is_object())
        return r.fail(key,
                      "must be a level (an integer >= 0), \"auto\", or {\"auto\": true, "
                      "\"budget_ms\": ms}");
    VS_RETURN_IF_ERROR(r.checkKeys(j, key, {"auto", "budget_ms"}));
    if (!j.contains("auto"))
        return r.fail(child(key, "auto"), "is required (true; a fixed level is an integer)");
    VS_ASSIGN_OR_RETURN(const bool automatic, r.boolean(j["auto"], child(key, "auto")));
    if (!automatic) return r.fail(child(key, "auto"), "must be true (a fixed level is an integer)");
    l.automatic = true;
    if (j.contains("budget_ms")) {
        VS_ASSIGN_OR_RETURN(l.budgetMs,
                            r.number(j["budget_ms"], child(key, "budget_ms"), kPositive));
    }
    return l;
}

Result<std::vector<Isosurface>> parseIsosurfaces(const Reader& r, const json& j) {
    const std::string key = "isosurfaces";
    if (!j.is_array())
        return r.fail(key, "must be a list of {\"value\": v, \"color\": [r, g, b, a]}");
    std::vector<Isosurface> out;
    out.reserve(j.size());
    for (size_t i = 0; i < j.size(); ++i) {
        const std::string ek = element(key, i);
        VS_RETURN_IF_ERROR(r.requireObject(j[i], ek));
        VS_RETURN_IF_ERROR(r.checkKeys(j[i], ek, {"value", "color"}));
        if (!j[i].contains("value")) return r.fail(child(ek, "value"), "is required");
        Isosurface s;
        VS_ASSIGN_OR_RETURN(s.value, r.number(j[i]["value"], child(ek, "value"), kFinite));
        if (j[i].contains("color")) {
            VS_ASSIGN_OR_RETURN(s.color, r.color(j[i]["color"], child(ek, "color")));
        }
        out.push_back(s);
    }
    // Two surfaces at one value would composite the same crossing twice.
    std::vector<size_t> order(out.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return out[a].value < out[b].value; });
    for (size_t k = 1; k < order.size(); ++k)
        if (out[order[k]].value == out[order[k - 1]].value) {
            const size_t first = std::min(order[k], order[k - 1]);
            const size_t second = std::max(order[k], order[k - 1]);
            return r.fail(child(element(key, second), "value"),
                          "duplicates isosurfaces[" + std::to_string(first) + "].value");
        }
    return out;
}

Result<Shading> parseShading(const Reader& r, const json& j) {
    const std::string key = "shading";
    Shading s;
    if (j.is_boolean()) {
        s.enabled = j.get<bool>();
        return s;
    }
    if (!j.is_object())
        return r.fail(key,
                      "must be true, false, or {\"enabled\", \"light\", \"ambient\", "
                      "\"diffuse\", \"specular\", \"shininess\"}");
    VS_RETURN_IF_ERROR(
        r.checkKeys(j, key, {"enabled", "light", "ambient", "diffuse", "specular", "shininess"}));
    s.enabled = true;  // writing the lighting parameters means lighting is wanted
    if (j.contains("enabled")) {
        VS_ASSIGN_OR_RETURN(s.enabled, r.boolean(j["enabled"], child(key, "enabled")));
    }
    if (j.contains("light")) {
        const std::string lk = child(key, "light");
        VS_ASSIGN_OR_RETURN(s.lightDirection, (r.numbers<3>(j["light"], lk, kFinite, "[x, y, z]")));
        std::array<double, 3> unit{};
        if (!normalized(s.lightDirection, &unit)) return r.fail(lk, "must not be zero");
    }
    const std::pair<const char*, float*> coefficients[] = {
        {"ambient", &s.ambient}, {"diffuse", &s.diffuse}, {"specular", &s.specular}};
    for (const auto& [name, dst] : coefficients)
        if (j.contains(name)) {
            VS_ASSIGN_OR_RETURN(const double v, r.number(j[name], child(key, name), kUnit));
            *dst = float(v);
        }
    if (j.contains("shininess")) {
        VS_ASSIGN_OR_RETURN(const double v, r.number(j["shininess"], child(key, "shininess"),
                                                     Range{0.0, 10000.0, true, false}));
        s.shininess = float(v);
    }
    return s;
}

Result<uint64_t> parseMemoryBudget(const Reader& r, const json& j) {
    if (j.is_string()) {
        const std::string prefix = "memory_budget: ";
        Result<uint64_t> b = parseByteSize(j.get<std::string>(), "memory_budget");
        if (!b.ok()) return r.fail("memory_budget", b.status().message().substr(prefix.size()));
        return *b;
    }
    VS_ASSIGN_OR_RETURN(const double v,
                        r.number(j, "memory_budget", Range{1.0, 1.8e19, true, false}));
    return uint64_t(v);
}

Result<Scene> parseSceneJson(const Reader& r, const json& j) {
    if (!j.is_object()) return invalidArgument(r.what() + ": a scene must be a JSON object");
    VS_RETURN_IF_ERROR(
        r.checkKeys(j, "",
                    {"data", "camera", "image", "transfer_function", "distribution", "method",
                     "opacity_floor", "level", "isosurfaces", "shading", "memory_budget"}));
    Scene s;
    if (!j.contains("data"))
        return r.fail("data", "is required (a .hybon path or {\"dtht\": ...})");
    VS_ASSIGN_OR_RETURN(s.data, parseData(r, j["data"]));
    if (j.contains("camera")) {
        VS_ASSIGN_OR_RETURN(s.camera, parseCamera(r, j["camera"]));
    } else {
        s.camera.autoFit = true;
    }
    if (j.contains("image")) {
        VS_ASSIGN_OR_RETURN(s.image, parseImage(r, j["image"]));
    }
    if (!j.contains("transfer_function"))
        return r.fail("transfer_function",
                      "is required ({\"points\": ...} or {\"paraview\": ...})");
    VS_ASSIGN_OR_RETURN(s.transferFunction, parseTransferFunction(r, j["transfer_function"]));
    if (j.contains("distribution")) {
        VS_ASSIGN_OR_RETURN(s.distribution, parseDistribution(r, j["distribution"]));
    }
    if (j.contains("method")) {
        VS_ASSIGN_OR_RETURN(s.method, parseMethod(r, j["method"]));
    }
    if (j.contains("opacity_floor")) {
        VS_ASSIGN_OR_RETURN(s.opacityFloor, r.number(j["opacity_floor"], "opacity_floor",
                                                     Range{0.0, 1.0, false, true}));
    }
    if (j.contains("level")) {
        VS_ASSIGN_OR_RETURN(s.level, parseLevel(r, j["level"]));
    }
    if (j.contains("isosurfaces")) {
        VS_ASSIGN_OR_RETURN(s.isosurfaces, parseIsosurfaces(r, j["isosurfaces"]));
    }
    if (j.contains("shading")) {
        VS_ASSIGN_OR_RETURN(s.shading, parseShading(r, j["shading"]));
    }
    if (j.contains("memory_budget")) {
        VS_ASSIGN_OR_RETURN(s.memoryBudget, parseMemoryBudget(r, j["memory_budget"]));
    }
    return s;
}

// --- ParaView presets -----------------------------------------------------------------------

/// Numbers of the preset's array `key`, in groups of 4.
Result<std::vector<std::array<double, 4>>> quads(const json& p, const char* key,
                                                 const std::string& label) {
    const json& a = p[key];
    if (!a.is_array() || a.empty() || a.size() % 4 != 0)
        return invalidArgument(label + ": \"" + key +
                               "\" must be a non-empty list of numbers in groups of 4");
    std::vector<std::array<double, 4>> out(a.size() / 4);
    for (size_t i = 0; i < a.size(); ++i) {
        if (!a[i].is_number())
            return invalidArgument(label + ": \"" + key + "\"[" + std::to_string(i) +
                                   "] must be a number");
        out[i / 4][i % 4] = a[i].get<double>();
    }
    return out;
}

Result<TransferFunction> presetFromJson(const json& doc, const std::string& path,
                                        const std::string& name) {
    if (!doc.is_object() && !doc.is_array())
        return invalidArgument(path + ": a ParaView preset file is an object or a list of them");
    const json* chosen = nullptr;
    std::vector<std::string> names;
    const size_t count = doc.is_array() ? doc.size() : 1;
    for (size_t i = 0; i < count; ++i) {
        const json& p = doc.is_array() ? doc[i] : doc;
        if (!p.is_object())
            return invalidArgument(path + ": preset " + std::to_string(i) + " is not an object");
        std::string n;
        if (p.contains("Name")) {
            if (!p["Name"].is_string())
                return invalidArgument(path + ": preset " + std::to_string(i) +
                                       ": \"Name\" must be a string");
            n = p["Name"].get<std::string>();
        }
        if (!chosen && (name.empty() || n == name)) chosen = &p;
        names.push_back(n);
    }
    if (!chosen) {
        if (name.empty()) return invalidArgument(path + ": no presets in the file");
        std::string list;
        for (size_t i = 0; i < names.size() && i < 10; ++i)
            list += (i ? ", '" : "'") + printable(names[i]) + "'";
        if (names.size() > 10) list += ", ...";
        return notFound(path + ": no preset named '" + printable(name) + "' (the file has " + list +
                        ")");
    }
    const json& p = *chosen;
    const std::string label =
        path + ": preset '" +
        printable(p.contains("Name") ? p["Name"].get_ref<const std::string&>() : "") + "'";
    if (p.contains("ColorSpace")) {
        // Lab and diverging interpolation differ from linear RGB only between control points;
        // HSV (around the hue circle) and Step do not resemble it at all.
        const json& cs = p["ColorSpace"];
        static const std::string_view kLinearish[] = {"RGB", "Lab", "Diverging", "Lab/CIEDE2000"};
        if (!cs.is_string() || std::find(std::begin(kLinearish), std::end(kLinearish),
                                         cs.get_ref<const std::string&>()) == std::end(kLinearish))
            return unsupported(label + ": \"ColorSpace\" " + printable(cs.dump()) +
                               " is not supported (RGB, Lab, Diverging are; all are interpolated "
                               "linearly in RGB)");
    }
    if (!p.contains("RGBPoints"))
        return invalidArgument(label +
                               ": no \"RGBPoints\" (indexed colour presets are not "
                               "supported)");
    VS_ASSIGN_OR_RETURN(auto rgbQuads, quads(p, "RGBPoints", label));
    std::vector<std::array<double, 2>> alpha;
    if (p.contains("Points")) {
        VS_ASSIGN_OR_RETURN(auto aQuads, quads(p, "Points", label));
        for (size_t i = 0; i < aQuads.size(); ++i) {
            const auto& q = aQuads[i];
            if (q[2] != 0.5 || q[3] != 0.0)
                return unsupported(label + ": opacity point " + std::to_string(i) + ": midpoint " +
                                   formatNumber(q[2]) + ", sharpness " + formatNumber(q[3]) +
                                   " (only linear segments, midpoint 0.5 and sharpness 0)");
            alpha.push_back({q[0], q[1]});
        }
    } else {
        // ParaView's default opacity: a ramp over the colour points' range.
        double lo = kInf, hi = -kInf;
        for (const auto& q : rgbQuads) {
            lo = std::min(lo, q[0]);
            hi = std::max(hi, q[0]);
        }
        alpha = {{lo, 0.0}, {hi, 1.0}};
    }
    std::vector<std::array<double, 4>> rgb(rgbQuads.begin(), rgbQuads.end());
    auto tf = TransferFunction::fromChannels(rgb, alpha);
    if (!tf.ok()) return Status(tf.status().code(), label + ": " + tf.status().message());
    return tf;
}

}  // namespace

const char* distributionName(Distribution d) {
    switch (d) {
        case Distribution::kMean:
            return "mean";
        case Distribution::kGaussian:
            return "gaussian";
    }
    return "?";
}

const char* methodName(RenderMethod m) {
    switch (m) {
        case RenderMethod::kSplat:
            return "splat";
        case RenderMethod::kRaymarch:
            return "raymarch";
        case RenderMethod::kAuto:
            return "auto";
    }
    return "?";
}

Result<Scene> parseScene(const std::string& text, const std::string& baseDir,
                         const std::string& what) {
    // Nothing below should throw once types are checked; the net keeps the no-exceptions promise
    // if an allocation fails or a check was missed.
    try {
        VS_ASSIGN_OR_RETURN(auto doc, parseJson(text, what));
        return parseSceneJson(Reader(what, baseDir), doc);
    } catch (const std::bad_alloc&) {
        return resourceExhausted(what + ": out of memory while parsing the scene");
    } catch (const std::exception& e) {
        return internalError(what + ": " + printable(e.what(), true, 200));
    }
}

Result<Scene> loadScene(const std::string& path) {
    VS_ASSIGN_OR_RETURN(const std::string text, readTextFile(path, "scene"));
    return parseScene(text, fs::path(path).parent_path().string(), path);
}

Result<TransferFunction> loadParaViewPreset(const std::string& path, const std::string& name) {
    try {
        VS_ASSIGN_OR_RETURN(const std::string text, readTextFile(path, "ParaView preset"));
        VS_ASSIGN_OR_RETURN(auto doc, parseJson(text, path));
        return presetFromJson(doc, path, name);
    } catch (const std::bad_alloc&) {
        return resourceExhausted(path + ": out of memory while reading the preset");
    } catch (const std::exception& e) {
        return internalError(path + ": " + printable(e.what(), true, 200));
    }
}

}  // namespace vs::render
