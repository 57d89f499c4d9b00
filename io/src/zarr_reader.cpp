// Zarr v2 directory stores: one 3D array (or 4D, time first) of a store or group, OME-Zarr (NGFF
// 0.4) multiscale groups at full resolution; boxes decode only the chunks they touch, in parallel.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>

#include "array_axes.h"
#include "file_util.h"
#include "readers.h"
#include "volstream/core/parallel_for.h"
#include "zarr_meta.h"

namespace vs::io {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr int kMaxGroupDepth = 4;
constexpr unsigned kMaxDecodeThreads = 8;

bool isFile(const fs::path& p) {
    std::error_code ec;
    return fs::is_regular_file(p, ec);
}

bool isZarrDirectory(const std::string& path) {
    const fs::path p(path);
    return isFile(p / ".zarray") || isFile(p / ".zgroup");
}

Result<std::string> readMetaFile(const fs::path& p) {
    VS_ASSIGN_OR_RETURN(const uint64_t size, fileSize(p.string()));
    if (size > kMaxZarrMetaBytes)
        return resourceExhausted(p.string() + ": metadata file of " + std::to_string(size) +
                                 " bytes exceeds " + std::to_string(kMaxZarrMetaBytes));
    return readFilePrefix(p.string(), kMaxZarrMetaBytes);
}

/// .zattrs of a directory as JSON (an empty object when there is none).
Result<json> readAttrs(const fs::path& dir) {
    const fs::path p = dir / ".zattrs";
    if (!isFile(p)) return json::object();
    VS_ASSIGN_OR_RETURN(const std::string text, readMetaFile(p));
    try {
        json j = json::parse(text);
        if (!j.is_object()) return corrupt(p.string() + ": not a JSON object");
        return j;
    } catch (const json::exception& e) {
        return corrupt(p.string() + ": not valid JSON (" + e.what() + ")");
    }
}

// Leading axes of size 1 (OME's t and c) do not count: a (1, 1, z, y, x) array is a volume.
size_t leadingOnes(const std::vector<int64_t>& shape) {
    size_t k = 0;
    while (shape.size() - k > 3 && shape[k] == 1) ++k;
    return k;
}

int effectiveRank(const std::vector<int64_t>& shape) {
    return static_cast<int>(shape.size() - leadingOnes(shape));
}

/// Spacing and origin of an OME-Zarr dataset, x first.
struct Placement {
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
};

// Applies a coordinateTransformations list (scale, then translation) on top of `p`.
Status applyTransforms(const std::string& what, const json& list, Placement& p) {
    if (!list.is_array()) return corrupt(what + ": coordinateTransformations is not a list");
    for (const json& t : list) {
        if (!t.is_object() || !t.contains("type") || !t["type"].is_string()) continue;
        const std::string type = t["type"].get<std::string>();
        if (type != "scale" && type != "translation") continue;
        if (!t.contains(type)) continue;  // a "path" to a binary transform: not supported, ignored
        const json& v = t[type];
        if (!v.is_array() || v.size() < 3)
            return corrupt(what + ": " + type + " is not a list of at least 3 numbers");
        for (int i = 0; i < 3; ++i) {
            const json& e = v[v.size() - 1 - static_cast<size_t>(i)];
            if (!e.is_number() || !std::isfinite(e.get<double>()))
                return corrupt(what + ": " + type + " holds a value that is not a finite number");
            const double x = e.get<double>();
            if (type == "scale") {
                if (!(x > 0)) return corrupt(what + ": scale holds a value that is not positive");
                p.spacing[i] *= x;
                p.origin[i] *= x;
            } else {
                p.origin[i] += x;
            }
        }
    }
    return Status::Ok();
}

/// Which array of a store opens, and where it sits in space.
struct Located {
    fs::path arrayDir;
    std::string name;  ///< relative to the store ("0", "sigma/0", "temperature"); "" for the root
    std::optional<Placement> placement;
    /// A multiscales group's axes (NGFF 0.4 objects or 0.3 names), and which one has type
    /// "time" (-1: none).
    std::vector<std::string> axisNames;
    int timeAxis = -1;
};

// The full-resolution array of a multiscales group: datasets[0] with its transforms.
Result<std::optional<Located>> multiscaleArray(const fs::path& group, const std::string& name) {
    VS_ASSIGN_OR_RETURN(const json attrs, readAttrs(group));
    if (!attrs.contains("multiscales")) return std::optional<Located>();
    const std::string what = (group / ".zattrs").string();
    const json& ms = attrs["multiscales"];
    if (!ms.is_array() || ms.empty() || !ms[0].is_object())
        return corrupt(what + ": multiscales is not a non-empty list of objects");
    const json& m = ms[0];
    if (!m.contains("datasets") || !m["datasets"].is_array() || m["datasets"].empty() ||
        !m["datasets"][0].is_object() || !m["datasets"][0].contains("path") ||
        !m["datasets"][0]["path"].is_string())
        return corrupt(what + ": multiscales[0].datasets[0] has no \"path\"");
    const json& ds = m["datasets"][0];
    const std::string path = ds["path"].get<std::string>();
    if (path.empty() || fs::path(path).is_absolute() || path.find("..") != std::string::npos)
        return corrupt(what + ": dataset path \"" + path.substr(0, 80) +
                       "\" is not inside the group");
    Located l;
    l.arrayDir = group / path;
    l.name = name.empty() ? path : name + "/" + path;
    Placement p;
    if (ds.contains("coordinateTransformations"))
        VS_RETURN_IF_ERROR(applyTransforms(what, ds["coordinateTransformations"], p));
    if (m.contains("coordinateTransformations"))
        VS_RETURN_IF_ERROR(applyTransforms(what, m["coordinateTransformations"], p));
    l.placement = p;
    if (m.contains("axes") && m["axes"].is_array())
        for (const json& a : m["axes"]) {
            if (a.is_object() && a.contains("type") && a["type"] == "time")
                l.timeAxis = static_cast<int>(l.axisNames.size());
            l.axisNames.push_back(a.is_string() ? a.get<std::string>()
                                  : a.is_object() && a.contains("name") && a["name"].is_string()
                                      ? a["name"].get<std::string>()
                                      : std::string());
        }
    if (!isFile(l.arrayDir / ".zarray"))
        return notFound(what + ": multiscales dataset \"" + path + "\" has no .zarray");
    return std::optional<Located>(std::move(l));
}

// Arrays of 3 or 4 (effective) axes below `dir`; a multiscales group counts as one.
Status collectCandidates(const fs::path& dir, const std::string& prefix, int depth,
                         std::vector<std::string>& out) {
    if (depth > kMaxGroupDepth) return Status::Ok();
    std::error_code ec;
    std::vector<fs::path> subdirs;
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec))
        if (e.is_directory(ec)) subdirs.push_back(e.path());
    std::sort(subdirs.begin(), subdirs.end());
    for (const fs::path& sub : subdirs) {
        const std::string name = prefix + sub.filename().string();
        if (isFile(sub / ".zarray")) {
            VS_ASSIGN_OR_RETURN(const std::string text, readMetaFile(sub / ".zarray"));
            Result<ZarrArrayMeta> meta = parseZarray((sub / ".zarray").string(), text);
            // Unreadable neighbours are no candidates; naming one with --array shows why.
            if (!meta.ok()) continue;
            const int r = effectiveRank(meta->shape);
            if (r == 3 || r == 4) out.push_back(name);
        } else if (isFile(sub / ".zgroup")) {
            VS_ASSIGN_OR_RETURN(const json attrs, readAttrs(sub));
            if (attrs.contains("multiscales"))
                out.push_back(name);
            else
                VS_RETURN_IF_ERROR(collectCandidates(sub, name + "/", depth + 1, out));
        }
    }
    return Status::Ok();
}

