// Series: τ volumes of one shape and type (time steps), from a 4D file, a directory, a glob or a
// list file. Every step's header is checked at open, so a mismatched step fails early and by name.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "volstream/io/volume_source.h"

namespace vs::io {

class Series {
  public:
    /// Opens SPEC: a 4D NIfTI/NRRD file, a directory (its volume files in natural sort order), a
    /// glob pattern (`dir/*.vti`), a text file listing one path per line (relative to the list's
    /// directory; '#' starts a comment), or a single 3D file (a series of one step).
    static Result<Series> open(const std::string& spec, const OpenOptions& options = {});

    int64_t steps() const { return static_cast<int64_t>(m_steps.size()); }
    /// Shape, type and spacing shared by all steps (those of step 0).
    const VolumeInfo& info() const { return m_info; }
    /// The file behind step t (the same file for every step of a 4D file).
    const std::string& stepPath(int64_t t) const { return m_steps[static_cast<size_t>(t)].path; }
    /// Opens a reader for step t (0-based).
    Result<std::unique_ptr<VolumeSource>> openStep(int64_t t) const;

  private:
    struct Step {
        std::string path;
        int64_t timeStepInFile = 0;
    };
    std::vector<Step> m_steps;
    VolumeInfo m_info;
    OpenOptions m_options;
};

/// Natural ("human") order: "a2" < "a10"; digit runs compare by value.
bool naturalLess(const std::string& a, const std::string& b);

}  // namespace vs::io
