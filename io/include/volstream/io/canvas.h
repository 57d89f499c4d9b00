// An RGB drawing surface (lines, boxes, text, pixels) drawn and written by the image module, so
// that charts, like every image, load OpenImageIO only when one is made.
#pragma once

#include <array>
#include <string>

#include "volstream/core/status.h"

struct VsImageCanvas;
struct VsImageModule;

namespace vs::io {

using Rgb = std::array<float, 3>;

/// A width x height RGB float image, pixel (0, 0) at the top left, filled white at creation.
/// Drawing outside it is clipped; text is DejaVu Sans where installed (OIIO's default otherwise).
class Canvas {
  public:
    enum class AlignX { kLeft = 0, kRight = 1, kCenter = 2 };
    enum class AlignY { kBaseline = 0, kTop = 1, kBottom = 2, kCenter = 3 };

    /// A white canvas; fails when the image module cannot be loaded or the size is not positive.
    static Result<Canvas> create(int width, int height);

    Canvas(Canvas&& other) noexcept;
    Canvas& operator=(Canvas&& other) noexcept;
    Canvas(const Canvas&) = delete;
    Canvas& operator=(const Canvas&) = delete;
    ~Canvas();

    int width() const { return m_width; }
    int height() const { return m_height; }

    /// A one-pixel line between the two points, both included.
    void line(int x0, int y0, int x1, int y1, const Rgb& rgb);
    /// The rectangle with corners (x0, y0) and (x1, y1), outlined or filled.
    void box(int x0, int y0, int x1, int y1, const Rgb& rgb, bool fill);
    /// `text` of `size` pixels, placed at (x, y) as the alignments say; nothing for "".
    void text(int x, int y, const std::string& text, int size, AlignX alignX, AlignY alignY,
              const Rgb& rgb = {0.f, 0.f, 0.f});
    /// `text` turned 90 degrees counter-clockwise (reading upwards), centred on (x, y).
    void textVertical(int x, int y, const std::string& text, int size,
                      const Rgb& rgb = {0.f, 0.f, 0.f});
    /// Copies `width` x `height` RGB floats (rows top to bottom) to the rectangle at (x0, y0).
    void setPixels(int x0, int y0, int width, int height, const float* rgb);

    /// Writes the canvas as 8 bits per channel to `path` (PNG, or any format OpenImageIO infers
    /// from the extension) through a temporary name, so a failed write leaves nothing there.
    Status write(const std::string& path) const;

  private:
    Canvas(const VsImageModule* module, VsImageCanvas* handle, int width, int height)
        : m_module(module), m_handle(handle), m_width(width), m_height(height) {}
    const VsImageModule* m_module = nullptr;
    VsImageCanvas* m_handle = nullptr;
    int m_width = 0, m_height = 0;
};

}  // namespace vs::io
