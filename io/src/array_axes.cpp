// The axis conventions shared by the HDF5 and NetCDF readers: array choice, time axis, z/y/x
// mapping, hyperslabs and coordinate variables.
#include "array_axes.h"

#include <cctype>
#include <cmath>

#include "readers.h"

namespace vs::io {

namespace {

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

bool sameName(const std::string& a, const std::string& b) {
    if (a == b) return true;
    auto strip = [](const std::string& s) { return s.size() > 1 && s[0] == '/' ? s.substr(1) : s; };
    return strip(a) == strip(b);
}

int spatialRank(const ArrayDesc& a) {
    return static_cast<int>(a.shape.size()) - (a.defaultTime >= 0 ? 1 : 0);
}

std::string listOf(const std::vector<const ArrayDesc*>& arrays) {
    std::string out;
    for (const ArrayDesc* a : arrays)
        out += (out.empty() ? "" : ", ") + a->name + " " + shapeString(a->shape);
    return out;
}

}  // namespace

std::string shapeString(const std::vector<int64_t>& shape) {
    std::string out = "(";
    for (size_t i = 0; i < shape.size(); ++i) out += (i ? ", " : "") + std::to_string(shape[i]);
    return out + ")";
}

Result<const ArrayDesc*> chooseArray(const std::string& path, const std::vector<ArrayDesc>& arrays,
                                     const OpenOptions& options, const char* kind) {
    std::vector<const ArrayDesc*> numeric;
    for (const ArrayDesc& a : arrays)
        if (a.numeric && !a.shape.empty()) numeric.push_back(&a);
    if (!options.arrayName.empty()) {
        for (const ArrayDesc& a : arrays)
            if (sameName(a.name, options.arrayName)) return &a;
        return notFound(path + ": no " + kind + " named \"" + options.arrayName + "\" (" +
                        (numeric.empty() ? std::string("the file holds none")
                                         : "numeric ones: " + listOf(numeric)) +
                        ")");
    }
    for (const int rank : {3, 2}) {
        std::vector<const ArrayDesc*> found;
        for (const ArrayDesc* a : numeric)
            if (spatialRank(*a) == rank) found.push_back(a);
        if (found.size() == 1) return found[0];
        if (found.size() > 1)
            return invalidArgument(
                path + ": " + std::to_string(found.size()) + " " + kind +
                "s could be the volume, choose one with --array: " + listOf(found));
    }
    return notFound(path + ": no 3D or 4D numeric " + kind + " in the file" +
                    (numeric.empty() ? std::string() : " (numeric ones: " + listOf(numeric) + ")"));
}

Result<ArrayAxes> mapAxes(const std::string& path, const ArrayDesc& a, const OpenOptions& options) {
    ArrayAxes ax;
    ax.shape = a.shape;
    const int rank = static_cast<int>(a.shape.size());
    const std::string what = path + ": " + a.name + " " + shapeString(a.shape);
    ax.time = a.defaultTime;
    if (!options.timeAxis.empty()) {
        const std::string t = options.timeAxis;
        char* end = nullptr;
        const long index = std::strtol(t.c_str(), &end, 10);
        if (lower(t) == "none") {
            ax.time = -1;
        } else if (!t.empty() && end && *end == '\0') {
            if (index < 0 || index >= rank)
                return outOfRange(what + ": --time-axis " + t + " is not an axis (0.." +
                                  std::to_string(rank - 1) + ")");
            ax.time = static_cast<int>(index);
        } else {
            ax.time = -1;
            for (int i = 0; i < rank && ax.time < 0; ++i)
                if (i < static_cast<int>(a.axisNames.size()) && a.axisNames[i] == t) ax.time = i;
            for (int i = 0; i < rank && ax.time < 0; ++i)
                if (i < static_cast<int>(a.axisNames.size()) && lower(a.axisNames[i]) == lower(t))
                    ax.time = i;
            if (ax.time < 0) {
                std::string names;
                for (const std::string& n : a.axisNames)
                    names += (names.empty() ? "" : ", ") + (n.empty() ? std::string("?") : n);
                return notFound(what + ": no axis named \"" + t +
                                "\" for --time-axis (axes: " + names + ")");
            }
        }
    }
    std::vector<int> spatial;
    for (int i = 0; i < rank; ++i)
        if (i != ax.time) spatial.push_back(i);
    if (spatial.empty() || spatial.size() > 3)
        return unsupported(what + " has " + std::to_string(spatial.size()) +
                           " spatial axes; volstream reads 1 to 3, plus one time axis "
                           "(--time-axis picks it)");
    const size_t n = spatial.size();
    ax.x = spatial[n - 1];
    ax.y = n >= 2 ? spatial[n - 2] : -1;
    ax.z = n >= 3 ? spatial[n - 3] : -1;
    auto len = [&](int i) { return i < 0 ? int64_t(1) : a.shape[static_cast<size_t>(i)]; };
    ax.dims = {len(ax.x), len(ax.y), len(ax.z)};
    VS_RETURN_IF_ERROR(checkDims(path, ax.dims, options));
    ax.steps = ax.time >= 0 ? a.shape[static_cast<size_t>(ax.time)] : 1;
    if (ax.steps <= 0) return corrupt(what + " has no time steps (its time axis is empty)");
    if (options.timeStep < 0 || options.timeStep >= ax.steps)
        return outOfRange(what + ": time step " + std::to_string(options.timeStep) +
                          " requested, the array has " + std::to_string(ax.steps));
    return ax;
}

void ArrayAxes::hyperslab(int64_t t, const Box3& box, std::vector<uint64_t>& start,
                          std::vector<uint64_t>& count) const {
    start.assign(shape.size(), 0);
    count.assign(shape.size(), 1);
    if (time >= 0) start[static_cast<size_t>(time)] = static_cast<uint64_t>(t);
    auto set = [&](int axis, int64_t lo, int64_t hi) {
        if (axis < 0) return;
        start[static_cast<size_t>(axis)] = static_cast<uint64_t>(lo);
        count[static_cast<size_t>(axis)] = static_cast<uint64_t>(hi - lo);
    };
    set(x, box.lo.x, box.hi.x);
    set(y, box.lo.y, box.hi.y);
    set(z, box.lo.z, box.hi.z);
}

void applyCoordinates(const std::vector<double> (&coords)[3], VolumeInfo& info) {
    for (int i = 0; i < 3; ++i) {
        const std::vector<double>& c = coords[i];
        if (c.empty()) continue;
        bool finite = true;
        for (double v : c) finite = finite && std::isfinite(v);
        if (!finite) continue;
        if (c.size() == 1) {
            info.origin[static_cast<size_t>(i)] = c[0];
            continue;
        }
        const double step = (c.back() - c.front()) / static_cast<double>(c.size() - 1);
        if (!(std::fabs(step) > 0)) continue;
        // Coordinates stored as float32 carry ~1e-7 of their magnitude in rounding.
        const double tol = 1e-4 * std::fabs(step) + 1e-6 * std::fabs(c.front());
        bool uniform = true;
        for (size_t k = 1; k < c.size() && uniform; ++k)
            uniform = std::fabs((c[k] - c[k - 1]) - step) <= tol;
        if (!uniform) continue;
        info.spacing[static_cast<size_t>(i)] = std::fabs(step);
        info.origin[static_cast<size_t>(i)] = c.front();
        if (step < 0) info.direction[static_cast<size_t>(i * 3 + i)] = -1.0;
    }
}

}  // namespace vs::io
