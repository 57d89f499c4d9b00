// The kernel sources compiled into the library: "histogram.cl", "shared/brick_stats.h", ...
#pragma once

#include <cstddef>
#include <string_view>

namespace vs::kernels {

struct EmbeddedFile {
    std::string_view name;    ///< path relative to kernels/, forward slashes
    std::string_view source;  ///< file contents
};

/// All embedded files, sorted by name.
const EmbeddedFile* embeddedFiles(size_t* count);
/// The embedded file `name`, or an empty view if there is none.
std::string_view findEmbedded(std::string_view name);

}  // namespace vs::kernels
