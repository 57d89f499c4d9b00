// NetCDF reader (libnetcdf): classic, 64-bit offset, CDF5 and NetCDF-4 files; one variable read by
// hyperslab, its unlimited or time-named dimension as the series axis; _FillValue/missing_value
// (and values outside valid_min/valid_max/valid_range)
// become NaN and scale_factor/add_offset are applied (float32); coordinates give the geometry.
#include <hdf5.h>
#include <netcdf.h>
#include <netcdf_filter.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "array_axes.h"
#include "hdf_library.h"
#include "payload_source.h"
#include "readers.h"

namespace vs::io {

namespace {

constexpr size_t kMaxCoordinateLength = size_t(1) << 24;
constexpr uint64_t kMaxChunkCacheBytes = uint64_t(1) << 30;

std::string ncText(int status) { return nc_strerror(status); }

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::optional<ScalarType> ncScalar(nc_type t, bool unsignedAttr) {
    switch (t) {
        case NC_BYTE:
            return unsignedAttr ? ScalarType::kUInt8 : ScalarType::kInt8;
        case NC_UBYTE:
            return ScalarType::kUInt8;
        case NC_SHORT:
            return unsignedAttr ? ScalarType::kUInt16 : ScalarType::kInt16;
        case NC_USHORT:
            return ScalarType::kUInt16;
        case NC_INT:
            return unsignedAttr ? ScalarType::kUInt32 : ScalarType::kInt32;
        case NC_UINT:
            return ScalarType::kUInt32;
        case NC_INT64:
            return unsignedAttr ? ScalarType::kUInt64 : ScalarType::kInt64;
        case NC_UINT64:
            return ScalarType::kUInt64;
        case NC_FLOAT:
            return ScalarType::kFloat32;
        case NC_DOUBLE:
            return ScalarType::kFloat64;
        default:
            return std::nullopt;
    }
}

const char* ncTypeName(nc_type t) {
    switch (t) {
        case NC_CHAR:
            return "char";
        case NC_STRING:
            return "string";
        default:
            return t > NC_MAX_ATOMIC_TYPE ? "user-defined (compound, vlen, enum or opaque)"
                                          : "unknown";
    }
}

struct NcVar {
    int group = 0, varid = 0;
    nc_type type = NC_NAT;
    std::vector<int> dimids;
};

/// Every variable of the file, with the unlimited dimensions of every group.
struct Listing {
    std::vector<ArrayDesc> arrays;
    std::vector<NcVar> vars;  // parallel to arrays
    std::set<int> unlimited;
};

Status listGroup(const std::string& path, int gid, Listing& out, int depth) {
    if (depth > 64) return corrupt(path + ": NetCDF groups nested deeper than 64");
    int nunlim = 0;
    if (nc_inq_unlimdims(gid, &nunlim, nullptr) == NC_NOERR && nunlim > 0) {
        std::vector<int> ids(static_cast<size_t>(nunlim));
        if (nc_inq_unlimdims(gid, &nunlim, ids.data()) == NC_NOERR)
            out.unlimited.insert(ids.begin(), ids.end());
    }
    size_t plen = 0;
    std::string prefix;
    if (depth > 0 && nc_inq_grpname_full(gid, &plen, nullptr) == NC_NOERR) {
        prefix.resize(plen);
        nc_inq_grpname_full(gid, &plen, prefix.data());
        prefix += "/";
    }
    int nvars = 0;
    if (int s = nc_inq_varids(gid, &nvars, nullptr); s != NC_NOERR)
        return corrupt(path + ": cannot list the variables: " + ncText(s));
    std::vector<int> varids(static_cast<size_t>(nvars));
    if (nvars > 0) nc_inq_varids(gid, &nvars, varids.data());
    for (int v : varids) {
        char name[NC_MAX_NAME + 1] = {};
        int ndims = 0;
        NcVar var;
        var.group = gid;
        var.varid = v;
        if (int s = nc_inq_var(gid, v, name, &var.type, &ndims, nullptr, nullptr); s != NC_NOERR)
            return corrupt(path + ": cannot read variable " + std::to_string(v) + ": " + ncText(s));
        if (ndims < 0 || ndims > NC_MAX_VAR_DIMS)
            return corrupt(path + ": variable " + name + " has " + std::to_string(ndims) + " dims");
        var.dimids.resize(static_cast<size_t>(ndims));
        nc_inq_vardimid(gid, v, var.dimids.data());
        ArrayDesc a;
        a.name = prefix + name;
        for (int d : var.dimids) {
            size_t len = 0;
            char dname[NC_MAX_NAME + 1] = {};
            if (int s = nc_inq_dim(gid, d, dname, &len); s != NC_NOERR)
                return corrupt(path + ": variable " + a.name + ": bad dimension: " + ncText(s));
            a.shape.push_back(static_cast<int64_t>(std::min<size_t>(len, INT64_MAX)));
            a.axisNames.push_back(dname);
        }
        a.numeric = ncScalar(var.type, false).has_value();
        out.arrays.push_back(std::move(a));
        out.vars.push_back(var);
    }
    int ngroups = 0;
    if (nc_inq_grps(gid, &ngroups, nullptr) == NC_NOERR && ngroups > 0) {
        std::vector<int> groups(static_cast<size_t>(ngroups));
        nc_inq_grps(gid, &ngroups, groups.data());
        for (int g : groups) VS_RETURN_IF_ERROR(listGroup(path, g, out, depth + 1));
    }
    return Status::Ok();
}

// The series axis by NetCDF's conventions: the unlimited dimension, else one named time.
void setDefaultTimes(Listing& l) {
    for (size_t i = 0; i < l.arrays.size(); ++i) {
        ArrayDesc& a = l.arrays[i];
        for (size_t k = 0; k < a.shape.size() && a.defaultTime < 0; ++k)
            if (l.unlimited.count(l.vars[i].dimids[k])) a.defaultTime = static_cast<int>(k);
        for (size_t k = 0; k < a.shape.size() && a.defaultTime < 0; ++k)
            if (lower(a.axisNames[k]) == "time") a.defaultTime = static_cast<int>(k);
    }
}

bool attDoubles(int gid, int varid, const char* name, std::vector<double>& out) {
    nc_type t = NC_NAT;
    size_t len = 0;
    if (nc_inq_att(gid, varid, name, &t, &len) != NC_NOERR || len == 0 || len > 1024) return false;
    if (t == NC_CHAR || t == NC_STRING || t > NC_MAX_ATOMIC_TYPE) return false;
    out.resize(len);
    return nc_get_att_double(gid, varid, name, out.data()) == NC_NOERR;
}

bool attIsTrue(int gid, int varid, const char* name) {
    nc_type t = NC_NAT;
    size_t len = 0;
    if (nc_inq_att(gid, varid, name, &t, &len) != NC_NOERR || t != NC_CHAR || len > 16)
        return false;
    std::string s(len, '\0');
    if (nc_get_att_text(gid, varid, name, s.data()) != NC_NOERR) return false;
    return lower(s.c_str()) == "true";
}

/// How raw samples become values.
struct Packing {
    bool packed = false;     // output float32 through fill, missing and scale/offset
    bool maskFloat = false;  // float variable without _FillValue: NaN for the default fill
    std::vector<double> missing;
    // valid_min / valid_max / valid_range, in stored units: values outside are missing (CF, and
    // what netCDF4-python masks).
    double validMin = -std::numeric_limits<double>::infinity();
    double validMax = std::numeric_limits<double>::infinity();
    double scale = 1.0, offset = 0.0;
};

template <typename T>
void unpack(const T* in, int64_t n, const Packing& p, float* out) {
    for (int64_t i = 0; i < n; ++i) {
        const double raw = static_cast<double>(in[i]);
        bool miss = raw < p.validMin || raw > p.validMax;
        for (double m : p.missing) miss = miss || raw == m;
        out[i] = miss ? std::numeric_limits<float>::quiet_NaN()
                      : static_cast<float>(raw * p.scale + p.offset);
    }
}

void unpackAny(ScalarType t, const void* in, int64_t n, const Packing& p, float* out) {
    switch (t) {
        case ScalarType::kUInt8:
            return unpack(static_cast<const uint8_t*>(in), n, p, out);
        case ScalarType::kInt8:
            return unpack(static_cast<const int8_t*>(in), n, p, out);
        case ScalarType::kUInt16:
            return unpack(static_cast<const uint16_t*>(in), n, p, out);
        case ScalarType::kInt16:
            return unpack(static_cast<const int16_t*>(in), n, p, out);
        case ScalarType::kUInt32:
            return unpack(static_cast<const uint32_t*>(in), n, p, out);
        case ScalarType::kInt32:
            return unpack(static_cast<const int32_t*>(in), n, p, out);
        case ScalarType::kUInt64:
            return unpack(static_cast<const uint64_t*>(in), n, p, out);
        case ScalarType::kInt64:
            return unpack(static_cast<const int64_t*>(in), n, p, out);
        case ScalarType::kFloat32:
            return unpack(static_cast<const float*>(in), n, p, out);
        case ScalarType::kFloat64:
            return unpack(static_cast<const double*>(in), n, p, out);
    }
}

template <typename T>
void maskInPlace(T* v, int64_t n, T fill) {
    for (int64_t i = 0; i < n; ++i)
        if (v[i] == fill) v[i] = std::numeric_limits<T>::quiet_NaN();
}

class NetcdfSource final : public BoxReadSource {
  public:
    NetcdfSource(std::string path, VolumeInfo info, int64_t steps, int ncid, NcVar var,
                 ScalarType fileType, Packing packing, ArrayAxes axes, int64_t timeStep)
        : BoxReadSource(std::move(path), std::move(info), steps),
          m_ncid(ncid),
          m_var(std::move(var)),
          m_fileType(fileType),
          m_packing(std::move(packing)),
          m_axes(std::move(axes)),
          m_timeStep(timeStep) {}

