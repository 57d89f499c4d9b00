// ClContext: platform/device enumeration, the selection rules, context and profiling queue.
#include "volstream/cl/context.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <cstdlib>

#include "volstream/cl/error.h"

namespace vs {
namespace {

std::string lower(std::string_view s) {
    std::string out(s);
    for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return out;
}

std::string_view trim(std::string_view s) {
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
    return s;
}

bool parseIndex(std::string_view s, int* out) {
    if (s.empty()) return false;
    auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
    return ec == std::errc() && p == s.data() + s.size() && *out >= 0;
}

int autoRank(DeviceKind k) {
    switch (k) {
        case DeviceKind::kGpu:
            return 0;
        case DeviceKind::kCpu:
            return 1;
        default:
            return 2;
    }
}

Result<std::string> platformString(cl_platform_id p, cl_platform_info what, const char* name) {
    size_t size = 0;
    VS_CL_RETURN_IF_ERROR("clGetPlatformInfo", clGetPlatformInfo(p, what, 0, nullptr, &size), name);
    std::string s(size, '\0');
    VS_CL_RETURN_IF_ERROR("clGetPlatformInfo", clGetPlatformInfo(p, what, size, s.data(), nullptr),
                          name);
    while (!s.empty() && s.back() == '\0') s.pop_back();
    return s;
}

Result<std::string> deviceString(cl_device_id d, cl_device_info what, const char* name) {
    size_t size = 0;
    VS_CL_RETURN_IF_ERROR("clGetDeviceInfo", clGetDeviceInfo(d, what, 0, nullptr, &size), name);
    std::string s(size, '\0');
    VS_CL_RETURN_IF_ERROR("clGetDeviceInfo", clGetDeviceInfo(d, what, size, s.data(), nullptr),
                          name);
    while (!s.empty() && s.back() == '\0') s.pop_back();
    return s;
}

template <typename T>
Status deviceValue(cl_device_id d, cl_device_info what, const char* name, T* out) {
    return clCheck(clGetDeviceInfo(d, what, sizeof(T), out, nullptr), "clGetDeviceInfo", name);
}

DeviceKind kindOf(cl_device_type t) {
    if (t & CL_DEVICE_TYPE_GPU) return DeviceKind::kGpu;
    if (t & CL_DEVICE_TYPE_CPU) return DeviceKind::kCpu;
    if (t & CL_DEVICE_TYPE_ACCELERATOR) return DeviceKind::kAccelerator;
    return DeviceKind::kOther;
}

/// "OpenCL C 1.2 PoCL" -> (1, 2).
void parseCVersion(const std::string& s, int* major, int* minor) {
    size_t p = s.find_first_of("0123456789");
    if (p == std::string::npos) return;
    int ma = 0, mi = 0;
    if (std::sscanf(s.c_str() + p, "%d.%d", &ma, &mi) == 2) {
        *major = ma;
        *minor = mi;
    }
}

std::string gib(uint64_t bytes) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.1f GiB", static_cast<double>(bytes) / (1ull << 30));
    return buf;
}

}  // namespace

const char* deviceKindName(DeviceKind kind) {
    switch (kind) {
        case DeviceKind::kGpu:
            return "gpu";
        case DeviceKind::kCpu:
            return "cpu";
        case DeviceKind::kAccelerator:
            return "accelerator";
        case DeviceKind::kOther:
            return "other";
    }
    return "other";
}

