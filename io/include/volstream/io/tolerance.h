// The one grammar of error tolerances every command takes: an absolute value in data units, or
// "N%" of the value range.
#pragma once

#include <string>

#include "volstream/core/status.h"

namespace vs::io {

/// A parsed tolerance: `value` in data units, or a percentage of the range when `percent`.
struct Tolerance {
    double value = 0.0;
    bool percent = false;

    /// The absolute bound over the value range [lo, hi] (a percentage of hi - lo).
    double resolve(double lo, double hi) const {
        return percent ? value / 100.0 * (hi - lo) : value;
    }
    /// As written: "0.5%" or "0.002".
    std::string toString() const;
};

/// Parses "T" (a finite number > 0, e.g. "0.01", "2e-3") or "N%" (0 < N <= 100). Anything else
/// (negative, zero, NaN, Inf, trailing text) is an invalid-argument error naming `flag`.
Result<Tolerance> parseTolerance(const std::string& text, const std::string& flag = "--tolerance");

}  // namespace vs::io
