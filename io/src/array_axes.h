// Private: the axis conventions of the N-dimensional array formats (HDF5, NetCDF): which array a
// file means (--array, or the only 3D/4D one), which axis is time (--time-axis), and how the
// others map to z, y, x (the last axis is x); hyperslab start/count for a time step and a box.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "volstream/io/volume_source.h"

namespace vs::io {

/// One array of a file as a reader sees it before choosing.
struct ArrayDesc {
    /// Path inside the file ("/group/data", or a NetCDF variable's name in the root group).
    std::string name;
    std::vector<int64_t> shape;          ///< slowest axis first (C order)
    std::vector<std::string> axisNames;  ///< one per axis; empty strings where unnamed
    /// The axis the format takes as time without --time-axis, or -1.
    int defaultTime = -1;
    /// False for arrays of non-numeric types: never chosen unless named (then refused).
    bool numeric = true;
};

/// How the chosen array's axes map to the volume.
struct ArrayAxes {
    std::vector<int64_t> shape;
    int time = -1;  ///< axis index of time, or -1
    int z = -1, y = -1,
        x = -1;  ///< axis indices; -1 where the array has fewer spatial axes (size 1)
    Dims3 dims;
    int64_t steps = 1;

    /// start/count over every axis of the array for time step `t` and box `box`.
    void hyperslab(int64_t t, const Box3& box, std::vector<uint64_t>& start,
                   std::vector<uint64_t>& count) const;
};

/// Picks the array: options.arrayName (matched exactly, then with a leading '/' added or
/// removed), else the only numeric array with three spatial axes, else the only one with two.
/// Errors name the file, and list the candidates when there are several or none matches.
Result<const ArrayDesc*> chooseArray(const std::string& path, const std::vector<ArrayDesc>& arrays,
                                     const OpenOptions& options, const char* kind);

/// Decides the time axis (options.timeAxis: a name, an index or "none"; else a.defaultTime) and
/// maps the rest to z, y, x. Refuses arrays with more than three spatial axes, and checks the
/// dims against options.maxVoxels and options.timeStep against the steps.
Result<ArrayAxes> mapAxes(const std::string& path, const ArrayDesc& a, const OpenOptions& options);

/// Spacing, origin and direction from per-axis coordinates (x, y, z order; an empty vector where
/// an axis has none): a uniform ascending axis gives its step and first value, a descending one
/// also a flipped direction; non-uniform coordinates are ignored.
void applyCoordinates(const std::vector<double> (&coords)[3], VolumeInfo& info);

/// "(4, 14, 48, 48)" for messages.
std::string shapeString(const std::vector<int64_t>& shape);

}  // namespace vs::io
