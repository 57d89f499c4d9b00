// Core value types shared by io and engine: scalar types, 3D extents and boxes, volume metadata.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace vs {

/// Sample types volstream reads. Inside the engine everything is float32 (or double for analysis).
enum class ScalarType : uint8_t {
    kUInt8,
    kInt8,
    kUInt16,
    kInt16,
    kUInt32,
    kInt32,
    kUInt64,
    kInt64,
    kFloat32,
    kFloat64,
};

/// Bytes per sample.
size_t scalarSize(ScalarType t);
/// Canonical lower-case name: "uint8", "int16", "float32", ...
const char* scalarTypeName(ScalarType t);
/// Parses canonical names plus the usual aliases (uchar, short, float, double, int16_t, ...).
std::optional<ScalarType> parseScalarType(const std::string& name);
bool isFloatingPoint(ScalarType t);

enum class Endian : uint8_t { kLittle, kBig };
inline constexpr Endian kHostEndian = Endian::kLittle;  // checked in types.cpp

/// A grid extent; 64-bit on every axis so products never overflow 32 bits.
struct Dims3 {
    int64_t x = 0, y = 0, z = 0;

    int64_t count() const { return x * y * z; }
    int64_t sliceCount() const { return x * y; }
    bool empty() const { return x <= 0 || y <= 0 || z <= 0; }
    int64_t operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
    friend bool operator==(const Dims3& a, const Dims3& b) {
        return a.x == b.x && a.y == b.y && a.z == b.z;
    }
    friend bool operator!=(const Dims3& a, const Dims3& b) { return !(a == b); }
};

std::string toString(const Dims3& d);  ///< "64x64x93"

/// A half-open box [lo, hi) of voxel indices.
struct Box3 {
    Dims3 lo, hi;

    Dims3 size() const { return {hi.x - lo.x, hi.y - lo.y, hi.z - lo.z}; }
    int64_t count() const { return size().count(); }
    bool empty() const { return size().empty(); }
    bool within(const Dims3& d) const {
        return lo.x >= 0 && lo.y >= 0 && lo.z >= 0 && hi.x <= d.x && hi.y <= d.y && hi.z <= d.z &&
               lo.x <= hi.x && lo.y <= hi.y && lo.z <= hi.z;
    }
};

/// What a reader knows about one volume before reading its samples.
struct VolumeInfo {
    Dims3 dims;
    ScalarType type = ScalarType::kFloat32;  ///< on-disk sample type
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    /// Row-major 3x3: column i is the world direction of axis i (unit length; spacing separate).
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
    /// value = raw * scale + offset (NIfTI scl_slope / scl_inter); identity elsewhere.
    double scale = 1.0;
    double offset = 0.0;
    std::string format;        ///< "nrrd", "nifti", "vti", "raw"
    std::string encoding;      ///< "raw", "gzip", "zlib", "base64+zlib", ...
    std::string arrayName;     ///< for multi-array formats (VTI)
    uint64_t storedBytes = 0;  ///< bytes of the sample payload on disk (compressed if compressed)

    int64_t voxelCount() const { return dims.count(); }
    uint64_t rawBytes() const { return static_cast<uint64_t>(dims.count()) * scalarSize(type); }
    bool hasScaling() const { return scale != 1.0 || offset != 0.0; }
};

}  // namespace vs
