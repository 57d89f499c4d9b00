// Series: time steps from a 4D file, a directory, a glob, a list file or one 3D file, with every
// step's header checked against step 0 at open.
#include "volstream/io/series.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "file_util.h"
#include "readers.h"

namespace vs::io {

namespace fs = std::filesystem;

namespace {

using detail::endsWith;
using detail::lowerName;

// Volume files a directory or glob may hold; data files of detached headers (quarter.1) and
// ANALYZE .img halves are left out, so they do not become steps of their own.
bool isVolumeName(const std::string& lower) {
    if (formatForExtension(lower)) return true;
    for (const char* e : {".hdr", ".hdr.gz"})  // NIfTI pairs, found by their magic
        if (endsWith(lower, e)) return true;
    return false;
}

bool hasWildcard(const std::string& s) { return s.find_first_of("*?") != std::string::npos; }

// Shell-style match of * and ? (no character classes), iterative with one backtrack point.
bool globMatch(const std::string& pattern, const std::string& name) {
    size_t p = 0, n = 0, starP = std::string::npos, starN = 0;
    while (n < name.size()) {
        if (p < pattern.size() && (pattern[p] == '?' || pattern[p] == name[n])) {
            ++p, ++n;
        } else if (p < pattern.size() && pattern[p] == '*') {
            starP = p++;
            starN = n;
        } else if (starP != std::string::npos) {
            p = starP + 1;
            n = ++starN;
        } else {
            return false;
        }
    }
    while (p < pattern.size() && pattern[p] == '*') ++p;
    return p == pattern.size();
}

void sortNatural(std::vector<std::string>& paths) {
    std::sort(paths.begin(), paths.end(), [](const std::string& a, const std::string& b) {
        return naturalLess(fs::path(a).filename().string(), fs::path(b).filename().string());
    });
}

Result<std::vector<std::string>> listDirectory(const std::string& dir) {
    std::vector<std::string> out;
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
        if (e.is_directory(ec) && formatForDirectory(e.path().string())) {
            out.push_back(e.path().string());  // one step per directory store
            continue;
        }
        if (!e.is_regular_file(ec)) continue;
        if (isVolumeName(lowerName(e.path()))) out.push_back(e.path().string());
    }
    if (ec) return ioError(dir + ": cannot list directory: " + ec.message());
    if (out.empty()) {
        std::string exts;
        for (const FormatReader* f : volumeFormats())
            for (const std::string& e : f->extensions) exts += e + ", ";
        return notFound(dir + ": directory holds no volume files (" + exts + ".hdr)");
    }
    sortNatural(out);
    return out;
}

Result<std::vector<std::string>> expandGlob(const std::string& spec) {
    const fs::path p(spec);
    const std::string dir = p.has_parent_path() ? p.parent_path().string() : ".";
    const std::string pattern = p.filename().string();
    if (hasWildcard(dir))
        return unsupported(spec + ": wildcards are only supported in the file name, not in '" +
                           dir + "'");
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) return notFound(spec + ": no such directory '" + dir + "'");
    std::vector<std::string> out;
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
        if (!e.is_regular_file(ec)) continue;
        if (globMatch(pattern, e.path().filename().string())) out.push_back(e.path().string());
    }
    if (ec) return ioError(dir + ": cannot list directory: " + ec.message());
    if (out.empty()) return notFound(spec + ": no files match");
    sortNatural(out);
    return out;
}

std::string trim(const std::string& s) {
    size_t a = 0, b = s.size();
    while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
    return s.substr(a, b - a);
}

// Entries of a list file: one path per line, '#' comments, blank lines ignored; relative paths
// are relative to the list's directory.
std::vector<std::string> parseList(const std::string& listPath, const std::string& text) {
    const fs::path dir = fs::path(listPath).parent_path();
    std::vector<std::string> out;
    size_t pos = 0;
    while (pos <= text.size()) {
        size_t nl = text.find('\n', pos);
        if (nl == std::string::npos) nl = text.size();
        std::string line = text.substr(pos, nl - pos);
        pos = nl + 1;
        if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
        line = trim(line);
        if (line.empty()) continue;
        const fs::path p(line);
        out.push_back((p.is_absolute() || dir.empty() ? p : dir / p).lexically_normal().string());
    }
    return out;
}

constexpr size_t kMaxListBytes = size_t(64) << 20;

// A list file is named .txt / .list, or is text whose first entry is an existing path.
Result<std::optional<std::vector<std::string>>> tryListFile(const std::string& path) {
    const std::string name = lowerName(path);
    const bool named = endsWith(name, ".txt") || endsWith(name, ".list");
    if (!named && isVolumeName(name)) return std::optional<std::vector<std::string>>();
    VS_ASSIGN_OR_RETURN(const uint64_t size, fileSize(path));
    if (size > kMaxListBytes) {
        if (named)
            return resourceExhausted(path + ": list file larger than " +
                                     std::to_string(kMaxListBytes) + " bytes");
        return std::optional<std::vector<std::string>>();
    }
    VS_ASSIGN_OR_RETURN(const std::string text, readFilePrefix(path, kMaxListBytes));
    if (!named) {
        // Sniff: binary data is never a list.
        if (text.find('\0') != std::string::npos) return std::optional<std::vector<std::string>>();
        std::vector<std::string> entries = parseList(path, text);
        std::error_code ec;
        if (entries.empty() || !fs::exists(entries.front(), ec))
            return std::optional<std::vector<std::string>>();
        return std::optional<std::vector<std::string>>(std::move(entries));
    }
    std::vector<std::string> entries = parseList(path, text);
    if (entries.empty()) return invalidArgument(path + ": list file names no volumes");
    return std::optional<std::vector<std::string>>(std::move(entries));
}

