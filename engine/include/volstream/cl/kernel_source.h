// KernelSources: where OpenCL C sources come from (embedded table or a directory) and the host-side
// resolution of `#include "shared/x.h"`, so programs build without -I paths or installed files.
#pragma once

#include <string>
#include <string_view>

#include "volstream/core/status.h"

namespace vs {

/// Reads kernel files by their name relative to kernels/ ("brick_stats.cl", "shared/x.h").
/// Copyable and immutable; safe to share between threads.
class KernelSources {
  public:
    /// Embedded sources (the build-time table of kernels/*.cl and kernels/shared/*.h).
    KernelSources() = default;
    /// Sources read from `dir` (a kernels/ directory) at each load; empty `dir` means embedded.
    explicit KernelSources(std::string dir) : m_dir(std::move(dir)) {}
    /// $VOLSTREAM_KERNEL_DIR if it is set and not empty, else embedded.
    static KernelSources fromEnvironment();

    bool fromDisk() const { return !m_dir.empty(); }
    const std::string& dir() const { return m_dir; }
    /// "embedded" or "directory /path/to/kernels", for messages and reports.
    std::string describe() const;

    /// The raw text of one file. NotFound names the file and where it was looked for.
    Result<std::string> readFile(std::string_view name) const;

    /// The file with every `#include "name"` line replaced by the named file's text, recursively.
    /// Names are looked up relative to the including file's directory first, then relative to
    /// kernels/. Each file is inserted at most once per program (as if it had `#pragma once`; its
    /// own include guards also keep working). `#line` directives keep the compiler's messages
    /// pointing at the original file and line. `#include <...>` lines are left to the compiler.
    /// Limitation: an `#include` line inside a /* block comment */ is still resolved.
    Result<std::string> load(std::string_view name) const;

    /// Resolves the includes of `source` (named `name` in #line directives and messages).
    Result<std::string> resolveIncludes(std::string_view name, std::string_view source) const;

  private:
    std::string m_dir;
};

}  // namespace vs