Result<DeviceSelector> parseDeviceSelector(std::string_view text) {
    std::string_view t = trim(text);
    DeviceSelector sel;
    if (t.empty()) return sel;
    std::string low = lower(t);
    if (low == "gpu" || low == "cpu" || low == "accelerator") {
        sel.mode = DeviceSelector::Mode::kKind;
        sel.kind = low == "gpu"   ? DeviceKind::kGpu
                   : low == "cpu" ? DeviceKind::kCpu
                                  : DeviceKind::kAccelerator;
        return sel;
    }
    size_t colon = t.find(':');
    bool digitsAndColon = t.find_first_not_of("0123456789: -+") == std::string_view::npos;
    if (colon != std::string_view::npos && digitsAndColon) {
        if (!parseIndex(t.substr(0, colon), &sel.platform) ||
            !parseIndex(t.substr(colon + 1), &sel.device))
            return invalidArgument("VOLSTREAM_CL_DEVICE '" + std::string(t) +
                                   "': expected PLATFORM:DEVICE indices such as 0:1, 'cpu', "
                                   "'gpu' or part of a device name");
        sel.mode = DeviceSelector::Mode::kIndex;
        return sel;
    }
    sel.mode = DeviceSelector::Mode::kName;
    sel.name = low;
    return sel;
}

std::string listDevices(const std::vector<DeviceCandidate>& devices) {
    if (devices.empty()) return "(no devices)";
    std::string out;
    for (const DeviceCandidate& d : devices) {
        if (!out.empty()) out += "; ";
        out += std::to_string(d.platform) + ":" + std::to_string(d.device) + " " +
               deviceKindName(d.kind) + " '" + d.deviceName + "' on '" + d.platformName + "'";
    }
    return out;
}

Result<size_t> chooseDevice(const std::vector<DeviceCandidate>& devices,
                            const DeviceSelector& selector) {
    if (devices.empty()) return notFound("no OpenCL devices on any platform");
    std::vector<size_t> matches;
    for (size_t i = 0; i < devices.size(); ++i) {
        const DeviceCandidate& d = devices[i];
        bool ok = false;
        switch (selector.mode) {
            case DeviceSelector::Mode::kAuto:
                ok = true;
                break;
            case DeviceSelector::Mode::kIndex:
                ok = d.platform == selector.platform && d.device == selector.device;
                break;
            case DeviceSelector::Mode::kKind:
                ok = d.kind == selector.kind;
                break;
            case DeviceSelector::Mode::kName:
                ok = lower(d.deviceName).find(selector.name) != std::string::npos ||
                     lower(d.platformName).find(selector.name) != std::string::npos;
                break;
        }
        if (ok) matches.push_back(i);
    }
    if (matches.empty()) {
        std::string what;
        switch (selector.mode) {
            case DeviceSelector::Mode::kIndex:
                what = std::to_string(selector.platform) + ":" + std::to_string(selector.device);
                break;
            case DeviceSelector::Mode::kKind:
                what = deviceKindName(selector.kind);
                break;
            default:
                what = selector.name;
                break;
        }
        return notFound("VOLSTREAM_CL_DEVICE '" + what +
                        "' matches no OpenCL device; there are: " + listDevices(devices));
    }
    return *std::min_element(matches.begin(), matches.end(), [&](size_t a, size_t b) {
        int ra = autoRank(devices[a].kind), rb = autoRank(devices[b].kind);
        return ra != rb ? ra < rb : a < b;
    });
}

std::string ClDeviceInfo::describe() const {
    std::string driver = driverVersion;
    return deviceName + " (" + deviceKindName(kind) + ", " + platformName + ", " + openclVersion +
           ", driver " + driver + ", " + std::to_string(computeUnits) + " CUs, " +
           gib(globalMemBytes) + ", wg " + std::to_string(maxWorkGroupSize) + ")";
}

ClContext::~ClContext() {
    // Drain the queue before the cache and buffers release objects it may still use.
    if (m_queue) clFinish(m_queue.get());
    m_profiler.reset();
    m_programs.reset();
}

