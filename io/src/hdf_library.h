// Private: one lock for every call into libhdf5 and libnetcdf (netCDF-C is not thread-safe, and
// it calls HDF5 itself), and the HDF5 error stack turned into one line.
#pragma once

#include <mutex>
#include <string>

namespace vs::io {

/// Held around every HDF5 and NetCDF call; readers on several threads take turns in the library.
std::mutex& hdfLibraryMutex();

/// Turns off HDF5's printing of error stacks for the calling thread (the setting is per thread).
void quietHdf5();

/// The HDF5 error stack of this thread as one line ("outer: innermost detail"), then cleared.
std::string hdf5ErrorText();

}  // namespace vs::io
