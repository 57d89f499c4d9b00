// Kernel source loading (embedded or from $VOLSTREAM_KERNEL_DIR) and host-side #include resolution.
#include "volstream/cl/kernel_source.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "volstream/kernels/embedded.h"

namespace vs {
namespace {

namespace fs = std::filesystem;

/// "a/./b/../c.h" -> "a/c.h" with forward slashes; names that climb above kernels/ keep "..".
std::string normalizeName(std::string_view name) {
    return fs::path(std::string(name)).lexically_normal().generic_string();
}

std::string parentOf(std::string_view name) {
    return fs::path(std::string(name)).parent_path().generic_string();
}

/// If `line` is `#include "x"` (spaces allowed around '#' and 'include'), returns x.
bool parseQuotedInclude(std::string_view line, std::string* target) {
    size_t i = 0;
    auto skipSpace = [&] {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    };
    skipSpace();
    if (i >= line.size() || line[i] != '#') return false;
    ++i;
    skipSpace();
    constexpr std::string_view kInclude = "include";
    if (line.substr(i, kInclude.size()) != kInclude) return false;
    i += kInclude.size();
    skipSpace();
    if (i >= line.size() || line[i] != '"') return false;
    size_t end = line.find('"', i + 1);
    if (end == std::string_view::npos) return false;
    *target = std::string(line.substr(i + 1, end - i - 1));
    return true;
}

struct Resolver {
    const KernelSources& sources;
    std::set<std::string> seen;
    std::string out;
    int depth = 0;

    Status run(const std::string& name, std::string_view text) {
        if (++depth > 32) return invalidArgument("kernel " + name + ": #include nesting too deep");
        out += "#line 1 \"" + name + "\"\n";
        int lineNo = 0;
        size_t pos = 0;
        while (pos < text.size()) {
            size_t eol = text.find('\n', pos);
            std::string_view line = text.substr(
                pos, eol == std::string_view::npos ? std::string_view::npos : eol - pos);
            pos = eol == std::string_view::npos ? text.size() : eol + 1;
            ++lineNo;
            std::string target;
            if (!parseQuotedInclude(line, &target)) {
                out += line;
                out += '\n';
                continue;
            }
            // Relative to the including file first (C's rule), then to kernels/.
            const std::string parent = parentOf(name);
            std::string local = normalizeName(parent.empty() ? target : parent + "/" + target);
            std::string root = normalizeName(target);
            std::string chosen;
            Result<std::string> body = notFound("");
            for (const std::string& candidate : {local, root}) {
                if (seen.count(candidate)) {
                    chosen = candidate;
                    break;
                }
                body = sources.readFile(candidate);
                if (body.ok()) {
                    chosen = candidate;
                    break;
                }
            }
            if (chosen.empty()) {
                return notFound("kernel " + name + ":" + std::to_string(lineNo) + ": #include \"" +
                                target + "\" not found in " + sources.describe());
            }
            if (seen.insert(chosen).second) {
                VS_RETURN_IF_ERROR(run(chosen, *body));
            } else {
                out += "/* #include \"" + target + "\": already included */\n";
            }
            out += "#line " + std::to_string(lineNo + 1) + " \"" + name + "\"\n";
        }
        --depth;
        return Status();
    }
};

}  // namespace

KernelSources KernelSources::fromEnvironment() {
    const char* env = std::getenv("VOLSTREAM_KERNEL_DIR");
    return KernelSources(env ? std::string(env) : std::string());
}

std::string KernelSources::describe() const {
    return fromDisk() ? "directory " + m_dir : std::string("the embedded kernel table");
}

Result<std::string> KernelSources::readFile(std::string_view name) const {
    std::string norm = normalizeName(name);
    if (!fromDisk()) {
        // A missing name gives a null view; an embedded empty file has a non-null pointer.
        std::string_view text = kernels::findEmbedded(norm);
        if (text.data() == nullptr)
            return notFound("kernel file " + norm + " not found in " + describe());
        return std::string(text);
    }
    fs::path path = fs::path(m_dir) / norm;
    std::ifstream f(path, std::ios::binary);
    if (!f) return notFound("kernel file " + path.string() + " cannot be opened");
    std::ostringstream ss;
    ss << f.rdbuf();
    if (f.bad()) return ioError("kernel file " + path.string() + ": read failed");
    return ss.str();
}

Result<std::string> KernelSources::load(std::string_view name) const {
    VS_ASSIGN_OR_RETURN(std::string text, readFile(name));
    return resolveIncludes(normalizeName(name), text);
}

Result<std::string> KernelSources::resolveIncludes(std::string_view name,
                                                   std::string_view source) const {
    Resolver r{*this, {}, {}, 0};
    std::string n(name);
    r.seen.insert(n);
    r.out.reserve(source.size() * 2);
    VS_RETURN_IF_ERROR(r.run(n, source));
    return std::move(r.out);
}

}  // namespace vs