    /// Raw samples from now on come from `raw`: the same variable opened as its HDF5 dataset.
    void readThrough(std::unique_ptr<VolumeSource> raw) { m_raw = std::move(raw); }

    ~NetcdfSource() override {
        std::lock_guard<std::mutex> lock(hdfLibraryMutex());
        quietHdf5();
        nc_close(m_ncid);
    }

  private:
    Status readInside(const Box3& box, void* out) override {
        std::vector<uint64_t> start, count;
        m_axes.hyperslab(m_timeStep, box, start, count);
        std::vector<size_t> s(start.begin(), start.end()), c(count.begin(), count.end());
        const int64_t n = box.count();
        void* dst = out;
        if (m_packing.packed) {
            m_scratch.resize(static_cast<size_t>(n) * scalarSize(m_fileType));
            dst = m_scratch.data();
        }
        if (m_raw) {
            VS_RETURN_IF_ERROR(m_raw->readBoxNative(box, dst));
        } else {
            std::lock_guard<std::mutex> lock(hdfLibraryMutex());
            quietHdf5();
            if (int st = nc_get_vara(m_var.group, m_var.varid, s.data(), c.data(), dst);
                st != NC_NOERR)
                return fail(StatusCode::kCorrupt,
                            "reading variable " + m_info.arrayName + ": " + ncText(st));
        }
        if (m_packing.packed) {
            unpackAny(m_fileType, dst, n, m_packing, static_cast<float*>(out));
        } else if (m_packing.maskFloat && m_fileType == ScalarType::kFloat32) {
            maskInPlace(static_cast<float*>(out), n, NC_FILL_FLOAT);
        } else if (m_packing.maskFloat && m_fileType == ScalarType::kFloat64) {
            maskInPlace(static_cast<double*>(out), n, NC_FILL_DOUBLE);
        }
        return Status::Ok();
    }

