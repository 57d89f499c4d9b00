// HybonPacking (io/hybon_packing.h): the packed payload layout of version-3 stores. Plane by
// plane, as the float layout is, so that a builder streaming planes can pack each as it comes:
//   level 0:  μ as raw samples of level0Type [, normals u16]
//   above it: μ float32, σ step float32, σ u16 codes [, normals u16]
#include "volstream/io/hybon_packing.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "volstream/io/hybon_format.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

bool rawRange(ScalarType t, int32_t* lo, int32_t* hi) {
    switch (t) {
        case ScalarType::kUInt8:
            *lo = 0, *hi = 255;
            return true;
        case ScalarType::kInt8:
            *lo = -128, *hi = 127;
            return true;
        case ScalarType::kUInt16:
            *lo = 0, *hi = 65535;
            return true;
        case ScalarType::kInt16:
            *lo = -32768, *hi = 32767;
            return true;
        default:
            return false;
    }
}

void storeRaw(ScalarType t, int32_t raw, uint8_t* out) {
    switch (scalarSize(t)) {
        case 1: {
            const uint8_t v = static_cast<uint8_t>(raw & 0xFF);
            *out = v;
            return;
        }
        default: {
            const uint16_t v = static_cast<uint16_t>(raw & 0xFFFF);
            std::memcpy(out, &v, 2);
            return;
        }
    }
}

// The planar predictor of an integer plane (w x h raw samples, bit patterns as U): each sample
// becomes its difference from left + up - upleft (0 outside the plane), modulo 2^bits, so the
// codec sees the residual of smooth scans, which is mostly small. Exactly invertible.
template <typename U>
void planarPredict(uint8_t* bytes, int64_t w, int64_t h, bool undo) {
    auto at = [&](int64_t x, int64_t y) {
        U v;
        std::memcpy(&v, bytes + size_t(y * w + x) * sizeof(U), sizeof(U));
        return v;
    };
    auto put = [&](int64_t x, int64_t y, U v) {
        std::memcpy(bytes + size_t(y * w + x) * sizeof(U), &v, sizeof(U));
    };
    auto predicted = [&](int64_t x, int64_t y) {
        const U left = x > 0 ? at(x - 1, y) : U(0), up = y > 0 ? at(x, y - 1) : U(0);
        const U corner = x > 0 && y > 0 ? at(x - 1, y - 1) : U(0);
        return U(left + up - corner);
    };
    if (undo) {
        // Raster order: the neighbours are already restored.
        for (int64_t y = 0; y < h; ++y)
            for (int64_t x = 0; x < w; ++x) put(x, y, U(at(x, y) + predicted(x, y)));
    } else {
        // Reverse raster order: the neighbours are still the samples themselves.
        for (int64_t y = h - 1; y >= 0; --y)
            for (int64_t x = w - 1; x >= 0; --x) put(x, y, U(at(x, y) - predicted(x, y)));
    }
}

// The common case of an unscaled integer plane, branch-free (the compiler vectorises it): every
// sample an integer in [lo, hi]. False (with `out` partly written) when one is not, or is NaN;
// the caller then takes the sample-by-sample path, which knows background and names errors.
template <typename T>
bool packUnscaled(const float* mu, size_t n, float lo, float hi, uint8_t* out) {
    bool ok = true;
    for (size_t i = 0; i < n; ++i) {
        const float v = mu[i];
        // Comparisons, not fmin/fmax: those may be library calls; NaN becomes lo here.
        float c = v > lo ? v : lo;
        c = c < hi ? c : hi;
        const int32_t r = static_cast<int32_t>(c);
        ok &= static_cast<float>(r) == v;  // false for NaN and for anything out of range
        const T t = static_cast<T>(r);
        std::memcpy(out + i * sizeof(T), &t, sizeof(T));
    }
    return ok;
}

}  // namespace

bool hybonPacksLevel0As(ScalarType type) {
    int32_t lo, hi;
    return rawRange(type, &lo, &hi);
}

bool hybonKeepsLevel0Native(ScalarType type) {
    switch (type) {
        case ScalarType::kInt32:
        case ScalarType::kUInt32:
        case ScalarType::kInt64:
        case ScalarType::kUInt64:
        case ScalarType::kFloat64:
            return true;
        default:
            return false;
    }
}

bool hybonStoresLevel0As(ScalarType type) {
    return type == ScalarType::kFloat32 || hybonPacksLevel0As(type) || hybonKeepsLevel0Native(type);
}

