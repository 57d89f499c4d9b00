// TIFF stacks through the image module (OpenImageIO): a multi-page TIFF is a volume of one page per
// z, and a directory of 2D TIFF or PNG slices of one size and type is a volume of one file per z.
#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>

#include "image_module.h"
#include "readers.h"
#include "volstream/io/series.h"

namespace vs::io {

namespace {

namespace fs = std::filesystem;

std::string lowerName(const fs::path& p) {
    std::string s = p.filename().string();
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

bool endsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool isTiffName(const std::string& lower) {
    return endsWith(lower, ".tif") || endsWith(lower, ".tiff");
}
bool isSliceName(const std::string& lower) { return isTiffName(lower) || endsWith(lower, ".png"); }

Result<ScalarType> scalarTypeOf(int t) {
    switch (t) {
        case VS_IMAGE_SAMPLE_UINT8:
            return ScalarType::kUInt8;
        case VS_IMAGE_SAMPLE_INT8:
            return ScalarType::kInt8;
        case VS_IMAGE_SAMPLE_UINT16:
            return ScalarType::kUInt16;
        case VS_IMAGE_SAMPLE_INT16:
            return ScalarType::kInt16;
        case VS_IMAGE_SAMPLE_UINT32:
            return ScalarType::kUInt32;
        case VS_IMAGE_SAMPLE_INT32:
            return ScalarType::kInt32;
        case VS_IMAGE_SAMPLE_UINT64:
            return ScalarType::kUInt64;
        case VS_IMAGE_SAMPLE_INT64:
            return ScalarType::kInt64;
        case VS_IMAGE_SAMPLE_FLOAT32:
            return ScalarType::kFloat32;
        case VS_IMAGE_SAMPLE_FLOAT64:
            return ScalarType::kFloat64;
        default:
            return unsupported("unsupported sample type");
    }
}

// One open image file of the module; closed with the object.
class ImageFile {
  public:
    static Result<std::unique_ptr<ImageFile>> open(const std::string& path) {
        VS_ASSIGN_OR_RETURN(const VsImageModule* m, detail::imageModule());
        detail::ModuleError err;
        auto f = std::unique_ptr<ImageFile>(new ImageFile(m));
        f->m_file = m->fileOpen(path.c_str(), &f->m_info, &detail::ModuleError::collect, &err);
        if (!f->m_file) return corrupt(path + ": " + err.message);
        if (f->m_info.channels != 1)
            return unsupported(path + ": has " + std::to_string(f->m_info.channels) +
                               " channels; volstream reads single-channel (grayscale) images "
                               "only, so split the channels first");
        return f;
    }
    ~ImageFile() {
        if (m_file) m_module->fileClose(m_file);
    }
    ImageFile(const ImageFile&) = delete;
    ImageFile& operator=(const ImageFile&) = delete;

    const VsImageFileInfo& info() const { return m_info; }

    Status readPage(const std::string& path, int page, void* out) {
        detail::ModuleError err;
        if (m_module->fileReadPage(m_file, page, 0, out, &detail::ModuleError::collect, &err) !=
            VS_IMAGE_OK)
            return corrupt(path + ": " + err.message);
        return Status::Ok();
    }

  private:
    explicit ImageFile(const VsImageModule* m) : m_module(m) {}
    const VsImageModule* m_module;
    VsImageFile* m_file = nullptr;
    VsImageFileInfo m_info{};
};

std::string shapeOf(const VsImageFileInfo& i, ScalarType t) {
    return std::to_string(i.width) + "x" + std::to_string(i.height) + " with " +
           std::to_string(i.pages) + " page(s) of " + scalarTypeName(t);
}

uint64_t readUnsigned(const unsigned char* p, int n, bool big) {
    uint64_t v = 0;
    for (int k = 0; k < n; ++k) v |= uint64_t(p[big ? n - 1 - k : k]) << (8 * k);
    return v;
}

// What the TIFF directories say, walked without OpenImageIO: libtiff (under OIIO) stops at a
// directory past the end of a file and decodes strips cut short without complaint, so a
// truncated file would read as fewer pages or as zeros; this walk refuses it instead.
struct TiffLayout {
    int64_t pages = 0;
    int64_t depth = 1;  ///< of the first page (SGI ImageDepth)
};

Result<TiffLayout> walkTiff(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::error_code ec;
    const uint64_t size = fs::file_size(path, ec);
    if (!in || ec) return ioError(path + ": cannot open");
    auto readAt = [&](uint64_t at, void* out, uint64_t n) {
        if (at > size || n > size - at) return false;
        in.clear();
        in.seekg(static_cast<std::streamoff>(at));
        return static_cast<bool>(in.read(static_cast<char*>(out), static_cast<std::streamsize>(n)));
    };
    unsigned char h[16] = {};
    if (!readAt(0, h, 8)) return corrupt(path + ": truncated TIFF header");
    const bool big = h[0] == 'M';
    if (!((h[0] == 'I' && h[1] == 'I') || (h[0] == 'M' && h[1] == 'M')))
        return corrupt(path + ": not a TIFF file (no II or MM byte-order mark)");
    const uint64_t version = readUnsigned(h + 2, 2, big);
    const bool bigTiff = version == 43;
    if (version != 42 && !bigTiff)
        return corrupt(path + ": not a TIFF file (version " + std::to_string(version) + ")");
    if (bigTiff && !readAt(0, h, 16)) return corrupt(path + ": truncated BigTIFF header");
    const int countBytes = bigTiff ? 8 : 2, entryBytes = bigTiff ? 20 : 12,
              valueBytes = bigTiff ? 8 : 4;
    uint64_t ifd = bigTiff ? readUnsigned(h + 8, 8, big) : readUnsigned(h + 4, 4, big);
    TiffLayout out;
    std::vector<unsigned char> entries, values;
    while (ifd != 0) {
        const std::string page = "page " + std::to_string(out.pages);
        if (ifd < 8 || ifd >= size)
            return corrupt(path + ": truncated TIFF: the directory of " + page + " at byte " +
                           std::to_string(ifd) + " is past the end of the file (" +
                           std::to_string(size) + " bytes)");
        unsigned char c[8] = {};
        if (!readAt(ifd, c, countBytes)) return corrupt(path + ": truncated TIFF in " + page);
        const uint64_t count = readUnsigned(c, countBytes, big);
        if (count == 0 || count > 4096)
            return corrupt(path + ": TIFF directory of " + page + " has " + std::to_string(count) +
                           " entries");
        entries.resize(static_cast<size_t>(count) * entryBytes + valueBytes);
        if (!readAt(ifd + countBytes, entries.data(), entries.size()))
            return corrupt(path + ": truncated TIFF: the directory of " + page +
                           " runs past the end of the file");
        // Offsets and byte counts of the strips or tiles, each either inline or an array.
        std::vector<uint64_t> arrays[2];
        for (uint64_t k = 0; k < count; ++k) {
            const unsigned char* e = entries.data() + k * entryBytes;
            const uint64_t tag = readUnsigned(e, 2, big), type = readUnsigned(e + 2, 2, big);
            const uint64_t n = readUnsigned(e + 4, bigTiff ? 8 : 4, big);
            const unsigned char* v = e + (bigTiff ? 12 : 8);
            const int es = type == 3 ? 2 : type == 4 ? 4 : type == 16 ? 8 : 0;
            if (tag == 32997 && out.pages == 0 && es && n == 1)
                out.depth = static_cast<int64_t>(readUnsigned(v, es, big));
            const int which = tag == 273 || tag == 324 ? 0 : tag == 279 || tag == 325 ? 1 : -1;
            if (which < 0) continue;
            if (!es || n == 0 || n > size) return corrupt(path + ": bad strip table in " + page);
            const unsigned char* src = v;
            if (n * es > static_cast<uint64_t>(valueBytes)) {
                values.resize(static_cast<size_t>(n * es));
                if (!readAt(readUnsigned(v, valueBytes, big), values.data(), values.size()))
                    return corrupt(path + ": truncated TIFF: the strip table of " + page +
                                   " is past the end of the file");
                src = values.data();
            }
            for (uint64_t i = 0; i < n; ++i)
                arrays[which].push_back(readUnsigned(src + i * es, es, big));
        }
        if (arrays[0].size() != arrays[1].size())
            return corrupt(path + ": TIFF " + page + " has " + std::to_string(arrays[0].size()) +
                           " strip offsets but " + std::to_string(arrays[1].size()) +
                           " byte counts");
        for (size_t i = 0; i < arrays[0].size(); ++i)
            if (arrays[0][i] > size || arrays[1][i] > size - arrays[0][i])
                return corrupt(path + ": truncated TIFF: strip " + std::to_string(i) + " of " +
                               page + " needs bytes up to " +
                               std::to_string(arrays[0][i] + arrays[1][i]) + ", file has " +
                               std::to_string(size));
        ++out.pages;
        const uint64_t next = readUnsigned(entries.data() + count * entryBytes, valueBytes, big);
        // Every writer we know puts directories in increasing order; a pointer backwards is
        // taken as a loop.
        if (next != 0 && next <= ifd)
            return corrupt(path + ": TIFF directory of page " + std::to_string(out.pages) +
                           " points backwards (a loop)");
        ifd = next;
    }
    return out;
}

// A multi-page TIFF: page z is slice z, read only when a slab covers it.
class TiffPagesSource final : public VolumeSource {
  public:
    TiffPagesSource(std::string path, VolumeInfo info, std::unique_ptr<ImageFile> file)
        : VolumeSource(std::move(path), std::move(info)), m_file(std::move(file)) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t sliceBytes =
            static_cast<size_t>(m_info.dims.sliceCount()) * scalarSize(m_info.type);
        auto* dst = static_cast<unsigned char*>(out);
        for (int64_t z = z0; z < z0 + nz; ++z, dst += sliceBytes)
            VS_RETURN_IF_ERROR(m_file->readPage(m_path, static_cast<int>(z), dst));
        return Status::Ok();
    }

  private:
    std::unique_ptr<ImageFile> m_file;
};

// A directory of 2D slices: each slab opens only the files it covers.
class SliceFolderSource final : public VolumeSource {
  public:
    SliceFolderSource(std::string path, VolumeInfo info, std::vector<std::string> files,
                      int sampleType)
        : VolumeSource(std::move(path), std::move(info)),
          m_files(std::move(files)),
          m_sampleType(sampleType) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t sliceBytes =
            static_cast<size_t>(m_info.dims.sliceCount()) * scalarSize(m_info.type);
        auto* dst = static_cast<unsigned char*>(out);
        for (int64_t z = z0; z < z0 + nz; ++z, dst += sliceBytes) {
            const std::string& f = m_files[static_cast<size_t>(z)];
            VS_ASSIGN_OR_RETURN(auto file, ImageFile::open(f));
            const VsImageFileInfo& i = file->info();
            // The file may have changed since open; never write past the slice.
            if (i.width != m_info.dims.x || i.height != m_info.dims.y || i.depth != 1 ||
                i.pages != 1 || i.sampleType != m_sampleType)
                return fail(StatusCode::kCorrupt, f + " changed since the directory was opened");
            VS_RETURN_IF_ERROR(file->readPage(f, 0, dst));
        }
        return Status::Ok();
    }

