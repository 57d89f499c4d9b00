// The lock shared by the HDF5 and NetCDF readers, and HDF5's error stack as one line.
#include "hdf_library.h"

#include <hdf5.h>

#include <vector>

namespace vs::io {

std::mutex& hdfLibraryMutex() {
    static std::mutex m;
    return m;
}

void quietHdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

std::string hdf5ErrorText() {
    std::vector<std::string> lines;
    H5Ewalk2(
        H5E_DEFAULT, H5E_WALK_DOWNWARD,
        [](unsigned, const H5E_error2_t* e, void* data) -> herr_t {
            if (e->desc && *e->desc)
                static_cast<std::vector<std::string>*>(data)->push_back(e->desc);
            return 0;
        },
        &lines);
    H5Eclear2(H5E_DEFAULT);
    if (lines.empty()) return "HDF5 library error";
    // Downward: the API call's own complaint first, the innermost cause (the useful detail,
    // e.g. "truncated file: eof = ...") last.
    std::string out = lines.front();
    if (lines.size() > 1 && lines.back() != lines.front()) out += ": " + lines.back();
    for (char& c : out)
        if (c == '\n' || c == '\r') c = ' ';
    return out;
}

}  // namespace vs::io
