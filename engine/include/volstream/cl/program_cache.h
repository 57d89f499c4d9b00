// ProgramCache: builds each OpenCL program once per (name, options, device, driver version) and
// keeps the kernels created from it, so callers ask by name and never rebuild.
#pragma once

#include <CL/cl.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <tuple>

#include "volstream/cl/handle.h"
#include "volstream/cl/kernel_source.h"
#include "volstream/core/status.h"

namespace vs {

/// What identifies one build. The device and driver version are part of it (Boost.Compute's
/// program_cache forgets the driver, and a driver update changes the binary); sourceHash tells
/// programs given as text apart (0 for programs loaded by file name).
struct ProgramKey {
    std::string name;
    std::string options;
    uintptr_t device = 0;
    std::string driverVersion;
    uint64_t sourceHash = 0;

    friend bool operator<(const ProgramKey& a, const ProgramKey& b) {
        return std::tie(a.name, a.options, a.device, a.driverVersion, a.sourceHash) <
               std::tie(b.name, b.options, b.device, b.driverVersion, b.sourceHash);
    }
};

/// A kernel object owned by the cache. OpenCL kernels keep their arguments as state, so whoever
/// sets arguments and enqueues holds argMutex() meanwhile (launch() does).
class ClKernel {
  public:
    ClKernel(std::string name, ClHandle<cl_kernel> kernel, size_t workGroupSize,
             size_t preferredMultiple)
        : m_name(std::move(name)),
          m_kernel(std::move(kernel)),
          m_workGroupSize(workGroupSize),
          m_preferredMultiple(preferredMultiple) {}

    const std::string& name() const { return m_name; }
    cl_kernel get() const { return m_kernel.get(); }
    /// CL_KERNEL_WORK_GROUP_SIZE: the largest local size this kernel can launch with.
    size_t workGroupSize() const { return m_workGroupSize; }
    /// CL_KERNEL_PREFERRED_WORK_GROUP_SIZE_MULTIPLE (warp / SIMD width hint).
    size_t preferredMultiple() const { return m_preferredMultiple; }
    std::mutex& argMutex() { return m_argMutex; }

  private:
    std::string m_name;
    ClHandle<cl_kernel> m_kernel;
    size_t m_workGroupSize;
    size_t m_preferredMultiple;
    std::mutex m_argMutex;
};

/// Counters for reports ("kernels_built") and tests.
struct ProgramCacheStats {
    uint64_t builds = 0;          ///< successful clBuildProgram calls
    uint64_t failedBuilds = 0;    ///< builds that failed (not cached: the next request retries)
    uint64_t hits = 0;            ///< requests served without building
    uint64_t kernelsCreated = 0;  ///< clCreateKernel calls
};

/// Thread-safe. Different programs build concurrently; concurrent requests for one program wait
/// for a single build. Returned cl_program / ClKernel* stay valid while the cache lives.
class ProgramCache {
  public:
    /// `baseOptions` go before every caller's options (e.g. "-cl-std=CL1.2").
    ProgramCache(cl_context context, cl_device_id device, std::string driverVersion,
                 KernelSources sources, std::string baseOptions);
    ProgramCache(const ProgramCache&) = delete;
    ProgramCache& operator=(const ProgramCache&) = delete;

    /// The program built from file `name` ("brick_stats" or "brick_stats.cl") of the sources.
    Result<cl_program> program(std::string_view name, std::string_view options = {});
    /// A program from source text (tests, generated code); `name` labels messages and the key.
    /// Its `#include "shared/x.h"` lines are resolved from the sources like a file's.
    Result<cl_program> programFromSource(std::string_view name, std::string_view source,
                                         std::string_view options = {});

    /// Kernel `kernel` of program file `program`, created once and cached.
    Result<ClKernel*> kernel(std::string_view program, std::string_view kernel,
                             std::string_view options = {});
    /// Kernel `kernel` of a program given as source text.
    Result<ClKernel*> kernelFromSource(std::string_view programName, std::string_view source,
                                       std::string_view kernel, std::string_view options = {});

    ProgramCacheStats stats() const;
    const KernelSources& sources() const { return m_sources; }
    const std::string& baseOptions() const { return m_baseOptions; }

  private:
    struct Entry {
        std::mutex mutex;  // held while building
        ClHandle<cl_program> program;
        std::map<std::string, std::unique_ptr<ClKernel>, std::less<>> kernels;
    };

    ProgramKey makeKey(std::string_view name, std::string_view options, uint64_t hash) const;
    /// Finds or builds; `source` is null for file programs (loaded only on a miss).
    Result<Entry*> entry(const ProgramKey& key, const std::string* source);
    Status build(Entry& e, const ProgramKey& key, const std::string* source);
    Result<ClKernel*> kernelOf(Entry& e, std::string_view programName, std::string_view kernel);

    cl_context m_context;
    cl_device_id m_device;
    std::string m_driverVersion;
    KernelSources m_sources;
    std::string m_baseOptions;

    mutable std::mutex m_mutex;  // guards m_entries and the counters
    std::map<ProgramKey, std::unique_ptr<Entry>> m_entries;
    ProgramCacheStats m_stats;
};

/// "brick_stats.cl" -> "brick_stats"; names without .cl are returned as they are.
std::string programBaseName(std::string_view name);

}  // namespace vs
