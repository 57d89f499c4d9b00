// HDF5 reader (libhdf5): one numeric dataset of any integer or float type, contiguous, compact or
// chunked with the library's own filters, read by hyperslab; a 4D dataset is a series (time first).
#include <hdf5.h>
#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "array_axes.h"
#include "hdf_library.h"
#include "payload_source.h"
#include "readers.h"
#include "volstream/core/parallel_for.h"

namespace vs::io {

namespace {

// Owns one HDF5 identifier of any kind; closing drops the library's reference.
class Hid {
  public:
    Hid() = default;
    explicit Hid(hid_t id) : m_id(id) {}
    Hid(Hid&& o) noexcept : m_id(o.m_id) { o.m_id = H5I_INVALID_HID; }
    Hid& operator=(Hid&& o) noexcept {
        std::swap(m_id, o.m_id);
        return *this;
    }
    Hid(const Hid&) = delete;
    Hid& operator=(const Hid&) = delete;
    ~Hid() {
        if (m_id >= 0) H5Idec_ref(m_id);
    }
    hid_t get() const { return m_id; }
    bool ok() const { return m_id >= 0; }

  private:
    hid_t m_id = H5I_INVALID_HID;
};

constexpr uint64_t kMaxChunkCacheBytes = uint64_t(1) << 30;

// The filters HDF5 applies itself; anything else (lzf, blosc, szip without libaec) is refused.
bool builtinFilter(H5Z_filter_t id) {
    return id == H5Z_FILTER_DEFLATE || id == H5Z_FILTER_SHUFFLE || id == H5Z_FILTER_FLETCHER32 ||
           id == H5Z_FILTER_SCALEOFFSET || id == H5Z_FILTER_NBIT;
}

std::string filterName(H5Z_filter_t id, const char* stored) {
    if (stored && *stored) return stored;
    switch (id) {
        case H5Z_FILTER_SZIP:
            return "szip";
        case 32000:
            return "lzf";
        case 32001:
            return "blosc";
        case 307:
            return "bzip2";
        case 32004:
            return "lz4";
        case 32015:
            return "zstd";
        default:
            return "unknown";
    }
}

struct SampleType {
    ScalarType type = ScalarType::kUInt8;
    hid_t memType = H5I_INVALID_HID;  // a library-owned native type: never closed
};

// The engine type a dataset's samples are read as; HDF5 converts byte order and float widths.
Result<SampleType> sampleType(const std::string& what, hid_t ftype) {
    const H5T_class_t cls = H5Tget_class(ftype);
    const size_t size = H5Tget_size(ftype);
    if (cls == H5T_INTEGER) {
        const bool sign = H5Tget_sign(ftype) == H5T_SGN_2;
        switch (size) {
            case 1:
                return sign ? SampleType{ScalarType::kInt8, H5T_NATIVE_INT8}
                            : SampleType{ScalarType::kUInt8, H5T_NATIVE_UINT8};
            case 2:
                return sign ? SampleType{ScalarType::kInt16, H5T_NATIVE_INT16}
                            : SampleType{ScalarType::kUInt16, H5T_NATIVE_UINT16};
            case 4:
                return sign ? SampleType{ScalarType::kInt32, H5T_NATIVE_INT32}
                            : SampleType{ScalarType::kUInt32, H5T_NATIVE_UINT32};
            case 8:
                return sign ? SampleType{ScalarType::kInt64, H5T_NATIVE_INT64}
                            : SampleType{ScalarType::kUInt64, H5T_NATIVE_UINT64};
            default:
                return unsupported(what + ": " + std::to_string(size) +
                                   "-byte integers are not supported (1, 2, 4 or 8 bytes)");
        }
    }
    if (cls == H5T_FLOAT) {
        // A float wider than a quad, or whose bits do not fit its bytes, is a damaged header:
        // libhdf5 1.10.8's conversion reads past its buffers on one (fuzz_hdf5 crash-dda5586f).
        const size_t precision = H5Tget_precision(ftype);
        const int offset = H5Tget_offset(ftype);
        if (size == 0 || size > 16 || precision == 0 || offset < 0 ||
            precision + size_t(offset) > 8 * size)
            return corrupt(what + ": float type of " + std::to_string(size) + " bytes and " +
                           std::to_string(precision) + " bits at bit " + std::to_string(offset) +
                           " is not a valid float");
        // float16 and other narrow floats widen to float32, long double narrows to float64.
        if (size <= 4) return SampleType{ScalarType::kFloat32, H5T_NATIVE_FLOAT};
        return SampleType{ScalarType::kFloat64, H5T_NATIVE_DOUBLE};
    }
    static const std::pair<H5T_class_t, const char*> kNames[] = {
        {H5T_TIME, "time"},     {H5T_STRING, "string"},        {H5T_BITFIELD, "bitfield"},
        {H5T_OPAQUE, "opaque"}, {H5T_COMPOUND, "compound"},    {H5T_REFERENCE, "reference"},
        {H5T_ENUM, "enum"},     {H5T_VLEN, "variable-length"}, {H5T_ARRAY, "array"}};
    std::string name = "unknown";
    for (const auto& [c, n] : kNames)
        if (c == cls) name = n;
    return unsupported(what + ": samples of HDF5 type class " + name +
                       " are not supported (integers or floats)");
}

// What reading chunks ourselves needs: the library hands over raw chunks (H5Dread_chunk) under
// the lock, and worker threads inflate and unshuffle them in parallel. Only for pipelines of
// deflate and shuffle over plain IEEE floats or full-width integers; everything else (fletcher32,
// scale-offset, n-bit, float16) goes through H5Dread.
struct ChunkPlan {
    std::vector<hsize_t> chunk;         // chunk shape, slowest axis first
    std::vector<H5Z_filter_t> filters;  // in the order they were applied on write
    size_t elementSize = 0;
    uint64_t chunkBytes = 0;
    bool swap = false;                // file byte order differs from the host's
    std::vector<unsigned char> fill;  // one element: what unallocated chunks read as
    uint64_t cacheBytes = 0;          // decoded chunks kept for the next reads
};

// Decoded chunks by origin, oldest dropped first past the byte limit: z-slabs thinner than a
// chunk then decode each chunk once.
class DecodedChunks {
  public:
    using Chunk = std::shared_ptr<const std::vector<unsigned char>>;
    explicit DecodedChunks(uint64_t limit) : m_limit(limit) {}
    Chunk find(const std::vector<hsize_t>& origin) {
        std::lock_guard<std::mutex> lock(m_mutex);
        const auto it = m_chunks.find(origin);
        return it == m_chunks.end() ? nullptr : it->second;
    }
    void add(const std::vector<hsize_t>& origin, Chunk chunk) {
        std::lock_guard<std::mutex> lock(m_mutex);
        if (chunk->size() > m_limit || m_chunks.count(origin)) return;
        m_bytes += chunk->size();
        m_chunks.emplace(origin, std::move(chunk));
        m_order.push_back(origin);
        while (m_bytes > m_limit && !m_order.empty()) {
            const auto it = m_chunks.find(m_order.front());
            m_bytes -= it->second->size();
            m_chunks.erase(it);
            m_order.pop_front();
        }
    }

