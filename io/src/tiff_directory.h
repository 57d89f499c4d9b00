// Private: the TIFF directory walk of the TIFF stack reader (every page's shape and strip table,
// checked against the file's size) and the direct strip decoder for the common layouts.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "file_util.h"
#include "volstream/core/status.h"

namespace vs::io::tiff {

/// The shape of one TIFF page, as its directory states it.
struct PageShape {
    uint64_t width = 0, height = 0;
    uint64_t bitsPerSample = 1, samplesPerPixel = 1;
    uint64_t sampleFormat = 1;  ///< 1 unsigned, 2 signed, 3 float
    uint64_t compression = 1, predictor = 1, photometric = ~uint64_t(0), fillOrder = 1;
    uint64_t rowsPerStrip = ~uint64_t(0);
    uint64_t depth = 1;  ///< SGI ImageDepth
    bool tiled = false;
    bool oddTag = false;  ///< a shape tag with a count or type this walk does not read

    bool sameAs(const PageShape& o) const {
        return width == o.width && height == o.height && bitsPerSample == o.bitsPerSample &&
               samplesPerPixel == o.samplesPerPixel && sampleFormat == o.sampleFormat &&
               depth == o.depth;
    }
};

/// What the directories of a TIFF file say. libtiff (under OpenImageIO) stops at a directory
/// past the end of a file and decodes strips cut short without complaint, so a truncated file
/// would read as fewer pages or as zeros; the walk refuses it instead.
struct Layout {
    int64_t pages = 0;
    int64_t depth = 1;  ///< of the first page (SGI ImageDepth)
    bool bigEndian = false;
    PageShape first;  ///< page 0
    /// Every page has a layout decodeStrip reads (strips, one sample per pixel, no
    /// compression or deflate, 8 to 64 bits) and the shape of page 0. Otherwise the file is
    /// read through OpenImageIO, which also names a page that differs.
    bool direct = false;
    /// Strip k of page p is entry stripBegin[p] + k of offsets and byteCounts; kept only when
    /// `direct`.
    std::vector<uint64_t> stripBegin, offsets, byteCounts;

    uint64_t stripsOf(int64_t page) const {
        return stripBegin[static_cast<size_t>(page) + 1] - stripBegin[static_cast<size_t>(page)];
    }
    uint64_t bytesPerSample() const { return first.bitsPerSample / 8; }
    uint64_t rowBytes() const { return first.width * bytesPerSample(); }
    uint64_t rowsPerStrip() const { return std::min(first.rowsPerStrip, first.height); }
};

/// Walks every directory of the TIFF file `path` (one clear error line naming it on a
/// truncated or malformed file).
Result<Layout> walk(const std::string& path);

/// Decodes strip `strip` of page `page` of a `direct` layout into `out` (that strip's rows of
/// the page, samples in host byte order); `scratch` holds the stored bytes between calls.
/// Thread-safe for distinct `out` and `scratch`.
Status decodeStrip(const RandomAccessFile& file, const Layout& layout, int64_t page, uint64_t strip,
                   unsigned char* out, std::vector<unsigned char>& scratch);

}  // namespace vs::io::tiff
