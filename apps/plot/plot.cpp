// Figure layout (axes, ticks, legends, colour maps) drawn on io::Canvas.
#include "volstream/plot/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace vs::plot {

namespace {

struct Rect {
    int x0, y0, x1, y1;  // pixels, y down
    int w() const { return x1 - x0; }
    int h() const { return y1 - y0; }
};

const Rgb kBlack{0.f, 0.f, 0.f};
const Rgb kGrey{0.55f, 0.55f, 0.55f};
const Rgb kLight{0.9f, 0.9f, 0.9f};
const Rgb kWhite{1.f, 1.f, 1.f};

void thickLine(io::Canvas& c, int x0, int y0, int x1, int y1, const Rgb& rgb) {
    c.line(x0, y0, x1, y1, rgb);
    c.line(x0, y0 + 1, x1, y1 + 1, rgb);
    c.line(x0 + 1, y0, x1 + 1, y1, rgb);
}

using AX = io::Canvas::AlignX;
using AY = io::Canvas::AlignY;

std::string tickLabel(double v, double step) {
    char b[64];
    const double a = std::fabs(v);
    if (v == 0) return "0";
    if (a >= 1e5 || a < 1e-3)
        std::snprintf(b, sizeof b, "%.2g", v);
    else {
        const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
        std::snprintf(b, sizeof b, "%.*f", decimals, v);
    }
    return b;
}

// A perceptually ordered colour map (viridis, sampled at 9 points, linearly interpolated).
Rgb viridis(double t) {
    static const float k[9][3] = {
        {0.267f, 0.005f, 0.329f}, {0.283f, 0.141f, 0.458f}, {0.254f, 0.265f, 0.530f},
        {0.207f, 0.372f, 0.553f}, {0.164f, 0.471f, 0.558f}, {0.128f, 0.567f, 0.551f},
        {0.135f, 0.659f, 0.518f}, {0.267f, 0.749f, 0.441f}, {0.993f, 0.906f, 0.144f}};
    t = std::clamp(t, 0.0, 1.0) * 8.0;
    const int i = std::min(7, static_cast<int>(t));
    const float f = static_cast<float>(t - i);
    return {k[i][0] + f * (k[i + 1][0] - k[i][0]), k[i][1] + f * (k[i + 1][1] - k[i][1]),
            k[i][2] + f * (k[i + 1][2] - k[i][2])};
}

void drawAxes(io::Canvas& c, const Rect& plot, const std::string& title, const std::string& xLabel,
              const std::string& yLabel, double xlo, double xhi, double ylo, double yhi, bool logY,
              bool logX = false) {
    auto px = [&](double x) {
        return plot.x0 + static_cast<int>((x - xlo) / (xhi - xlo) * plot.w());
    };
    auto py = [&](double y) {
        return plot.y1 - static_cast<int>((y - ylo) / (yhi - ylo) * plot.h());
    };
    for (double t : niceTicks(xlo, xhi, 8)) {
        const int x = px(t);
        if (x < plot.x0 || x > plot.x1) continue;
        c.line(x, plot.y1, x, plot.y1 + 6, kBlack);
        const std::string label = logX ? tickLabel(std::pow(10.0, t), std::pow(10.0, t) / 2)
                                       : tickLabel(t, (xhi - xlo) / 8);
        c.text(x, plot.y1 + 10, label, 15, AX::kCenter, AY::kTop);
    }
    for (double t : niceTicks(ylo, yhi, 6)) {
        const int y = py(t);
        if (y < plot.y0 || y > plot.y1) continue;
        c.line(plot.x0 - 6, y, plot.x0, y, kBlack);
        std::string label = logY ? tickLabel(std::pow(10.0, t), std::pow(10.0, t) / 2)
                                 : tickLabel(t, (yhi - ylo) / 6);
        c.text(plot.x0 - 10, y, label, 15, AX::kRight, AY::kCenter);
    }
    c.box(plot.x0, plot.y0, plot.x1, plot.y1, kBlack, false);
    c.text((plot.x0 + plot.x1) / 2, plot.y0 - 10, title, 19, AX::kCenter, AY::kBottom);
    c.text((plot.x0 + plot.x1) / 2, plot.y1 + 34, xLabel, 16, AX::kCenter, AY::kTop);
    c.textVertical(plot.x0 - 72, (plot.y0 + plot.y1) / 2, yLabel, 16);
}

void drawLines(io::Canvas& c, const Rect& plot, const LinePanel& p) {
    double xlo = INFINITY, xhi = -INFINITY, ylo = INFINITY, yhi = -INFINITY;
    auto ty = [&](double y) { return p.logY ? std::log10(y) : y; };
    for (const LineSeries& s : p.series)
        for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
            if (!p.logX || s.x[i] > 0) {
                xlo = std::min(xlo, p.logX ? std::log10(s.x[i]) : s.x[i]);
                xhi = std::max(xhi, p.logX ? std::log10(s.x[i]) : s.x[i]);
            }
            if (p.logY && !(s.y[i] > 0)) continue;
            ylo = std::min(ylo, ty(s.y[i]));
            yhi = std::max(yhi, ty(s.y[i]));
        }
    if (!std::isfinite(xlo)) xlo = 0, xhi = 1;
    if (!std::isfinite(ylo)) ylo = 0, yhi = 1;
    if (xhi == xlo) xhi = xlo + 1;
    if (p.logX) {  // a margin so the extreme points do not sit on the frame
        const double m = (xhi - xlo) * 0.03;
        xlo -= m, xhi += m;
    }
    auto tx = [&](double x) { return p.logX ? (x > 0 ? std::log10(x) : xlo) : x; };
    if (!p.logY) ylo = std::min(ylo, 0.0);
    if (yhi == ylo) yhi = ylo + 1;
    yhi += (yhi - ylo) * 0.05;
    // Grid first, so data draws over it.
    for (double t : niceTicks(ylo, yhi, 6)) {
        const int y = plot.y1 - static_cast<int>((t - ylo) / (yhi - ylo) * plot.h());
        if (y > plot.y0 && y < plot.y1) c.line(plot.x0 + 1, y, plot.x1 - 1, y, kLight);
    }
    for (const LineSeries& s : p.series) {
        int lastX = 0, lastY = 0;
        bool have = false;
        for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
            double yv = s.y[i];
            if (p.logY) yv = yv > 0 ? std::log10(yv) : ylo;
            const int x = plot.x0 + static_cast<int>((tx(s.x[i]) - xlo) / (xhi - xlo) * plot.w());
            const int y = plot.y1 - static_cast<int>((yv - ylo) / (yhi - ylo) * plot.h());
            if (have) thickLine(c, lastX, lastY, x, y, s.color);
            if (s.x.size() <= 120) c.box(x - 2, y - 2, x + 2, y + 2, s.color, true);
            lastX = x, lastY = y, have = true;
        }
    }
    drawAxes(c, plot, p.title, p.xLabel, p.yLabel, xlo, xhi, ylo, yhi, p.logY, p.logX);
    // Legend on a white card, in the top corner (left or right) that covers fewer data points.
    int entries = 0, widest = 0;
    for (const LineSeries& s : p.series)
        if (!s.label.empty()) {
            ++entries;
            widest = std::max(widest, static_cast<int>(s.label.size()) * 9);
        }
    if (entries == 0) return;
    const int cardW = 50 + widest, cardH = 6 + 22 * entries;
    auto covered = [&](int x0) {
        int n = 0;
        for (const LineSeries& s : p.series)
            for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
                double yv = s.y[i];
                if (p.logY) yv = yv > 0 ? std::log10(yv) : ylo;
                const int x =
                    plot.x0 + static_cast<int>((tx(s.x[i]) - xlo) / (xhi - xlo) * plot.w());
                const int y = plot.y1 - static_cast<int>((yv - ylo) / (yhi - ylo) * plot.h());
                n += x >= x0 && x <= x0 + cardW && y >= plot.y0 && y <= plot.y0 + 4 + cardH;
            }
        return n;
    };
    const int leftX = plot.x0 + 6, rightX = plot.x1 - 6 - cardW;
    const int cx = covered(rightX) < covered(leftX) ? rightX : leftX;
    c.box(cx, plot.y0 + 4, cx + cardW, plot.y0 + 4 + cardH, kWhite, true);
    c.box(cx, plot.y0 + 4, cx + cardW, plot.y0 + 4 + cardH, kGrey, false);
    int ly = plot.y0 + 18;
    for (const LineSeries& s : p.series) {
        if (s.label.empty()) continue;
        c.box(cx + 6, ly - 3, cx + 30, ly + 1, s.color, true);
        c.text(cx + 38, ly, s.label, 15, AX::kLeft, AY::kCenter);
        ly += 22;
    }
}