Result<HybonPacking> HybonPacking::fromHeader(const HybonHeader& h) {
    HybonPacking p;
    p.m_level0 = h.level0Type;
    p.m_scale = h.level0Scale;
    p.m_offset = h.level0Offset;
    p.m_sigmaU16 = h.sigmaForm == HybonSigmaForm::kU16PerPlane;
    p.m_normals = h.hasNormals();
    p.m_sections = h.version >= 3;
    if (p.m_level0 == ScalarType::kFloat32) return p;
    if (!std::isfinite(p.m_scale) || p.m_scale == 0.0 || !std::isfinite(p.m_offset))
        return corrupt("bad level-0 scale or offset");
    if (hybonKeepsLevel0Native(p.m_level0)) {
        // Native samples are stored as read; background is found on the float32 they convert
        // to, by the builder's own rule (only a background float32 holds exactly marks samples).
        p.m_native = true;
        p.m_background = float(h.background);
        p.m_hasBackground =
            (h.flags & kHybonHasBackground) && double(float(h.background)) == h.background;
        return p;
    }
    if (!rawRange(p.m_level0, &p.m_rawMin, &p.m_rawMax))
        return corrupt(std::string("level 0 cannot be packed as ") + scalarTypeName(p.m_level0));
    // Every raw value's float, made by the reader's own conversion: decoding with it gives back
    // exactly what the builder was given.
    const size_t count = size_t(p.m_rawMax - p.m_rawMin + 1);
    std::vector<uint8_t> raws(count * scalarSize(p.m_level0));
    for (int32_t r = p.m_rawMin; r <= p.m_rawMax; ++r)
        storeRaw(p.m_level0, r, raws.data() + size_t(r - p.m_rawMin) * scalarSize(p.m_level0));
    std::vector<float> values(count);
    convertSamples(p.m_level0, raws.data(), int64_t(count), p.m_scale, p.m_offset, values.data());
    if (h.flags & kHybonHasBackground) {
        // The builder's rule (BuildOptions::background): only a background float32 holds exactly
        // marks samples; they became NaN and are stored as the raw value of the background.
        const bool exact = double(float(h.background)) == h.background;
        p.m_background = float(h.background);
        for (size_t i = 0; exact && i < count && !p.m_hasBackground; ++i)
            if (values[i] == p.m_background) {
                p.m_hasBackground = true;
                p.m_backgroundRaw = p.m_rawMin + int32_t(i);
            }
    }
    if (p.m_scale != 1.0 || p.m_offset != 0.0) {
        p.m_values.resize(count);
        for (size_t i = 0; i < count; ++i) p.m_values[i] = {values[i], p.m_rawMin + int32_t(i)};
        std::sort(p.m_values.begin(), p.m_values.end());
    }
    return p;
}

std::array<uint64_t, 4> HybonPacking::planeParts(uint64_t n, uint32_t level) const {
    const uint64_t normals = m_normals ? 2 * n : 0;
    if (level == 0) return {n * scalarSize(m_level0), normals, 0, 0};
    if (m_sigmaU16) return {4 * n, 4, 2 * n, normals};
    return {4 * n, 4 * n, normals, 0};
}

uint64_t HybonPacking::planeBytes(uint64_t n, uint32_t level) const {
    const std::array<uint64_t, 4> p = planeParts(n, level);
    return p[0] + p[1] + p[2] + p[3];
}

void HybonPacking::predictLevel0(uint8_t* plane, const Dims3& shape, bool undo) const {
    // Integers only: the predictor's wrap-around arithmetic is exact on their bit patterns.
    if (isFloatingPoint(m_level0)) return;
    switch (scalarSize(m_level0)) {
        case 1:
            return planarPredict<uint8_t>(plane, shape.x, shape.y, undo);
        case 2:
            return planarPredict<uint16_t>(plane, shape.x, shape.y, undo);
        case 4:
            return planarPredict<uint32_t>(plane, shape.x, shape.y, undo);
        default:
            return planarPredict<uint64_t>(plane, shape.x, shape.y, undo);
    }
}

