// DTHT scenario benchmark: list/array crossover of leaf encodings, storage as a share of the raw
// series (thesis Table 3.1), direct versus differential playback time (thesis Fig. 3.9), the cost
// of incremental transfer-function changes (Fig. 3.13), and a 256³ run (the viscous fingers series
// upsampled) that shows what a time step costs against bytes read and against active-set size.
// Usage: dtht_bench [DATA_DIR] [OUT_DIR] [--only=crossover,storage,range] [--scale]
//                   [--scale-first=T] [--scale-steps=N] [--scale-lambdas=L,L] [--cold]
//   DATA_DIR defaults to ../shared/data; --scale runs only the 256³ study (CSV files to OUT_DIR).
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/codec.h"
#include "volstream/io/dtht_format.h"
#include "volstream/io/series.h"

using namespace vs;

namespace {

/// Encoded bytes of one 32³ leaf at `fill`, as the writer would store it with `enc` and `codec`.
size_t leafBytes(io::DthtLeafEncoding enc, io::Codec codec, const std::vector<uint32_t>& idx,
                 const std::vector<float>& val, uint32_t n) {
    std::vector<uint8_t> raw;
    if (enc == io::DthtLeafEncoding::kList) {
        for (uint32_t i : idx) raw.push_back(uint8_t(i)), raw.push_back(uint8_t(i >> 8));
    } else {
        raw.assign((n + 7) / 8, 0);
        for (uint32_t i : idx) raw[i >> 3] |= uint8_t(1u << (i & 7));
    }
    const size_t off = raw.size();
    raw.resize(off + 4 * val.size());
    std::memcpy(raw.data() + off, val.data(), 4 * val.size());
    if (codec == io::Codec::kNone) return raw.size();
    std::vector<uint8_t> out;
    (void)io::encodePayload(codec, raw.data(), raw.size(), out);
    return std::min(out.size(), raw.size());
}

void crossover(const std::vector<float>& values) {
    std::printf(
        "\n== Leaf encoding crossover (32^3 brick, values from the data, clustered active "
        "voxels)\n");
    std::printf("%-6s %-6s %10s %10s\n", "codec", "fill%", "list B", "bitmask B");
    const uint32_t n = 32 * 32 * 32;
    for (io::Codec codec : {io::Codec::kNone, io::Codec::kZstd, io::Codec::kLz4}) {
        double cross = -1;
        for (double fill : {0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.10, 0.12, 0.15, 0.2,
                            0.3, 0.45, 0.6}) {
            std::mt19937 rng(7);
            std::vector<uint32_t> idx;
            std::vector<float> val;
            // Clustered like an active set: runs of active voxels along x.
            for (uint32_t i = 0; i < n; ++i) {
                const double p = (std::sin(i * 0.013) * 0.5 + 0.5) * 2 * fill;
                if (std::uniform_real_distribution<double>(0, 1)(rng) < p) {
                    idx.push_back(i);
                    val.push_back(values[i % values.size()]);
                }
            }
            const size_t l = leafBytes(io::DthtLeafEncoding::kList, codec, idx, val, n);
            const size_t m = leafBytes(io::DthtLeafEncoding::kBitmask, codec, idx, val, n);
            if (cross < 0 && m < l) cross = 100.0 * double(idx.size()) / n;
            std::printf("%-6s %6.2f %10zu %10zu\n", io::codecName(codec), 100.0 * idx.size() / n, l,
                        m);
        }
        std::printf("-> %s: bitmask array smaller from about %.1f%% fill\n", io::codecName(codec),
                    cross);
    }
}

struct Row {
    double lambda;
    uint64_t raw, active, diff, first, flatList;
    double directMs[4], diffMs[4];
    uint64_t directBytes[4], diffBytes[4];
};

double playMs(const std::shared_ptr<io::DthtReader>& r, double lo, double hi, bool direct,
              uint64_t* bytes) {
    dtht::ActiveSet set(r);
    (void)set.reset(0, lo, hi);
    double ms = 0;
    *bytes = 0;
    for (int64_t t = 1; t < r->header().steps; ++t) {
        auto q = direct ? set.reload(t) : set.setTime(t);
        if (!q.ok()) {
            std::fprintf(stderr, "%s\n", q.status().toString().c_str());
            return NAN;
        }
        ms += q->ms;
        *bytes += q->bytesRead;
    }
    return ms;
}

void runDataset(const std::string& name, const std::vector<std::string>& specs,
                const std::string& outDir) {
    const double widths[4] = {0.1, 0.25, 0.5, 1.0};
    std::printf("\n== %s (%zu series)\n", name.c_str(), specs.size());
    std::vector<Row> rows;
    for (double lambda : {0.0, 0.003, 0.01, 0.03}) {
        Row row{};
        row.lambda = lambda;
        for (const std::string& spec : specs) {
            auto series = io::Series::open(spec);
            if (!series.ok()) {
                std::fprintf(stderr, "%s\n", series.status().toString().c_str());
                return;
            }
            auto src = dtht::seriesSource(*series);
            dtht::BuildOptions opt;
            opt.lambda = lambda;
            opt.keyframeInterval = 1;
            const std::string path = outDir + "/" + name + ".dtht";
            auto sum = dtht::buildDtht(*src, path, opt);
            if (!sum.ok()) {
                std::fprintf(stderr, "%s\n", sum.status().toString().c_str());
                return;
            }
            auto r = *io::DthtReader::open(path);
            row.raw += sum->rawBytes;
            row.active += sum->activeBytes;
            row.diff += sum->differentialBytes();
            for (int k = 0; k < r->header().bins; ++k)
                row.first += r->entry(io::DthtSetKind::kActive, 0, k).bytes;
            // Thesis "List": every active voxel with a 32-bit position and a float value.
            row.flatList += 8 * (sum->activeVoxels + sum->arrowVoxels);
            const double lo = r->header().rangeMin, span = r->header().rangeMax - lo;
            for (int w = 0; w < 4; ++w) {
                uint64_t b1 = 0, b2 = 0;
                // Left-aligned transfer functions of growing width (thesis Fig. 3.9).
                row.directMs[w] += playMs(r, lo, lo + widths[w] * span, true, &b1);
                row.diffMs[w] += playMs(r, lo, lo + widths[w] * span, false, &b2);
                row.directBytes[w] += b1;
                row.diffBytes[w] += b2;
            }
            std::filesystem::remove(path);
        }
        rows.push_back(row);
    }
    std::printf("%-7s %12s %12s %12s %12s   (share of the raw float32 series)\n", "lambda",
                "flat list", "all active", "1st active", "diff only");
    for (const Row& r : rows) {
        const double raw = double(r.raw);
        std::printf("%-6.1f%% %11.1f%% %11.1f%% %11.1f%% %11.1f%%\n", 100 * r.lambda,
                    100 * r.flatList / raw, 100 * (r.active + r.diff) / raw,
                    100 * (r.first + r.diff) / raw, 100 * r.diff / raw);
    }
    std::printf("%-7s %-6s %12s %12s %8s %14s %14s %8s\n", "lambda", "width", "direct ms",
                "diff ms", "ratio", "direct bytes", "diff bytes", "ratio");
    for (const Row& r : rows)
        for (int w = 0; w < 4; ++w)
            std::printf("%-6.1f%% %5.0f%% %12.2f %12.2f %8.2f %14llu %14llu %8.2f\n",
                        100 * r.lambda, 100 * widths[w], r.directMs[w], r.diffMs[w],
                        r.directMs[w] / r.diffMs[w], (unsigned long long)r.directBytes[w],
                        (unsigned long long)r.diffBytes[w],
                        double(r.directBytes[w]) / double(std::max<uint64_t>(1, r.diffBytes[w])));
}

// ------------------------------------------------------------------------- statistics

double pearson(const std::vector<double>& x, const std::vector<double>& y) {
    const double n = double(x.size());
    if (n < 2) return NAN;
    const double mx = std::accumulate(x.begin(), x.end(), 0.0) / n;
    const double my = std::accumulate(y.begin(), y.end(), 0.0) / n;
    double sxy = 0, sxx = 0, syy = 0;
    for (size_t i = 0; i < x.size(); ++i) {
        sxy += (x[i] - mx) * (y[i] - my);
        sxx += (x[i] - mx) * (x[i] - mx);
        syy += (y[i] - my) * (y[i] - my);
    }
    return sxx > 0 && syy > 0 ? sxy / std::sqrt(sxx * syy) : NAN;
}

/// Least squares y = c0 + c1·x1 + c2·x2 (normal equations, centred); returns {c0, c1, c2, R²}.
std::array<double, 4> fit2(const std::vector<double>& x1, const std::vector<double>& x2,
                           const std::vector<double>& y) {
    const double n = double(y.size());
    const double m1 = std::accumulate(x1.begin(), x1.end(), 0.0) / n;
    const double m2 = std::accumulate(x2.begin(), x2.end(), 0.0) / n;
    const double my = std::accumulate(y.begin(), y.end(), 0.0) / n;
    double s11 = 0, s22 = 0, s12 = 0, s1y = 0, s2y = 0, syy = 0;
    for (size_t i = 0; i < y.size(); ++i) {
        const double a = x1[i] - m1, b = x2[i] - m2, c = y[i] - my;
        s11 += a * a, s22 += b * b, s12 += a * b, s1y += a * c, s2y += b * c, syy += c * c;
    }
    const double det = s11 * s22 - s12 * s12;
    if (!(std::abs(det) > 0)) return {NAN, NAN, NAN, NAN};
    const double c1 = (s1y * s22 - s2y * s12) / det;
    const double c2 = (s2y * s11 - s1y * s12) / det;
    const double ssr = syy - (c1 * s1y + c2 * s2y);
    return {my - c1 * m1 - c2 * m2, c1, c2, syy > 0 ? 1 - ssr / syy : NAN};
}

double median(std::vector<double> v) {
    if (v.empty()) return NAN;
    std::sort(v.begin(), v.end());
    return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

/// Drops the store's clean pages from the page cache, so the next read comes from the disk.
void evictFromCache(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY);
    if (fd < 0) return;
    (void)::posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
    ::close(fd);
}

// ------------------------------------------------------------------------- range changes

/// The centre of bin k: [centre(a), centre(b)] selects exactly bins a..b.
double binCentre(const io::DthtHeader& h, int k) {
    return h.rangeMin + (k + 0.5) * (h.rangeMax - h.rangeMin) / h.bins;
}

struct RangeChange {
    int bin = 0;  ///< the bin that entered or left
    double ms = 0;
    uint64_t bytes = 0;
    int64_t added = 0, removed = 0, resident = 0;  ///< resident: voxels held before the change
};

/// Fig. 3.13 at step t: growing a left-aligned transfer function one bin at a time from empty to
/// everything, shrinking it back, and sliding a window of `window` bins across the range. Each
/// sequence runs `reps` times; the per-change time is the median.
void rangeChanges(const std::shared_ptr<io::DthtReader>& r, int64_t t, int window, int reps,
                  const std::string& label, const std::string& outDir) {
    const io::DthtHeader& h = r->header();
    const int bins = h.bins;
    struct Op {
        const char* name;
        std::vector<RangeChange> changes;
        std::vector<std::vector<double>> ms;
    };
    Op ops[3] = {{"grow", {}, {}}, {"shrink", {}, {}}, {"slide", {}, {}}};
    auto record = [&](Op& op, size_t i, int bin, const dtht::QueryStats& q, int64_t resident) {
        if (op.changes.size() <= i) {
            op.changes.resize(i + 1);
            op.ms.resize(i + 1);
        }
        RangeChange& c = op.changes[i];
        c.bin = bin;
        c.bytes = q.bytesRead;
        c.added = q.added;
        c.removed = q.removed;
        c.resident = resident;
        op.ms[i].push_back(q.ms);
    };
    for (int rep = 0; rep < reps; ++rep) {
        dtht::ActiveSet set(r);
        auto must = [](Result<dtht::QueryStats> q) {
            if (!q.ok()) {
                std::fprintf(stderr, "%s\n", q.status().toString().c_str());
                std::exit(1);
            }
            return *q;
        };
        must(set.reset(t, 1, 0));  // nothing active
        for (int b = 0; b < bins; ++b) {
            const int64_t before = set.voxelCount();
            record(ops[0], size_t(b), b, must(set.setRange(binCentre(h, 0), binCentre(h, b))),
                   before);
        }
        for (int b = bins - 2; b >= 0; --b) {
            const int64_t before = set.voxelCount();
            record(ops[1], size_t(bins - 2 - b), b + 1,
                   must(set.setRange(binCentre(h, 0), binCentre(h, b))), before);
        }
        must(set.setRange(binCentre(h, 0), binCentre(h, window - 1)));
        for (int s = 1; s + window <= bins; ++s) {
            const int64_t before = set.voxelCount();
            record(ops[2], size_t(s - 1), s + window - 1,
                   must(set.setRange(binCentre(h, s), binCentre(h, s + window - 1))), before);
        }
    }
    std::printf(
        "\n== Incremental transfer-function changes (Fig. 3.13): %s, step %lld, lambda %.1f%%, "
        "keyframes %s, median of %d runs\n",
        label.c_str(), (long long)t, 100 * h.lambda, h.keyframeInterval == 1 ? "all" : "first",
        reps);
    std::printf("%-7s %7s %10s %9s %9s %11s %10s %10s %8s %8s\n", "op", "changes", "total ms",
                "mean ms", "max ms", "(at bin)", "total MB", "max MB", "r(bytes)", "r(resid)");
    for (Op& op : ops) {
        std::vector<double> ms, bytes, resident;
        double total = 0, mx = 0, mxBytes = 0;
        int mxBin = 0;
        uint64_t totalBytes = 0;
        for (size_t i = 0; i < op.changes.size(); ++i) {
            const double m = median(op.ms[i]);
            op.changes[i].ms = m;
            ms.push_back(m);
            bytes.push_back(double(op.changes[i].bytes));
            resident.push_back(double(op.changes[i].resident));
            total += m;
            if (m > mx) mx = m, mxBin = op.changes[i].bin;
            mxBytes = std::max(mxBytes, double(op.changes[i].bytes));
            totalBytes += op.changes[i].bytes;
        }
        std::printf("%-7s %7zu %10.2f %9.3f %9.3f %11d %10.2f %10.2f %8.2f %8.2f\n", op.name,
                    op.changes.size(), total, total / double(std::max<size_t>(1, ms.size())), mx,
                    mxBin, totalBytes / 1e6, mxBytes / 1e6, pearson(ms, bytes),
                    pearson(ms, resident));
        // Coarse profile: ms summed over each tenth of the changes.
        std::printf("        ms per tenth:");
        const size_t n = op.changes.size();
        for (int d = 0; d < 10; ++d) {
            double sum = 0;
            for (size_t i = n * d / 10; i < n * (d + 1) / 10; ++i) sum += ms[i];
            std::printf(" %7.2f", sum);
        }
        std::printf("\n");
        const std::string csv = outDir + "/range_" + label + "_" + op.name + ".csv";
        if (FILE* f = std::fopen(csv.c_str(), "w")) {
            std::fprintf(f, "bin,ms,bytes_read,voxels_added,voxels_removed,resident_before\n");
            for (const RangeChange& c : op.changes)
                std::fprintf(f, "%d,%.4f,%llu,%lld,%lld,%lld\n", c.bin, c.ms,
                             (unsigned long long)c.bytes, (long long)c.added, (long long)c.removed,
                             (long long)c.resident);
            std::fclose(f);
        }
    }
}

void runRangeStudy(const std::string& label, const std::string& spec, int64_t t,
                   const std::string& outDir) {
    auto series = io::Series::open(spec);
    if (!series.ok()) {
        std::fprintf(stderr, "%s\n", series.status().toString().c_str());
        return;
    }
    auto src = dtht::seriesSource(*series);
    dtht::BuildOptions opt;
    opt.lambda = 0.01;
    opt.keyframeInterval = 1;
    const std::string path = outDir + "/" + label + "_range.dtht";
    auto sum = dtht::buildDtht(*src, path, opt);
    if (!sum.ok()) {
        std::fprintf(stderr, "%s\n", sum.status().toString().c_str());
        return;
    }
    rangeChanges(*io::DthtReader::open(path), t, 10, 5, label, outDir);
    std::filesystem::remove(path);
}

// ------------------------------------------------------------------------- 256³ study

/// Steps [first, first + steps) of a series, each upsampled by `factor` per axis with trilinear
/// interpolation at cell centres: a large series with the temporal coherence of the original.
class UpsampledSeries {
  public:
    UpsampledSeries(io::Series series, int64_t first, int factor)
        : m_series(std::move(series)), m_first(first), m_factor(factor) {
        m_in = m_series.info().dims;
        m_out = {m_in.x * factor, m_in.y * factor, m_in.z * factor};
        m_buf.resize(size_t(m_in.count()));
        for (int a = 0; a < 3; ++a) {
            const int64_t n = a == 0 ? m_in.x : a == 1 ? m_in.y : m_in.z;
            for (int64_t i = 0; i < n * factor; ++i) {
                const double u =
                    std::clamp((i + 0.5) / factor - 0.5, 0.0, static_cast<double>(n - 1));
                const int64_t i0 = std::min<int64_t>(int64_t(u), n - 1);
                m_axis[a].push_back({i0, std::min(i0 + 1, n - 1), float(u - double(i0))});
            }
        }
    }
    Dims3 dims() const { return m_out; }

