// Input flags, progress bar and number parsing for the subcommands.
#include "cli_common.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <sstream>

namespace vs::cli {

void InputFlags::addTo(CLI::App& app) {
    app.add_option("--dims", dims, "raw input: X,Y,Z");
    app.add_option("--type", type, "raw input: sample type (uint8, int16, float32, ...)");
    app.add_option("--endian", endian, "raw input: little|big")
        ->check(CLI::IsMember({"little", "big"}));
    app.add_option("--offset", offset, "raw input: header bytes to skip");
    app.add_option("--array", array,
                   "multi-array input: VTI/VTK point-data array, HDF5 dataset path, NetCDF "
                   "variable or Zarr array path (default: VTI the first; HDF5/NetCDF/Zarr the "
                   "only 3D or 4D array)");
    app.add_option("--time-axis", timeAxis,
                   "HDF5/NetCDF/Zarr input: the time axis, by dimension name or 0-based index, "
                   "or 'none' (default: a leading 4th axis; NetCDF's unlimited or time "
                   "dimension)");
}

Result<io::OpenOptions> InputFlags::toOptions() const {
    io::OpenOptions o;
    o.arrayName = array;
    o.timeAxis = timeAxis;
    if (dims.empty() && type.empty()) return o;
    if (dims.empty() || type.empty())
        return invalidArgument("raw input needs both --dims X,Y,Z and --type T");
    VS_ASSIGN_OR_RETURN(std::vector<double> d, parseNumberList(dims, "--dims"));
    if (d.size() != 3)
        return invalidArgument("--dims needs three numbers X,Y,Z, got '" + dims + "'");
    for (double v : d)
        if (v < 1 || v != std::floor(v) || v > 9.0e15)
            return invalidArgument("--dims values must be positive integers, got '" + dims + "'");
    auto t = parseScalarType(type);
    if (!t) return invalidArgument("--type: unknown sample type '" + type + "'");
    o.raw = true;
    o.rawDims = {static_cast<int64_t>(d[0]), static_cast<int64_t>(d[1]),
                 static_cast<int64_t>(d[2])};
    o.rawType = *t;
    o.rawEndian = endian == "big" ? Endian::kBig : Endian::kLittle;
    o.rawOffset = offset;
    return o;
}

Progress::Progress(std::string label)
    : m_label(std::move(label)),
      m_tty(::isatty(STDERR_FILENO) != 0),
      m_start(std::chrono::steady_clock::now()),
      m_last(m_start) {}

Progress::~Progress() { finish(); }

void Progress::update(int64_t done, int64_t total, const std::string& what) {
    if (!m_tty || total <= 0) return;
    const auto now = std::chrono::steady_clock::now();
    if (done < total && now - m_last < std::chrono::milliseconds(100)) return;
    m_last = now;
    const double f = std::min(1.0, static_cast<double>(done) / static_cast<double>(total));
    const int width = 30, full = static_cast<int>(f * width);
    const double secs = std::chrono::duration<double>(now - m_start).count();
    std::string bar(static_cast<size_t>(full), '#');
    bar.append(static_cast<size_t>(width - full), '.');
    std::fprintf(stderr, "\r%s [%s] %3d%% %lld/%lld %s %.1fs\033[K", m_label.c_str(), bar.c_str(),
                 static_cast<int>(f * 100), static_cast<long long>(done),
                 static_cast<long long>(total), what.c_str(), secs);
    std::fflush(stderr);
    m_drawn = true;
}

void Progress::finish() {
    if (m_drawn) std::fprintf(stderr, "\r\033[K");
    m_drawn = false;
}

Result<std::vector<double>> parseNumberList(const std::string& text, const std::string& flag) {
    std::vector<double> out;
    std::stringstream ss(text);
    std::string item;
    while (std::getline(ss, item, ',')) {
        size_t used = 0;
        double v = 0;
        try {
            v = std::stod(item, &used);
        } catch (...) {
            used = 0;
        }
        while (used < item.size() && item[used] == ' ') ++used;
        if (item.empty() || used != item.size())
            return invalidArgument(flag + ": '" + item + "' is not a number");
        out.push_back(v);
    }
    if (out.empty()) return invalidArgument(flag + ": needs at least one number");
    return out;
}

std::string humanBytes(double b) {
    const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
    int u = 0;
    while (b >= 1024 && u < 4) b /= 1024, ++u;
    char buf[32];
    std::snprintf(buf, sizeof buf, u == 0 ? "%.0f %s" : "%.2f %s", b, units[u]);
    return buf;
}

}  // namespace vs::cli