void drawHeatmap(io::Canvas& c, const Rect& full, const HeatmapPanel& p) {
    const Rect plot{full.x0, full.y0, full.x1 - 90, full.y1};
    double vmax = 0;
    auto tv = [&](double v) { return p.logScale ? std::log10(1.0 + std::max(0.0, v)) : v; };
    for (double v : p.values) vmax = std::max(vmax, tv(v));
    if (vmax <= 0) vmax = 1;
    if (p.cols > 0 && p.rows > 0 && plot.w() > 1 && plot.h() > 1) {
        // The cells' pixels inside the frame, handed over in one piece.
        const int w = plot.w() - 1, h = plot.h() - 1;
        std::vector<float> pixels(size_t(w) * size_t(h) * 3);
        for (int y = plot.y0 + 1; y < plot.y1; ++y) {
            const int row = std::clamp(static_cast<int>((plot.y1 - y) / double(plot.h()) * p.rows),
                                       0, p.rows - 1);
            for (int x = plot.x0 + 1; x < plot.x1; ++x) {
                const int col = std::clamp(
                    static_cast<int>((x - plot.x0) / double(plot.w()) * p.cols), 0, p.cols - 1);
                const Rgb rgb =
                    viridis(tv(p.values[static_cast<size_t>(row) * p.cols + col]) / vmax);
                std::copy(rgb.begin(), rgb.end(),
                          pixels.begin() + std::ptrdiff_t((size_t(y - plot.y0 - 1) * size_t(w) +
                                                           size_t(x - plot.x0 - 1)) *
                                                          3));
            }
        }
        c.setPixels(plot.x0 + 1, plot.y0 + 1, w, h, pixels.data());
    }
    drawAxes(c, plot, p.title, p.xLabel, p.yLabel, p.x0, p.x1, p.y0, p.y1, false);
    // Colour bar.
    const Rect bar{plot.x1 + 20, plot.y0, plot.x1 + 40, plot.y1};
    for (int y = bar.y0; y <= bar.y1; ++y) {
        const Rgb rgb = viridis(double(bar.y1 - y) / bar.h());
        c.line(bar.x0, y, bar.x1, y, rgb);
    }
    c.box(bar.x0, bar.y0, bar.x1, bar.y1, kGrey, false);
    const double top = p.logScale ? std::pow(10.0, vmax) - 1 : vmax;
    char b[64];
    std::snprintf(b, sizeof b, "%.3g", top);
    c.text(bar.x1 + 4, bar.y0, b, 14, AX::kLeft, AY::kTop);
    c.text(bar.x1 + 4, bar.y1, "0", 14, AX::kLeft, AY::kBottom);
    c.textVertical(bar.x1 + 30, (bar.y0 + bar.y1) / 2, p.valueLabel, 15);
}

}  // namespace