// Planes (each z: its parts side by side) and sections (each part: its z planes in a row) are one
// transposition, read one way or the other; the level-0 predictor runs on the section side.
void HybonPacking::transposeSections(const uint8_t* from, const Dims3& shape, uint32_t level,
                                     uint8_t* to, bool toSections) const {
    const uint64_t n = uint64_t(shape.x * shape.y), plane = planeBytes(n, level);
    const std::array<uint64_t, 4> parts = planeParts(n, level);
    uint64_t at = 0, section = 0;
    for (uint64_t part : parts) {
        for (int64_t z = 0; z < shape.z; ++z, section += part) {
            const uint64_t inPlane = uint64_t(z) * plane + at;
            if (toSections) {
                std::memcpy(to + section, from + inPlane, part);
                if (level == 0 && at == 0) predictLevel0(to + section, shape, false);
            } else {
                std::memcpy(to + inPlane, from + section, part);
                if (level == 0 && at == 0) predictLevel0(to + inPlane, shape, true);
            }
        }
        at += part;
    }
}

void HybonPacking::toSections(const uint8_t* packed, const Dims3& shape, uint32_t level,
                              uint8_t* out) const {
    transposeSections(packed, shape, level, out, true);
}

void HybonPacking::fromSections(const uint8_t* in, const Dims3& shape, uint32_t level,
                                uint8_t* packed) const {
    transposeSections(in, shape, level, packed, false);
}

size_t HybonPacking::codecElementSize(uint32_t level) const {
    return level == 0 ? scalarSize(m_level0) : 4;
}

uint64_t HybonPacking::bytes(const Dims3& shape, uint32_t level) const {
    return uint64_t(shape.z) * planeBytes(uint64_t(shape.x * shape.y), level);
}

int32_t HybonPacking::encodeLevel0(float v) const {
    if (std::isnan(v)) return m_hasBackground ? m_backgroundRaw : INT32_MIN;
    // A value that decodes as background would turn this sample into background.
    if (m_hasBackground && v == m_background) return INT32_MIN;
    if (m_values.empty()) {
        // Unscaled: the sample is its raw value.
        if (!(v >= float(m_rawMin) && v <= float(m_rawMax))) return INT32_MIN;
        const int32_t r = static_cast<int32_t>(v);
        return float(r) == v ? r : INT32_MIN;
    }
    auto it =
        std::lower_bound(m_values.begin(), m_values.end(), std::pair<float, int32_t>(v, INT32_MIN));
    return it != m_values.end() && it->first == v ? it->second : INT32_MIN;
}

void HybonPacking::decodeLevel0(const uint8_t* in, size_t n, float* out) const {
    convertSamples(m_level0, in, int64_t(n), m_scale, m_offset, out);
    constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
    if (m_native) {
        // As the builder marked them: a non-finite float32 (a float64 NaN, Inf or one past
        // float32's range) and background are NaN.
        for (size_t i = 0; i < n; ++i)
            if (!std::isfinite(out[i]) || (m_hasBackground && out[i] == m_background))
                out[i] = kNaN;
        return;
    }
    if (m_hasBackground)
        for (size_t i = 0; i < n; ++i)
            if (out[i] == m_background) out[i] = kNaN;
}

Status HybonPacking::packPlane(uint32_t level, size_t n, const float* mu, const float* sigma,
                               const uint16_t* normals, uint8_t* out) const {
    if (level == 0) {
        if (m_native)
            return invalidArgument(std::string("a ") + scalarTypeName(m_level0) +
                                   " level 0 is kept from the input's native samples, not packed "
                                   "from float32");
        if (m_level0 == ScalarType::kFloat32) {
            std::memcpy(out, mu, n * 4);
            out += n * 4;
        } else {
            const size_t es = scalarSize(m_level0);
            const float lo = float(m_rawMin), hi = float(m_rawMax);
            const bool fast = m_values.empty() &&
                              (es == 1 ? packUnscaled<uint8_t>(mu, n, lo, hi, out)
                                       : packUnscaled<uint16_t>(mu, n, lo, hi, out)) &&
                              !(m_hasBackground && std::any_of(mu, mu + n, [&](float v) {
                                    return v == m_background;  // would read back as background
                                }));
            if (fast) out += n * es;
            for (size_t i = 0; i < n && !fast; ++i, out += es) {
                const int32_t r = encodeLevel0(mu[i]);
                if (r == INT32_MIN)
                    return invalidArgument(
                        "level-0 sample " + std::to_string(mu[i]) + " is not a value of the " +
                        scalarTypeName(m_level0) + " level 0 (raw * " + std::to_string(m_scale) +
                        " + " + std::to_string(m_offset) +
                        (std::isnan(mu[i]) ? ", and it has no background value)" : ")"));
                storeRaw(m_level0, r, out);
            }
        }
    } else {
        std::memcpy(out, mu, n * 4);
        out += n * 4;
        if (!m_sigmaU16) {
            std::memcpy(out, sigma, n * 4);
            out += n * 4;
        } else {
            float top = 0.0f;
            for (size_t i = 0; i < n; ++i)
                if (std::isfinite(sigma[i])) top = std::max(top, sigma[i]);
            // The step as stored, rounded up where needed so that the top code is in range.
            float step = float(double(top) / kHybonSigmaSteps);
            if (double(step) * kHybonSigmaSteps < double(top))
                step = std::nextafter(step, std::numeric_limits<float>::infinity());
            std::memcpy(out, &step, 4);
            out += 4;
            // Rounded to the nearest code by floor(x + 0.5) on x >= 0, with the inverse step:
            // a code off by one from the exact quotient only at a tie, within the bound.
            const double inv = step > 0.0f ? 1.0 / double(step) : 0.0;
            for (size_t i = 0; i < n; ++i, out += 2) {
                const float s = sigma[i];
                uint16_t c;
                if (std::isnan(s))
                    c = kHybonSigmaNaN;
                else if (std::isinf(s))
                    c = kHybonSigmaInf;
                else if (!(s > 0.0f))
                    c = 0;
                else
                    c = static_cast<uint16_t>(
                        std::min<double>(kHybonSigmaSteps, std::floor(double(s) * inv + 0.5)));
                std::memcpy(out, &c, 2);
            }
        }
    }
    if (m_normals) std::memcpy(out, normals, n * 2);
    return Status::Ok();
}