  private:
    std::vector<std::string> m_files;
    int m_sampleType;
};

Result<std::unique_ptr<VolumeSource>> openTiffFile(const std::string& path,
                                                   const OpenOptions& options) {
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a TIFF stack holds one volume");
    VS_ASSIGN_OR_RETURN(const TiffLayout layout, walkTiff(path));
    VS_ASSIGN_OR_RETURN(auto file, ImageFile::open(path));
    const VsImageFileInfo& i = file->info();
    if (layout.pages != i.pages)
        return corrupt(path + ": " + std::to_string(layout.pages) + " TIFF directories, but " +
                       std::to_string(i.pages) + " pages decode");
    VS_ASSIGN_OR_RETURN(const ScalarType type, scalarTypeOf(i.sampleType));
    if (i.depth > 1)
        return unsupported(path + ": volumetric TIFF pages (ImageDepth " + std::to_string(i.depth) +
                           ") are not supported; write one page per z");
    VolumeInfo info;
    info.dims = Dims3{i.width, i.height, i.pages};
    VS_RETURN_IF_ERROR(checkDims(path, info.dims, options));
    info.type = type;
    info.format = i.format;
    info.encoding = "tiff";
    std::error_code ec;
    info.storedBytes = fs::file_size(path, ec);
    if (ec) info.storedBytes = 0;
    return std::unique_ptr<VolumeSource>(
        new TiffPagesSource(path, std::move(info), std::move(file)));
}

// The image files of a directory (hidden ones left out), in natural name order; empty when the
// directory also holds a volume file of another format, so it stays a series.
std::vector<std::string> sliceFiles(const std::string& dir) {
    std::vector<std::string> out;
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
        if (!e.is_regular_file(ec)) continue;
        const std::string lower = lowerName(e.path());
        if (lower.empty() || lower[0] == '.') continue;
        if (isSliceName(lower)) {
            out.push_back(e.path().string());
        } else if (formatForExtension(lower)) {
            return {};
        }
    }
    if (ec) return {};
    std::sort(out.begin(), out.end(), [](const std::string& a, const std::string& b) {
        return naturalLess(fs::path(a).filename().string(), fs::path(b).filename().string());
    });
    return out;
}

