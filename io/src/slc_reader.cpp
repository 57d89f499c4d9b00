// VolVis SLC reader (.slc, magic 11111): 8-bit voxels, raw or run-length-encoded slices after a
// text header and an RGB icon. RLE slices are indexed at open and decoded per slab.
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "payload_source.h"
#include "readers.h"
#include "text_scan.h"

namespace vs::io {

namespace {

/// One run-length-encoded slice: where its bytes are and how many.
struct SlcSlice {
    uint64_t offset = 0;
    uint64_t bytes = 0;
};

// VolVis 8-bit RLE: a control byte c; low 7 bits = run length (0 ends the slice); high bit set:
// that many literal bytes follow, clear: one byte repeated that many times.
Status decodeRle(const unsigned char* in, size_t inSize, unsigned char* out, size_t outSize,
                 const std::string& what) {
    size_t i = 0, o = 0;
    while (o < outSize) {
        if (i >= inSize)
            return corrupt(what + ": RLE data ends after " + std::to_string(o) + " of " +
                           std::to_string(outSize) + " voxels");
        const unsigned char c = in[i++];
        const size_t run = c & 0x7f;
        if (run == 0)
            return corrupt(what + ": RLE data ends after " + std::to_string(o) + " of " +
                           std::to_string(outSize) + " voxels");
        if (run > outSize - o) return corrupt(what + ": RLE run overflows the slice");
        if (c & 0x80) {
            if (run > inSize - i) return corrupt(what + ": RLE literal run past the slice's data");
            std::memcpy(out + o, in + i, run);
            i += run;
        } else {
            if (i >= inSize) return corrupt(what + ": RLE run without its value");
            std::memset(out + o, in[i++], run);
        }
        o += run;
    }
    return Status::Ok();
}

class SlcRleSource final : public VolumeSource {
  public:
    SlcRleSource(std::string path, VolumeInfo info, RandomAccessFile file,
                 std::vector<SlcSlice> slices)
        : VolumeSource(std::move(path), std::move(info)),
          m_file(std::move(file)),
          m_slices(std::move(slices)) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t plane = static_cast<size_t>(m_info.dims.sliceCount());
        auto* dst = static_cast<unsigned char*>(out);
        for (int64_t z = z0; z < z0 + nz; ++z, dst += plane) {
            const SlcSlice& s = m_slices[static_cast<size_t>(z)];
            m_buf.resize(static_cast<size_t>(s.bytes));
            VS_RETURN_IF_ERROR(m_file.readAt(s.offset, m_buf.data(), m_buf.size()));
            VS_RETURN_IF_ERROR(decodeRle(m_buf.data(), m_buf.size(), dst, plane,
                                         m_path + ": slice " + std::to_string(z)));
        }
        return Status::Ok();
    }

  private:
    RandomAccessFile m_file;
    std::vector<SlcSlice> m_slices;
    std::vector<unsigned char> m_buf;
};

Result<std::unique_ptr<VolumeSource>> openSlc(const std::string& path, const OpenOptions& options) {
    VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(path));
    TextScanner scan(file);
    std::string w;
    auto next = [&](const std::string& what) -> Result<std::string> {
        VS_ASSIGN_OR_RETURN(const bool got, scan.token(w));
        if (!got) return corrupt(path + ": SLC header ends where " + what + " was expected");
        return w;
    };
    auto nextInt = [&](const std::string& what) -> Result<int64_t> {
        VS_ASSIGN_OR_RETURN(const std::string t, next(what));
        auto v = parseInt64(t);
        if (!v) return corrupt(path + ": SLC " + what + ": bad integer '" + t.substr(0, 40) + "'");
        return *v;
    };
    VS_ASSIGN_OR_RETURN(const int64_t magic, nextInt("magic number"));
    if (magic != 11111) return corrupt(path + ": not an SLC file (magic number is not 11111)");
    Dims3 dims;
    VS_ASSIGN_OR_RETURN(dims.x, nextInt("x size"));
    VS_ASSIGN_OR_RETURN(dims.y, nextInt("y size"));
    VS_ASSIGN_OR_RETURN(dims.z, nextInt("z size"));
    VS_ASSIGN_OR_RETURN(const int64_t bits, nextInt("bits per voxel"));
    std::array<double, 3> spacing{1, 1, 1};
    for (int i = 0; i < 3; ++i) {
        VS_ASSIGN_OR_RETURN(const std::string t, next("spacing"));
        auto v = parseFloat64(t);
        if (!v) return corrupt(path + ": SLC spacing: bad number '" + t.substr(0, 40) + "'");
        if (std::isfinite(*v) && std::fabs(*v) > 0) spacing[i] = std::fabs(*v);
    }
    for (const char* what : {"unit type", "data origin", "data modification"}) {
        VS_ASSIGN_OR_RETURN(const int64_t ignored, nextInt(what));
        (void)ignored;
    }
    VS_ASSIGN_OR_RETURN(const int64_t compression, nextInt("compression"));
    VS_RETURN_IF_ERROR(checkDims(path, dims, options));
    if (bits != 8)
        return unsupported(path + ": SLC with " + std::to_string(bits) +
                           " bits per voxel is not supported (8)");
    if (compression != 0 && compression != 1)
        return unsupported(path + ": SLC compression " + std::to_string(compression) +
                           " is not supported (0: none, 1: run-length)");
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but an SLC file holds one volume");
    VS_ASSIGN_OR_RETURN(const int64_t iconW, nextInt("icon width"));
    VS_ASSIGN_OR_RETURN(const int64_t iconH, nextInt("icon height"));
    VS_ASSIGN_OR_RETURN(const bool x, scan.consume('X'));
    if (!x) return corrupt(path + ": SLC icon size is not followed by 'X'");
    // The icon's red, green and blue planes follow the 'X' directly.
    uint64_t iconBytes = 0;
    if (iconW < 0 || iconH < 0 ||
        !checkedMul(static_cast<uint64_t>(iconW), static_cast<uint64_t>(iconH), &iconBytes) ||
        !checkedMul(iconBytes, 3, &iconBytes) || iconBytes > file.size() ||
        scan.offset() > file.size() - iconBytes)
        return corrupt(path + ": SLC icon of " + std::to_string(iconW) + "x" +
                       std::to_string(iconH) + " runs past the end of the file");
    const uint64_t dataStart = scan.offset() + iconBytes;