std::string joinNames(const std::vector<std::string>& names) {
    std::string s;
    for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
    return s;
}

Result<Located> locateArray(const std::string& root, const std::string& arrayName) {
    const fs::path start = arrayName.empty() ? fs::path(root) : fs::path(root) / arrayName;
    if (isFile(start / ".zarray")) return Located{start, arrayName, std::nullopt, {}, -1};
    if (isFile(start / ".zgroup")) {
        VS_ASSIGN_OR_RETURN(std::optional<Located> ms, multiscaleArray(start, arrayName));
        if (ms) return std::move(*ms);
        std::vector<std::string> names;
        VS_RETURN_IF_ERROR(
            collectCandidates(start, arrayName.empty() ? "" : arrayName + "/", 0, names));
        if (names.size() == 1) return locateArray(root, names[0]);
        const std::string where = arrayName.empty() ? root : (start.string());
        if (names.empty()) return notFound(where + ": Zarr group holds no 3D or 4D array");
        return invalidArgument(where + ": Zarr group holds several 3D/4D arrays (" +
                               joinNames(names) + "); choose one with --array NAME");
    }
    if (arrayName.empty())
        return invalidArgument(root + ": not a Zarr v2 store (no .zarray or .zgroup)");
    std::vector<std::string> names;
    if (isFile(fs::path(root) / ".zgroup"))
        VS_RETURN_IF_ERROR(collectCandidates(root, "", 0, names));
    return notFound(root + ": no Zarr array or group \"" + arrayName + "\"" +
                    (names.empty() ? std::string() : " (arrays: " + joinNames(names) + ")"));
}

