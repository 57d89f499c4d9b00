// NRRD writer: header + raw little-endian samples, through AtomicFileWriter.
#include "volstream/io/volume_writer.h"

#include <sstream>

#include "volstream/io/atomic_file.h"

namespace vs::io {

Status writeNrrd(const std::string& path, const Dims3& dims, ScalarType type, const void* data,
                 const NrrdWriteOptions& options) {
    if (dims.empty()) return invalidArgument(path + ": cannot write empty dims " + toString(dims));
    // NRRD's names for the floating types; its integer names include ours (int8 ... uint64).
    const char* nrrdType = type == ScalarType::kFloat32   ? "float"
                           : type == ScalarType::kFloat64 ? "double"
                                                          : scalarTypeName(type);
    std::ostringstream h;
    h.precision(17);
    h << "NRRD0004\n";
    if (!options.comment.empty()) h << "# " << options.comment << "\n";
    h << "type: " << nrrdType << "\ndimension: 3\nsizes: " << dims.x << " " << dims.y << " "
      << dims.z << "\n";
    h << "space dimension: 3\nspace directions: (" << options.spacing[0] << ",0,0) (0,"
      << options.spacing[1] << ",0) (0,0," << options.spacing[2] << ")\n";
    h << "space origin: (" << options.origin[0] << "," << options.origin[1] << ","
      << options.origin[2] << ")\n";
    h << "endian: little\nencoding: raw\n\n";
    const std::string header = h.str();
    VS_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFileWriter> w, AtomicFileWriter::create(path));
    VS_RETURN_IF_ERROR(w->append(header.data(), header.size()));
    VS_RETURN_IF_ERROR(w->append(data, static_cast<size_t>(dims.count()) * scalarSize(type)));
    return w->commit();
}

Status writeNrrd(const std::string& path, const Dims3& dims, const float* data,
                 const NrrdWriteOptions& options) {
    return writeNrrd(path, dims, ScalarType::kFloat32, data, options);
}

}  // namespace vs::io