    int m_ncid;
    NcVar m_var;
    ScalarType m_fileType;
    Packing m_packing;
    ArrayAxes m_axes;
    int64_t m_timeStep;
    std::vector<unsigned char> m_scratch;
    std::unique_ptr<VolumeSource> m_raw;
};

// Closes the file on every early return of the opener.
struct NcFile {
    int id = -1;
    ~NcFile() {
        if (id >= 0) nc_close(id);
    }
};

const char* formatName(int fmt) {
    switch (fmt) {
        case NC_FORMAT_CLASSIC:
            return "netcdf3-classic";
        case NC_FORMAT_64BIT_OFFSET:
            return "netcdf3-64bit-offset";
        case NC_FORMAT_CDF5:
            return "netcdf3-cdf5";
        case NC_FORMAT_NETCDF4:
            return "netcdf4";
        case NC_FORMAT_NETCDF4_CLASSIC:
            return "netcdf4-classic";
        default:
            return "netcdf";
    }
}

// netCDF-3 reads past the end of a truncated file as zeros: compare the file's size with the
// bytes its header lays out (every variable padded to 4 bytes, records times numrecs).
Status checkClassicSize(const std::string& path, int ncid, const Listing& l) {
    uint64_t fixedBytes = 0, recordBytes = 0, numrecs = 0;
    int recordVars = 0;
    bool overflow = false;
    for (size_t i = 0; i < l.vars.size(); ++i) {
        const NcVar& v = l.vars[i];
        size_t tsize = 0;
        if (nc_inq_type(ncid, v.type, nullptr, &tsize) != NC_NOERR) continue;
        uint64_t bytes = tsize;
        const bool record = !v.dimids.empty() && l.unlimited.count(v.dimids[0]);
        for (size_t k = record ? 1 : 0; k < v.dimids.size(); ++k)
            overflow =
                overflow || !checkedMul(bytes, static_cast<uint64_t>(l.arrays[i].shape[k]), &bytes);
        if (record) {
            numrecs = static_cast<uint64_t>(l.arrays[i].shape[0]);
            ++recordVars;
        }
        const uint64_t padded = bytes + (4 - bytes % 4) % 4;
        overflow = overflow || !checkedAdd(record ? recordBytes : fixedBytes, padded,
                                           record ? &recordBytes : &fixedBytes);
    }
    uint64_t need = 0;
    overflow = overflow || !checkedMul(recordBytes, numrecs, &need) ||
               !checkedAdd(need, fixedBytes, &need);
    (void)recordVars;
    std::error_code ec;
    const uint64_t have = std::filesystem::file_size(path, ec);
    if (ec) return ioError(path + ": cannot stat: " + ec.message());
    if (overflow || have < need)
        return corrupt(path + ": file is truncated: its header lays out at least " +
                       (overflow ? std::string("2^64") : std::to_string(need)) +
                       " bytes of data, the file has " + std::to_string(have));
    return Status::Ok();
}

// Walks a classic (CDF-1/2/5) header far enough to check every count in it against the bytes
// the file has: libnetcdf allocates its dimension, attribute and variable tables from those
// counts before reading them, so a few bytes claiming 2^31 variables would allocate gigabytes.
// Only counts are checked here; everything else is left to the library.
class ClassicHeaderCheck {
  public:
    ClassicHeaderCheck(std::string path, std::string head, uint64_t fileBytes)
        : m_path(std::move(path)), m_head(std::move(head)), m_file(fileBytes) {}