uint64_t storedBytesOf(const fs::path& arrayDir) {
    // Bounded walk: a store with millions of chunks is not worth a second of counting.
    uint64_t total = 0;
    size_t seen = 0;
    std::error_code ec;
    for (auto it = fs::recursive_directory_iterator(arrayDir, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
        if (++seen > 200000) return 0;
        if (it->is_regular_file(ec) && it->path().filename().string()[0] != '.')
            total += it->file_size(ec);
    }
    return total;
}

// Which axes of the stored array are x, y, z and time (-1: none), as the reader maps them.
struct ZarrAxes {
    int x = -1, y = -1, z = -1, time = -1;
};

class ZarrSource final : public BoxReadSource {
  public:
    ZarrSource(std::string path, VolumeInfo info, int64_t steps, ZarrArrayMeta meta,
               fs::path arrayDir, ZarrAxes axes, int64_t timeStep)
        : BoxReadSource(std::move(path), std::move(info), steps),
          m_meta(std::move(meta)),
          m_arrayDir(std::move(arrayDir)),
          m_axes(axes),
          m_timeStep(timeStep) {
        const size_t r = m_meta.shape.size();
        // Strides inside a chunk (C order over every stored axis), in samples.
        std::vector<int64_t> stride(r, 1);
        for (size_t a = r - 1; a-- > 0;) stride[a] = stride[a + 1] * m_meta.chunks[a + 1];
        const int spatial[3] = {axes.x, axes.y, axes.z};
        for (int i = 0; i < 3; ++i) {
            m_chunk[i] = spatial[i] >= 0 ? m_meta.chunks[size_t(spatial[i])] : 1;
            m_stride[i] = spatial[i] >= 0 ? stride[size_t(spatial[i])] : 0;
        }
        if (axes.time >= 0)
            m_stepOffset =
                (m_timeStep % m_meta.chunks[size_t(axes.time)]) * stride[size_t(axes.time)];
        m_elem = scalarSize(m_meta.type);
        m_fillZero = std::all_of(m_meta.fillBytes.begin(), m_meta.fillBytes.end(),
                                 [](unsigned char c) { return c == 0; });
    }

    Status readInside(const Box3& box, void* out) override {
        int64_t lo[3], hi[3], n[3];
        for (int i = 0; i < 3; ++i) {
            lo[i] = box.lo[i] / m_chunk[i];
            hi[i] = (box.hi[i] - 1) / m_chunk[i];
            n[i] = hi[i] - lo[i] + 1;
        }
        const size_t count = static_cast<size_t>(n[0] * n[1] * n[2]);
        if (!m_pool)
            m_pool =
                std::make_unique<WorkerPool>(std::min<unsigned>(kMaxDecodeThreads, workerCount(0)));
        std::mutex errorMutex;
        Status firstError;
        std::atomic<bool> failed{false};
        parallelFor(*m_pool, count, [&](size_t begin, size_t end) {
            std::unique_ptr<unsigned char[]> chunk;
            std::vector<unsigned char> stored;
            for (size_t k = begin; k < end && !failed.load(); ++k) {
                const int64_t c[3] = {
                    lo[0] + static_cast<int64_t>(k % size_t(n[0])),
                    lo[1] + static_cast<int64_t>((k / size_t(n[0])) % size_t(n[1])),
                    lo[2] + static_cast<int64_t>(k / size_t(n[0] * n[1]))};
                Status s = copyChunk(c, box, static_cast<unsigned char*>(out), chunk, stored);
                if (!s.ok()) {
                    std::lock_guard<std::mutex> lock(errorMutex);
                    if (!failed.exchange(true)) firstError = s;
                }
            }
        });
        return firstError;
    }

  private:
    std::string chunkKey(const int64_t c[3]) const {
        std::string key;
        for (int a = 0; a < static_cast<int>(m_meta.shape.size()); ++a) {
            const int64_t index = a == m_axes.x      ? c[0]
                                  : a == m_axes.y    ? c[1]
                                  : a == m_axes.z    ? c[2]
                                  : a == m_axes.time ? m_timeStep / m_meta.chunks[size_t(a)]
                                                     : 0;
            key += (a ? std::string(1, m_meta.separator) : std::string()) + std::to_string(index);
        }
        return key;
    }

    // Decodes chunk c (x, y, z chunk indices) and copies its part of `box` into `out`.
    Status copyChunk(const int64_t c[3], const Box3& box, unsigned char* out,
                     std::unique_ptr<unsigned char[]>& chunk,
                     std::vector<unsigned char>& stored) const {
        const fs::path file = m_arrayDir / chunkKey(c);
        int64_t a[3], b[3];  // the chunk's part of the box, in volume voxels
        for (int i = 0; i < 3; ++i) {
            a[i] = std::max(box.lo[i], c[i] * m_chunk[i]);
            b[i] = std::min(box.hi[i], (c[i] + 1) * m_chunk[i]);
        }
        const Dims3 bs = box.size();
        const size_t rowBytes = static_cast<size_t>(b[0] - a[0]) * m_elem;
        auto dst = [&](int64_t y, int64_t z) {
            return out + static_cast<size_t>(((z - box.lo.z) * bs.y + (y - box.lo.y)) * bs.x +
                                             (a[0] - box.lo.x)) *
                             m_elem;
        };
        Result<RandomAccessFile> f = RandomAccessFile::open(file.string());
        if (!f.ok() && f.status().code() == StatusCode::kNotFound) {
            // Never written: the array's fill_value.
            for (int64_t z = a[2]; z < b[2]; ++z)
                for (int64_t y = a[1]; y < b[1]; ++y) {
                    unsigned char* p = dst(y, z);
                    if (m_fillZero) {
                        std::memset(p, 0, rowBytes);
                    } else {
                        for (size_t x = 0; x < rowBytes; x += m_elem)
                            std::memcpy(p + x, m_meta.fillBytes.data(), m_elem);
                    }
                }
            return Status::Ok();
        }
        if (!f.ok()) return f.status();
        const size_t want = static_cast<size_t>(m_meta.chunkBytes());
        // Compressors add little to incompressible data; more than this is no chunk of ours.
        const uint64_t maxStored = uint64_t(want) + want / 8 + (uint64_t(1) << 16);
        if (f->size() > maxStored)
            return corrupt(file.string() + ": chunk file of " + std::to_string(f->size()) +
                           " bytes is larger than a " + std::to_string(want) +
                           "-byte chunk can encode to");
        stored.resize(static_cast<size_t>(f->size()));
        VS_RETURN_IF_ERROR(f->readAt(0, stored.data(), stored.size()));
        if (!chunk) chunk.reset(new unsigned char[want]);
        VS_RETURN_IF_ERROR(
            decodeZarrChunk(m_meta, file.string(), stored.data(), stored.size(), chunk.get()));
        const unsigned char* base = chunk.get() + static_cast<size_t>(m_stepOffset) * m_elem;
        for (int64_t z = a[2]; z < b[2]; ++z)
            for (int64_t y = a[1]; y < b[1]; ++y) {
                const int64_t at = (z - c[2] * m_chunk[2]) * m_stride[2] +
                                   (y - c[1] * m_chunk[1]) * m_stride[1] +
                                   (a[0] - c[0] * m_chunk[0]) * m_stride[0];
                const unsigned char* src = base + static_cast<size_t>(at) * m_elem;
                if (m_stride[0] == 1) {
                    std::memcpy(dst(y, z), src, rowBytes);
                } else {  // time after x: samples of a row are strided
                    unsigned char* d = dst(y, z);
                    const size_t step = static_cast<size_t>(m_stride[0]) * m_elem;
                    for (int64_t x = a[0]; x < b[0]; ++x, d += m_elem, src += step)
                        std::memcpy(d, src, m_elem);
                }
            }
        return Status::Ok();
    }

    ZarrArrayMeta m_meta;
    fs::path m_arrayDir;
    ZarrAxes m_axes;
    int64_t m_timeStep = 0;
    int64_t m_chunk[3] = {1, 1, 1};   // x, y, z
    int64_t m_stride[3] = {0, 0, 0};  // x, y, z, inside a chunk
    size_t m_elem = 1;
    bool m_fillZero = true;
    int64_t m_stepOffset = 0;  // this time step's offset inside its chunk
    std::unique_ptr<WorkerPool> m_pool;
};

Result<std::unique_ptr<VolumeSource>> openZarr(const std::string& path,
                                               const OpenOptions& options) {
    if (!fs::is_directory(path))
        return invalidArgument(path + ": a Zarr store is a directory (with .zarray or .zgroup)");
    VS_ASSIGN_OR_RETURN(const Located loc, locateArray(path, options.arrayName));
    const fs::path zarray = loc.arrayDir / ".zarray";
    VS_ASSIGN_OR_RETURN(const std::string text, readMetaFile(zarray));
    VS_ASSIGN_OR_RETURN(ZarrArrayMeta meta, parseZarray(zarray.string(), text));
    const size_t r = meta.shape.size();
    // Axis names: a multiscales group's axes, else xarray's _ARRAY_DIMENSIONS.
    std::vector<std::string> names = loc.axisNames;
    int omeTime = loc.axisNames.size() == r ? loc.timeAxis : -1;
    if (names.size() != r) {
        names.assign(r, std::string());
        VS_ASSIGN_OR_RETURN(const json attrs, readAttrs(loc.arrayDir));
        const json dims = attrs.value("_ARRAY_DIMENSIONS", json());
        if (dims.is_array() && dims.size() == r)
            for (size_t a = 0; a < r; ++a)
                if (dims[a].is_string()) names[a] = dims[a].get<std::string>();
    }
    // The axis --time-axis asks for, in the stored order (-1: none or not found here; the
    // mapping below gives the error).
    int requested = -1;
    if (!options.timeAxis.empty()) {
        char* end = nullptr;
        const long i = std::strtol(options.timeAxis.c_str(), &end, 10);
        if (*end == '\0' && i >= 0 && size_t(i) < r) requested = static_cast<int>(i);
        for (size_t a = 0; a < r && requested < 0; ++a)
            if (names[a] == options.timeAxis) requested = static_cast<int>(a);
    }
    // Leading axes of size 1 (OME's t and c) drop out, unless asked for as time: a
    // (1, 1, z, y, x) array is a volume.
    std::vector<int> kept;
    for (size_t a = 0; a < r; ++a)
        if (a + 3 >= r || meta.shape[a] != 1 || int(a) == requested) kept.push_back(int(a));
    ArrayDesc desc;
    desc.name = loc.name.empty() ? std::string("/") : loc.name;
    for (int a : kept) {
        desc.shape.push_back(meta.shape[size_t(a)]);
        desc.axisNames.push_back(names[size_t(a)]);
    }
    const auto at = [&](int a) {
        return static_cast<int>(std::find(kept.begin(), kept.end(), a) - kept.begin());
    };
    desc.defaultTime = kept.size() == 4 ? (omeTime >= 0 && at(omeTime) < 4 ? at(omeTime) : 0) : -1;
    OpenOptions mapped = options;
    if (requested >= 0) mapped.timeAxis = std::to_string(at(requested));
    if (r < 3)
        return unsupported(zarray.string() + ": array of shape " + shapeString(meta.shape) +
                           " is not a volume (3 axes z, y, x, or 4 with time first)");
    VS_ASSIGN_OR_RETURN(const ArrayAxes ax, mapAxes(zarray.string(), desc, mapped));
    ZarrAxes axes;
    const auto stored = [&](int i) { return i < 0 ? -1 : kept[size_t(i)]; };
    axes.x = stored(ax.x);
    axes.y = stored(ax.y);
    axes.z = stored(ax.z);
    axes.time = stored(ax.time);
    VolumeInfo info;
    info.dims = ax.dims;
    const int64_t steps = ax.steps;
    info.type = meta.type;
    info.format = "zarr";
    info.encoding = meta.compressorName;
    info.arrayName = loc.name;
    if (loc.placement) {
        info.spacing = loc.placement->spacing;
        info.origin = loc.placement->origin;
    }
    info.storedBytes = storedBytesOf(loc.arrayDir);
    if (info.storedBytes == 0) info.storedBytes = info.rawBytes();
    return std::unique_ptr<VolumeSource>(std::make_unique<ZarrSource>(
        path, std::move(info), steps, std::move(meta), loc.arrayDir, axes, options.timeStep));
}

}  // namespace

const FormatReader& zarrFormat() {
    static const FormatReader kFormat{"Zarr v2", {".zarr"}, nullptr, openZarr, isZarrDirectory};
    return kFormat;
}

}  // namespace vs::io