std::vector<double> niceTicks(double lo, double hi, int target) {
    std::vector<double> ticks;
    if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi) || target < 1) return ticks;
    const double raw = (hi - lo) / target;
    const double mag = std::pow(10.0, std::floor(std::log10(raw)));
    double step = mag;
    for (double m : {1.0, 2.0, 5.0, 10.0})
        if (raw <= m * mag) {
            step = m * mag;
            break;
        }
    for (double t = std::ceil(lo / step) * step; t <= hi + step * 1e-9; t += step)
        ticks.push_back(std::fabs(t) < step * 1e-9 ? 0.0 : t);
    return ticks;
}

Status writeFigure(const Figure& fig, const std::string& path) {
    if (fig.width < 200 || fig.height < 150 || fig.width > 16384 || fig.height > 16384)
        return invalidArgument(path + ": figure size out of range");
    VS_ASSIGN_OR_RETURN(io::Canvas c, io::Canvas::create(fig.width, fig.height));
    const int top = fig.title.empty() ? 10 : 50;
    c.text(fig.width / 2, 12, fig.title, 22, AX::kCenter, AY::kTop);
    const int n = std::max<int>(1, static_cast<int>(fig.panels.size()));
    const int ph = (fig.height - top) / n;
    for (int i = 0; i < static_cast<int>(fig.panels.size()); ++i) {
        const Rect r{100, top + i * ph + 36, fig.width - 40, top + (i + 1) * ph - 70};
        if (const auto* lp = std::get_if<LinePanel>(&fig.panels[static_cast<size_t>(i)]))
            drawLines(c, r, *lp);
        else
            drawHeatmap(c, r, std::get<HeatmapPanel>(fig.panels[static_cast<size_t>(i)]));
    }
    return c.write(path);
}

}  // namespace vs::plot