    Status run() {
        if (m_head.size() < 4 || m_head.compare(0, 3, "CDF") != 0) return Status::Ok();
        VS_RETURN_IF_ERROR(walk());
        // A header that runs past the end of a file read whole is truncated: libnetcdf would
        // go on parsing whatever it reads there.
        if (m_short && m_head.size() >= m_file)
            return corrupt(m_path + ": NetCDF header is truncated (the file ends after " +
                           std::to_string(m_file) + " bytes, inside the header)");
        return Status::Ok();
    }
    /// The header went on past the bytes given (checked only up to them).
    bool ranShortOfBytes() const { return m_short; }

  private:
    Status walk() {
        m_wide = m_head[3] == 5;  // CDF-5: 64-bit counts
        m_at = 4;
        uint64_t numrecs = 0;
        if (!count(&numrecs)) return Status::Ok();
        // Dimensions: a name and a length each.
        VS_RETURN_IF_ERROR(
            list("dimensions", 2 * step() + 4, [&]() { return name() && skip(step()); }));
        VS_RETURN_IF_ERROR(
            list("global attributes", 2 * step() + 8, [&]() { return attribute(); }));
        return list("variables", 4 * step() + 16, [&]() {
            uint64_t ndims = 0;
            if (!name() || !count(&ndims)) return false;
            if (ndims > remaining() / step()) {
                m_error = "a variable with " + std::to_string(ndims) + " dimensions";
                return false;
            }
            if (!skip(ndims * step())) return false;
            return listOf([&]() { return attribute(); }) && skip(4 + step()) &&
                   skip(m_head[3] == 1 ? 4 : 8);
        });
    }