Status HybonPacking::pack(const uint8_t* in, const Dims3& shape, uint32_t level,
                          uint8_t* out) const {
    const size_t n = size_t(shape.x * shape.y);
    const size_t fields = level > 0 ? 2 : 1;
    std::vector<float> plane(n * fields);
    std::vector<uint16_t> nrm(m_normals ? n : 0);
    for (int64_t z = 0; z < shape.z; ++z) {
        std::memcpy(plane.data(), in, n * fields * 4);
        in += n * fields * 4;
        if (m_normals) {
            std::memcpy(nrm.data(), in, n * 2);
            in += n * 2;
        }
        VS_RETURN_IF_ERROR(packPlane(level, n, plane.data(), level > 0 ? plane.data() + n : nullptr,
                                     nrm.data(), out));
        out += planeBytes(n, level);
    }
    return Status::Ok();
}

Status HybonPacking::unpack(const uint8_t* in, size_t bytesIn, const Dims3& shape, uint32_t level,
                            uint8_t* out, size_t outBytes) const {
    const size_t n = size_t(shape.x * shape.y);
    const size_t fields = level > 0 ? 2 : 1;
    const size_t floatPlane = n * fields * 4 + (m_normals ? n * 2 : 0);
    if (bytesIn != this->bytes(shape, level) || outBytes != floatPlane * size_t(shape.z))
        return corrupt("packed payload of " + std::to_string(bytesIn) + " bytes, expected " +
                       std::to_string(this->bytes(shape, level)));
    std::vector<float> mu(n);
    for (int64_t z = 0; z < shape.z; ++z) {
        if (level == 0) {
            if (m_level0 == ScalarType::kFloat32) {
                std::memcpy(out, in, n * 4);
            } else {
                decodeLevel0(in, n, mu.data());
                std::memcpy(out, mu.data(), n * 4);
            }
            in += n * scalarSize(m_level0);
            out += n * 4;
        } else {
            std::memcpy(out, in, n * 4);
            in += n * 4, out += n * 4;
            if (!m_sigmaU16) {
                std::memcpy(out, in, n * 4);
                in += n * 4, out += n * 4;
            } else {
                float step;
                std::memcpy(&step, in, 4);
                in += 4;
                if (!std::isfinite(step) || step < 0.0f) return corrupt("bad sigma step");
                for (size_t i = 0; i < n; ++i, in += 2, out += 4) {
                    uint16_t c;
                    std::memcpy(&c, in, 2);
                    const float s = c == kHybonSigmaNaN   ? std::numeric_limits<float>::quiet_NaN()
                                    : c == kHybonSigmaInf ? std::numeric_limits<float>::infinity()
                                                          : float(double(c) * double(step));
                    std::memcpy(out, &s, 4);
                }
            }
        }
        if (m_normals) {
            std::memcpy(out, in, n * 2);
            in += n * 2, out += n * 2;
        }
    }
    return Status::Ok();
}

}  // namespace vs::io
