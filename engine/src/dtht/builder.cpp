// DTHT builder: min/max scan, then one pass keeping the represented field and writing sets.
#include "volstream/dtht/builder.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <vector>

#include "volstream/analysis/coherence.h"
#include "volstream/io/dtht_format.h"

namespace vs::dtht {

namespace {

class SeriesSource final : public StepSource {
  public:
    explicit SeriesSource(io::Series s) : m_series(std::move(s)) {}
    Dims3 dims() const override { return m_series.info().dims; }
    int64_t steps() const override { return m_series.steps(); }
    std::string stepName(int64_t t) const override {
        return m_series.stepPath(t) + " (step " + std::to_string(t) + ")";
    }
    std::array<double, 3> spacing() const override { return m_series.info().spacing; }
    std::array<double, 3> origin() const override { return m_series.info().origin; }
    Status read(int64_t t, float* out) override {
        VS_ASSIGN_OR_RETURN(std::unique_ptr<io::VolumeSource> src, m_series.openStep(t));
        const VolumeInfo& info = src->info();
        if (info.dims != dims())
            return invalidArgument(stepName(t) + ": shape " + toString(info.dims) +
                                   " differs from step 0's " + toString(dims()));
        if (info.type != m_series.info().type)
            return invalidArgument(stepName(t) + ": sample type " + scalarTypeName(info.type) +
                                   " differs from step 0's " +
                                   scalarTypeName(m_series.info().type));
        // Big slabs: few calls, each a long sequential read.
        const int64_t slice = dims().sliceCount();
        const int64_t per =
            std::max<int64_t>(1, (int64_t(32) << 20) / std::max<int64_t>(1, slice * 4));
        for (int64_t z = 0; z < dims().z; z += per) {
            const int64_t nz = std::min(per, dims().z - z);
            VS_RETURN_IF_ERROR(src->readSlab(z, nz, out + z * slice));
        }
        return Status::Ok();
    }

  private:
    io::Series m_series;
};

class FunctionSource final : public StepSource {
  public:
    FunctionSource(Dims3 d, int64_t n, std::function<Status(int64_t, float*)> fn)
        : m_dims(d), m_steps(n), m_fn(std::move(fn)) {}
    Dims3 dims() const override { return m_dims; }
    int64_t steps() const override { return m_steps; }
    Status read(int64_t t, float* out) override { return m_fn(t, out); }

  private:
    Dims3 m_dims;
    int64_t m_steps;
    std::function<Status(int64_t, float*)> m_fn;
};

double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Per-bin (local index, value) lists of one brick for one set kind, reused across bricks.
struct BinLists {
    std::vector<std::vector<uint32_t>> index;
    std::vector<std::vector<float>> value;
    std::vector<int> touched;

