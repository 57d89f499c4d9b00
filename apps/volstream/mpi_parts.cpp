#if VOLSTREAM_MPI
#include "mpi_parts.h"

#include <filesystem>

namespace vs::cli {

namespace fs = std::filesystem;

Status preparePartsFolder(const std::string& out) {
    const fs::path index(out);
    const fs::path folder = index.string() + ".d";
    std::error_code ec;
    fs::create_directories(folder, ec);
    if (ec) return ioError(folder.string() + ": cannot create the parts folder: " + ec.message());
    auto clear = [](const fs::path& dir, const std::string& prefix) {
        std::error_code e;
        for (const auto& entry : fs::directory_iterator(dir, e)) {
            const std::string name = entry.path().filename().string();
            if (name.rfind(prefix, 0) == 0 && name.find(".tmp-") != std::string::npos)
                fs::remove(entry.path(), e);
        }
    };
    clear(folder, ".part-");
    clear(index.parent_path().empty() ? fs::path(".") : index.parent_path(),
          "." + index.filename().string() + ".tmp-");
    return Status::Ok();
}

void removeOtherParts(const std::string& out, const std::set<std::string>& keep) {
    std::error_code e;
    for (const auto& entry : fs::directory_iterator(out + ".d", e)) {
        const std::string name = entry.path().filename().string();
        if (name.rfind("part-", 0) == 0 && !keep.count(name)) fs::remove(entry.path(), e);
    }
}

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
