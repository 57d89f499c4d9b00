// Helpers for the reader tests: random volumes of every type, byte-order conversion, and a
// checker that reads a source every way (whole, slabs in random order, boxes) against the truth.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "volstream/core/types.h"
#include "volstream/io/volume_source.h"

namespace vs::test {

inline const std::vector<ScalarType>& allScalarTypes() {
    static const std::vector<ScalarType> kTypes = {
        ScalarType::kUInt8,   ScalarType::kInt8,   ScalarType::kUInt16, ScalarType::kInt16,
        ScalarType::kUInt32,  ScalarType::kInt32,  ScalarType::kUInt64, ScalarType::kInt64,
        ScalarType::kFloat32, ScalarType::kFloat64};
    return kTypes;
}

/// A volume held in memory in host byte order: the truth the readers are compared with.
struct RefVolume {
    Dims3 dims;
    ScalarType type = ScalarType::kUInt8;
    std::vector<unsigned char> native;

    size_t elementSize() const { return scalarSize(type); }
    /// The samples in byte order `endian`, as a file would hold them.
    std::string bytes(Endian endian) const {
        std::string out(reinterpret_cast<const char*>(native.data()), native.size());
        if (endian != kHostEndian) io::byteSwap(out.data(), elementSize(), dims.count());
        return out;
    }
    std::vector<unsigned char> box(const Box3& b) const {
        const size_t es = elementSize();
        std::vector<unsigned char> out;
        out.reserve(static_cast<size_t>(b.count()) * es);
        for (int64_t z = b.lo.z; z < b.hi.z; ++z)
            for (int64_t y = b.lo.y; y < b.hi.y; ++y) {
                const size_t at = static_cast<size_t>((z * dims.y + y) * dims.x + b.lo.x) * es;
                out.insert(out.end(), native.begin() + at,
                           native.begin() + at + static_cast<size_t>(b.size().x) * es);
            }
        return out;
    }
};

/// Random samples of `type` spanning much of the type's range (never all zeros).
inline RefVolume randomVolume(Dims3 dims, ScalarType type, uint32_t seed) {
    RefVolume v{dims, type, {}};
    const size_t es = scalarSize(type);
    const int64_t n = dims.count();
    v.native.resize(static_cast<size_t>(n) * es);
    std::mt19937_64 rng(seed);
    for (int64_t i = 0; i < n; ++i) {
        unsigned char* p = v.native.data() + static_cast<size_t>(i) * es;
        if (type == ScalarType::kFloat32) {
            const float f = std::uniform_real_distribution<float>(-1000.0f, 1000.0f)(rng);
            std::memcpy(p, &f, 4);
        } else if (type == ScalarType::kFloat64) {
            const double d = std::uniform_real_distribution<double>(-1e6, 1e6)(rng);
            std::memcpy(p, &d, 8);
        } else {
            const uint64_t r = rng();
            std::memcpy(p, &r, es);  // little-endian host: the low bytes of a uniform word
        }
    }
    return v;
}

/// Reads `src` whole, in slabs (random order, so gzip goes backwards too) and in random boxes,
/// natively and as double, and compares every byte with `ref`.
inline void expectSourceMatches(io::VolumeSource& src, const RefVolume& ref, uint32_t seed,
                                double scale = 1.0, double offset = 0.0) {
    ASSERT_EQ(src.info().dims, ref.dims);
    ASSERT_EQ(src.info().type, ref.type);
    const Dims3 d = ref.dims;
    const size_t es = ref.elementSize();
    const size_t sliceBytes = static_cast<size_t>(d.sliceCount()) * es;

    std::vector<unsigned char> all(ref.native.size());
    ASSERT_TRUE(src.readSlabNative(0, d.z, all.data()).ok());
    ASSERT_TRUE(all == ref.native) << "whole volume differs";

    std::vector<double> asDouble(static_cast<size_t>(d.count()));
    ASSERT_TRUE(src.readSlab(0, d.z, asDouble.data()).ok());
    std::vector<double> expect(asDouble.size());
    io::convertSamples(ref.type, ref.native.data(), d.count(), scale, offset, expect.data());
    ASSERT_TRUE(asDouble == expect) << "converted volume differs";

    std::mt19937 rng(seed);
    // Slabs of random thickness at random places: forwards, backwards, repeated.
    for (int i = 0; i < 12; ++i) {
        const int64_t z0 = std::uniform_int_distribution<int64_t>(0, d.z - 1)(rng);
        const int64_t nz = std::uniform_int_distribution<int64_t>(1, d.z - z0)(rng);
        std::vector<unsigned char> slab(static_cast<size_t>(nz) * sliceBytes);
        ASSERT_TRUE(src.readSlabNative(z0, nz, slab.data()).ok()) << "slab " << z0 << "+" << nz;
        ASSERT_TRUE(std::equal(slab.begin(), slab.end(), ref.native.begin() + z0 * sliceBytes))
            << "slab z=" << z0 << " nz=" << nz << " differs";
    }
    // The last slice, then the first: the worst order for a forward-only decoder.
    for (int64_t z0 : {d.z - 1, int64_t(0)}) {
        std::vector<unsigned char> slab(sliceBytes);
        ASSERT_TRUE(src.readSlabNative(z0, 1, slab.data()).ok());
        ASSERT_TRUE(std::equal(slab.begin(), slab.end(), ref.native.begin() + z0 * sliceBytes));
    }
    // Boxes: narrow (row by row), wide (row spans), full width, and single voxels.
    for (int i = 0; i < 16; ++i) {
        Box3 b;
        for (int a = 0; a < 3; ++a) {
            const int64_t n = d[a];
            const int64_t lo = std::uniform_int_distribution<int64_t>(0, n - 1)(rng);
            const int64_t hi = std::uniform_int_distribution<int64_t>(lo + 1, n)(rng);
            (a == 0 ? b.lo.x : a == 1 ? b.lo.y : b.lo.z) = lo;
            (a == 0 ? b.hi.x : a == 1 ? b.hi.y : b.hi.z) = hi;
        }
        if (i == 0) b = Box3{{0, 0, 0}, d};
        if (i == 1) b = Box3{{d.x - 1, d.y - 1, d.z - 1}, d};
        std::vector<unsigned char> got(static_cast<size_t>(b.count()) * es);
        ASSERT_TRUE(src.readBoxNative(b, got.data()).ok());
        ASSERT_TRUE(got == ref.box(b)) << "box " << toString(b.lo) << ".." << toString(b.hi);
        std::vector<double> gotD(static_cast<size_t>(b.count()));
        ASSERT_TRUE(src.readBox(b, gotD.data()).ok());
        std::vector<double> expD(gotD.size());
        const std::vector<unsigned char> refBox = ref.box(b);
        io::convertSamples(ref.type, refBox.data(), b.count(), scale, offset, expD.data());
        ASSERT_TRUE(gotD == expD);
    }
}

/// True if `haystack` contains `needle` (for checking that messages name what they should).
inline bool contains(const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
}

}  // namespace vs::test
