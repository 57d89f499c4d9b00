// parseTolerance: "T" or "N%".
#include "volstream/io/tolerance.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace vs::io {

std::string Tolerance::toString() const {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.9g%s", value, percent ? "%" : "");
    return buf;
}

Result<Tolerance> parseTolerance(const std::string& text, const std::string& flag) {
    const std::string why = flag + ": '" + text +
                            "' is not a tolerance (a positive number in data units, or N% of the "
                            "value range)";
    std::string number = text;
    Tolerance t;
    if (!number.empty() && number.back() == '%') {
        t.percent = true;
        number.pop_back();
    }
    // strtod alone would take leading blanks, hex floats and "nan"; a tolerance is a decimal.
    if (number.empty() || number.find_first_not_of("0123456789.eE+-") != std::string::npos)
        return invalidArgument(why);
    errno = 0;
    char* end = nullptr;
    t.value = std::strtod(number.c_str(), &end);
    if (end != number.c_str() + number.size() || errno == ERANGE) return invalidArgument(why);
    if (!std::isfinite(t.value) || !(t.value > 0))
        return invalidArgument(flag + ": the tolerance must be a positive number, not '" + text +
                               "'");
    if (t.percent && t.value > 100)
        return invalidArgument(flag + ": '" + text + "' is more than the whole value range");
    return t;
}

}  // namespace vs::io
