// Transfer functions: validation, evaluation, sampling, visible range and hash (the ParaView
// preset reader lives in scene.cpp, beside the strict JSON reader it shares with scenes).
#include "volstream/render/transfer_function.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "volstream/io/codec.h"

namespace vs::render {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Where x lies between a and b (a < b), in [0, 1]. Values may span more than the double range
/// (-1e308 .. 1e308), so an overflowing difference is taken on halves.
double fraction(double x, double a, double b) {
    const double d = b - a;
    const double t = std::isfinite(d) ? (x - a) / d : (x * 0.5 - a * 0.5) / (b * 0.5 - a * 0.5);
    return std::clamp(t, 0.0, 1.0);
}

/// Index of the first point whose value is > x (upper bound; >= x with `orEqual` false, the
/// lower bound): evaluation between points[i-1] and points[i] at the upper bound is
/// right-continuous at a step (two points at one value).
template <typename Points, typename ValueOf>
size_t boundIndex(const Points& points, double x, ValueOf valueOf, bool orEqual = true) {
    size_t lo = 0, hi = points.size();
    while (lo < hi) {
        const size_t mid = lo + (hi - lo) / 2;
        const double v = valueOf(points[mid]);
        if (v < x || (orEqual && v == x))
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/// One channel of a ParaView-style preset (N components after the value), sorted by value.
template <size_t N>
struct Channel {
    std::vector<std::array<double, N>> points;

    /// The channel's values at x: every point exactly at x in order (a step has two), or the
    /// one interpolated (or clamped) value when no point sits at x.
    std::vector<std::array<double, N - 1>> at(double x) const {
        const auto valueOf = [](const std::array<double, N>& p) { return p[0]; };
        const size_t first = boundIndex(points, x, valueOf, false);
        const size_t i = boundIndex(points, x, valueOf);
        if (first < i) {
            std::vector<std::array<double, N - 1>> out;
            for (size_t k = first; k < i; ++k) out.push_back(components(points[k]));
            return out;
        }
        if (i == 0) return {components(points.front())};
        if (i == points.size()) return {components(points.back())};
        const auto& a = points[i - 1];
        const auto& b = points[i];
        const double t = fraction(x, a[0], b[0]);
        std::array<double, N - 1> c{};
        for (size_t k = 0; k + 1 < N; ++k) c[k] = std::lerp(a[k + 1], b[k + 1], t);
        return {c};
    }
    static std::array<double, N - 1> components(const std::array<double, N>& p) {
        std::array<double, N - 1> c{};
        for (size_t k = 0; k + 1 < N; ++k) c[k] = p[k + 1];
        return c;
    }
};

Status checkPoint(const char* kind, size_t i, double value, const double* c, int n) {
    const std::string where =
        std::string("transfer function: ") + kind + " point " + std::to_string(i) + ": ";
    if (!std::isfinite(value)) return invalidArgument(where + "value must be finite");
    for (int k = 0; k < n; ++k)
        if (!(c[k] >= 0.0 && c[k] <= 1.0))  // also false for NaN
            return invalidArgument(where + "component " + std::to_string(k) + " must be in [0, 1]");
    return Status::Ok();
}

}  // namespace

Result<TransferFunction> TransferFunction::fromPoints(std::vector<TfPoint> points) {
    if (points.empty()) return invalidArgument("transfer function: no control points");
    for (size_t i = 0; i < points.size(); ++i) {
        const double c[4] = {points[i].rgba[0], points[i].rgba[1], points[i].rgba[2],
                             points[i].rgba[3]};
        VS_RETURN_IF_ERROR(checkPoint("control", i, points[i].value, c, 4));
    }
    std::stable_sort(points.begin(), points.end(),
                     [](const TfPoint& a, const TfPoint& b) { return a.value < b.value; });
    TransferFunction tf;
    tf.m_points = std::move(points);
    return tf;
}

Result<TransferFunction> TransferFunction::fromChannels(
    const std::vector<std::array<double, 4>>& rgb,
    const std::vector<std::array<double, 2>>& alpha) {
    if (rgb.empty()) return invalidArgument("transfer function: no colour points");
    if (alpha.empty()) return invalidArgument("transfer function: no opacity points");
    for (size_t i = 0; i < rgb.size(); ++i)
        VS_RETURN_IF_ERROR(checkPoint("colour", i, rgb[i][0], &rgb[i][1], 3));
    for (size_t i = 0; i < alpha.size(); ++i)
        VS_RETURN_IF_ERROR(checkPoint("opacity", i, alpha[i][0], &alpha[i][1], 1));

    Channel<4> colour{rgb};
    Channel<2> opacity{alpha};
    const auto byValue = [](const auto& a, const auto& b) { return a[0] < b[0]; };
    std::stable_sort(colour.points.begin(), colour.points.end(), byValue);
    std::stable_sort(opacity.points.begin(), opacity.points.end(), byValue);

    std::vector<double> xs;
    xs.reserve(rgb.size() + alpha.size());
    for (const auto& p : colour.points) xs.push_back(p[0]);
    for (const auto& p : opacity.points) xs.push_back(p[0]);
    std::sort(xs.begin(), xs.end());
    xs.erase(std::unique(xs.begin(), xs.end()), xs.end());

    // At each x both channels are linear up to the next x (each channel's breakpoints are a
    // subset), so these points represent both exactly. Where a channel steps at x (two points
    // there), its first value is the limit from the left and its last the one from the right:
    // pairing first with first and last with last keeps both steps.
    std::vector<TfPoint> merged;
    merged.reserve(xs.size());
    for (double x : xs) {
        const auto c = colour.at(x);
        const auto a = opacity.at(x);
        const size_t n = std::max(c.size(), a.size());
        for (size_t k = 0; k < n; ++k) {
            const auto& ck = c[std::min(k, c.size() - 1)];
            const auto& ak = a[std::min(k, a.size() - 1)];
            merged.push_back({x, Rgba{float(ck[0]), float(ck[1]), float(ck[2]), float(ak[0])}});
        }
    }
    return fromPoints(std::move(merged));
}

Rgba TransferFunction::evaluate(double value) const {
    if (m_points.empty()) return Rgba{0, 0, 0, 0};
    if (std::isnan(value)) return Rgba{0, 0, 0, 0};  // a missing sample shows nothing
    const size_t i = boundIndex(m_points, value, [](const TfPoint& p) { return p.value; });
    if (i == 0) return m_points.front().rgba;
    if (i == m_points.size()) return m_points.back().rgba;
    const TfPoint& a = m_points[i - 1];
    const TfPoint& b = m_points[i];
    const double t = fraction(value, a.value, b.value);
    Rgba out{};
    for (size_t k = 0; k < 4; ++k)
        out[k] = float(std::lerp(double(a.rgba[k]), double(b.rgba[k]), t));
    return out;
}

std::vector<Rgba> TransferFunction::sample(int n, double lo, double hi) const {
    // n < 2 has no spacing; one sample at lo is the only sensible answer, none for n <= 0.
    if (n <= 0) return {};
    if (n == 1) return {evaluate(lo)};
    std::vector<Rgba> out(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) {
        // lerp is exact at both ends, so the table's first and last entries are V(lo), V(hi).
        const double t = double(i) / double(n - 1);
        out[size_t(i)] = evaluate(std::lerp(lo, hi, t));
    }
    return out;
}

std::pair<double, double> TransferFunction::visibleRange() const {
    const size_t n = m_points.size();
    size_t first = n, last = n;
    for (size_t i = 0; i < n; ++i)
        if (m_points[i].rgba[3] > 0.0f) {
            if (first == n) first = i;
            last = i;
        }
    if (first == n) return {kInf, -kInf};
    // Alpha rises linearly from the zero point before `first`, and clamping carries the end
    // points' alpha to ±infinity.
    const double lo = first == 0 ? -kInf : m_points[first - 1].value;
    const double hi = last == n - 1 ? kInf : m_points[last + 1].value;
    return {lo, hi};
}

uint64_t TransferFunction::hash() const {
    // Bytes of every (value, r, g, b, a) in order; -0 is folded into +0 so that equal functions
    // hash equal (they evaluate identically).
    std::vector<unsigned char> bytes;
    bytes.reserve(m_points.size() * 24);
    const auto put = [&bytes](const void* p, size_t size) {
        const auto* b = static_cast<const unsigned char*>(p);
        bytes.insert(bytes.end(), b, b + size);
    };
    for (const TfPoint& p : m_points) {
        const double v = p.value == 0.0 ? 0.0 : p.value;
        put(&v, sizeof v);
        for (float c : p.rgba) {
            const float f = c == 0.0f ? 0.0f : c;
            put(&f, sizeof f);
        }
    }
    const uint64_t count = m_points.size();
    put(&count, sizeof count);
    return io::checksum64(bytes.data(), bytes.size());
}

}  // namespace vs::render