  private:
    std::mutex m_mutex;
    std::map<std::vector<hsize_t>, Chunk> m_chunks;
    std::deque<std::vector<hsize_t>> m_order;
    uint64_t m_bytes = 0;
    const uint64_t m_limit;
};

bool plainNumber(hid_t ftype, size_t size) {
    if (H5Tget_class(ftype) == H5T_FLOAT)
        return (size == 4 &&
                (H5Tequal(ftype, H5T_IEEE_F32LE) > 0 || H5Tequal(ftype, H5T_IEEE_F32BE) > 0)) ||
               (size == 8 &&
                (H5Tequal(ftype, H5T_IEEE_F64LE) > 0 || H5Tequal(ftype, H5T_IEEE_F64BE) > 0));
    return H5Tget_class(ftype) == H5T_INTEGER && H5Tget_precision(ftype) == size * 8 &&
           H5Tget_offset(ftype) == 0;
}

/// Inverts the filters of one chunk (the mask's bit k set: filter k was skipped for it).
Status decodeChunk(const ChunkPlan& plan, uint32_t mask, std::vector<unsigned char>& data,
                   std::vector<unsigned char>& scratch) {
    for (size_t k = plan.filters.size(); k-- > 0;) {
        if (mask & (1u << k)) continue;
        scratch.resize(static_cast<size_t>(plan.chunkBytes));
        if (plan.filters[k] == H5Z_FILTER_DEFLATE) {
            uLongf n = static_cast<uLongf>(plan.chunkBytes);
            if (uncompress(scratch.data(), &n, data.data(), static_cast<uLong>(data.size())) !=
                    Z_OK ||
                n != plan.chunkBytes)
                return corrupt("a deflate chunk does not inflate to " +
                               std::to_string(plan.chunkBytes) + " bytes");
        } else {
            // HDF5's shuffle stores byte j of every element together: plane j holds n bytes.
            if (data.size() != plan.chunkBytes)
                return corrupt("a shuffled chunk holds " + std::to_string(data.size()) +
                               " bytes, expected " + std::to_string(plan.chunkBytes));
            const size_t es = plan.elementSize, n = data.size() / es;
            for (size_t j = 0; j < es; ++j) {
                const unsigned char* src = data.data() + j * n;
                for (size_t i = 0; i < n; ++i) scratch[i * es + j] = src[i];
            }
            std::copy(data.begin() + static_cast<std::ptrdiff_t>(n * es), data.end(),
                      scratch.begin() + static_cast<std::ptrdiff_t>(n * es));
        }
        data.swap(scratch);
    }
    if (data.size() != plan.chunkBytes)
        return corrupt("a chunk holds " + std::to_string(data.size()) + " bytes, expected " +
                       std::to_string(plan.chunkBytes));
    return Status::Ok();
}

// Every dataset in the file, by its path from the root.
struct Visit {
    std::vector<ArrayDesc> arrays;
};

// Objects, not links, are visited, with every field of their info read (as h5py's visit does):
// H5Lvisit of 1.10.8, and H5Ovisit with basic info only, follow a damaged symbol table into a
// null read and crash (fuzz_hdf5 crash-5f6c2232, tests/fuzz/regressions), where reading all of
// an object's info first fails with an error. A dataset linked under two names is listed once.
herr_t visitObject(hid_t root, const char* name, const H5O_info_t* info, void* data) {
    if (info->type != H5O_TYPE_DATASET) return 0;
    Hid obj(H5Oopen(root, name, H5P_DEFAULT));
    if (!obj.ok() || H5Iget_type(obj.get()) != H5I_DATASET) return 0;
    Hid space(H5Dget_space(obj.get()));
    Hid type(H5Dget_type(obj.get()));
    if (!space.ok() || !type.ok()) return 0;
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank < 0 || rank > 32) return 0;
    ArrayDesc a;
    a.name = std::string("/") + name;
    std::vector<hsize_t> dims(static_cast<size_t>(rank));
    H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
    for (hsize_t d : dims) a.shape.push_back(static_cast<int64_t>(std::min<hsize_t>(d, INT64_MAX)));
    a.axisNames.assign(a.shape.size(), "");
    a.defaultTime = rank == 4 ? 0 : -1;
    const H5T_class_t cls = H5Tget_class(type.get());
    a.numeric = cls == H5T_INTEGER || cls == H5T_FLOAT;
    static_cast<Visit*>(data)->arrays.push_back(std::move(a));
    return 0;
}

// h5py's `dims[i].label` (the DIMENSION_LABELS attribute), so --time-axis can name an axis.
std::vector<std::string> dimensionLabels(hid_t ds, size_t rank) {
    std::vector<std::string> out(rank);
    if (H5Aexists(ds, "DIMENSION_LABELS") <= 0) return out;
    Hid attr(H5Aopen(ds, "DIMENSION_LABELS", H5P_DEFAULT));
    Hid space(attr.ok() ? H5Aget_space(attr.get()) : H5I_INVALID_HID);
    Hid ftype(attr.ok() ? H5Aget_type(attr.get()) : H5I_INVALID_HID);
    if (!space.ok() || !ftype.ok() || H5Tget_class(ftype.get()) != H5T_STRING ||
        H5Tis_variable_str(ftype.get()) <= 0 ||
        H5Sget_simple_extent_npoints(space.get()) != static_cast<hssize_t>(rank))
        return out;
    Hid mtype(H5Tcopy(H5T_C_S1));
    H5Tset_size(mtype.get(), H5T_VARIABLE);
    std::vector<char*> labels(rank, nullptr);
    if (H5Aread(attr.get(), mtype.get(), labels.data()) >= 0)
        for (size_t i = 0; i < rank; ++i)
            if (labels[i]) {
                out[i] = labels[i];
                H5free_memory(labels[i]);
            }
    return out;
}

// The first dimension scale attached to each axis (HDF5's DIMENSION_LIST: per axis a variable
// length list of object references), read through the core library so that the high-level one
// is not needed. Axes without a scale get an invalid id.
std::vector<Hid> dimensionScales(hid_t ds, size_t rank) {
    std::vector<Hid> out(rank);
    if (H5Aexists(ds, "DIMENSION_LIST") <= 0) return out;
    Hid attr(H5Aopen(ds, "DIMENSION_LIST", H5P_DEFAULT));
    Hid space(attr.ok() ? H5Aget_space(attr.get()) : H5I_INVALID_HID);
    Hid ftype(attr.ok() ? H5Aget_type(attr.get()) : H5I_INVALID_HID);
    if (!space.ok() || !ftype.ok() || H5Tget_class(ftype.get()) != H5T_VLEN ||
        H5Sget_simple_extent_npoints(space.get()) != static_cast<hssize_t>(rank))
        return out;
    Hid mtype(H5Tvlen_create(H5T_STD_REF_OBJ));
    std::vector<hvl_t> lists(rank, hvl_t{0, nullptr});
    if (H5Aread(attr.get(), mtype.get(), lists.data()) < 0) {
        H5Eclear2(H5E_DEFAULT);
        return out;
    }
    for (size_t i = 0; i < rank; ++i) {
        if (lists[i].len == 0 || !lists[i].p) continue;
        hobj_ref_t ref = static_cast<const hobj_ref_t*>(lists[i].p)[0];
        Hid scale(H5Rdereference2(ds, H5P_DEFAULT, H5R_OBJECT, &ref));
        if (scale.ok() && H5Iget_type(scale.get()) == H5I_DATASET) out[i] = std::move(scale);
    }
    H5Dvlen_reclaim(mtype.get(), space.get(), H5P_DEFAULT, lists.data());
    H5Eclear2(H5E_DEFAULT);
    return out;
}

// A scale's name: its NAME attribute (what h5py's make_scale(name) writes, and what NetCDF-4
// dimensions carry), else the last part of its path.
std::string scaleName(hid_t scale) {
    if (H5Aexists(scale, "NAME") > 0) {
        Hid attr(H5Aopen(scale, "NAME", H5P_DEFAULT));
        Hid ftype(attr.ok() ? H5Aget_type(attr.get()) : H5I_INVALID_HID);
        if (ftype.ok() && H5Tget_class(ftype.get()) == H5T_STRING &&
            H5Tis_variable_str(ftype.get()) == 0) {
            std::string name(H5Tget_size(ftype.get()), '\0');
            if (!name.empty() && H5Aread(attr.get(), ftype.get(), name.data()) >= 0) {
                name.resize(std::strlen(name.c_str()));
                // NetCDF-4's scales of dimensions without a variable say so in NAME.
                if (!name.empty() && name.find("This is a netCDF dimension") == std::string::npos)
                    return name;
            }
        }
        H5Eclear2(H5E_DEFAULT);
    }
    char path[1024] = {};
    if (H5Iget_name(scale, path, sizeof path) <= 0) return {};
    const std::string full(path);
    return full.substr(full.find_last_of('/') + 1);
}

// The values of a 1D numeric scale of `len` entries, or nothing (other shapes, types or
// lengths carry no geometry).
std::vector<double> scaleValues(hid_t scale, int64_t len) {
    constexpr int64_t kMaxCoordinateLength = int64_t(1) << 24;
    std::vector<double> v;
    Hid space(H5Dget_space(scale));
    Hid ftype(H5Dget_type(scale));
    if (!space.ok() || !ftype.ok() || len <= 0 || len > kMaxCoordinateLength ||
        H5Sget_simple_extent_ndims(space.get()) != 1 ||
        H5Sget_simple_extent_npoints(space.get()) != len)
        return v;
    const H5T_class_t c = H5Tget_class(ftype.get());
    if (c != H5T_INTEGER && c != H5T_FLOAT) return v;
    v.resize(static_cast<size_t>(len));
    if (H5Dread(scale, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0) {
        H5Eclear2(H5E_DEFAULT);
        v.clear();
    }
    return v;
}

class Hdf5Source final : public BoxReadSource {
  public:
    Hdf5Source(std::string path, VolumeInfo info, int64_t steps, Hid file, Hid dataset,
               hid_t memType, ArrayAxes axes, int64_t timeStep, std::optional<ChunkPlan> plan)
        : BoxReadSource(std::move(path), std::move(info), steps),
          m_file(std::move(file)),
          m_dataset(std::move(dataset)),
          m_memType(memType),
          m_axes(std::move(axes)),
          m_timeStep(timeStep),
          m_plan(std::move(plan)),
          m_decoded(m_plan ? m_plan->cacheBytes : 0) {}

    ~Hdf5Source() override {
        std::lock_guard<std::mutex> lock(hdfLibraryMutex());
        m_dataset = Hid();
        m_file = Hid();
    }

  private:
    Status readInside(const Box3& box, void* out) override {
        std::vector<uint64_t> start, count;
        m_axes.hyperslab(m_timeStep, box, start, count);
        std::vector<hsize_t> hs(start.begin(), start.end()), hc(count.begin(), count.end());
        if (m_plan) {
            uint64_t chunks = 1;
            for (size_t a = 0; a < hs.size(); ++a)
                chunks *= (hs[a] + hc[a] - 1) / m_plan->chunk[a] - hs[a] / m_plan->chunk[a] + 1;
            if (chunks >= 2) return readChunks(hs, hc, out);
        }
        std::lock_guard<std::mutex> lock(hdfLibraryMutex());
        quietHdf5();
        Hid fspace(H5Dget_space(m_dataset.get()));
        const hsize_t n = static_cast<hsize_t>(box.count());
        Hid mspace(H5Screate_simple(1, &n, nullptr));
        if (!fspace.ok() || !mspace.ok() ||
            H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, hs.data(), nullptr, hc.data(),
                                nullptr) < 0 ||
            H5Dread(m_dataset.get(), m_memType, mspace.get(), fspace.get(), H5P_DEFAULT, out) < 0)
            return fail(StatusCode::kCorrupt,
                        "reading dataset " + m_info.arrayName + ": " + hdf5ErrorText());
        return Status::Ok();
    }

    // Every chunk the hyperslab touches, fetched raw under the lock and decoded and copied into
    // `out` (the hyperslab in C order) on the pool's threads.
    Status readChunks(const std::vector<hsize_t>& start, const std::vector<hsize_t>& count,
                      void* out) {
        const ChunkPlan& plan = *m_plan;
        const size_t rank = start.size(), es = plan.elementSize;
        std::vector<hsize_t> first(rank), last(rank);
        for (size_t a = 0; a < rank; ++a) {
            first[a] = start[a] / plan.chunk[a];
            last[a] = (start[a] + count[a] - 1) / plan.chunk[a];
        }
        std::vector<std::vector<hsize_t>> origins;
        std::vector<hsize_t> at = first;
        for (;;) {
            std::vector<hsize_t> o(rank);
            for (size_t a = 0; a < rank; ++a) o[a] = at[a] * plan.chunk[a];
            origins.push_back(std::move(o));
            size_t a = rank;
            while (a-- > 0 && ++at[a] > last[a]) at[a] = first[a];
            if (a == SIZE_MAX) break;
        }
        if (!m_pool) m_pool = std::make_unique<WorkerPool>(std::min(8u, workerCount(0)));
        std::mutex errorMutex;
        Status error;
        auto* dst = static_cast<unsigned char*>(out);
        parallelFor(*m_pool, origins.size(), [&](size_t begin, size_t end) {
            std::vector<unsigned char> data, scratch;
            std::vector<hsize_t> idx(rank);
            for (size_t c = begin; c < end; ++c) {
                const std::vector<hsize_t>& o = origins[c];
                if (const DecodedChunks::Chunk hit = m_decoded.find(o)) {
                    copyChunk(o, hit->data(), start, count, dst, idx);
                    continue;
                }
                hsize_t bytes = 0;
                uint32_t mask = 0;
                Status s;
                {
                    std::lock_guard<std::mutex> lock(hdfLibraryMutex());
                    quietHdf5();
                    if (H5Dget_chunk_storage_size(m_dataset.get(), o.data(), &bytes) < 0) {
                        H5Eclear2(H5E_DEFAULT);
                        bytes = 0;  // a chunk never written
                    }
                    if (bytes > plan.chunkBytes * 2 + 4096) {
                        s = corrupt("a chunk claims " + std::to_string(bytes) + " bytes");
                    } else if (bytes > 0) {
                        data.resize(static_cast<size_t>(bytes));
                        if (H5Dread_chunk(m_dataset.get(), H5P_DEFAULT, o.data(), &mask,
                                          data.data()) < 0)
                            s = corrupt(hdf5ErrorText());
                    }
                }
                if (s.ok() && bytes > 0) s = decodeChunk(plan, mask, data, scratch);
                if (s.ok() && bytes == 0) {
                    data.resize(static_cast<size_t>(plan.chunkBytes));
                    for (size_t i = 0; i < data.size(); i += es)
                        std::memcpy(data.data() + i, plan.fill.data(), es);
                }
                if (!s.ok()) {
                    const std::vector<int64_t> origin(o.begin(), o.end());
                    s = corrupt("chunk at " + shapeString(origin) + ": " + s.message());
                    std::lock_guard<std::mutex> lock(errorMutex);
                    if (error.ok()) error = s;
                    continue;
                }
                if (plan.swap) byteSwap(data.data(), es, static_cast<int64_t>(data.size() / es));
                copyChunk(o, data.data(), start, count, dst, idx);
                if (!fullyInside(o, start, count))
                    m_decoded.add(o, std::make_shared<const std::vector<unsigned char>>(data));
            }
        });
        if (!error.ok())
            return fail(StatusCode::kCorrupt,
                        "reading dataset " + m_info.arrayName + ": " + error.message());
        return Status::Ok();
    }

    // A chunk the hyperslab holds whole is not kept: slabs along z do not come back to it.
    bool fullyInside(const std::vector<hsize_t>& o, const std::vector<hsize_t>& start,
                     const std::vector<hsize_t>& count) const {
        for (size_t a = 0; a < o.size(); ++a)
            if (o[a] < start[a] || o[a] + m_plan->chunk[a] > start[a] + count[a]) return false;
        return true;
    }

    // Copies the part of one decoded chunk inside the hyperslab, a run along the last axis at a
    // time.
    void copyChunk(const std::vector<hsize_t>& o, const unsigned char* chunk,
                   const std::vector<hsize_t>& start, const std::vector<hsize_t>& count,
                   unsigned char* dst, std::vector<hsize_t>& idx) const {
        const std::vector<hsize_t>& cs = m_plan->chunk;
        const size_t rank = o.size(), es = m_plan->elementSize;
        std::vector<hsize_t> lo(rank), hi(rank);
        for (size_t a = 0; a < rank; ++a) {
            lo[a] = std::max(o[a], start[a]);
            hi[a] = std::min(o[a] + cs[a], start[a] + count[a]);
        }
        idx = lo;
        const size_t run = static_cast<size_t>(hi[rank - 1] - lo[rank - 1]) * es;
        for (;;) {
            size_t src = 0, out = 0;
            for (size_t a = 0; a < rank; ++a) {
                src = src * cs[a] + (idx[a] - o[a]);
                out = out * count[a] + (idx[a] - start[a]);
            }
            std::memcpy(dst + out * es, chunk + src * es, run);
            size_t a = rank - 1;
            while (a-- > 0 && ++idx[a] >= hi[a]) idx[a] = lo[a];
            if (a == SIZE_MAX) break;
        }
    }

    Hid m_file, m_dataset;
    hid_t m_memType;
    ArrayAxes m_axes;
    int64_t m_timeStep;
    std::optional<ChunkPlan> m_plan;
    DecodedChunks m_decoded;
    std::unique_ptr<WorkerPool> m_pool;
};

bool hasHdf5Extension(const std::string& path) {
    std::string name = std::filesystem::path(path).filename().string();
    for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    for (const char* e : {".h5", ".hdf5", ".he5", ".hdf"})
        if (name.size() >= std::strlen(e) &&
            name.compare(name.size() - std::strlen(e), std::strlen(e), e) == 0)
            return true;
    return false;
}

Result<std::unique_ptr<VolumeSource>> openHdf5Impl(const std::string& path,
                                                   const OpenOptions& options, bool mayBeNetcdf) {
    std::unique_lock<std::mutex> lock(hdfLibraryMutex());
    quietHdf5();
    Hid file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
    if (!file.ok()) return corrupt(path + ": cannot open as HDF5: " + hdf5ErrorText());
    // A NetCDF-4 file under a name that is not HDF5's: NetCDF's conventions (fill values,
    // scale_factor, coordinates) apply.
    if (mayBeNetcdf && !hasHdf5Extension(path) && H5Aexists(file.get(), "_NCProperties") > 0) {
        file = Hid();
        lock.unlock();
        return openNetcdf(path, options);
    }

    Visit visit;
    if (H5Ovisit2(file.get(), H5_INDEX_NAME, H5_ITER_INC, visitObject, &visit, H5O_INFO_ALL) < 0)
        return corrupt(path + ": cannot list the datasets: " + hdf5ErrorText());
    VS_ASSIGN_OR_RETURN(const ArrayDesc* chosen,
                        chooseArray(path, visit.arrays, options, "dataset"));
    ArrayDesc desc = *chosen;
    const std::string what = path + ": dataset " + desc.name;

    Hid dataset(H5Dopen2(file.get(), desc.name.c_str(), H5P_DEFAULT));
    if (!dataset.ok()) return corrupt(what + ": cannot open: " + hdf5ErrorText());
    Hid dcpl(H5Dget_create_plist(dataset.get()));
    Hid ftype(H5Dget_type(dataset.get()));
    if (!ftype.ok() || !dcpl.ok())
        return corrupt(what + ": cannot read its header: " + hdf5ErrorText());
    VS_ASSIGN_OR_RETURN(const SampleType st, sampleType(what, ftype.get()));
    desc.axisNames = dimensionLabels(dataset.get(), desc.shape.size());
    const std::vector<Hid> scales = dimensionScales(dataset.get(), desc.shape.size());
    for (size_t i = 0; i < scales.size(); ++i)
        if (desc.axisNames[i].empty() && scales[i].ok())
            desc.axisNames[i] = scaleName(scales[i].get());
    VS_ASSIGN_OR_RETURN(ArrayAxes axes, mapAxes(path, desc, options));

    // Filters: only those HDF5 itself applies and has compiled in.
    const H5D_layout_t layout = H5Pget_layout(dcpl.get());
    std::string encoding = layout == H5D_CHUNKED   ? "chunked"
                           : layout == H5D_COMPACT ? "compact"
                                                   : "contiguous";
    const int nfilters = H5Pget_nfilters(dcpl.get());
    for (int i = 0; i < nfilters; ++i) {
        unsigned flags = 0, config = 0;
        size_t nelems = 0;
        char name[256] = {};
        const H5Z_filter_t id = H5Pget_filter2(dcpl.get(), static_cast<unsigned>(i), &flags,
                                               &nelems, nullptr, sizeof name, name, &config);
        const std::string fname = filterName(id, name);
        if (id < 0 || !builtinFilter(id) || H5Zfilter_avail(id) <= 0)
            return unsupported(what + " is compressed with HDF5 filter " + fname + " (id " +
                               std::to_string(id) +
                               "), which is not supported (deflate, shuffle, fletcher32, "
                               "scale-offset, nbit)");
        encoding += "+" + std::string(id == H5Z_FILTER_DEFLATE       ? "deflate"
                                      : id == H5Z_FILTER_SHUFFLE     ? "shuffle"
                                      : id == H5Z_FILTER_FLETCHER32  ? "fletcher32"
                                      : id == H5Z_FILTER_SCALEOFFSET ? "scaleoffset"
                                                                     : "nbit");
    }

    std::optional<ChunkPlan> plan;
    if (layout == H5D_CHUNKED && plainNumber(ftype.get(), scalarSize(st.type))) {
        ChunkPlan p;
        p.elementSize = scalarSize(st.type);
        p.chunk.assign(desc.shape.size(), 1);
        const int rank = static_cast<int>(desc.shape.size());
        bool ok = H5Pget_chunk(dcpl.get(), rank, p.chunk.data()) == rank;
        uint64_t bytes = p.elementSize;
        for (hsize_t c : p.chunk) ok = ok && c > 0 && checkedMul(bytes, c, &bytes);
        p.chunkBytes = bytes;
        ok = ok && bytes <= (uint64_t(1) << 31);
        for (int i = 0; i < nfilters && ok; ++i) {
            unsigned flags = 0, config = 0;
            size_t nelems = 0;
            const H5Z_filter_t id = H5Pget_filter2(dcpl.get(), static_cast<unsigned>(i), &flags,
                                                   &nelems, nullptr, 0, nullptr, &config);
            ok = id == H5Z_FILTER_DEFLATE || id == H5Z_FILTER_SHUFFLE;
            p.filters.push_back(id);
        }
        const H5T_order_t order = H5Tget_order(ftype.get());
        ok = ok && (order == H5T_ORDER_LE || order == H5T_ORDER_BE || p.elementSize == 1);
        p.swap = p.elementSize > 1 && (order == H5T_ORDER_BE) != (kHostEndian == Endian::kBig);
        p.fill.assign(p.elementSize, 0);
        H5D_fill_value_t defined = H5D_FILL_VALUE_UNDEFINED;
        if (ok && H5Pfill_value_defined(dcpl.get(), &defined) >= 0 &&
            defined != H5D_FILL_VALUE_UNDEFINED)
            ok = H5Pget_fill_value(dcpl.get(), st.memType, p.fill.data()) >= 0;
        H5Eclear2(H5E_DEFAULT);
        if (ok) plan = std::move(p);
    }

    if (layout == H5D_CHUNKED) {
        // A chunk cache that holds one layer of chunks across x and y, so z-slabs thinner than
        // a chunk decode each chunk once instead of once per slab.
        const int rank = static_cast<int>(desc.shape.size());
        std::vector<hsize_t> chunk(static_cast<size_t>(rank), 1);
        if (H5Pget_chunk(dcpl.get(), rank, chunk.data()) != rank)
            return corrupt(what + ": cannot read its chunk shape: " + hdf5ErrorText());
        uint64_t bytes = scalarSize(st.type), chunks = 1;
        bool fits = true;
        for (int i = 0; i < rank; ++i) {
            const uint64_t c = std::max<hsize_t>(1, chunk[static_cast<size_t>(i)]);
            fits = fits && checkedMul(bytes, c, &bytes);
            if (i == axes.x || i == axes.y) {
                const uint64_t len = static_cast<uint64_t>(desc.shape[static_cast<size_t>(i)]);
                fits = fits && checkedMul(chunks, len / c + (len % c ? 1 : 0), &chunks);
            }
        }
        uint64_t layer = 0;
        fits = fits && checkedMul(bytes, chunks, &layer);
        const uint64_t cache = fits ? std::min(layer, kMaxChunkCacheBytes) : kMaxChunkCacheBytes;
        if (plan) plan->cacheBytes = cache;
        if (cache > (uint64_t(1) << 20)) {
            Hid dapl(H5Pcreate(H5P_DATASET_ACCESS));
            const size_t slots = static_cast<size_t>(std::min<uint64_t>(chunks * 10 + 1, 1000003));
            H5Pset_chunk_cache(dapl.get(), slots, cache, 1.0);
            dataset = Hid(H5Dopen2(file.get(), desc.name.c_str(), dapl.get()));
            if (!dataset.ok()) return corrupt(what + ": cannot open: " + hdf5ErrorText());
        }
    }

    VolumeInfo info;
    info.dims = axes.dims;
    info.type = st.type;
    info.format = "hdf5";
    info.encoding = encoding;
    info.arrayName = desc.name;
    info.storedBytes = H5Dget_storage_size(dataset.get());
    // Dimension scales are HDF5's coordinate variables: uniform ones give spacing and origin.
    std::vector<double> coords[3];
    const int axisOf[3] = {axes.x, axes.y, axes.z};
    for (int i = 0; i < 3; ++i)
        if (axisOf[i] >= 0 && scales[size_t(axisOf[i])].ok())
            coords[i] = scaleValues(scales[size_t(axisOf[i])].get(), desc.shape[size_t(axisOf[i])]);
    applyCoordinates(coords, info);
    return std::unique_ptr<VolumeSource>(
        new Hdf5Source(path, std::move(info), axes.steps, std::move(file), std::move(dataset),
                       st.memType, std::move(axes), options.timeStep, std::move(plan)));
}

Result<std::unique_ptr<VolumeSource>> openHdf5(const std::string& path,
                                               const OpenOptions& options) {
    return openHdf5Impl(path, options, true);
}

bool sniffHdf5(const unsigned char* head, size_t n) {
    static const unsigned char kMagic[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
    // The superblock may follow a user block of 512, 1024, 2048, ... bytes; the sniff sees 1 KiB.
    for (size_t at = 0; at + 8 <= n; at = at ? at * 2 : 512)
        if (std::memcmp(head + at, kMagic, 8) == 0) return true;
    return false;
}

}  // namespace

Result<std::unique_ptr<VolumeSource>> openHdf5Dataset(const std::string& path,
                                                      const OpenOptions& options) {
    return openHdf5Impl(path, options, false);
}

const FormatReader& hdf5Format() {
    static const FormatReader kFormat{
        "HDF5", {".h5", ".hdf5", ".he5", ".hdf"}, sniffHdf5, openHdf5};
    return kFormat;
}

}  // namespace vs::io