    uint64_t step() const { return m_wide ? 8 : 4; }
    uint64_t remaining() const { return m_file > m_at ? m_file - m_at : 0; }
    // False once the walk leaves the bytes read (a header larger than the read: not checked).
    bool count(uint64_t* v) {
        if (m_at + step() > m_head.size()) return ranShort();
        uint64_t x = 0;
        for (uint64_t i = 0; i < step(); ++i)
            x = (x << 8) | static_cast<unsigned char>(m_head[size_t(m_at + i)]);
        m_at += step();
        *v = x;
        return true;
    }
    bool word(uint64_t* v) {  // tags and types are 32 bits in every version
        if (m_at + 4 > m_head.size()) return ranShort();
        uint64_t x = 0;
        for (int i = 0; i < 4; ++i) x = (x << 8) | static_cast<unsigned char>(m_head[m_at++]);
        *v = x;
        return true;
    }
    bool ranShort() {
        m_short = true;
        return false;
    }
    bool skip(uint64_t n) {
        if (n > m_head.size() - std::min<uint64_t>(m_at, m_head.size())) return ranShort();
        m_at += n;
        return true;
    }
    bool name() {
        uint64_t n = 0;
        if (!count(&n)) return false;
        if (n > remaining()) {
            m_error = "a name of " + std::to_string(n) + " bytes";
            return false;
        }
        return skip((n + 3) / 4 * 4);
    }
    bool attribute() {
        uint64_t type = 0, n = 0;
        if (!name() || !word(&type) || !count(&n)) return false;
        static const uint64_t kSize[] = {0, 1, 1, 2, 4, 4, 8, 1, 2, 4, 8, 8};
        const uint64_t es = type < 12 ? kSize[type] : 1;
        if (n > remaining() / std::max<uint64_t>(es, 1)) {
            m_error = "an attribute of " + std::to_string(n) + " values";
            return false;
        }
        return skip((n * es + 3) / 4 * 4);
    }
    // A tag (or ABSENT) and a count, then `each` per element; `minBytes` is what one element
    // takes at least, so a count the file cannot hold is refused without walking it.
    template <typename Each>
    Status list(const char* what, uint64_t minBytes, Each each) {
        uint64_t tag = 0, n = 0;
        // Past the bytes read, the walk has lost its place: nothing after it is checked.
        if (m_short || !word(&tag) || !count(&n)) return Status::Ok();
        if (n > remaining() / minBytes)
            return corrupt(m_path + ": NetCDF header claims " + std::to_string(n) + " " + what +
                           ", more than its " + std::to_string(m_file) + " bytes can hold");
        for (uint64_t i = 0; i < n; ++i)
            if (!each()) break;
        if (!m_error.empty())
            return corrupt(m_path + ": NetCDF header claims " + m_error + ", more than its " +
                           std::to_string(m_file) + " bytes can hold");
        return Status::Ok();
    }
    template <typename Each>
    bool listOf(Each each) {
        uint64_t tag = 0, n = 0;
        if (!word(&tag) || !count(&n)) return false;
        if (n > remaining() / (2 * step() + 8)) {
            m_error = std::to_string(n) + " variable attributes";
            return false;
        }
        for (uint64_t i = 0; i < n; ++i)
            if (!each()) return false;
        return true;
    }

