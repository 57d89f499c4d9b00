// volstream.open: any volume or series the engine reads, as numpy arrays in the file's sample type.
#include <cmath>

#include "common.h"
#include "volstream/io/series.h"
#include "volstream/io/volume_source.h"

namespace vs::python {
namespace {

/// An opened volume: a Series, so that 4D files, folders and globs give several steps.
class Volume {
  public:
    Volume(const std::string& path, io::Series series)
        : m_path(path), m_series(std::move(series)) {}

    const VolumeInfo& info() const { return m_series.info(); }
    const std::string& path() const { return m_path; }
    int64_t steps() const { return m_series.steps(); }
    bool scaled() const { return info().hasScaling(); }
    ScalarType outputType() const { return scaled() ? ScalarType::kFloat32 : info().type; }

    py::array read(int64_t step) {
        if (step < 0 || step >= steps())
            raise(outOfRange(m_path + ": step " + std::to_string(step) + " outside 0.." +
                             std::to_string(steps() - 1)));
        const Dims3 dims = info().dims;
        py::array out = newVolumeArray(dims, outputType());
        void* dst = out.mutable_data();
        Status s;
        {
            py::gil_scoped_release nogil;
            Result<std::unique_ptr<io::VolumeSource>> src = m_series.openStep(step);
            if (!src.ok()) {
                s = src.status();
            } else if ((*src)->info().dims != dims || (*src)->info().type != info().type ||
                       (*src)->info().hasScaling() != scaled()) {
                s = corrupt((*src)->path() + ": step " + std::to_string(step) +
                            " differs in shape or type from step 0");
            } else if (scaled()) {
                s = (*src)->readSlab(0, dims.z, static_cast<float*>(dst));
            } else {
                s = (*src)->readSlabNative(0, dims.z, dst);
            }
        }
        check(s);
        return out;
    }

  private:
    std::string m_path;
    io::Series m_series;
};

std::unique_ptr<Volume> openVolume(const py::object& pathArg, const py::object& array,
                                   const py::object& dims, const py::object& dtype,
                                   const std::string& endian, uint64_t offset,
                                   const py::object& timeAxis) {
    const auto path = pathOf(pathArg);
    if (!path) raise(invalidArgument("open: path must be a str or os.PathLike"));
    io::OpenOptions o;
    if (!array.is_none()) o.arrayName = py::str(array).cast<std::string>();
    if (!timeAxis.is_none()) o.timeAxis = py::str(timeAxis).cast<std::string>();
    if (!dims.is_none() || !dtype.is_none()) {
        // Headerless raw samples, as `--dims X,Y,Z --type T` on the command line.
        if (dims.is_none() || dtype.is_none())
            raise(invalidArgument(*path + ": raw input needs both dims=(x, y, z) and dtype"));
        const auto d = triple(dims, *path + ": dims");
        for (double v : *d)
            if (!(v >= 1) || v != std::floor(v) || v > 9.0e15)
                raise(invalidArgument(*path + ": dims must be three positive integers"));
        py::dtype dt;
        try {
            dt = py::dtype::from_args(dtype);
        } catch (py::error_already_set&) {
            raise(invalidArgument(*path + ": dtype " + std::string(py::str(dtype)) +
                                  " is not a numpy dtype"));
        }
        const auto t = scalarTypeOf(dt);
        if (!t)
            raise(invalidArgument(*path + ": dtype " + std::string(py::str(py::handle(dt))) +
                                  " is not an engine sample type"));
        if (endian != "little" && endian != "big")
            raise(invalidArgument(*path + ": endian must be 'little' or 'big'"));
        o.raw = true;
        o.rawDims = {int64_t((*d)[0]), int64_t((*d)[1]), int64_t((*d)[2])};
        o.rawType = *t;
        o.rawEndian = endian == "big" ? Endian::kBig : Endian::kLittle;
        o.rawOffset = offset;
    }
    Result<io::Series> series = [&] {
        py::gil_scoped_release nogil;
        return io::Series::open(*path, o);
    }();
    return std::make_unique<Volume>(*path, unwrap(std::move(series)));
}

}  // namespace

void registerVolume(py::module_& m) {
    py::class_<Volume>(m, "Volume",
                       "A volume file (NRRD, NIfTI, VTI, raw) or a series of them (a 4D file, a "
                       "folder, a glob, a list file), opened by volstream.open. Only headers are "
                       "read until read() is called.")
        .def_property_readonly("path", &Volume::path, "The path it was opened from.")
        .def_property_readonly(
            "dims", [](const Volume& v) { return dimsTuple(v.info().dims); },
            "(x, y, z) voxels; read() returns arrays of shape (z, y, x).")
        .def_property_readonly(
            "dtype", [](const Volume& v) { return dtypeOf(v.outputType()); },
            "numpy dtype of read(): the file's sample type, or float32 where the file scales "
            "its samples (NIfTI scl_slope / scl_inter).")
        .def_property_readonly(
            "file_dtype", [](const Volume& v) { return dtypeOf(v.info().type); },
            "The sample type stored in the file.")
        .def_property_readonly(
            "spacing", [](const Volume& v) { return tripleTuple(v.info().spacing); },
            "(x, y, z) voxel spacing.")
        .def_property_readonly(
            "origin", [](const Volume& v) { return tripleTuple(v.info().origin); },
            "(x, y, z) world position of voxel (0, 0, 0).")
        .def_property_readonly(
            "scale",
            [](const Volume& v) { return py::make_tuple(v.info().scale, v.info().offset); },
            "(slope, intercept): value = raw * slope + intercept; (1.0, 0.0) when unscaled.")
        .def_property_readonly(
            "format", [](const Volume& v) { return v.info().format; },
            "'nrrd', 'nifti', 'vti' or 'raw'.")
        .def_property_readonly("steps", &Volume::steps,
                               "Time steps: the 4th axis of a 4D file, the files of a series, "
                               "else 1.")
        .def("read", &Volume::read, py::arg("step") = 0,
             "read(step=0) -> numpy array (z, y, x) of `dtype`: the whole of time step `step`, "
             "read with the GIL released. Raises volstream.Error on a damaged or short file.")
        .def("__repr__", [](const Volume& v) {
            return "<volstream.Volume " + v.path() + " " + toString(v.info().dims) + " " +
                   scalarTypeName(v.info().type) + " steps=" + std::to_string(v.steps()) + ">";
        });

    m.def("open", &openVolume, py::arg("path"), py::arg("array") = py::none(),
          py::arg("dims") = py::none(), py::arg("dtype") = py::none(), py::arg("endian") = "little",
          py::arg("offset") = 0, py::arg("time_axis") = py::none(),
          "open(path, array=None, dims=None, dtype=None, endian='little', offset=0, "
          "time_axis=None) -> Volume\n\n"
          "Opens a volume by extension and magic bytes (NRRD, NIfTI-1, VTI, MetaImage, legacy "
          "VTK, SLC, BOV, HDF5, NetCDF, Zarr v2 / OME-Zarr, multi-page TIFF or a folder of 2D "
          "TIFF/PNG slices; docs/FORMATS.md), or a series (4D "
          "file, folder, glob, list file). `array` names the array of a file that holds several "
          "(VTI/VTK point data, an HDF5 dataset path, a NetCDF variable, a Zarr array in a "
          "group), as --array; `time_axis` overrides which axis of a 4D array is time (a "
          "dimension name, a 0-based index, or 'none'), as --time-axis. "
          "Headerless raw files need dims=(x, y, z) and dtype (and optionally endian and a byte "
          "offset). Raises volstream.Error naming the file when it is missing or malformed.");
}

}  // namespace vs::python
