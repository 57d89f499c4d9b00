// OME-Zarr export: NGFF 0.4 multiscale μ and σ groups on Zarr v2, chunks encoded in parallel, the
// whole tree renamed into place at the end.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>

#include "volstream/core/parallel_for.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/hybon_packing.h"
#include "volstream/io/ome_zarr.h"
#include "zarr_meta.h"

namespace vs::io {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

Status writeWhole(const fs::path& p, const void* data, size_t n) {
    FILE* f = std::fopen(p.c_str(), "wb");
    if (!f) return ioError(p.string() + ": cannot create: " + std::strerror(errno));
    const bool ok = (n == 0 || std::fwrite(data, 1, n, f) == n);
    const int err = errno;
    if (std::fclose(f) != 0 || !ok)
        return ioError(p.string() + ": write failed: " + std::strerror(ok ? errno : err));
    return Status::Ok();
}

Status writeText(const fs::path& p, const std::string& text) {
    return writeWhole(p, text.data(), text.size());
}

json multiscales(uint32_t levels, const OmeZarrOptions& o, const std::string& what) {
    json datasets = json::array();
    for (uint32_t l = 0; l < levels; ++l) {
        const double f = std::ldexp(1.0, static_cast<int>(l));
        json scale = json::array(), translation = json::array();
        for (int i = 2; i >= 0; --i) {  // z, y, x
            scale.push_back(o.spacing[i] * f);
            translation.push_back(o.origin[i] + 0.5 * (f - 1.0) * o.spacing[i]);
        }
        datasets.push_back({{"path", std::to_string(l)},
                            {"coordinateTransformations",
                             {{{"type", "scale"}, {"scale", scale}},
                              {{"type", "translation"}, {"translation", translation}}}}});
    }
    json axes = json::array();
    for (const char* a : {"z", "y", "x"}) axes.push_back({{"name", a}, {"type", "space"}});
    return json::array({{{"version", "0.4"},
                         {"name", o.name + (what.empty() ? "" : " " + what)},
                         {"axes", axes},
                         {"datasets", datasets},
                         {"type", "mean"},
                         {"metadata", {{"method", "volstream hybon pyramid"}, {"field", what}}}}});
}

// One level array's .zarray and its chunk directories.
Status startArray(const fs::path& dir, const Dims3& d, uint32_t chunk, ScalarType type,
                  int64_t fill) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) return ioError(dir.string() + ": cannot create: " + ec.message());
    const int64_t c = chunk;
    VS_RETURN_IF_ERROR(
        writeText(dir / ".zarray", zarrayText({d.z, d.y, d.x}, {c, c, c}, type, fill)));
    for (int64_t cz = 0; cz < (d.z + c - 1) / c; ++cz)
        for (int64_t cy = 0; cy < (d.y + c - 1) / c; ++cy) {
            fs::create_directories(dir / std::to_string(cz) / std::to_string(cy), ec);
            if (ec) return ioError((dir / std::to_string(cz)).string() + ": " + ec.message());
        }
    return Status::Ok();
}

// One chunk's float samples as `type` (an 8/16-bit integer: NaN becomes `fill`; every other
// sample is a value of the type, as the store's integer level 0 guarantees).
void toType(const std::vector<float>& in, ScalarType type, int64_t fill,
            std::vector<uint8_t>& out) {
    const size_t es = scalarSize(type);
    out.resize(in.size() * es);
    for (size_t i = 0; i < in.size(); ++i) {
        const int64_t v = std::isnan(in[i]) ? fill : static_cast<int64_t>(in[i]);
        const uint16_t bits = static_cast<uint16_t>(v & 0xFFFF);
        std::memcpy(out.data() + i * es, &bits, es);  // little endian: the low bytes first
    }
}

