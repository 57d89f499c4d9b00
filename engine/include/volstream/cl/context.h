// ClContext: the chosen OpenCL device with its context, profiling in-order queue, program cache
// and kernel profiler; plus the pure device-selection rules (GPU, else CPU, else any;
// $VOLSTREAM_CL_DEVICE overrides).
#pragma once

#include <CL/cl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "volstream/cl/handle.h"
#include "volstream/cl/kernel_source.h"
#include "volstream/cl/profiler.h"
#include "volstream/cl/program_cache.h"
#include "volstream/core/status.h"

namespace vs {

enum class DeviceKind : uint8_t { kGpu, kCpu, kAccelerator, kOther };
const char* deviceKindName(DeviceKind kind);  ///< "gpu", "cpu", "accelerator", "other"

/// One device as seen by selection: its indices and names (no OpenCL handles, so that the
/// selection rules are testable without a device).
struct DeviceCandidate {
    int platform = 0;
    int device = 0;  ///< index within its platform
    std::string platformName;
    std::string deviceName;
    DeviceKind kind = DeviceKind::kOther;
};

/// A parsed $VOLSTREAM_CL_DEVICE value.
struct DeviceSelector {
    enum class Mode : uint8_t {
        kAuto,   ///< "" : GPU if present, else CPU, else the first device
        kIndex,  ///< "P:D": platform P, device D
        kKind,   ///< "gpu", "cpu", "accelerator" (case-insensitive)
        kName,   ///< anything else: case-insensitive substring of the platform or device name
    };
    Mode mode = Mode::kAuto;
    int platform = 0;
    int device = 0;
    DeviceKind kind = DeviceKind::kGpu;
    std::string name;
};

/// Parses a selector; surrounding spaces are ignored. InvalidArgument for malformed indices
/// ("1:", "-1:0", "1:2:3"); text with letters is a name.
Result<DeviceSelector> parseDeviceSelector(std::string_view text);

/// The index into `devices` that `selector` picks. Among several matches the auto order wins
/// (GPU, CPU, other), then enumeration order. NotFound lists the devices there are.
Result<size_t> chooseDevice(const std::vector<DeviceCandidate>& devices,
                            const DeviceSelector& selector);

/// "0:0 cpu 'pthread-...' on 'Portable Computing Language'; 1:0 gpu ..." for messages.
std::string listDevices(const std::vector<DeviceCandidate>& devices);

/// What the chosen device is, for reports and for sizing launches and buffers.
struct ClDeviceInfo {
    int platformIndex = 0;
    int deviceIndex = 0;
    std::string platformName;
    std::string platformVersion;
    std::string deviceName;
    std::string vendor;
    std::string driverVersion;   ///< CL_DRIVER_VERSION
    std::string openclVersion;   ///< CL_DEVICE_VERSION, "OpenCL 3.0 PoCL ..."
    std::string openclCVersion;  ///< CL_DEVICE_OPENCL_C_VERSION
    DeviceKind kind = DeviceKind::kOther;
    uint32_t computeUnits = 0;
    size_t maxWorkGroupSize = 0;
    uint64_t globalMemBytes = 0;
    uint64_t localMemBytes = 0;
    uint64_t maxAllocBytes = 0;     ///< CL_DEVICE_MAX_MEM_ALLOC_SIZE: the largest single buffer
    uint64_t constantMemBytes = 0;  ///< CL_DEVICE_MAX_CONSTANT_BUFFER_SIZE
    int openclCMajor = 1;
    int openclCMinor = 0;

    /// One line: "pthread-skylake (cpu, Portable Computing Language, OpenCL 3.0 PoCL, driver
    /// 3.1, 2 CUs, 21.5 GiB, wg 4096)".
    std::string describe() const;
};

/// How to open a context; unset fields come from the environment.
struct ClContextOptions {
    /// Device selector text (see DeviceSelector); unset: $VOLSTREAM_CL_DEVICE, else auto.
    std::optional<std::string> device;
    /// Kernel source directory; unset: $VOLSTREAM_KERNEL_DIR, else embedded; "" forces embedded.
    std::optional<std::string> kernelDir;
};

/// One device, its context and one in-order queue with profiling enabled. Not copyable or
/// movable (the cache and buffers refer to it). OpenCL calls are thread-safe, and so are the
/// cache and profiler; commands from several threads interleave on the one queue.
class ClContext {
  public:
    /// Enumerates platforms and devices, picks one, creates the context and queue. Fails with
    /// a message naming the ICD packages to install when there is no OpenCL platform.
    static Result<std::unique_ptr<ClContext>> create(const ClContextOptions& options = {});
    ~ClContext();
    ClContext(const ClContext&) = delete;
    ClContext& operator=(const ClContext&) = delete;

    const ClDeviceInfo& info() const { return m_info; }
    cl_context context() const { return m_context.get(); }
    cl_command_queue queue() const { return m_queue.get(); }
    cl_device_id device() const { return m_device; }

    ProgramCache& programs() { return *m_programs; }
    KernelProfiler& profiler() { return m_profiler; }
    const KernelSources& sources() const { return m_programs->sources(); }

    /// clFinish, then folds all profiling events into the totals.
    Status finish();

  private:
    ClContext() = default;

    ClDeviceInfo m_info;
    cl_device_id m_device = nullptr;
    ClHandle<cl_context> m_context;
    ClHandle<cl_command_queue> m_queue;
    std::unique_ptr<ProgramCache> m_programs;
    KernelProfiler m_profiler;
};

/// The ICD hint of the no-platform error (also for apps that print their own).
inline constexpr const char* kNoOpenClPlatformHint =
    "no OpenCL platform found: install an OpenCL ICD (Debian/Ubuntu: apt install "
    "pocl-opencl-icd ocl-icd-libopencl1 for the CPU, or your GPU vendor's ICD, e.g. "
    "nvidia-opencl-icd, intel-opencl-icd, mesa-opencl-icd)";

}  // namespace vs