    Status read(int64_t t, float* out) {
        VS_ASSIGN_OR_RETURN(auto src, m_series.openStep(m_first + t));
        VS_RETURN_IF_ERROR(src->readSlab(0, m_in.z, m_buf.data()));
        const int64_t sx = m_in.x, sxy = m_in.x * m_in.y;
        for (int64_t z = 0; z < m_out.z; ++z) {
            const Tap& tz = m_axis[2][size_t(z)];
            for (int64_t y = 0; y < m_out.y; ++y) {
                const Tap& ty = m_axis[1][size_t(y)];
                const float* r00 = m_buf.data() + tz.i0 * sxy + ty.i0 * sx;
                const float* r01 = m_buf.data() + tz.i0 * sxy + ty.i1 * sx;
                const float* r10 = m_buf.data() + tz.i1 * sxy + ty.i0 * sx;
                const float* r11 = m_buf.data() + tz.i1 * sxy + ty.i1 * sx;
                float* row = out + (z * m_out.y + y) * m_out.x;
                for (int64_t x = 0; x < m_out.x; ++x) {
                    const Tap& tx = m_axis[0][size_t(x)];
                    auto lerp = [&](const float* p) {
                        return p[tx.i0] + tx.w * (p[tx.i1] - p[tx.i0]);
                    };
                    const float a = lerp(r00) + ty.w * (lerp(r01) - lerp(r00));
                    const float b = lerp(r10) + ty.w * (lerp(r11) - lerp(r10));
                    row[x] = a + tz.w * (b - a);
                }
            }
        }
        return Status::Ok();
    }