// The chunks of layer `cz` (samples: its slices, x fastest) that are not wholly NaN.
Status writeLayer(const fs::path& dir, const Dims3& d, int64_t cz, const float* samples,
                  uint32_t chunk, ScalarType type, int64_t fill, WorkerPool& pool) {
    const int64_t c = chunk;
    const int64_t n[2] = {(d.x + c - 1) / c, (d.y + c - 1) / c};
    const int64_t nz = std::min(c, d.z - cz * c);
    std::mutex m;
    Status first;
    std::atomic<bool> failed{false};
    parallelFor(pool, static_cast<size_t>(n[0] * n[1]), [&](size_t begin, size_t end) {
        std::vector<float> buf(static_cast<size_t>(c * c * c));
        std::vector<uint8_t> coded, typed;
        for (size_t k = begin; k < end && !failed.load(); ++k) {
            const int64_t cx = static_cast<int64_t>(k % size_t(n[0]));
            const int64_t cy = static_cast<int64_t>(k / size_t(n[0]));
            bool any = false;
            std::fill(buf.begin(), buf.end(), std::numeric_limits<float>::quiet_NaN());
            for (int64_t z = 0; z < nz; ++z)
                for (int64_t y = 0; y < c && cy * c + y < d.y; ++y) {
                    const int64_t x0 = cx * c, nx = std::min(c, d.x - x0);
                    const float* src = samples + (z * d.y + cy * c + y) * d.x + x0;
                    float* dst = buf.data() + (z * c + y) * c;
                    for (int64_t x = 0; x < nx; ++x) {
                        dst[x] = src[x];
                        any |= !std::isnan(src[x]);
                    }
                }
            if (!any) continue;  // fill_value NaN: readers see the same without the file
            Status s;
            if (type == ScalarType::kFloat32) {
                s = encodeFloat32Chunk(buf.data(), buf.size(), coded);
            } else {
                toType(buf, type, fill, typed);
                s = encodeChunk(typed.data(), buf.size(), scalarSize(type), coded);
            }
            if (s.ok())
                s = writeWhole(dir / std::to_string(cz) / std::to_string(cy) / std::to_string(cx),
                               coded.data(), coded.size());
            if (!s.ok()) {
                std::lock_guard<std::mutex> lock(m);
                if (!failed.exchange(true)) first = s;
            }
        }
    });
    return first;
}

// fsync of directory `dir` (a rename in it becomes durable), or with `wholeFileSystem`
// syncfs of the file system holding it: one call for the thousands of chunk files of an export
// instead of an fsync each.
Status syncDirectory(const fs::path& dir, bool wholeFileSystem) {
    const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
    if (fd < 0) return ioError(dir.string() + ": cannot open: " + std::strerror(errno));
    const int rc = wholeFileSystem ? ::syncfs(fd) : ::fsync(fd);
    const int err = errno;
    ::close(fd);
    if (rc != 0) return ioError(dir.string() + ": cannot flush to disk: " + std::strerror(err));
    return Status::Ok();
}

bool isZarrStore(const fs::path& p) {
    std::error_code ec;
    return fs::is_directory(p, ec) &&
           (fs::exists(p / ".zgroup", ec) || fs::exists(p / ".zarray", ec));
}

std::string tempName(const fs::path& out, const char* tag) {
    static std::atomic<int> counter{0};
    return (out.parent_path() / ("." + out.filename().string() + tag + std::to_string(::getpid()) +
                                 "-" + std::to_string(counter++)))
        .string();
}

// Removes the temporary tree unless the export was renamed into place.
struct TreeGuard {
    fs::path path;
    bool keep = false;
    ~TreeGuard() {
        std::error_code ec;
        if (!keep) fs::remove_all(path, ec);
    }
};

}  // namespace

