// Figures as PNG for the volstream tool: line charts and heat maps with axes, ticks, labels and
// legends — enough to make the analysis output a picture a person can read without Python.
#pragma once

#include <string>
#include <variant>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/io/canvas.h"

namespace vs::plot {

using io::Rgb;

struct LineSeries {
    std::string label;
    std::vector<double> x, y;
    Rgb color{0.12f, 0.47f, 0.71f};
};

/// A chart of lines over a shared x axis.
struct LinePanel {
    std::string title, xLabel, yLabel;
    std::vector<LineSeries> series;
    bool logY = false;  ///< log10 y axis (non-positive values are clipped to the axis bottom)
    /// log10 x axis (non-positive values are clipped to the left edge): costs that span decades.
    bool logX = false;
};

/// A grid of values drawn as colours (e.g. histogram count per time step and bin).
struct HeatmapPanel {
    std::string title, xLabel, yLabel, valueLabel;
    int cols = 0, rows = 0;
    std::vector<double> values;  ///< rows × cols, row-major, row 0 at the bottom
    double x0 = 0, x1 = 1;       ///< data coordinates of the left edge of col 0 / right of the last
    double y0 = 0, y1 = 1;       ///< data coordinates of the bottom of row 0 / top of the last
    bool logScale = true;        ///< colour by log10(1 + value)
};

/// Panels stacked top to bottom under an optional title.
struct Figure {
    int width = 1200, height = 900;
    std::string title;
    std::vector<std::variant<LinePanel, HeatmapPanel>> panels;
};

/// Renders the figure on an io::Canvas and writes it to `path` (PNG, or any format OpenImageIO
/// infers from the extension) through a temporary name, so a failed write never leaves a partial
/// file.
Status writeFigure(const Figure& figure, const std::string& path);

/// "Nice" tick positions (1, 2, 5 × 10^k steps) covering [lo, hi], about `target` of them.
std::vector<double> niceTicks(double lo, double hi, int target = 6);

}  // namespace vs::plot
