// Transfer functions: piecewise-linear RGBA over scalar value (scene control points or a ParaView
// JSON colormap preset), sampled into the 1D table the renderer uploads.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "volstream/core/status.h"

namespace vs::render {

/// RGBA, colour not premultiplied; alpha is the opacity of one level-0 voxel length.
using Rgba = std::array<float, 4>;

/// One control point: `value` in data units.
struct TfPoint {
    double value = 0.0;
    Rgba rgba{0, 0, 0, 0};
};

/// V(value): linear between control points sorted by value, clamped to the end points outside
/// them (the colour and opacity of the first/last point). Colour and opacity may have separate
/// control values (ParaView presets); they are merged into one sorted list of points.
class TransferFunction {
  public:
    TransferFunction() = default;
    /// Points are sorted by value (stable). InvalidArgument: none, non-finite values or
    /// components, components outside [0, 1].
    static Result<TransferFunction> fromPoints(std::vector<TfPoint> points);
    /// Separate colour points (value, r, g, b) and opacity points (value, a): the union of their
    /// values, each channel interpolated on its own points.
    static Result<TransferFunction> fromChannels(const std::vector<std::array<double, 4>>& rgb,
                                                 const std::vector<std::array<double, 2>>& alpha);

    const std::vector<TfPoint>& points() const { return m_points; }
    Rgba evaluate(double value) const;
    /// `n` samples at lo + i (hi - lo) / (n - 1), i = 0 .. n-1 (n >= 2): the renderer's table.
    std::vector<Rgba> sample(int n, double lo, double hi) const;
    /// The smallest interval of values where alpha > 0 ([+inf, -inf] when nowhere): what the
    /// visualization code of the transfer function covers.
    std::pair<double, double> visibleRange() const;
    /// Changes whenever the points change (tile caches key on it). Equal functions hash equal.
    uint64_t hash() const;

  private:
    std::vector<TfPoint> m_points;
};

/// Reads a ParaView JSON colormap preset (an array of objects or one object, with "RGBPoints":
/// [x, r, g, b, ...] and optional "Points": [x, alpha, midpoint, sharpness, ...]; midpoint and
/// sharpness other than 0.5 / 0 are an error, not silently ignored). `name` picks the preset by its
/// "Name" when the file holds several ("" = the first). Without opacity points, alpha is a ramp
/// from 0 at the first RGB point to 1 at the last.
Result<TransferFunction> loadParaViewPreset(const std::string& path, const std::string& name = "");

}  // namespace vs::render