Status writeOmeZarr(
    const std::string& outPath, const std::vector<Dims3>& levelDims,
    const std::function<Result<OmeZarrSlab>(uint32_t level, int64_t z0, int64_t nz)>& slab,
    const OmeZarrOptions& o) {
    fs::path out = fs::path(outPath).lexically_normal();
    if (out.filename().empty()) out = out.parent_path();
    const uint32_t levels = static_cast<uint32_t>(levelDims.size());
    if (levels == 0) return invalidArgument(outPath + ": nothing to export (no levels)");
    if (o.level0Type != ScalarType::kFloat32 && !hybonPacksLevel0As(o.level0Type))
        return invalidArgument(outPath + ": level 0 cannot be exported as " +
                               scalarTypeName(o.level0Type));
    if (o.chunk == 0 || o.chunk > 1024)
        return invalidArgument(outPath + ": chunk edge " + std::to_string(o.chunk) +
                               " outside 1..1024");
    for (uint32_t l = 0; l < levels; ++l)
        if (levelDims[l].empty())
            return invalidArgument(outPath + ": level " + std::to_string(l) + " has no voxels");
    std::error_code ec;
    if (fs::exists(out, ec) && !isZarrStore(out))
        return invalidArgument(outPath + ": exists and is not a Zarr store; not replacing it");
    const fs::path parent = out.parent_path().empty() ? fs::path(".") : out.parent_path();
    if (!fs::is_directory(parent, ec))
        return notFound(outPath + ": no directory " + parent.string());
    TreeGuard tmp{tempName(out, ".tmp-")};
    fs::create_directories(tmp.path / "sigma", ec);
    if (ec) return ioError(tmp.path.string() + ": cannot create: " + ec.message());
    const std::string group = "{\n    \"zarr_format\": 2\n}\n";
    VS_RETURN_IF_ERROR(writeText(tmp.path / ".zgroup", group));
    VS_RETURN_IF_ERROR(writeText(tmp.path / "sigma" / ".zgroup", group));
    VS_RETURN_IF_ERROR(writeText(tmp.path / ".zattrs",
                                 json{{"multiscales", multiscales(levels, o, "mu")}}.dump(4)));
    VS_RETURN_IF_ERROR(writeText(tmp.path / "sigma" / ".zattrs",
                                 json{{"multiscales", multiscales(levels, o, "sigma")}}.dump(4)));
    WorkerPool pool(workerCount(o.threads));
    const int64_t c = o.chunk;
    for (uint32_t l = 0; l < levels; ++l) {
        const Dims3 d = levelDims[l];
        const fs::path mu = tmp.path / std::to_string(l),
                       sigma = tmp.path / "sigma" / mu.filename();
        const ScalarType muType = l == 0 ? o.level0Type : ScalarType::kFloat32;
        VS_RETURN_IF_ERROR(startArray(mu, d, o.chunk, muType, o.level0Fill));
        VS_RETURN_IF_ERROR(startArray(sigma, d, o.chunk, ScalarType::kFloat32, 0));
        for (int64_t cz = 0; cz * c < d.z; ++cz) {
            const int64_t nz = std::min(c, d.z - cz * c);
            VS_ASSIGN_OR_RETURN(const OmeZarrSlab s, slab(l, cz * c, nz));
            const size_t n = static_cast<size_t>(d.x * d.y * nz);
            if (s.mu.size() != n || s.sigma.size() != n)
                return internalError(
                    outPath + ": level " + std::to_string(l) + " slab z=" + std::to_string(cz * c) +
                    " has " + std::to_string(s.mu.size()) + " samples, not " + std::to_string(n));
            VS_RETURN_IF_ERROR(
                writeLayer(mu, d, cz, s.mu.data(), o.chunk, muType, o.level0Fill, pool));
            VS_RETURN_IF_ERROR(
                writeLayer(sigma, d, cz, s.sigma.data(), o.chunk, ScalarType::kFloat32, 0, pool));
        }
    }
    VS_RETURN_IF_ERROR(syncDirectory(tmp.path, true));
    // Into place: a directory cannot be renamed over a non-empty one, so an old export moves
    // aside first and goes once the new one is in.
    TreeGuard old{tempName(out, ".old-")};
    old.keep = true;
    if (fs::exists(out, ec)) {
        fs::rename(out, old.path, ec);
        if (ec) return ioError(outPath + ": cannot move the old store aside: " + ec.message());
        old.keep = false;
    }
    fs::rename(tmp.path, out, ec);
    if (ec) {
        std::error_code back;
        if (!old.keep) fs::rename(old.path, out, back);
        old.keep = true;
        return ioError(outPath + ": cannot rename the export into place: " + ec.message());
    }
    tmp.keep = true;
    return syncDirectory(parent, false);
}

}  // namespace vs::io
