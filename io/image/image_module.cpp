// libvolstream_image: every OpenImageIO call of volstream behind the C table of image_module_abi.h,
// built as a module that volstream_io loads on the first image call.
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <filesystem>
#include <string>
#include <vector>

#include "image_module_abi.h"

struct VsImageCanvas {
    OIIO::ImageBuf buf;
    std::string font;
};

namespace {

static_assert(int(OIIO::ImageBufAlgo::TextAlignX::Left) == 0 &&
              int(OIIO::ImageBufAlgo::TextAlignX::Right) == 1 &&
              int(OIIO::ImageBufAlgo::TextAlignX::Center) == 2);
static_assert(int(OIIO::ImageBufAlgo::TextAlignY::Baseline) == 0 &&
              int(OIIO::ImageBufAlgo::TextAlignY::Top) == 1 &&
              int(OIIO::ImageBufAlgo::TextAlignY::Bottom) == 2 &&
              int(OIIO::ImageBufAlgo::TextAlignY::Center) == 3);

void report(VsImageErrorFn error, void* user, const std::string& message) {
    if (error) error(user, message.c_str());
}

int writeRgba(const char* path, int width, int height, const float* rgba, int half,
              VsImageErrorFn error, void* user) {
    OIIO::ImageSpec spec(width, height, 4, OIIO::TypeDesc::FLOAT);
    spec.alpha_channel = 3;
    OIIO::ImageBuf buf(spec, const_cast<float*>(rgba));  // wraps, no copy
    buf.set_write_format(half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::UINT8);
    if (!buf.write(path)) {
        std::string err = buf.geterror();
        if (err.empty()) err = OIIO::geterror();
        report(error, user, "cannot write image: " + err);
        return VS_IMAGE_IO_ERROR;
    }
    return VS_IMAGE_OK;
}

int read(const char* path, int64_t maxPixels, VsImageAllocFn alloc, VsImageErrorFn error,
         void* user) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) {
        report(error, user, "cannot read image: " + OIIO::geterror());
        return VS_IMAGE_IO_ERROR;
    }
    const OIIO::ImageSpec& spec = in->spec();
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels < 1 || spec.depth != 1) {
        report(error, user, "not a 2D image");
        return VS_IMAGE_CORRUPT;
    }
    if (int64_t(spec.width) * spec.height > maxPixels) {
        report(error, user, "image too large");
        return VS_IMAGE_TOO_LARGE;
    }
    float* out = alloc(user, spec.width, spec.height, spec.nchannels);
    if (!out) {
        report(error, user, "image too large");
        return VS_IMAGE_TOO_LARGE;
    }
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, out)) {
        report(error, user, "cannot decode image: " + in->geterror());
        return VS_IMAGE_CORRUPT;
    }
    return VS_IMAGE_OK;
}

// The Debian font every machine with fontconfig has (fonts-dejavu-core); OIIO searches too.
std::string fontPath() {
    for (const char* p : {"/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                          "/usr/share/fonts/dejavu/DejaVuSans.ttf"})
        if (std::filesystem::exists(p)) return p;
    return "";
}

VsImageCanvas* canvasCreate(int width, int height, const float* background) {
    if (width <= 0 || height <= 0) return nullptr;
    auto* c = new VsImageCanvas{
        OIIO::ImageBuf(OIIO::ImageSpec(width, height, 3, OIIO::TypeDesc::FLOAT)), fontPath()};
    OIIO::ImageBufAlgo::fill(c->buf, OIIO::cspan<float>(background, 3));
    return c;
}

void canvasDestroy(VsImageCanvas* c) { delete c; }

void canvasLine(VsImageCanvas* c, int x0, int y0, int x1, int y1, const float* rgb) {
    OIIO::ImageBufAlgo::render_line(c->buf, x0, y0, x1, y1, OIIO::cspan<float>(rgb, 3));
}

void canvasBox(VsImageCanvas* c, int x0, int y0, int x1, int y1, const float* rgb, int fill) {
    OIIO::ImageBufAlgo::render_box(c->buf, x0, y0, x1, y1, OIIO::cspan<float>(rgb, 3), fill != 0);
}

void canvasText(VsImageCanvas* c, int x, int y, const char* text, int size, int alignX, int alignY,
                const float* rgb) {
    OIIO::ImageBufAlgo::render_text(c->buf, x, y, text, size, c->font, OIIO::cspan<float>(rgb, 3),
                                    OIIO::ImageBufAlgo::TextAlignX(alignX),
                                    OIIO::ImageBufAlgo::TextAlignY(alignY));
}

// Render into a scratch buffer, rotate, paste.
void canvasTextVertical(VsImageCanvas* c, int x, int y, const char* text, int size,
                        const float* rgb) {
    OIIO::ROI r = OIIO::ImageBufAlgo::text_size(text, size, c->font);
    if (!r.defined()) return;
    const int w = r.width() + 4, h = size + size / 2;
    OIIO::ImageBuf tmp(OIIO::ImageSpec(w, h, 3, OIIO::TypeDesc::FLOAT));
    const float white[3] = {1.f, 1.f, 1.f};
    OIIO::ImageBufAlgo::fill(tmp, white);
    OIIO::ImageBufAlgo::render_text(tmp, 2, size, text, size, c->font, OIIO::cspan<float>(rgb, 3));
    OIIO::ImageBuf rot = OIIO::ImageBufAlgo::rotate270(tmp);
    OIIO::ImageBufAlgo::paste(c->buf, x - h / 2, y - w / 2, 0, 0, rot);
}

void canvasPixels(VsImageCanvas* c, int x0, int y0, int width, int height, const float* rgb) {
    if (width <= 0 || height <= 0) return;
    c->buf.set_pixels(OIIO::ROI(x0, x0 + width, y0, y0 + height, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT,
                      rgb);
}

int canvasWrite(const VsImageCanvas* c, const char* path, VsImageErrorFn error, void* user) {
    OIIO::ImageBuf out = c->buf.copy(OIIO::TypeDesc::UINT8);
    if (!out.write(path)) {
        report(error, user, "cannot write image: " + out.geterror());
        return VS_IMAGE_IO_ERROR;
    }
    return VS_IMAGE_OK;
}

const VsImageModule kModule = {VS_IMAGE_MODULE_ABI, writeRgba,    read,       canvasCreate,
                               canvasDestroy,       canvasLine,   canvasBox,  canvasText,
                               canvasTextVertical,  canvasPixels, canvasWrite};

}  // namespace

extern "C" __attribute__((visibility("default"))) const VsImageModule* vs_image_module(
    uint32_t abi) {
    return abi == VS_IMAGE_MODULE_ABI ? &kModule : nullptr;
}