bool isSliceDirectory(const std::string& dir) {
    const std::vector<std::string> files = sliceFiles(dir);
    if (files.empty()) return false;
    const std::string first = lowerName(files.front());
    if (!isTiffName(first)) return true;
    auto layout = walkTiff(files.front());
    return !layout.ok() || (layout->pages == 1 && layout->depth <= 1);
}

Result<std::unique_ptr<VolumeSource>> openSliceDirectory(const std::string& dir,
                                                         const OpenOptions& options) {
    if (options.timeStep != 0)
        return outOfRange(dir + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a directory of slices holds one volume");
    std::vector<std::string> files = sliceFiles(dir);
    if (files.empty()) return notFound(dir + ": directory holds no .tif, .tiff or .png slices");
    VsImageFileInfo first{};
    ScalarType type = ScalarType::kUInt8;
    // Every slice is checked at open (headers only), so a bad one fails here, by name.
    for (size_t k = 0; k < files.size(); ++k) {
        if (isTiffName(lowerName(files[k]))) {
            auto layout = walkTiff(files[k]);
            if (!layout.ok())
                return Status(layout.status().code(), dir + ": " + layout.status().message());
        }
        auto file = ImageFile::open(files[k]);
        if (!file.ok()) return Status(file.status().code(), dir + ": " + file.status().message());
        const VsImageFileInfo i = (*file)->info();
        VS_ASSIGN_OR_RETURN(const ScalarType t, scalarTypeOf(i.sampleType));
        if (k == 0) {
            first = i;
            type = t;
            if (i.pages != 1 || i.depth != 1)
                return unsupported(dir + ": " + files[k] + " has " + std::to_string(i.pages) +
                                   " pages; a directory of slices needs 2D images");
            VS_RETURN_IF_ERROR(checkDims(
                dir, Dims3{i.width, i.height, static_cast<int64_t>(files.size())}, options));
        } else if (i.width != first.width || i.height != first.height || i.pages != 1 ||
                   i.depth != 1 || i.sampleType != first.sampleType) {
            return invalidArgument(dir + ": slice " + files[k] + " is " + shapeOf(i, t) +
                                   ", unlike the first slice " + files[0] + " (" +
                                   shapeOf(first, type) + ")");
        }
    }
    VolumeInfo info;
    info.dims = Dims3{first.width, first.height, static_cast<int64_t>(files.size())};
    info.type = type;
    info.format = "slices";
    info.encoding = first.format;
    std::error_code ec;
    for (const std::string& f : files) info.storedBytes += fs::file_size(f, ec);
    return std::unique_ptr<VolumeSource>(
        new SliceFolderSource(dir, std::move(info), std::move(files), first.sampleType));
}

Result<std::unique_ptr<VolumeSource>> openTiffStack(const std::string& path,
                                                    const OpenOptions& options) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) return openSliceDirectory(path, options);
    return openTiffFile(path, options);
}

bool sniffTiff(const unsigned char* h, size_t n) {
    if (n < 4) return false;
    return (h[0] == 'I' && h[1] == 'I' && (h[2] == 42 || h[2] == 43) && h[3] == 0) ||
           (h[0] == 'M' && h[1] == 'M' && h[2] == 0 && (h[3] == 42 || h[3] == 43));
}

}  // namespace

const FormatReader& tiffStackFormat() {
    static const FormatReader kFormat{
        "TIFF stack", {".tif", ".tiff"}, sniffTiff, openTiffStack, isSliceDirectory};
    return kFormat;
}

}  // namespace vs::io
