// PNG / EXR output and input through OpenImageIO (2.4 API).
#include "volstream/io/image_io.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <filesystem>
#include <system_error>
#include <unistd.h>

namespace vs::io {

Status writeRgbaImage(const std::string& path, int width, int height, const float* rgba) {
    if (width <= 0 || height <= 0) return invalidArgument(path + ": empty image");
    const std::filesystem::path p(path);
    const std::string ext = p.extension().string();
    // The temporary keeps the extension: OIIO picks the format by it.
    const std::string tmp = (p.parent_path() / ("." + p.stem().string() + ".tmp-" +
                                                std::to_string(::getpid()) + ext))
                                .string();
    OIIO::ImageSpec spec(width, height, 4, OIIO::TypeDesc::FLOAT);
    spec.alpha_channel = 3;
    OIIO::ImageBuf buf(spec, const_cast<float*>(rgba));  // wraps, no copy
    const bool exr = ext == ".exr" || ext == ".EXR";
    buf.set_write_format(exr ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::UINT8);
    if (!buf.write(tmp)) {
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
        std::string err = buf.geterror();
        if (err.empty()) err = OIIO::geterror();
        return ioError(path + ": cannot write image: " + err);
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) {
        std::filesystem::remove(tmp, ec);
        return ioError(path + ": cannot rename the finished image into place: " + ec.message());
    }
    return Status::Ok();
}

Result<RgbaImage> readRgbaImage(const std::string& path) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) return ioError(path + ": cannot read image: " + OIIO::geterror());
    const OIIO::ImageSpec& spec = in->spec();
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels < 1 || spec.depth != 1)
        return corrupt(path + ": not a 2D image");
    if (int64_t(spec.width) * spec.height > (int64_t(1) << 28))
        return resourceExhausted(path + ": image too large");
    const int n = spec.nchannels;
    std::vector<float> raw(size_t(spec.width) * spec.height * n);
    if (!in->read_image(0, 0, 0, n, OIIO::TypeDesc::FLOAT, raw.data()))
        return corrupt(path + ": cannot decode image: " + in->geterror());
    RgbaImage img;
    img.width = spec.width;
    img.height = spec.height;
    img.rgba.resize(size_t(spec.width) * spec.height * 4);
    for (size_t i = 0; i < size_t(spec.width) * spec.height; ++i) {
        const float* s = raw.data() + i * n;
        const float a = n == 4 ? s[3] : (n == 2 ? s[1] : 1.0f);
        const int colours = n >= 3 ? 3 : 1;
        for (int c = 0; c < 3; ++c) img.rgba[4 * i + c] = s[colours == 3 ? c : 0];
        img.rgba[4 * i + 3] = a;
    }
    // OIIO hands back associated alpha unless the file says otherwise (PNG is unassociated on
    // disk; OIIO premultiplies on read by default).
    return img;
}

}  // namespace vs::io
