#if VOLSTREAM_MPI
#include "mpi_parts.h"

#include <unistd.h>

#include <filesystem>
#include <random>

#include "volstream/distributed/mpi.h"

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

uint64_t newBuildId() {
    uint64_t id = 0;
    if (dist::rank() == 0)
        id = (uint64_t(std::random_device{}()) << 32) ^ std::random_device{}() ^
             uint64_t(::getpid());
    return dist::allGather(id)[0];
}

double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace vs::cli
#endif  // VOLSTREAM_MPI
