// Pieces every subcommand shares: input options (raw, array, time axis), a progress bar.
#pragma once

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdint>
#include <string>

#include "volstream/core/status.h"
#include "volstream/io/volume_source.h"

namespace vs::cli {

/// Flags that say how to read an input: --dims/--type/--endian/--offset for raw, --array for
/// multi-array formats (VTI, VTK, HDF5, NetCDF), --time-axis for HDF5 and NetCDF.
struct InputFlags {
    std::string dims, type, endian = "little", array, timeAxis;
    uint64_t offset = 0;

    void addTo(CLI::App& app);
    Result<io::OpenOptions> toOptions() const;
};

/// A one-line progress bar on stderr, drawn only when stderr is a terminal.
class Progress {
  public:
    explicit Progress(std::string label);
    ~Progress();
    void update(int64_t done, int64_t total, const std::string& what = "");
    void finish();

  private:
    std::string m_label;
    bool m_tty;
    bool m_drawn = false;
    std::chrono::steady_clock::time_point m_start, m_last;
};

/// Parses "0.003,0.01,0.03" into numbers; an error names the bad item.
Result<std::vector<double>> parseNumberList(const std::string& text, const std::string& flag);

/// Formats a byte count as "1.5 MiB".
std::string humanBytes(double bytes);

}  // namespace vs::cli
