// Byte-size grammar shared by every budget option (see byte_size.h).
#include "volstream/core/byte_size.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace vs {

Result<uint64_t> parseByteSize(const std::string& text, const std::string& what) {
    const char* begin = text.c_str();
    char* end = nullptr;
    const double v = std::strtod(begin, &end);
    if (end == begin || text.empty() || std::isspace(static_cast<unsigned char>(text[0])))
        return invalidArgument(what + ": not a size: '" + text + "' (e.g. 4096, 256M, 1.5G)");
    std::string unit(end);
    for (char& c : unit) c = char(std::toupper(static_cast<unsigned char>(c)));
    double mul = 0;
    if (unit.empty() || unit == "B")
        mul = 1;
    else if (unit == "K" || unit == "KB" || unit == "KIB")
        mul = 1024.0;
    else if (unit == "M" || unit == "MB" || unit == "MIB")
        mul = 1024.0 * 1024;
    else if (unit == "G" || unit == "GB" || unit == "GIB")
        mul = 1024.0 * 1024 * 1024;
    else if (unit == "T" || unit == "TB" || unit == "TIB")
        mul = 1024.0 * 1024 * 1024 * 1024;
    else
        return invalidArgument(what + ": unknown unit in '" + text + "' (use K, M, G or T)");
    const double bytes = v * mul;
    if (!std::isfinite(bytes) || !(bytes >= 1.0))
        return invalidArgument(what + ": must be at least one byte: '" + text + "'");
    if (bytes >= 18446744073709549568.0)  // the largest double below 2^64
        return invalidArgument(what + ": too large: '" + text + "'");
    return static_cast<uint64_t>(bytes);
}

std::string formatByteSize(uint64_t bytes) {
    static const char* const kUnits[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB"};
    double v = double(bytes);
    int u = 0;
    while (v >= 1024.0 && u < 5) v /= 1024.0, ++u;
    char buf[32];
    if (u == 0)
        std::snprintf(buf, sizeof buf, "%llu B", static_cast<unsigned long long>(bytes));
    else
        std::snprintf(buf, sizeof buf, "%.2f %s", v, kUnits[u]);
    return buf;
}

}  // namespace vs