    VolumeInfo info;
    info.dims = dims;
    info.type = ScalarType::kUInt8;
    info.spacing = spacing;
    info.format = "slc";
    if (compression == 0) {
        PayloadLayout layout;
        layout.rowsPerFile = dims.y * dims.z;
        layout.files.push_back(PayloadFile{path, dataStart, 0});
        return openPayload(path, std::move(info), 1, std::move(layout));
    }
    // Each slice is "SIZE X" then SIZE bytes; the index costs 16 bytes per slice, and every slice
    // takes at least 3 bytes of file, so a hostile z size fails at the end of the file first.
    std::vector<SlcSlice> slices;
    scan.seek(dataStart);
    const uint64_t plane = static_cast<uint64_t>(dims.sliceCount());
    for (int64_t z = 0; z < dims.z; ++z) {
        const std::string what = "slice " + std::to_string(z) + " size";
        VS_ASSIGN_OR_RETURN(const int64_t size, nextInt(what));
        VS_ASSIGN_OR_RETURN(const bool mark, scan.consume('X'));
        if (!mark) return corrupt(path + ": SLC " + what + " is not followed by 'X'");
        const uint64_t at = scan.offset();
        // RLE can at most double a slice (one control byte per literal run of up to 127).
        if (size < 0 || static_cast<uint64_t>(size) > 2 * plane + 2)
            return corrupt(path + ": SLC slice " + std::to_string(z) + " claims " +
                           std::to_string(size) + " bytes for " + std::to_string(plane) +
                           " voxels");
        if (static_cast<uint64_t>(size) > file.size() - at)
            return corrupt(path + ": truncated data: SLC slice " + std::to_string(z) + " needs " +
                           std::to_string(size) + " bytes from byte " + std::to_string(at) +
                           ", file has " + std::to_string(file.size()) + " bytes");
        slices.push_back(SlcSlice{at, static_cast<uint64_t>(size)});
        scan.skip(static_cast<uint64_t>(size));
    }
    info.encoding = "rle";
    info.storedBytes = file.size() - dataStart;
    return std::unique_ptr<VolumeSource>(
        new SlcRleSource(path, std::move(info), std::move(file), std::move(slices)));
}

bool sniffSlc(const unsigned char* head, size_t n) {
    size_t i = 0;
    while (i < n && (head[i] == ' ' || head[i] == '\t' || head[i] == '\r' || head[i] == '\n')) ++i;
    return n - i >= 6 && std::memcmp(head + i, "11111", 5) == 0 &&
           (head[i + 5] == ' ' || head[i + 5] == '\n' || head[i + 5] == '\r' ||
            head[i + 5] == '\t');
}

}  // namespace

const FormatReader& slcFormat() {
    static const FormatReader kFormat{"SLC", {".slc"}, sniffSlc, openSlc};
    return kFormat;
}

}  // namespace vs::io
