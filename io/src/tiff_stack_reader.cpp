// TIFF stacks: a multi-page TIFF is a volume of one page per z, and a directory of 2D TIFF or PNG
// slices of one size and type is a volume of one file per z; strips in the layouts of
// tiff_directory.h are decoded here, everything else through the image module (OpenImageIO).
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <mutex>

#include "file_util.h"
#include "image_module.h"
#include "readers.h"
#include "tiff_directory.h"
#include "volstream/core/parallel_for.h"
#include "volstream/io/series.h"

namespace vs::io {

namespace {

namespace fs = std::filesystem;

using detail::endsWith;
using detail::lowerName;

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

// The sample type a direct layout delivers.
Result<int> sampleTypeOf(const tiff::PageShape& s) {
    const uint64_t b = s.bitsPerSample;
    if (s.sampleFormat == 3) return b == 32 ? VS_IMAGE_SAMPLE_FLOAT32 : VS_IMAGE_SAMPLE_FLOAT64;
    const bool sign = s.sampleFormat == 2;
    switch (b) {
        case 8:
            return sign ? VS_IMAGE_SAMPLE_INT8 : VS_IMAGE_SAMPLE_UINT8;
        case 16:
            return sign ? VS_IMAGE_SAMPLE_INT16 : VS_IMAGE_SAMPLE_UINT16;
        case 32:
            return sign ? VS_IMAGE_SAMPLE_INT32 : VS_IMAGE_SAMPLE_UINT32;
        case 64:
            return sign ? VS_IMAGE_SAMPLE_INT64 : VS_IMAGE_SAMPLE_UINT64;
        default:
            return unsupported("unsupported sample type");
    }
}

// What OpenImageIO would report for a direct layout, so both paths share their checks.
VsImageFileInfo infoOf(const tiff::Layout& l) {
    VsImageFileInfo i{};
    i.width = static_cast<int>(l.first.width);
    i.height = static_cast<int>(l.first.height);
    i.depth = 1;
    i.pages = static_cast<int>(std::min<int64_t>(l.pages, std::numeric_limits<int>::max()));
    i.channels = 1;
    auto t = sampleTypeOf(l.first);
    i.sampleType = t.ok() ? *t : VS_IMAGE_SAMPLE_UNSUPPORTED;
    std::snprintf(i.format, sizeof(i.format), "tiff");
    return i;
}

// Threads that decode strips; a few are enough to keep up with the page cache.
constexpr unsigned kMaxDecodeThreads = 8;

// The pool of a source, started on its first read.
class DecodePool {
  public:
    WorkerPool& get() {
        std::call_once(m_once, [this] {
            m_pool = std::make_unique<WorkerPool>(std::min(kMaxDecodeThreads, workerCount(0)));
        });
        return *m_pool;
    }

  private:
    std::once_flag m_once;
    std::unique_ptr<WorkerPool> m_pool;
};

// Runs item(k, scratch) for k in [0, n) on the pool, each thread with its own scratch buffer,
// and returns the first error.
Status forEachItem(DecodePool& pool, size_t n,
                   const std::function<Status(size_t, std::vector<unsigned char>&)>& item) {
    std::mutex errorMutex;
    Status firstError;
    std::atomic<bool> failed{false};
    parallelFor(pool.get(), n, [&](size_t begin, size_t end) {
        std::vector<unsigned char> scratch;
        for (size_t k = begin; k < end && !failed.load(); ++k) {
            Status s = item(k, scratch);
            if (!s.ok()) {
                std::lock_guard<std::mutex> lock(errorMutex);
                if (!failed.exchange(true)) firstError = s;
            }
        }
    });
    return firstError;
}

// A multi-page TIFF: page z is slice z, read only when a slab covers it. Pages of a direct
// layout decode strip by strip in parallel; others go through OpenImageIO one page at a time.
class TiffPagesSource final : public VolumeSource {
  public:
    TiffPagesSource(std::string path, VolumeInfo info, std::unique_ptr<ImageFile> file)
        : VolumeSource(std::move(path), std::move(info)), m_file(std::move(file)) {}
    TiffPagesSource(std::string path, VolumeInfo info, RandomAccessFile file, tiff::Layout layout)
        : VolumeSource(std::move(path), std::move(info)),
          m_direct(std::move(file)),
          m_layout(std::move(layout)) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t sliceBytes =
            static_cast<size_t>(m_info.dims.sliceCount()) * scalarSize(m_info.type);
        auto* dst = static_cast<unsigned char*>(out);
        if (!m_file) {
            const uint64_t strips = m_layout.stripsOf(0);
            const uint64_t stripBytes = m_layout.rowsPerStrip() * m_layout.rowBytes();
            return forEachItem(m_pool, static_cast<size_t>(uint64_t(nz) * strips),
                               [&](size_t k, std::vector<unsigned char>& scratch) {
                                   const int64_t z = static_cast<int64_t>(k / strips);
                                   const uint64_t strip = k % strips;
                                   return tiff::decodeStrip(
                                       m_direct, m_layout, z0 + z, strip,
                                       dst + size_t(z) * sliceBytes + strip * stripBytes, scratch);
                               });
        }
        for (int64_t z = z0; z < z0 + nz; ++z, dst += sliceBytes)
            VS_RETURN_IF_ERROR(m_file->readPage(m_path, static_cast<int>(z), dst));
        return Status::Ok();
    }