    std::string m_path, m_head;
    uint64_t m_file = 0, m_at = 0;
    bool m_wide = false;
    bool m_short = false;  ///< the walk needed bytes past those read
    std::string m_error;
};

// Headers are usually a few KiB: the check reads 64 KiB, and more (up to 16 MiB) only while
// the header runs past what it has read.
Status checkClassicCounts(const std::string& path) {
    std::error_code ec;
    const uint64_t size = std::filesystem::file_size(path, ec);
    if (ec) return Status::Ok();  // nc_open says what is wrong with the path
    for (uint64_t cap = uint64_t(1) << 16;; cap *= 8) {
        std::ifstream in(path, std::ios::binary);
        std::string head(static_cast<size_t>(std::min(size, cap)), '\0');
        in.read(head.data(), static_cast<std::streamsize>(head.size()));
        head.resize(static_cast<size_t>(in.gcount()));
        const bool whole = head.size() >= size;
        ClassicHeaderCheck check(path, std::move(head), size);
        VS_RETURN_IF_ERROR(check.run());
        if (whole || !check.ranShortOfBytes() || cap >= (uint64_t(1) << 24)) return Status::Ok();
    }
}

}  // namespace

Result<std::unique_ptr<VolumeSource>> openNetcdf(const std::string& path,
                                                 const OpenOptions& options) {
    std::unique_lock<std::mutex> lock(hdfLibraryMutex());
    quietHdf5();
    VS_RETURN_IF_ERROR(checkClassicCounts(path));
    NcFile file;
    if (int s = nc_open(path.c_str(), NC_NOWRITE, &file.id); s != NC_NOERR) {
        file.id = -1;
        std::string detail = ncText(s);
        // NetCDF-4 says "HDF error" alone; HDF5 itself says what is wrong (a truncated file).
        if (s == NC_EHDFERR) {
            const hid_t h = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
            if (h < 0)
                detail += ": " + hdf5ErrorText();
            else
                H5Fclose(h);
        }
        return corrupt(path + ": cannot open as NetCDF: " + detail);
    }
    int fmt = 0;
    nc_inq_format(file.id, &fmt);
    const bool nc4 = fmt == NC_FORMAT_NETCDF4 || fmt == NC_FORMAT_NETCDF4_CLASSIC;
    Listing listing;
    VS_RETURN_IF_ERROR(listGroup(path, file.id, listing, 0));
    setDefaultTimes(listing);
    if (!nc4) VS_RETURN_IF_ERROR(checkClassicSize(path, file.id, listing));
    VS_ASSIGN_OR_RETURN(const ArrayDesc* chosen,
                        chooseArray(path, listing.arrays, options, "variable"));
    const size_t index = static_cast<size_t>(chosen - listing.arrays.data());
    const ArrayDesc& desc = *chosen;
    const NcVar& var = listing.vars[index];
    const std::string what = path + ": variable " + desc.name;
    const bool unsignedAttr = attIsTrue(var.group, var.varid, "_Unsigned");
    const std::optional<ScalarType> fileType = ncScalar(var.type, unsignedAttr);
    if (!fileType)
        return unsupported(what + " holds " + ncTypeName(var.type) +
                           " values, not numbers (integers or floats)");
    VS_ASSIGN_OR_RETURN(ArrayAxes axes, mapAxes(path, desc, options));

    std::string encoding = formatName(fmt);
    bool chunked = false;
    if (nc4) {
        size_t nfilters = 0;
        if (nc_inq_var_filter_ids(var.group, var.varid, &nfilters, nullptr) == NC_NOERR &&
            nfilters > 0 && nfilters < 64) {
            std::vector<unsigned> ids(nfilters);
            nc_inq_var_filter_ids(var.group, var.varid, &nfilters, ids.data());
            for (unsigned id : ids) {
                const char* name = id == 1       ? "deflate"
                                   : id == 2     ? "shuffle"
                                   : id == 3     ? "fletcher32"
                                   : id == 4     ? "szip"
                                   : id == 5     ? "nbit"
                                   : id == 6     ? "scaleoffset"
                                   : id == 307   ? "bzip2"
                                   : id == 32000 ? "lzf"
                                   : id == 32001 ? "blosc"
                                   : id == 32004 ? "lz4"
                                   : id == 32015 ? "zstd"
                                                 : "unknown";
                if (nc_inq_filter_avail(file.id, id) != NC_NOERR)
                    return unsupported(what + " is compressed with filter " + name + " (id " +
                                       std::to_string(id) +
                                       "), which this NetCDF library cannot decode");
                encoding += std::string("+") + name;
            }
        }
        int storage = 0;
        std::vector<size_t> chunk(desc.shape.size(), 1);
        if (!desc.shape.empty() &&
            nc_inq_var_chunking(var.group, var.varid, &storage, chunk.data()) == NC_NOERR &&
            storage == NC_CHUNKED) {
            chunked = true;
            // One layer of chunks across x and y in the cache: thin z-slabs decode each chunk once.
            uint64_t bytes = scalarSize(*fileType), chunks = 1;
            bool fits = true;
            for (size_t i = 0; i < desc.shape.size(); ++i) {
                const uint64_t c = std::max<size_t>(1, chunk[i]);
                fits = fits && checkedMul(bytes, c, &bytes);
                if (static_cast<int>(i) == axes.x || static_cast<int>(i) == axes.y) {
                    const uint64_t len = static_cast<uint64_t>(desc.shape[i]);
                    fits = fits && checkedMul(chunks, len / c + (len % c ? 1 : 0), &chunks);
                }
            }
            uint64_t layer = 0;
            fits = fits && checkedMul(bytes, chunks, &layer);
            const uint64_t cache =
                fits ? std::min(layer, kMaxChunkCacheBytes) : kMaxChunkCacheBytes;
            if (cache > (uint64_t(16) << 20))
                nc_set_var_chunk_cache(
                    var.group, var.varid, static_cast<size_t>(cache),
                    static_cast<size_t>(std::min<uint64_t>(chunks * 10 + 1, 1000003)), 1.0f);
        }
    }

    Packing packing;
    std::vector<double> v;
    const bool hasFill = attDoubles(var.group, var.varid, "_FillValue", v);
    if (hasFill) packing.missing.push_back(v[0]);
    if (attDoubles(var.group, var.varid, "missing_value", v))
        packing.missing.insert(packing.missing.end(), v.begin(), v.end());
    const bool hasScale = attDoubles(var.group, var.varid, "scale_factor", v);
    if (hasScale) packing.scale = v[0];
    const bool hasOffset = attDoubles(var.group, var.varid, "add_offset", v);
    if (hasOffset) packing.offset = v[0];
    bool hasValid = false;
    if (attDoubles(var.group, var.varid, "valid_range", v) && v.size() >= 2) {
        packing.validMin = v[0];
        packing.validMax = v[1];
        hasValid = true;
    } else {
        if (attDoubles(var.group, var.varid, "valid_min", v)) packing.validMin = v[0];
        if (attDoubles(var.group, var.varid, "valid_max", v)) packing.validMax = v[0];
        hasValid = std::isfinite(packing.validMin) || std::isfinite(packing.validMax);
    }
    packing.packed = !packing.missing.empty() || hasScale || hasOffset || hasValid;
    if (!packing.packed &&
        (*fileType == ScalarType::kFloat32 || *fileType == ScalarType::kFloat64)) {
        int noFill = 0;
        double dummy[2] = {};  // large enough for one double
        packing.maskFloat =
            nc_inq_var_fill(var.group, var.varid, &noFill, dummy) == NC_NOERR && noFill == 0;
    }

    VolumeInfo info;
    info.dims = axes.dims;
    info.type = packing.packed ? ScalarType::kFloat32 : *fileType;
    info.format = "netcdf";
    info.encoding = encoding;
    info.arrayName = desc.name;
    info.storedBytes = static_cast<uint64_t>(axes.dims.count()) * scalarSize(*fileType) *
                       static_cast<uint64_t>(axes.steps);

    // Coordinate variables: a 1D variable named as its dimension, in the variable's group or
    // the root.
    std::vector<double> coords[3];
    const int axisOf[3] = {axes.x, axes.y, axes.z};
    for (int i = 0; i < 3; ++i) {
        if (axisOf[i] < 0) continue;
        const size_t k = static_cast<size_t>(axisOf[i]);
        const size_t len = static_cast<size_t>(desc.shape[k]);
        if (len == 0 || len > kMaxCoordinateLength) continue;
        int cv = -1, cg = var.group;
        if (nc_inq_varid(cg, desc.axisNames[k].c_str(), &cv) != NC_NOERR) {
            cg = file.id;
            if (nc_inq_varid(cg, desc.axisNames[k].c_str(), &cv) != NC_NOERR) continue;
        }
        int ndims = 0, dimid = -1;
        nc_type ct = NC_NAT;
        if (nc_inq_var(cg, cv, nullptr, &ct, &ndims, nullptr, nullptr) != NC_NOERR || ndims != 1 ||
            !ncScalar(ct, false))
            continue;
        nc_inq_vardimid(cg, cv, &dimid);
        if (dimid != var.dimids[k]) continue;
        coords[i].resize(len);
        if (nc_get_var_double(cg, cv, coords[i].data()) != NC_NOERR) coords[i].clear();
    }
    applyCoordinates(coords, info);

    const int ncid = file.id;
    file.id = -1;
    const int time = axes.time;
    const Dims3 dims = axes.dims;
    const int64_t steps = axes.steps;
    auto source =
        std::make_unique<NetcdfSource>(path, std::move(info), steps, ncid, var, *fileType,
                                       std::move(packing), std::move(axes), options.timeStep);
    lock.unlock();
    if (chunked) {
        // A chunked NetCDF-4 variable is an HDF5 dataset of the same path: read its chunks
        // through the HDF5 reader, which decodes them in parallel. Any mismatch keeps netCDF.
        OpenOptions o = options;
        o.arrayName = desc.name[0] == '/' ? desc.name : "/" + desc.name;
        o.timeAxis = time >= 0 ? std::to_string(time) : "none";
        Result<std::unique_ptr<VolumeSource>> raw = openHdf5Dataset(path, o);
        if (raw.ok() && (*raw)->info().dims == dims && (*raw)->fileTimeSteps() == steps &&
            scalarSize((*raw)->info().type) == scalarSize(*fileType) &&
            isFloatingPoint((*raw)->info().type) == isFloatingPoint(*fileType))
            source->readThrough(std::move(*raw));
    }
    return std::unique_ptr<VolumeSource>(std::move(source));
}

namespace {

bool sniffNetcdf(const unsigned char* head, size_t n) {
    return n >= 4 && head[0] == 'C' && head[1] == 'D' && head[2] == 'F' &&
           (head[3] == 1 || head[3] == 2 || head[3] == 5);
}

}  // namespace

const FormatReader& netcdfFormat() {
    static const FormatReader kFormat{
        "NetCDF", {".nc", ".nc4", ".cdf", ".netcdf"}, sniffNetcdf, openNetcdf};
    return kFormat;
}

}  // namespace vs::io