    explicit BinLists(int bins)
        : index(static_cast<size_t>(bins)), value(static_cast<size_t>(bins)) {}
    void push(int bin, uint32_t i, float v) {
        auto& idx = index[static_cast<size_t>(bin)];
        if (idx.empty()) touched.push_back(bin);
        idx.push_back(i);
        value[static_cast<size_t>(bin)].push_back(v);
    }
    Status flush(io::DthtWriter& w, io::DthtSetKind kind, int64_t t, int64_t brick) {
        std::sort(touched.begin(), touched.end());
        for (int k : touched) {
            auto& idx = index[static_cast<size_t>(k)];
            auto& val = value[static_cast<size_t>(k)];
            VS_RETURN_IF_ERROR(w.addLeaf(kind, t, k, brick, idx, val));
            idx.clear();
            val.clear();
        }
        touched.clear();
        return Status::Ok();
    }
};

/// The quantized ĉ of a finite f: the centre of its cell when that lies in f's bin and within
/// `tolerance` of f, else f itself (stored exactly by an escape code). A function of f alone, so
/// every set that names the voxel with this value holds the same float.
float represent(const io::DthtQuantizer& q, const analysis::EqualBins& bins, float f,
                double tolerance, uint64_t& escaped) {
    const int k = bins.binOf(f);
    const float r = q.centre(q.cellOf(f, k), k);
    if (bins.binOf(r) == k &&
        std::abs(static_cast<double>(r) - static_cast<double>(f)) <= tolerance) [[likely]]
        return r;
    ++escaped;
    return f;
}

}  // namespace

std::unique_ptr<StepSource> seriesSource(io::Series series) {
    return std::make_unique<SeriesSource>(std::move(series));
}

std::unique_ptr<StepSource> functionSource(Dims3 dims, int64_t steps,
                                           std::function<Status(int64_t, float*)> fn) {
    return std::make_unique<FunctionSource>(dims, steps, std::move(fn));
}

namespace {

Status checkOptions(const StepSource& source, const std::string& path,
                    const BuildOptions& options) {
    const Dims3 dims = source.dims();
    if (dims.empty()) return invalidArgument(path + ": the series has empty dimensions");
    if (source.steps() < 1) return invalidArgument(path + ": the series has no steps");
    if (!(options.lambda >= 0.0 && options.lambda <= 1.0))
        return invalidArgument("--lambda must lie in [0, 1] (a fraction of the range)");
    if (options.bins < 1 || options.bins > 65535)
        return invalidArgument("--bins must lie in [1, 65535]");
    if (options.brick < 8 || options.brick > 128 || (options.brick & (options.brick - 1)) != 0)
        return invalidArgument("--brick must be a power of two from 8 to 128");
    if (options.keyframeInterval < 0) return invalidArgument("keyframe interval must be >= 0");
    const double listThreshold =
        options.listThreshold < 0 ? defaultListThreshold(options.codec) : options.listThreshold;
    if (!(listThreshold <= 1.0)) return invalidArgument("list threshold must lie in [0, 1]");
    // Two steps of float32 are the working set; refuse what cannot be afforded before allocating.
    if (dims.count() > (int64_t(1) << 36))
        return resourceExhausted(path + ": " + toString(dims) + " needs two steps of " +
                                 std::to_string(dims.count() * 4) + " bytes in memory");
    if (!options.quantize && options.tolerance)
        return invalidArgument("--tolerance needs a quantized store (codec " +
                               std::string(io::codecName(options.codec)) + " is lossless)");
    if (options.quantize && codecIsLossy(options.codec))
        return invalidArgument(std::string("the payload codec of a quantized store must be "
                                           "lossless, not ") +
                               io::codecName(options.codec));
    return Status::Ok();
}

/// The store's header for the global range [lo, hi] (no parts).
Result<io::DthtHeader> makeHeader(const StepSource& source, const BuildOptions& options, double lo,
                                  double hi, int64_t nonFinite) {
    io::DthtHeader h;
    h.dims = source.dims();
    h.brick = options.brick;
    h.bins = options.bins;
    h.steps = source.steps();
    h.lambda = options.lambda;
    h.rangeMin = lo;
    h.rangeMax = hi;
    h.codec = options.codec;
    h.keyframeInterval = options.keyframeInterval;
    h.listThreshold =
        options.listThreshold < 0 ? defaultListThreshold(options.codec) : options.listThreshold;
    h.spacing = source.spacing();
    h.origin = source.origin();
    h.nonFinite = nonFinite;
    const double bound = options.lambda * (hi - lo);
    if (options.quantize && bound > 0.0) {
        // A constant series (or lambda 0) leaves the codec no share: its values stay exact.
        const double tol = options.tolerance ? options.tolerance->resolve(lo, hi) : 0.5 * bound;
        if (!(std::isfinite(tol) && tol > 0.0 && tol < bound))
            return invalidArgument(
                "--tolerance " +
                (options.tolerance ? options.tolerance->toString() : std::to_string(tol)) + " (" +
                std::to_string(tol) + ") must be below lambda x range = " + std::to_string(bound) +
                ", the total bound");
        h.valueCoding = io::DthtValueCoding::kQuantized;
        h.tolerance = tol;
    }
    if (h.valueCoding == io::DthtValueCoding::kQuantized) {
        auto q = io::DthtQuantizer::fromHeader(h);
        if (!q.ok()) return invalidArgument("--tolerance: " + q.status().message());
    }
    return h;
}

/// Pass 2 over steps [first, last): the represented field restarts at `first` (c = f there,
/// quantized if the store is, as at step 0) and evolves by the temporal threshold; active sets at
/// keyframes, arrows between consecutive steps. With `seam`, also the arrows from last − 1 to
/// `last`, where the next part's field restarts (its keyframe), so queries run across the seam.
Status buildSteps(StepSource& source, io::DthtWriter& writer, const io::DthtHeader& h,
                  const BuildOptions& options, int64_t first, int64_t last, bool seam,
                  BuildSummary& sum) {
    const Dims3 dims = h.dims;
    const int64_t voxels = dims.count();
    std::vector<float> f(static_cast<size_t>(voxels)), c(static_cast<size_t>(voxels));
    std::optional<io::DthtQuantizer> quant;
    if (h.valueCoding == io::DthtValueCoding::kQuantized) quant = *io::DthtQuantizer::fromHeader(h);
    const double threshold = options.lambda * (h.rangeMax - h.rangeMin);
    const analysis::EqualBins bins(h.rangeMin, h.rangeMax, options.bins);
    const std::vector<int64_t> order = io::bonBrickOrder(h.brickGrid());
    BinLists active(options.bins), forward(options.bins), reverse(options.bins);
    std::fill(c.begin(), c.end(), std::numeric_limits<float>::quiet_NaN());
    const int64_t end = seam ? last + 1 : last;
    uint64_t seamEscapes = 0;  // the next part counts its keyframe's escapes itself
    for (int64_t t = first; t < end; ++t) {
        if (options.progress) options.progress("build", t - first, end - first);
        VS_RETURN_IF_ERROR(source.read(t, f.data()));
        const bool restart = t == last;  // the seam step: the next part's keyframe field
        const bool key = !restart && h.isKeyframe(t);
        for (int64_t brick : order) {
            const Box3 box = h.brickBox(brick);
            uint32_t local = 0;
            for (int64_t z = box.lo.z; z < box.hi.z; ++z)
                for (int64_t y = box.lo.y; y < box.hi.y; ++y) {
                    const int64_t row = (z * dims.y + y) * dims.x;
                    for (int64_t x = box.lo.x; x < box.hi.x; ++x, ++local) {
                        float& cv = c[static_cast<size_t>(row + x)];
                        const float old = cv;
                        // At the seam the field restarts as from background, as at step 0.
                        if (restart) cv = std::numeric_limits<float>::quiet_NaN();
                        bool changed =
                            updateRepresented(cv, f[static_cast<size_t>(row + x)], threshold);
                        if (quant && changed && !std::isnan(cv))
                            cv = represent(*quant, bins, cv, h.tolerance,
                                           restart ? seamEscapes : sum.escapedValues);
                        changed = std::bit_cast<uint32_t>(cv) != std::bit_cast<uint32_t>(old) &&
                                  !(std::isnan(cv) && std::isnan(old));
                        if (t > first && changed) {
                            if (!std::isnan(cv)) forward.push(bins.binOf(cv), local, cv);
                            if (!std::isnan(old)) reverse.push(bins.binOf(old), local, old);
                        }
                        if (key && !std::isnan(cv)) active.push(bins.binOf(cv), local, cv);
                    }
                }
            VS_RETURN_IF_ERROR(active.flush(writer, io::DthtSetKind::kActive, t, brick));
            if (t > first) {
                VS_RETURN_IF_ERROR(forward.flush(writer, io::DthtSetKind::kForward, t - 1, brick));
                VS_RETURN_IF_ERROR(reverse.flush(writer, io::DthtSetKind::kReverse, t - 1, brick));
            }
        }
        sum.peakBufferBytes = std::max(sum.peakBufferBytes, writer.bufferedBytes());
        VS_RETURN_IF_ERROR(writer.flush());
    }
    if (options.progress) options.progress("build", end - first, end - first);
    return Status::Ok();
}

void summarize(const io::DthtWriter& writer, BuildSummary& sum) {
    sum.activeBytes = writer.bytesByKind[0];
    sum.forwardBytes = writer.bytesByKind[1];
    sum.reverseBytes = writer.bytesByKind[2];
    sum.activeVoxels = writer.voxelsByKind[0];
    sum.arrowVoxels = writer.voxelsByKind[1] + writer.voxelsByKind[2];
    sum.leavesList = writer.leavesByEncoding[0];
    sum.leavesBitmask = writer.leavesByEncoding[1];
    sum.leavesDense = writer.leavesByEncoding[2];
    sum.fileBytes = writer.fileBytes();
}

}  // namespace

Result<StepRange> scanSteps(StepSource& source, int64_t first, int64_t last, bool strict,
                            const std::function<void(const char*, int64_t, int64_t)>& progress) {
    VS_CHECK(first >= 0 && first <= last && last <= source.steps());
    std::vector<float> f(static_cast<size_t>(source.dims().count()));
    StepRange r;
    for (int64_t t = first; t < last; ++t) {
        if (progress) progress("range", t - first, last - first);
        VS_RETURN_IF_ERROR(source.read(t, f.data()));
        int64_t bad = 0;
        float mn = std::numeric_limits<float>::infinity(), mx = -mn;
        for (float v : f) {
            if (!std::isfinite(v)) {
                ++bad;
                continue;
            }
            mn = std::min(mn, v);
            mx = std::max(mx, v);
        }
        if (bad > 0 && strict)
            return invalidArgument(
                source.stepName(t) + ": " + std::to_string(bad) +
                " non-finite samples (NaN/Inf); without --strict they are background");
        r.nonFinite += bad;
        r.lo = std::min(r.lo, static_cast<double>(mn));
        r.hi = std::max(r.hi, static_cast<double>(mx));
    }
    if (progress) progress("range", last - first, last - first);
    return r;
}

Result<BuildSummary> buildDtht(StepSource& source, const std::string& path,
                               const BuildOptions& options) {
    VS_RETURN_IF_ERROR(checkOptions(source, path, options));
    const int64_t steps = source.steps();
    BuildSummary sum;
    sum.steps = steps;
    sum.voxelsPerStep = source.dims().count();
    sum.rawBytes = static_cast<uint64_t>(sum.voxelsPerStep) * 4 * static_cast<uint64_t>(steps);

    // Pass 1: the global range of the finite samples (the bound needs it first).
    auto t0 = std::chrono::steady_clock::now();
    VS_ASSIGN_OR_RETURN(StepRange range,
                        scanSteps(source, 0, steps, options.strict, options.progress));
    // A series without a finite sample is a store without an active voxel (range [0, 0]).
    if (!(range.lo <= range.hi)) range.lo = range.hi = 0.0;
    sum.rangeMin = range.lo;
    sum.rangeMax = range.hi;
    sum.nonFinite = range.nonFinite;
    sum.scanSeconds = secondsSince(t0);

    VS_ASSIGN_OR_RETURN(io::DthtHeader h,
                        makeHeader(source, options, range.lo, range.hi, range.nonFinite));
    sum.tolerance = h.tolerance;
    VS_ASSIGN_OR_RETURN(std::unique_ptr<io::DthtWriter> writer, io::DthtWriter::create(path, h));
    t0 = std::chrono::steady_clock::now();
    VS_RETURN_IF_ERROR(buildSteps(source, *writer, h, options, 0, steps, false, sum));
    VS_RETURN_IF_ERROR(writer->commit());
    sum.buildSeconds = secondsSince(t0);
    summarize(*writer, sum);
    return sum;
}

Result<PartBuildResult> buildDthtPart(StepSource& source, const std::string& path,
                                      const BuildOptions& options, const PartSpec& spec) {
    VS_RETURN_IF_ERROR(checkOptions(source, path, options));
    const int64_t steps = source.steps();
    if (spec.firstStep < 0 || spec.steps < 1 || spec.firstStep + spec.steps > steps)
        return invalidArgument(path + ": part steps " + std::to_string(spec.firstStep) + "+" +
                               std::to_string(spec.steps) + " outside the series' " +
                               std::to_string(steps));
    const double lo = spec.rangeMin <= spec.rangeMax ? spec.rangeMin : 0.0;
    const double hi = spec.rangeMin <= spec.rangeMax ? spec.rangeMax : 0.0;
    PartBuildResult out;
    VS_ASSIGN_OR_RETURN(out.header, makeHeader(source, options, lo, hi, spec.nonFinite));
    BuildSummary& sum = out.summary;
    sum.steps = spec.steps;
    sum.voxelsPerStep = source.dims().count();
    sum.rawBytes = static_cast<uint64_t>(sum.voxelsPerStep) * 4 * static_cast<uint64_t>(spec.steps);
    sum.rangeMin = lo;
    sum.rangeMax = hi;
    sum.nonFinite = spec.nonFinite;
    sum.tolerance = out.header.tolerance;
    io::DthtPart part;
    part.firstStep = spec.firstStep;
    part.steps = spec.steps;
    part.buildId = spec.buildId;
    // The part's own header must know it starts a part: its first step is a keyframe.
    io::DthtHeader h = out.header;
    h.parts = {part};
    if (spec.firstStep > 0) h.parts.insert(h.parts.begin(), io::DthtPart{0, spec.firstStep});
    VS_ASSIGN_OR_RETURN(std::unique_ptr<io::DthtWriter> writer,
                        io::DthtWriter::createPart(path, out.header, spec.index, part));
    const auto t0 = std::chrono::steady_clock::now();
    const int64_t last = spec.firstStep + spec.steps;
    VS_RETURN_IF_ERROR(
        buildSteps(source, *writer, h, options, spec.firstStep, last, last < steps, sum));
    VS_RETURN_IF_ERROR(writer->commit());
    sum.buildSeconds = secondsSince(t0);
    summarize(*writer, sum);
    out.table = writer->table();
    out.fileBytes = writer->fileBytes();
    return out;
}

}  // namespace vs::dtht