Result<std::unique_ptr<ClContext>> ClContext::create(const ClContextOptions& options) {
    std::string selText;
    if (options.device) {
        selText = *options.device;
    } else if (const char* env = std::getenv("VOLSTREAM_CL_DEVICE")) {
        selText = env;
    }
    VS_ASSIGN_OR_RETURN(DeviceSelector selector, parseDeviceSelector(selText));

    cl_uint numPlatforms = 0;
    cl_int err = clGetPlatformIDs(0, nullptr, &numPlatforms);
    // The ICD loader says CL_PLATFORM_NOT_FOUND_KHR (-1001) when no ICD is installed.
    if (err == -1001 || (err == CL_SUCCESS && numPlatforms == 0))
        return Status(StatusCode::kOpenCL, kNoOpenClPlatformHint);
    VS_CL_RETURN_IF_ERROR("clGetPlatformIDs", err, "");
    std::vector<cl_platform_id> platforms(numPlatforms);
    VS_CL_RETURN_IF_ERROR("clGetPlatformIDs",
                          clGetPlatformIDs(numPlatforms, platforms.data(), nullptr), "");

    std::vector<DeviceCandidate> candidates;
    std::vector<cl_device_id> ids;
    for (cl_uint p = 0; p < numPlatforms; ++p) {
        VS_ASSIGN_OR_RETURN(std::string pname,
                            platformString(platforms[p], CL_PLATFORM_NAME, "CL_PLATFORM_NAME"));
        cl_uint n = 0;
        err = clGetDeviceIDs(platforms[p], CL_DEVICE_TYPE_ALL, 0, nullptr, &n);
        if (err == CL_DEVICE_NOT_FOUND || n == 0) continue;  // a platform without devices
        VS_CL_RETURN_IF_ERROR("clGetDeviceIDs", err, pname);
        std::vector<cl_device_id> devs(n);
        VS_CL_RETURN_IF_ERROR(
            "clGetDeviceIDs",
            clGetDeviceIDs(platforms[p], CL_DEVICE_TYPE_ALL, n, devs.data(), nullptr), pname);
        for (cl_uint d = 0; d < n; ++d) {
            DeviceCandidate c;
            c.platform = static_cast<int>(p);
            c.device = static_cast<int>(d);
            c.platformName = pname;
            VS_ASSIGN_OR_RETURN(c.deviceName,
                                deviceString(devs[d], CL_DEVICE_NAME, "CL_DEVICE_NAME"));
            cl_device_type type = 0;
            VS_RETURN_IF_ERROR(deviceValue(devs[d], CL_DEVICE_TYPE, "CL_DEVICE_TYPE", &type));
            c.kind = kindOf(type);
            candidates.push_back(std::move(c));
            ids.push_back(devs[d]);
        }
    }
    if (candidates.empty())
        return Status(
            StatusCode::kOpenCL,
            std::string("OpenCL platforms exist but have no devices; ") + kNoOpenClPlatformHint);
    VS_ASSIGN_OR_RETURN(size_t chosen, chooseDevice(candidates, selector));

    std::unique_ptr<ClContext> ctx(new ClContext());
    cl_device_id dev = ids[chosen];
    ctx->m_device = dev;
    ClDeviceInfo& info = ctx->m_info;
    info.platformIndex = candidates[chosen].platform;
    info.deviceIndex = candidates[chosen].device;
    info.platformName = candidates[chosen].platformName;
    info.deviceName = candidates[chosen].deviceName;
    info.kind = candidates[chosen].kind;
    cl_platform_id platform = platforms[static_cast<size_t>(info.platformIndex)];
    VS_ASSIGN_OR_RETURN(info.platformVersion,
                        platformString(platform, CL_PLATFORM_VERSION, "CL_PLATFORM_VERSION"));
    VS_ASSIGN_OR_RETURN(info.vendor, deviceString(dev, CL_DEVICE_VENDOR, "CL_DEVICE_VENDOR"));
    VS_ASSIGN_OR_RETURN(info.driverVersion,
                        deviceString(dev, CL_DRIVER_VERSION, "CL_DRIVER_VERSION"));
    VS_ASSIGN_OR_RETURN(info.openclVersion,
                        deviceString(dev, CL_DEVICE_VERSION, "CL_DEVICE_VERSION"));
    VS_ASSIGN_OR_RETURN(info.openclCVersion, deviceString(dev, CL_DEVICE_OPENCL_C_VERSION,
                                                          "CL_DEVICE_OPENCL_C_VERSION"));
    parseCVersion(info.openclCVersion, &info.openclCMajor, &info.openclCMinor);
    cl_uint cus = 0;
    cl_ulong global = 0, local = 0, maxAlloc = 0, constant = 0;
    VS_RETURN_IF_ERROR(
        deviceValue(dev, CL_DEVICE_MAX_COMPUTE_UNITS, "CL_DEVICE_MAX_COMPUTE_UNITS", &cus));
    VS_RETURN_IF_ERROR(deviceValue(dev, CL_DEVICE_MAX_WORK_GROUP_SIZE,
                                   "CL_DEVICE_MAX_WORK_GROUP_SIZE", &info.maxWorkGroupSize));
    VS_RETURN_IF_ERROR(
        deviceValue(dev, CL_DEVICE_GLOBAL_MEM_SIZE, "CL_DEVICE_GLOBAL_MEM_SIZE", &global));
    VS_RETURN_IF_ERROR(
        deviceValue(dev, CL_DEVICE_LOCAL_MEM_SIZE, "CL_DEVICE_LOCAL_MEM_SIZE", &local));
    VS_RETURN_IF_ERROR(
        deviceValue(dev, CL_DEVICE_MAX_MEM_ALLOC_SIZE, "CL_DEVICE_MAX_MEM_ALLOC_SIZE", &maxAlloc));
    VS_RETURN_IF_ERROR(deviceValue(dev, CL_DEVICE_MAX_CONSTANT_BUFFER_SIZE,
                                   "CL_DEVICE_MAX_CONSTANT_BUFFER_SIZE", &constant));
    info.computeUnits = cus;
    info.globalMemBytes = global;
    info.localMemBytes = local;
    info.maxAllocBytes = maxAlloc;
    info.constantMemBytes = constant;

    // Everything volstream builds is OpenCL C 1.2 (local atomics, printf-free); 1.1 devices would
    // fail in confusing ways at build time, so refuse them here.
    if (info.openclCMajor == 1 && info.openclCMinor < 2)
        return unsupported("OpenCL device '" + info.deviceName + "' supports only " +
                           info.openclCVersion + "; volstream needs OpenCL C 1.2");

    cl_context_properties props[] = {CL_CONTEXT_PLATFORM,
                                     reinterpret_cast<cl_context_properties>(platform), 0};
    ClHandle<cl_context> context(clCreateContext(props, 1, &dev, nullptr, nullptr, &err));
    VS_CL_RETURN_IF_ERROR("clCreateContext", err, info.deviceName);
    ClHandle<cl_command_queue> queue(
        clCreateCommandQueue(context.get(), dev, CL_QUEUE_PROFILING_ENABLE, &err));
    VS_CL_RETURN_IF_ERROR("clCreateCommandQueue", err, info.deviceName);
    ctx->m_context = std::move(context);
    ctx->m_queue = std::move(queue);

    KernelSources sources =
        options.kernelDir ? KernelSources(*options.kernelDir) : KernelSources::fromEnvironment();
    // -cl-std pins the language to 1.2 even on 2.0+ drivers, so a kernel that builds here
    // builds on any 1.2 device (and work-groups must be uniform, as 1.2 requires).
    ctx->m_programs = std::make_unique<ProgramCache>(ctx->m_context.get(), dev, info.driverVersion,
                                                     std::move(sources), "-cl-std=CL1.2");
    return ctx;
}

Status ClContext::finish() {
    VS_CL_RETURN_IF_ERROR("clFinish", clFinish(m_queue.get()), m_info.deviceName);
    return m_profiler.collect(true);
}

}  // namespace vs