  private:
    std::unique_ptr<ImageFile> m_file;  // null for a direct layout
    RandomAccessFile m_direct;
    tiff::Layout m_layout;
    DecodePool m_pool;
};

// A directory of 2D slices: each slab opens only the files it covers, several at a time.
class SliceFolderSource final : public VolumeSource {
  public:
    SliceFolderSource(std::string path, VolumeInfo info, std::vector<std::string> files,
                      std::vector<char> direct, int sampleType)
        : VolumeSource(std::move(path), std::move(info)),
          m_files(std::move(files)),
          m_direct(std::move(direct)),
          m_sampleType(sampleType) {}

    Status readSlabNative(int64_t z0, int64_t nz, void* out) override {
        VS_RETURN_IF_ERROR(checkSlab(z0, nz));
        const size_t sliceBytes =
            static_cast<size_t>(m_info.dims.sliceCount()) * scalarSize(m_info.type);
        auto* dst = static_cast<unsigned char*>(out);
        return forEachItem(m_pool, static_cast<size_t>(nz),
                           [&](size_t k, std::vector<unsigned char>& scratch) {
                               const size_t z = static_cast<size_t>(z0) + k;
                               return readSlice(z, dst + k * sliceBytes, scratch);
                           });
    }

  private:
    Status readSlice(size_t z, unsigned char* dst, std::vector<unsigned char>& scratch) const {
        const std::string& f = m_files[z];
        if (m_direct[z]) {
            VS_ASSIGN_OR_RETURN(const tiff::Layout layout, tiff::walk(f));
            VS_RETURN_IF_ERROR(
                checkUnchanged(f, layout.direct ? infoOf(layout) : VsImageFileInfo{}));
            VS_ASSIGN_OR_RETURN(RandomAccessFile file, RandomAccessFile::open(f));
            const uint64_t stripBytes = layout.rowsPerStrip() * layout.rowBytes();
            for (uint64_t s = 0; s < layout.stripsOf(0); ++s)
                VS_RETURN_IF_ERROR(
                    tiff::decodeStrip(file, layout, 0, s, dst + s * stripBytes, scratch));
            return Status::Ok();
        }
        VS_ASSIGN_OR_RETURN(auto file, ImageFile::open(f));
        VS_RETURN_IF_ERROR(checkUnchanged(f, file->info()));
        return file->readPage(f, 0, dst);
    }

    // The file may have changed since open; never write past the slice.
    Status checkUnchanged(const std::string& f, const VsImageFileInfo& i) const {
        if (i.width != m_info.dims.x || i.height != m_info.dims.y || i.depth != 1 || i.pages != 1 ||
            i.sampleType != m_sampleType)
            return fail(StatusCode::kCorrupt, f + " changed since the directory was opened");
        return Status::Ok();
    }

    std::vector<std::string> m_files;
    std::vector<char> m_direct;  // per file: read without OpenImageIO
    int m_sampleType;
    mutable DecodePool m_pool;
};

Result<std::unique_ptr<VolumeSource>> openTiffFile(const std::string& path,
                                                   const OpenOptions& options) {
    if (options.timeStep != 0)
        return outOfRange(path + ": time step " + std::to_string(options.timeStep) +
                          " requested, but a TIFF stack holds one volume");
    VS_ASSIGN_OR_RETURN(tiff::Layout layout, tiff::walk(path));
    std::unique_ptr<ImageFile> file;
    VsImageFileInfo i = infoOf(layout);
    if (!layout.direct) {
        VS_ASSIGN_OR_RETURN(file, ImageFile::open(path));
        i = file->info();
        if (layout.pages != i.pages)
            return corrupt(path + ": " + std::to_string(layout.pages) + " TIFF directories, but " +
                           std::to_string(i.pages) + " pages decode");
    }
    VS_ASSIGN_OR_RETURN(const ScalarType type, scalarTypeOf(i.sampleType));
    if (i.depth > 1)
        return unsupported(path + ": volumetric TIFF pages (ImageDepth " + std::to_string(i.depth) +
                           ") are not supported; write one page per z");
    VolumeInfo info;
    info.dims = Dims3{i.width, i.height, layout.pages};
    VS_RETURN_IF_ERROR(checkDims(path, info.dims, options));
    info.type = type;
    info.format = i.format;
    info.encoding = "tiff";
    std::error_code ec;
    info.storedBytes = fs::file_size(path, ec);
    if (ec) info.storedBytes = 0;
    if (file)
        return std::unique_ptr<VolumeSource>(
            new TiffPagesSource(path, std::move(info), std::move(file)));
    VS_ASSIGN_OR_RETURN(RandomAccessFile direct, RandomAccessFile::open(path));
    return std::unique_ptr<VolumeSource>(
        new TiffPagesSource(path, std::move(info), std::move(direct), std::move(layout)));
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
    auto layout = tiff::walk(files.front());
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
    std::vector<char> direct(files.size(), 0);
    // Every slice is checked at open (headers only), so a bad one fails here, by name.
    for (size_t k = 0; k < files.size(); ++k) {
        VsImageFileInfo i{};
        if (isTiffName(lowerName(files[k]))) {
            auto layout = tiff::walk(files[k]);
            if (!layout.ok())
                return Status(layout.status().code(), dir + ": " + layout.status().message());
            direct[k] = layout->direct;
            if (layout->direct) i = infoOf(*layout);
        }
        if (!direct[k]) {
            auto file = ImageFile::open(files[k]);
            if (!file.ok())
                return Status(file.status().code(), dir + ": " + file.status().message());
            i = (*file)->info();
        }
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
    return std::unique_ptr<VolumeSource>(new SliceFolderSource(
        dir, std::move(info), std::move(files), std::move(direct), first.sampleType));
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
