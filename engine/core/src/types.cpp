// Scalar-type names and sizes.
#include "volstream/core/types.h"

#include <algorithm>
#include <bit>
#include <cctype>

namespace vs {

static_assert(std::endian::native == std::endian::little,
              "volstream assumes a little-endian host (kHostEndian)");

size_t scalarSize(ScalarType t) {
    switch (t) {
        case ScalarType::kUInt8:
        case ScalarType::kInt8:
            return 1;
        case ScalarType::kUInt16:
        case ScalarType::kInt16:
            return 2;
        case ScalarType::kUInt32:
        case ScalarType::kInt32:
        case ScalarType::kFloat32:
            return 4;
        case ScalarType::kUInt64:
        case ScalarType::kInt64:
        case ScalarType::kFloat64:
            return 8;
    }
    return 0;
}

const char* scalarTypeName(ScalarType t) {
    switch (t) {
        case ScalarType::kUInt8:
            return "uint8";
        case ScalarType::kInt8:
            return "int8";
        case ScalarType::kUInt16:
            return "uint16";
        case ScalarType::kInt16:
            return "int16";
        case ScalarType::kUInt32:
            return "uint32";
        case ScalarType::kInt32:
            return "int32";
        case ScalarType::kUInt64:
            return "uint64";
        case ScalarType::kInt64:
            return "int64";
        case ScalarType::kFloat32:
            return "float32";
        case ScalarType::kFloat64:
            return "float64";
    }
    return "?";
}

bool isFloatingPoint(ScalarType t) {
    return t == ScalarType::kFloat32 || t == ScalarType::kFloat64;
}

std::optional<ScalarType> parseScalarType(const std::string& name) {
    std::string n;
    for (char c : name) n += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    // NRRD allows "unsigned char", "signed short int", ...: normalise spaces away.
    n.erase(std::remove(n.begin(), n.end(), ' '), n.end());
    struct Alias {
        const char* name;
        ScalarType type;
    };
    static const Alias kAliases[] = {
        {"uint8", ScalarType::kUInt8},
        {"uint8_t", ScalarType::kUInt8},
        {"uchar", ScalarType::kUInt8},
        {"unsignedchar", ScalarType::kUInt8},
        {"u8", ScalarType::kUInt8},
        {"int8", ScalarType::kInt8},
        {"int8_t", ScalarType::kInt8},
        {"signedchar", ScalarType::kInt8},
        {"char", ScalarType::kInt8},
        {"i8", ScalarType::kInt8},
        {"uint16", ScalarType::kUInt16},
        {"uint16_t", ScalarType::kUInt16},
        {"ushort", ScalarType::kUInt16},
        {"unsignedshort", ScalarType::kUInt16},
        {"unsignedshortint", ScalarType::kUInt16},
        {"u16", ScalarType::kUInt16},
        {"int16", ScalarType::kInt16},
        {"int16_t", ScalarType::kInt16},
        {"short", ScalarType::kInt16},
        {"shortint", ScalarType::kInt16},
        {"signedshort", ScalarType::kInt16},
        {"signedshortint", ScalarType::kInt16},
        {"i16", ScalarType::kInt16},
        {"uint32", ScalarType::kUInt32},
        {"uint32_t", ScalarType::kUInt32},
        {"uint", ScalarType::kUInt32},
        {"unsignedint", ScalarType::kUInt32},
        {"u32", ScalarType::kUInt32},
        {"int32", ScalarType::kInt32},
        {"int32_t", ScalarType::kInt32},
        {"int", ScalarType::kInt32},
        {"signedint", ScalarType::kInt32},
        {"i32", ScalarType::kInt32},
        {"uint64", ScalarType::kUInt64},
        {"uint64_t", ScalarType::kUInt64},
        {"ulonglong", ScalarType::kUInt64},
        {"unsignedlonglong", ScalarType::kUInt64},
        {"unsignedlonglongint", ScalarType::kUInt64},
        {"u64", ScalarType::kUInt64},
        {"int64", ScalarType::kInt64},
        {"int64_t", ScalarType::kInt64},
        {"longlong", ScalarType::kInt64},
        {"longlongint", ScalarType::kInt64},
        {"signedlonglong", ScalarType::kInt64},
        {"signedlonglongint", ScalarType::kInt64},
        {"i64", ScalarType::kInt64},
        {"float32", ScalarType::kFloat32},
        {"float", ScalarType::kFloat32},
        {"f32", ScalarType::kFloat32},
        {"float64", ScalarType::kFloat64},
        {"double", ScalarType::kFloat64},
        {"f64", ScalarType::kFloat64},
    };
    for (const Alias& a : kAliases)
        if (n == a.name) return a.type;
    return std::nullopt;
}

std::string toString(const Dims3& d) {
    return std::to_string(d.x) + "x" + std::to_string(d.y) + "x" + std::to_string(d.z);
}

}  // namespace vs
