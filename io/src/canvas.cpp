// Canvas: each drawing call goes to the image module's canvas, loaded when the first is created.
#include "volstream/io/canvas.h"

#include <utility>

#include "image_module.h"

namespace vs::io {

Result<Canvas> Canvas::create(int width, int height) {
    if (width <= 0 || height <= 0) return invalidArgument("canvas size must be positive");
    VS_ASSIGN_OR_RETURN(const VsImageModule* module, detail::imageModule());
    const float white[3] = {1.f, 1.f, 1.f};
    VsImageCanvas* h = module->canvasCreate(width, height, white);
    if (!h)
        return resourceExhausted("cannot make a " + std::to_string(width) + " x " +
                                 std::to_string(height) + " canvas");
    return Canvas(module, h, width, height);
}

Canvas::Canvas(Canvas&& other) noexcept
    : m_module(other.m_module),
      m_handle(std::exchange(other.m_handle, nullptr)),
      m_width(other.m_width),
      m_height(other.m_height) {}

Canvas& Canvas::operator=(Canvas&& other) noexcept {
    if (this != &other) {
        if (m_handle) m_module->canvasDestroy(m_handle);
        m_module = other.m_module;
        m_handle = std::exchange(other.m_handle, nullptr);
        m_width = other.m_width;
        m_height = other.m_height;
    }
    return *this;
}

Canvas::~Canvas() {
    if (m_handle) m_module->canvasDestroy(m_handle);
}

void Canvas::line(int x0, int y0, int x1, int y1, const Rgb& rgb) {
    m_module->canvasLine(m_handle, x0, y0, x1, y1, rgb.data());
}

void Canvas::box(int x0, int y0, int x1, int y1, const Rgb& rgb, bool fill) {
    m_module->canvasBox(m_handle, x0, y0, x1, y1, rgb.data(), fill ? 1 : 0);
}

void Canvas::text(int x, int y, const std::string& text, int size, AlignX alignX, AlignY alignY,
                  const Rgb& rgb) {
    if (text.empty()) return;
    m_module->canvasText(m_handle, x, y, text.c_str(), size, int(alignX), int(alignY), rgb.data());
}

void Canvas::textVertical(int x, int y, const std::string& text, int size, const Rgb& rgb) {
    if (text.empty()) return;
    m_module->canvasTextVertical(m_handle, x, y, text.c_str(), size, rgb.data());
}

void Canvas::setPixels(int x0, int y0, int width, int height, const float* rgb) {
    m_module->canvasPixels(m_handle, x0, y0, width, height, rgb);
}

Status Canvas::write(const std::string& path) const {
    return detail::writeThroughTemporary(path, [&](const char* tmp, detail::ModuleError& err) {
        return m_module->canvasWrite(m_handle, tmp, &detail::ModuleError::collect, &err);
    });
}

}  // namespace vs::io
