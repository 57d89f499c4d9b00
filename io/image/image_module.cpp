// libvolstream_image: every OpenImageIO call of volstream behind the C table of image_module_abi.h,
// built as a module that volstream_io loads on the first image call.
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "image_module_abi.h"

struct VsImageFile {
    std::unique_ptr<OIIO::ImageInput> in;
    VsImageFileInfo info;
};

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

int sampleTypeOf(OIIO::TypeDesc t) {
    if (t == OIIO::TypeDesc::UINT8) return VS_IMAGE_SAMPLE_UINT8;
    if (t == OIIO::TypeDesc::INT8) return VS_IMAGE_SAMPLE_INT8;
    if (t == OIIO::TypeDesc::UINT16) return VS_IMAGE_SAMPLE_UINT16;
    if (t == OIIO::TypeDesc::INT16) return VS_IMAGE_SAMPLE_INT16;
    if (t == OIIO::TypeDesc::UINT32) return VS_IMAGE_SAMPLE_UINT32;
    if (t == OIIO::TypeDesc::INT32) return VS_IMAGE_SAMPLE_INT32;
    if (t == OIIO::TypeDesc::UINT64) return VS_IMAGE_SAMPLE_UINT64;
    if (t == OIIO::TypeDesc::INT64) return VS_IMAGE_SAMPLE_INT64;
    if (t == OIIO::TypeDesc::HALF || t == OIIO::TypeDesc::FLOAT) return VS_IMAGE_SAMPLE_FLOAT32;
    if (t == OIIO::TypeDesc::DOUBLE) return VS_IMAGE_SAMPLE_FLOAT64;
    return VS_IMAGE_SAMPLE_UNSUPPORTED;
}

OIIO::TypeDesc typeDescOf(int sampleType) {
    switch (sampleType) {
        case VS_IMAGE_SAMPLE_UINT8:
            return OIIO::TypeDesc::UINT8;
        case VS_IMAGE_SAMPLE_INT8:
            return OIIO::TypeDesc::INT8;
        case VS_IMAGE_SAMPLE_UINT16:
            return OIIO::TypeDesc::UINT16;
        case VS_IMAGE_SAMPLE_INT16:
            return OIIO::TypeDesc::INT16;
        case VS_IMAGE_SAMPLE_UINT32:
            return OIIO::TypeDesc::UINT32;
        case VS_IMAGE_SAMPLE_INT32:
            return OIIO::TypeDesc::INT32;
        case VS_IMAGE_SAMPLE_UINT64:
            return OIIO::TypeDesc::UINT64;
        case VS_IMAGE_SAMPLE_INT64:
            return OIIO::TypeDesc::INT64;
        case VS_IMAGE_SAMPLE_FLOAT32:
            return OIIO::TypeDesc::FLOAT;
        case VS_IMAGE_SAMPLE_FLOAT64:
            return OIIO::TypeDesc::DOUBLE;
        default:
            return OIIO::TypeDesc::UNKNOWN;
    }
}

std::string shapeOf(const OIIO::ImageSpec& s) {
    return std::to_string(s.width) + "x" + std::to_string(s.height) +
           (s.depth > 1 ? "x" + std::to_string(s.depth) : "") + ", " + std::to_string(s.nchannels) +
           " channel(s) of " + s.format.c_str();
}

// Every page's spec is read here (one directory parse each, no pixels), so a page that differs
// from the first is refused at open rather than in the middle of a read.
VsImageFile* fileOpen(const char* path, VsImageFileInfo* info, VsImageErrorFn error, void* user) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) {
        report(error, user, "cannot read image: " + OIIO::geterror());
        return nullptr;
    }
    const OIIO::ImageSpec first = in->spec();
    if (first.width <= 0 || first.height <= 0 || first.depth <= 0 || first.nchannels < 1) {
        report(error, user, "not an image (size " + shapeOf(first) + ")");
        return nullptr;
    }
    const int type = sampleTypeOf(first.format);
    if (type == VS_IMAGE_SAMPLE_UNSUPPORTED) {
        report(error, user, std::string("unsupported sample type ") + first.format.c_str());
        return nullptr;
    }
    int pages = 1;
    while (pages < std::numeric_limits<int>::max() && in->seek_subimage(pages, 0)) {
        const OIIO::ImageSpec& s = in->spec();
        if (s.width != first.width || s.height != first.height || s.depth != first.depth ||
            s.nchannels != first.nchannels || s.format != first.format) {
            report(error, user,
                   "page " + std::to_string(pages) + " is " + shapeOf(s) + ", unlike page 0 (" +
                       shapeOf(first) + ")");
            return nullptr;
        }
        ++pages;
    }
    in->seek_subimage(0, 0);
    auto* f = new VsImageFile{std::move(in), {}};
    f->info.width = first.width;
    f->info.height = first.height;
    f->info.depth = first.depth;
    f->info.pages = pages;
    f->info.channels = first.nchannels;
    f->info.sampleType = type;
    std::snprintf(f->info.format, sizeof(f->info.format), "%s", f->in->format_name());
    *info = f->info;
    return f;
}

int fileReadPage(VsImageFile* f, int page, int channel, void* out, VsImageErrorFn error,
                 void* user) {
    if (page < 0 || page >= f->info.pages || channel < 0 || channel >= f->info.channels) {
        report(error, user,
               "page " + std::to_string(page) + " channel " + std::to_string(channel) +
                   " outside the file");
        return VS_IMAGE_INVALID;
    }
    // read_image takes a whole subimage; native byte order is the host's after OIIO.
    if (!f->in->read_image(page, 0, channel, channel + 1, typeDescOf(f->info.sampleType), out)) {
        std::string e = f->in->geterror();
        report(error, user,
               "cannot decode page " + std::to_string(page) + ": " +
                   (e.empty() ? OIIO::geterror() : e));
        return VS_IMAGE_CORRUPT;
    }
    return VS_IMAGE_OK;
}

void fileClose(VsImageFile* f) {
    if (f && f->in) f->in->close();
    delete f;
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

const VsImageModule kModule = {VS_IMAGE_MODULE_ABI, writeRgba,  read,         fileOpen,
                               fileReadPage,        fileClose,  canvasCreate, canvasDestroy,
                               canvasLine,          canvasBox,  canvasText,   canvasTextVertical,
                               canvasPixels,        canvasWrite};

}  // namespace

extern "C" __attribute__((visibility("default"))) const VsImageModule* vs_image_module(
    uint32_t abi) {
    return abi == VS_IMAGE_MODULE_ABI ? &kModule : nullptr;
}
