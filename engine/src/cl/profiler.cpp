// KernelProfiler: folds OpenCL profiling events into per-kernel totals and prints the table.
#include "volstream/cl/profiler.h"

#include <algorithm>
#include <cstdio>

#include "volstream/cl/error.h"

namespace vs {
namespace {
// Events are folded in batches: keeping thousands pending would hold driver memory.
constexpr size_t kFoldThreshold = 256;
}  // namespace

void KernelProfiler::record(std::string_view name, ClEvent event) {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_pending.push_back({std::string(name), std::move(event)});
    if (m_pending.size() < kFoldThreshold) return;
    // Fold what has finished; errors surface on the next collect() of that event.
    auto it = std::remove_if(m_pending.begin(), m_pending.end(), [&](Pending& p) {
        cl_int st = CL_QUEUED;
        if (clGetEventInfo(p.event.get(), CL_EVENT_COMMAND_EXECUTION_STATUS, sizeof(st), &st,
                           nullptr) != CL_SUCCESS ||
            st != CL_COMPLETE)
            return false;
        return foldLocked(p).ok();
    });
    m_pending.erase(it, m_pending.end());
}

Status KernelProfiler::foldLocked(Pending& p) {
    cl_int st = CL_QUEUED;
    VS_CL_RETURN_IF_ERROR(
        "clGetEventInfo",
        clGetEventInfo(p.event.get(), CL_EVENT_COMMAND_EXECUTION_STATUS, sizeof(st), &st, nullptr),
        p.name);
    if (st < 0) return clError("command execution", st, p.name);
    cl_ulong start = 0, end = 0;
    VS_CL_RETURN_IF_ERROR("clGetEventProfilingInfo",
                          clGetEventProfilingInfo(p.event.get(), CL_PROFILING_COMMAND_START,
                                                  sizeof(start), &start, nullptr),
                          p.name);
    VS_CL_RETURN_IF_ERROR("clGetEventProfilingInfo",
                          clGetEventProfilingInfo(p.event.get(), CL_PROFILING_COMMAND_END,
                                                  sizeof(end), &end, nullptr),
                          p.name);
    double ms = end > start ? static_cast<double>(end - start) * 1e-6 : 0.0;
    auto it = m_totals.find(p.name);
    if (it == m_totals.end()) it = m_totals.emplace(p.name, KernelTiming{p.name}).first;
    it->second.launches += 1;
    it->second.deviceMs += ms;
    it->second.maxMs = std::max(it->second.maxMs, ms);
    return Status();
}

Status KernelProfiler::collect(bool wait) {
    std::lock_guard<std::mutex> lock(m_mutex);
    Status first;
    std::vector<Pending> keep;
    for (Pending& p : m_pending) {
        if (wait) {
            cl_event e = p.event.get();
            cl_int err = clWaitForEvents(1, &e);
            // A failed command makes clWaitForEvents fail; foldLocked names the real status.
            if (err != CL_SUCCESS && err != CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST) {
                if (first.ok()) first = clError("clWaitForEvents", err, p.name);
                continue;
            }
        } else {
            cl_int st = CL_QUEUED;
            cl_int err = clGetEventInfo(p.event.get(), CL_EVENT_COMMAND_EXECUTION_STATUS,
                                        sizeof(st), &st, nullptr);
            if (err == CL_SUCCESS && st > CL_COMPLETE) {  // queued, submitted or running
                keep.push_back(std::move(p));
                continue;
            }
        }
        Status s = foldLocked(p);
        if (!s.ok() && first.ok()) first = s;
    }
    m_pending = std::move(keep);
    return first;
}

Result<std::vector<KernelTiming>> KernelProfiler::timings() {
    VS_RETURN_IF_ERROR(collect(true));
    std::lock_guard<std::mutex> lock(m_mutex);
    std::vector<KernelTiming> out;
    for (const auto& [name, t] : m_totals) out.push_back(t);
    std::stable_sort(out.begin(), out.end(), [](const KernelTiming& a, const KernelTiming& b) {
        return a.deviceMs > b.deviceMs;
    });
    return out;
}

Result<KernelTiming> KernelProfiler::timing(std::string_view name) {
    VS_RETURN_IF_ERROR(collect(true));
    std::lock_guard<std::mutex> lock(m_mutex);
    auto it = m_totals.find(name);
    if (it == m_totals.end()) return KernelTiming{std::string(name)};
    return it->second;
}

void KernelProfiler::reset() {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_pending.clear();
    m_totals.clear();
}

size_t KernelProfiler::pendingCount() const {
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_pending.size();
}

std::string formatTimingReport(const std::vector<KernelTiming>& timings) {
    double total = 0.0;
    size_t width = 6;
    for (const KernelTiming& t : timings) {
        total += t.deviceMs;
        width = std::max(width, t.name.size());
    }
    std::string out;
    char line[512];
    std::snprintf(line, sizeof(line), "%-*s %10s %12s %10s %10s %6s\n", static_cast<int>(width),
                  "kernel", "launches", "total ms", "mean ms", "max ms", "%");
    out += line;
    for (const KernelTiming& t : timings) {
        double mean = t.launches ? t.deviceMs / static_cast<double>(t.launches) : 0.0;
        double share = total > 0 ? 100.0 * t.deviceMs / total : 0.0;
        std::snprintf(line, sizeof(line), "%-*s %10llu %12.3f %10.3f %10.3f %6.1f\n",
                      static_cast<int>(width), t.name.c_str(),
                      static_cast<unsigned long long>(t.launches), t.deviceMs, mean, t.maxMs,
                      share);
        out += line;
    }
    return out;
}

}  // namespace vs