std::string stepName(size_t t, const std::string& path) {
    return "step " + std::to_string(t) + " (" + path + ")";
}

}  // namespace

bool naturalLess(const std::string& a, const std::string& b) {
    size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        const unsigned char ca = static_cast<unsigned char>(a[i]);
        const unsigned char cb = static_cast<unsigned char>(b[j]);
        if (std::isdigit(ca) && std::isdigit(cb)) {
            // Compare digit runs by value: skip leading zeros, then the longer run is larger.
            size_t ia = i, jb = j;
            while (ia < a.size() && a[ia] == '0') ++ia;
            while (jb < b.size() && b[jb] == '0') ++jb;
            size_t ea = ia, eb = jb;
            while (ea < a.size() && std::isdigit(static_cast<unsigned char>(a[ea]))) ++ea;
            while (eb < b.size() && std::isdigit(static_cast<unsigned char>(b[eb]))) ++eb;
            if (ea - ia != eb - jb) return ea - ia < eb - jb;
            const int c = a.compare(ia, ea - ia, b, jb, eb - jb);
            if (c != 0) return c < 0;
            i = ea;
            j = eb;
            continue;
        }
        const int la = std::tolower(ca), lb = std::tolower(cb);
        if (la != lb) return la < lb;
        ++i;
        ++j;
    }
    if ((a.size() - i) != (b.size() - j)) return a.size() - i < b.size() - j;
    // Equal by value ("a01" vs "a1", "A" vs "a"): fall back to bytes for a strict order.
    return a < b;
}

Result<Series> Series::open(const std::string& spec, const OpenOptions& options) {
    std::error_code ec;
    std::vector<std::string> files;
    if (fs::is_directory(spec, ec) && formatForDirectory(spec)) {
        files = {spec};  // a directory store (Zarr) is one file, 4D or not
    } else if (fs::is_directory(spec, ec)) {
        VS_ASSIGN_OR_RETURN(files, listDirectory(spec));
    } else if (fs::exists(spec, ec)) {
        std::optional<std::vector<std::string>> list;
        if (!options.raw) {
            VS_ASSIGN_OR_RETURN(list, tryListFile(spec));
        }
        if (list)
            files = std::move(*list);
        else
            files = {spec};
    } else if (hasWildcard(fs::path(spec).filename().string()) || hasWildcard(spec)) {
        VS_ASSIGN_OR_RETURN(files, expandGlob(spec));
    } else {
        return notFound(spec + ": no such file or directory");
    }

    Series series;
    series.m_options = options;
    series.m_options.timeStep = 0;
    bool first = true;
    for (const std::string& path : files) {
        const size_t t = series.m_steps.size();
        std::error_code existsEc;
        if (!fs::exists(path, existsEc)) return notFound(stepName(t, path) + ": no such file");
        Result<std::unique_ptr<VolumeSource>> src = openVolume(path, series.m_options);
        if (!src.ok()) return src.status().withContext(stepName(t, path));
        const VolumeInfo& info = (*src)->info();
        if (first) {
            series.m_info = info;
            first = false;
        } else if (info.dims != series.m_info.dims) {
            return invalidArgument(stepName(t, path) + ": dims " + toString(info.dims) +
                                   " differ from step 0 (" + toString(series.m_info.dims) + ")");
        } else if (info.type != series.m_info.type) {
            return invalidArgument(stepName(t, path) + ": type " + scalarTypeName(info.type) +
                                   " differs from step 0 (" + scalarTypeName(series.m_info.type) +
                                   ")");
        }
        // A 4D file contributes all its steps; the steps of one file share one header.
        for (int64_t k = 0; k < (*src)->fileTimeSteps(); ++k) series.m_steps.push_back({path, k});
    }
    return series;
}

Result<std::unique_ptr<VolumeSource>> Series::openStep(int64_t t) const {
    if (t < 0 || t >= steps())
        return outOfRange("time step " + std::to_string(t) + " outside 0.." +
                          std::to_string(steps() - 1));
    const Step& step = m_steps[static_cast<size_t>(t)];
    OpenOptions o = m_options;
    o.timeStep = step.timeStepInFile;
    Result<std::unique_ptr<VolumeSource>> src = openVolume(step.path, o);
    if (!src.ok()) return src.status().withContext(stepName(static_cast<size_t>(t), step.path));
    return src;
}

}  // namespace vs::io
