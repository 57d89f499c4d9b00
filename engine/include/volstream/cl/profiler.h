// KernelProfiler: per-kernel launch counts and device time from OpenCL profiling events.
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "volstream/cl/handle.h"
#include "volstream/core/status.h"

namespace vs {

/// Accumulated device time of one kernel (or transfer kind, "[upload]" / "[download]").
struct KernelTiming {
    std::string name;
    uint64_t launches = 0;
    double deviceMs = 0.0;  ///< sum of CL_PROFILING_COMMAND_END - START
    double maxMs = 0.0;     ///< the slowest single launch
};

/// Collects profiling events of a queue created with CL_QUEUE_PROFILING_ENABLE. Events are kept
/// until they complete; collect() folds finished ones into the totals. Thread-safe.
class KernelProfiler {
  public:
    /// Takes an event of an enqueued command to be timed under `name`.
    void record(std::string_view name, ClEvent event);

    /// Folds completed events into the totals; with `wait`, waits for all pending ones first.
    /// A command that failed on the device is reported here, naming it.
    Status collect(bool wait);

    /// Totals so far (waits for pending events), sorted by device time, largest first.
    Result<std::vector<KernelTiming>> timings();
    /// Totals of one name (zero launches if it never ran); waits for pending events.
    Result<KernelTiming> timing(std::string_view name);

    /// Drops totals and pending events.
    void reset();

    /// Number of events not yet folded in (for tests).
    size_t pendingCount() const;

  private:
    struct Pending {
        std::string name;
        ClEvent event;
    };
    Status foldLocked(Pending& p);

    mutable std::mutex m_mutex;
    std::vector<Pending> m_pending;
    std::map<std::string, KernelTiming, std::less<>> m_totals;
};

/// A fixed-width table: kernel, launches, total ms, mean ms, max ms, share of the total.
std::string formatTimingReport(const std::vector<KernelTiming>& timings);

}  // namespace vs
