// Byte sizes as people write them ("256M", "1.5GiB", "4096"): one grammar for every budget the
// CLI, the scene and the embedding API take.
#pragma once

#include <cstdint>
#include <string>

#include "volstream/core/status.h"

namespace vs {

/// Parses a positive size: a number (bytes) with an optional binary unit K, M, G or T (each
/// also as KiB/KB.., case-insensitive; "B" alone means bytes). `what` names the option in the
/// error ("--memory-budget: not a size: 'x'").
Result<uint64_t> parseByteSize(const std::string& text, const std::string& what);

/// "256 MiB", "1.50 GiB", "512 B": the unit that keeps the number below 1024.
std::string formatByteSize(uint64_t bytes);

}  // namespace vs
