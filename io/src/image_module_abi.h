// The C interface between volstream_io and the image module (libvolstream_image, OpenImageIO),
// which io loads with dlopen on the first image call so that no other command pays for OIIO.
#pragma once

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/// Bumped whenever a member of VsImageModule changes; io refuses a module of another version.
#define VS_IMAGE_MODULE_ABI 2
/// The one symbol the module exports: returns its table for `abi`, or NULL for another version.
#define VS_IMAGE_MODULE_ENTRY "vs_image_module"

/// Results; the message goes to the error callback.
enum VsImageResult {
    VS_IMAGE_OK = 0,
    VS_IMAGE_IO_ERROR = 1,   ///< open, write or rename failed
    VS_IMAGE_CORRUPT = 2,    ///< not a decodable 2D image
    VS_IMAGE_TOO_LARGE = 3,  ///< the caller's size limit refused it
    VS_IMAGE_INVALID = 4     ///< an argument out of range
};

/// Receives an error message (valid only during the call).
typedef void (*VsImageErrorFn)(void* user, const char* message);
/// Returns room for width * height * channels floats, kept by the caller; NULL refuses.
typedef float* (*VsImageAllocFn)(void* user, int width, int height, int channels);

typedef struct VsImageCanvas VsImageCanvas;
typedef struct VsImageFile VsImageFile;

/// Sample types a page is delivered in (half floats arrive as float32).
enum VsImageSampleType {
    VS_IMAGE_SAMPLE_UNSUPPORTED = 0,
    VS_IMAGE_SAMPLE_UINT8 = 1,
    VS_IMAGE_SAMPLE_INT8 = 2,
    VS_IMAGE_SAMPLE_UINT16 = 3,
    VS_IMAGE_SAMPLE_INT16 = 4,
    VS_IMAGE_SAMPLE_UINT32 = 5,
    VS_IMAGE_SAMPLE_INT32 = 6,
    VS_IMAGE_SAMPLE_UINT64 = 7,
    VS_IMAGE_SAMPLE_INT64 = 8,
    VS_IMAGE_SAMPLE_FLOAT32 = 9,
    VS_IMAGE_SAMPLE_FLOAT64 = 10
};

/// The shape of an image file opened by fileOpen: every page (subimage) has the first one's.
typedef struct VsImageFileInfo {
    int width, height;
    int depth;  ///< > 1 only for a volumetric page (TIFF ImageDepth)
    int pages;
    int channels;
    int sampleType;  ///< a VsImageSampleType
    /// The reader's format name ("tiff", "png"), NUL-terminated.
    char format[16];
} VsImageFileInfo;

typedef struct VsImageModule {
    uint32_t abi;
    /// Writes width x height x 4 floats to exactly `path` (the format from its extension),
    /// stored as half floats when `half` is set, else 8-bit.
    int (*writeRgba)(const char* path, int width, int height, const float* rgba, int half,
                     VsImageErrorFn error, void* user);
    /// Reads the first subimage as floats in its own channel count (alloc gets the shape);
    /// refuses images of more than `maxPixels` pixels before allocating.
    int (*read)(const char* path, int64_t maxPixels, VsImageAllocFn alloc, VsImageErrorFn error,
                void* user);

    /// Opens an image file for page reads and fills `info`; refuses a file whose pages differ
    /// in size, channel count or sample type (naming the first odd page). NULL on error.
    VsImageFile* (*fileOpen)(const char* path, VsImageFileInfo* info, VsImageErrorFn error,
                             void* user);
    /// Reads page `page` (0-based) of one channel as samples of info.sampleType in host byte
    /// order into `out` (width * height * depth samples).
    int (*fileReadPage)(VsImageFile* file, int page, int channel, void* out, VsImageErrorFn error,
                        void* user);
    void (*fileClose)(VsImageFile* file);

    /// An RGB float canvas filled with `background`; NULL when it cannot be made.
    VsImageCanvas* (*canvasCreate)(int width, int height, const float* background);
    void (*canvasDestroy)(VsImageCanvas* canvas);
    void (*canvasLine)(VsImageCanvas* canvas, int x0, int y0, int x1, int y1, const float* rgb);
    void (*canvasBox)(VsImageCanvas* canvas, int x0, int y0, int x1, int y1, const float* rgb,
                      int fill);
    /// alignX: 0 left, 1 right, 2 centre; alignY: 0 baseline, 1 top, 2 bottom, 3 centre.
    void (*canvasText)(VsImageCanvas* canvas, int x, int y, const char* text, int size, int alignX,
                       int alignY, const float* rgb);
    /// Text turned 90 degrees counter-clockwise, centred on (x, y).
    void (*canvasTextVertical)(VsImageCanvas* canvas, int x, int y, const char* text, int size,
                               const float* rgb);
    /// Copies width x height RGB floats (rows top to bottom) to the rectangle at (x0, y0).
    void (*canvasPixels)(VsImageCanvas* canvas, int x0, int y0, int width, int height,
                         const float* rgb);
    /// Writes the canvas as 8-bit to exactly `path` (the format from its extension).
    int (*canvasWrite)(const VsImageCanvas* canvas, const char* path, VsImageErrorFn error,
                       void* user);
} VsImageModule;

typedef const VsImageModule* (*VsImageModuleEntryFn)(uint32_t abi);

#ifdef __cplusplus
}
#endif