  private:
    struct Tap {
        int64_t i0, i1;
        float w;
    };
    io::Series m_series;
    int64_t m_first;
    int m_factor;
    Dims3 m_in, m_out;
    std::vector<float> m_buf;
    std::vector<Tap> m_axis[3];
};

struct StepSample {
    double lambda, width;
    bool direct;
    int64_t t;
    double ms;
    uint64_t bytes;
    int64_t active, changed, bricks;
};

void runScale(const std::string& vf, int64_t first, int64_t steps,
              const std::vector<double>& lambdas, bool cold, const std::string& outDir) {
    auto series = io::Series::open(vf);
    if (!series.ok()) {
        std::fprintf(stderr, "%s\n", series.status().toString().c_str());
        return;
    }
    steps = std::min(steps, series->steps() - first);
    auto up = std::make_shared<UpsampledSeries>(*series, first, 4);
    const Dims3 dims = up->dims();
    std::printf(
        "\n== 256^3 study: %s steps %lld..%lld (0-based) upsampled x4 per axis (trilinear, cell "
        "centres) to %lldx%lldx%lld, %lld steps; keyframes all, codec none, 100 bins, brick 32; "
        "reads %s\n",
        vf.c_str(), (long long)first, (long long)(first + steps - 1), (long long)dims.x,
        (long long)dims.y, (long long)dims.z, (long long)steps,
        cold ? "cold (store evicted from the page cache before every query)" : "page-cache warm");
    const double widths[4] = {0.1, 0.25, 0.5, 1.0};
    std::vector<StepSample> samples;
    std::printf("%-7s %10s %10s %11s %11s %11s %11s %8s %8s\n", "lambda", "store GB", "build s",
                "flat list", "all active", "1st active", "diff only", "voxels", "changed");
    struct PlayRow {
        double lambda, width, directMs, diffMs;
        uint64_t directBytes, diffBytes;
    };
    std::vector<PlayRow> play;
    for (double lambda : lambdas) {
        auto src = dtht::functionSource(dims, steps,
                                        [up](int64_t t, float* out) { return up->read(t, out); });
        dtht::BuildOptions opt;
        opt.lambda = lambda;
        opt.keyframeInterval = 1;
        const std::string path = outDir + "/vf256.dtht";
        auto sum = dtht::buildDtht(*src, path, opt);
        if (!sum.ok()) {
            std::fprintf(stderr, "%s\n", sum.status().toString().c_str());
            return;
        }
        auto r = *io::DthtReader::open(path);
        uint64_t firstBytes = 0;
        for (int k = 0; k < r->header().bins; ++k)
            firstBytes += r->entry(io::DthtSetKind::kActive, 0, k).bytes;
        const double raw = double(sum->rawBytes);
        std::printf("%-6.1f%% %10.2f %10.1f %10.1f%% %10.1f%% %10.1f%% %10.1f%% %8.1f%% %s\n",
                    100 * lambda, sum->fileBytes / 1e9, sum->scanSeconds + sum->buildSeconds,
                    100 * 8.0 * double(sum->activeVoxels + sum->arrowVoxels) / raw,
                    100 * double(sum->activeBytes + sum->differentialBytes()) / raw,
                    100 * double(firstBytes + sum->differentialBytes()) / raw,
                    100 * double(sum->differentialBytes()) / raw,
                    100 * double(sum->arrowVoxels) / 2 /
                        double(sum->voxelsPerStep * std::max<int64_t>(1, steps - 1)),
                    "(changed: mean share of voxels per arrow)");
        std::fflush(stdout);
        const double lo = r->header().rangeMin, span = r->header().rangeMax - lo;
        for (double w : widths) {
            PlayRow row{lambda, w, 0, 0, 0, 0};
            for (bool direct : {true, false}) {
                dtht::ActiveSet set(r);
                if (cold) evictFromCache(path);
                (void)set.reset(0, lo, lo + w * span);
                for (int64_t t = 1; t < steps; ++t) {
                    if (cold) evictFromCache(path);
                    auto q = direct ? set.reload(t) : set.setTime(t);
                    if (!q.ok()) {
                        std::fprintf(stderr, "%s\n", q.status().toString().c_str());
                        return;
                    }
                    samples.push_back({lambda, w, direct, t, q->ms, q->bytesRead, set.voxelCount(),
                                       q->added + q->removed, q->bricksTouched});
                    (direct ? row.directMs : row.diffMs) += q->ms;
                    (direct ? row.directBytes : row.diffBytes) += q->bytesRead;
                }
            }
            play.push_back(row);
        }
        if (lambda == 0.01) rangeChanges(r, steps / 2, 10, 1, "vf256", outDir);
        std::filesystem::remove(path);
    }
    std::printf("\n%-7s %-6s %12s %12s %8s %12s %12s %8s\n", "lambda", "width", "direct ms",
                "diff ms", "ratio", "direct MB", "diff MB", "ratio");
    for (const PlayRow& p : play)
        std::printf("%-6.1f%% %5.0f%% %12.1f %12.1f %8.2f %12.1f %12.1f %8.2f\n", 100 * p.lambda,
                    100 * p.width, p.directMs, p.diffMs, p.directMs / p.diffMs, p.directBytes / 1e6,
                    p.diffBytes / 1e6,
                    double(p.directBytes) / double(std::max<uint64_t>(1, p.diffBytes)));

    // What a time step costs: fit ms against MB read and million active voxels, per mode.
    std::printf(
        "\nPer-step update time against bytes read and active-set size (all lambdas and widths, "
        "%lld steps each)\n",
        (long long)(steps - 1));
    std::printf("%-12s %6s %9s %9s %10s %12s %12s %7s\n", "mode", "n", "r(MB)", "r(Mvox)",
                "fit c0 ms", "ms per MB", "ms per Mvox", "R^2");
    for (bool direct : {false, true}) {
        std::vector<double> ms, mb, mv;
        for (const StepSample& s : samples)
            if (s.direct == direct) {
                ms.push_back(s.ms);
                mb.push_back(s.bytes / 1e6);
                mv.push_back(s.active / 1e6);
            }
        const auto f = fit2(mb, mv, ms);
        std::printf("%-12s %6zu %9.3f %9.3f %10.3f %12.4f %12.4f %7.3f\n",
                    direct ? "direct" : "differential", ms.size(), pearson(ms, mb), pearson(ms, mv),
                    f[0], f[1], f[2], f[3]);
    }
    // A table: differential steps grouped by MB read, with the active-set sizes they span.
    std::vector<StepSample> diff;
    for (const StepSample& s : samples)
        if (!s.direct) diff.push_back(s);
    std::sort(diff.begin(), diff.end(),
              [](const StepSample& a, const StepSample& b) { return a.bytes < b.bytes; });
    std::printf("\nDifferential steps in deciles of MB read:\n%-8s %10s %10s %12s %12s %10s\n",
                "decile", "MB read", "mean ms", "Mvox min", "Mvox max", "ms/MB");
    for (int d = 0; d < 10 && !diff.empty(); ++d) {
        const size_t a = diff.size() * d / 10, b = diff.size() * (d + 1) / 10;
        double mb = 0, ms = 0, vmin = 1e30, vmax = 0;
        for (size_t i = a; i < b; ++i) {
            mb += diff[i].bytes / 1e6;
            ms += diff[i].ms;
            vmin = std::min(vmin, diff[i].active / 1e6);
            vmax = std::max(vmax, diff[i].active / 1e6);
        }
        const double n = double(std::max<size_t>(1, b - a));
        std::printf("%-8d %10.2f %10.2f %12.2f %12.2f %10.2f\n", d + 1, mb / n, ms / n, vmin, vmax,
                    mb > 0 ? ms / mb : 0.0);
    }
    // Same-size active sets, different bytes: the widest function (everything active).
    std::printf("\nWidth 100%% (all %lld voxels active every step), differential:\n",
                (long long)dims.count());
    for (double lambda : lambdas) {
        std::vector<double> ms, mb;
        for (const StepSample& s : samples)
            if (!s.direct && s.width == 1.0 && s.lambda == lambda) {
                ms.push_back(s.ms);
                mb.push_back(s.bytes / 1e6);
            }
        std::printf("  lambda %.1f%%: MB read per step %.1f..%.1f, ms %.1f..%.1f, r(ms, MB) %.3f\n",
                    100 * lambda, *std::min_element(mb.begin(), mb.end()),
                    *std::max_element(mb.begin(), mb.end()),
                    *std::min_element(ms.begin(), ms.end()),
                    *std::max_element(ms.begin(), ms.end()), pearson(ms, mb));
    }
    const std::string csv = outDir + "/scale_vf256_steps.csv";
    if (FILE* f = std::fopen(csv.c_str(), "w")) {
        std::fprintf(f,
                     "lambda,width,mode,step,ms,bytes_read,active_voxels,voxels_changed,bricks\n");
        for (const StepSample& s : samples)
            std::fprintf(f, "%g,%g,%s,%lld,%.4f,%llu,%lld,%lld,%lld\n", s.lambda, s.width,
                         s.direct ? "direct" : "differential", (long long)s.t, s.ms,
                         (unsigned long long)s.bytes, (long long)s.active, (long long)s.changed,
                         (long long)s.bricks);
        std::fclose(f);
        std::printf("per-step samples: %s\n", csv.c_str());
    }
}

std::string isabelBurst(const std::string& isabel, const std::string& out,
                        const std::vector<int>& burst) {
    const std::string list = out + "/isabel_burst_" + std::to_string(burst[0]) + ".txt";
    FILE* f = std::fopen(list.c_str(), "w");
    if (!f) return {};
    for (int h : burst) std::fprintf(f, "%s/isabel_%02d.vti\n", isabel.c_str(), h);
    std::fclose(f);
    return list;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<std::string> pos;
    std::set<std::string> only;
    bool scale = false, cold = false;
    int64_t scaleFirst = 50, scaleSteps = 40;
    std::vector<double> scaleLambdas{0.003, 0.01, 0.03};
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&](const char* flag) -> const char* {
            const size_t n = std::strlen(flag);
            return a.compare(0, n, flag) == 0 ? a.c_str() + n : nullptr;
        };
        if (const char* v = value("--only=")) {
            std::stringstream ss(v);
            for (std::string item; std::getline(ss, item, ',');) only.insert(item);
        } else if (a == "--scale") {
            scale = true;
        } else if (a == "--cold") {
            cold = true;
        } else if (const char* v1 = value("--scale-first=")) {
            scaleFirst = std::atoll(v1);
        } else if (const char* v2 = value("--scale-steps=")) {
            scaleSteps = std::atoll(v2);
        } else if (const char* v3 = value("--scale-lambdas=")) {
            scaleLambdas.clear();
            std::stringstream ss(v3);
            for (std::string item; std::getline(ss, item, ',');)
                scaleLambdas.push_back(std::stod(item));
        } else if (a.rfind("--", 0) == 0) {
            std::fprintf(stderr, "dtht_bench: unknown option %s\n", a.c_str());
            return 2;
        } else {
            pos.push_back(a);
        }
    }
    auto want = [&](const char* s) { return only.empty() || only.count(s); };
    // Absolute: the Isabel burst list files live in OUT_DIR and name the steps by this path.
    const std::string data =
        std::filesystem::absolute(pos.size() > 0 ? pos[0] : "../shared/data").string();
    const std::string out =
        pos.size() > 1 ? pos[1] : std::filesystem::temp_directory_path().string();
    const std::string vf = data + "/ttk_viscous_fingers_run01";
    const std::string isabel = data + "/ttk_isabel_velmag";
    if (!std::filesystem::exists(vf)) {
        std::fprintf(stderr, "dtht_bench: %s not found\n", vf.c_str());
        return 1;
    }
    if (scale) {
        runScale(vf, scaleFirst, scaleSteps, scaleLambdas, cold, out);
        return 0;
    }
    if (want("crossover")) {
        auto s = io::Series::open(vf);
        auto src = s.ok() ? s->openStep(0) : Result<std::unique_ptr<io::VolumeSource>>(s.status());
        if (!src.ok()) return 1;
        std::vector<float> v(static_cast<size_t>((*src)->info().dims.count()));
        if (!(*src)->readSlab(0, (*src)->info().dims.z, v.data()).ok()) return 1;
        crossover(v);
    }
    const bool haveIsabel = std::filesystem::exists(isabel);
    if (want("storage")) {
        runDataset("ttk_viscous_fingers_run01", {vf}, out);
        if (haveIsabel) {
            // The three bursts of consecutive hours, each its own series (list files).
            std::vector<std::string> lists;
            for (auto burst : {std::vector<int>{2, 3, 4, 5}, {30, 31, 32, 33}, {45, 46, 47, 48}})
                lists.push_back(isabelBurst(isabel, out, burst));
            runDataset("ttk_isabel_velmag", lists, out);
        }
    }
    if (want("range")) {
        runRangeStudy("ttk_viscous_fingers_run01", vf, 49, out);
        if (haveIsabel)
            runRangeStudy("ttk_isabel_velmag_30-33", isabelBurst(isabel, out, {30, 31, 32, 33}), 1,
                          out);
    }
    return 0;
}
