// ProgramCache: one clBuildProgram per key, build logs in the failure Status, cached kernels.
#include "volstream/cl/program_cache.h"

#include <vector>

#include "volstream/cl/error.h"

namespace vs {
namespace {

uint64_t fnv1a(std::string_view s) {
    uint64_t h = 1469598103934665603ull;
    for (unsigned char c : s) {
        h ^= c;
        h *= 1099511628211ull;
    }
    return h == 0 ? 1 : h;  // 0 marks programs loaded by file name
}

std::string joinOptions(const std::string& base, std::string_view extra) {
    if (base.empty()) return std::string(extra);
    if (extra.empty()) return base;
    return base + " " + std::string(extra);
}

std::string buildLog(cl_program program, cl_device_id device) {
    size_t size = 0;
    if (clGetProgramBuildInfo(program, device, CL_PROGRAM_BUILD_LOG, 0, nullptr, &size) !=
            CL_SUCCESS ||
        size == 0)
        return "(no build log)";
    std::string log(size, '\0');
    if (clGetProgramBuildInfo(program, device, CL_PROGRAM_BUILD_LOG, size, log.data(), nullptr) !=
        CL_SUCCESS)
        return "(build log unavailable)";
    while (!log.empty() && (log.back() == '\0' || log.back() == '\n' || log.back() == ' '))
        log.pop_back();
    return log.empty() ? "(empty build log)" : log;
}

}  // namespace

std::string programBaseName(std::string_view name) {
    if (name.size() > 3 && name.substr(name.size() - 3) == ".cl")
        return std::string(name.substr(0, name.size() - 3));
    return std::string(name);
}

ProgramCache::ProgramCache(cl_context context, cl_device_id device, std::string driverVersion,
                           KernelSources sources, std::string baseOptions)
    : m_context(context),
      m_device(device),
      m_driverVersion(std::move(driverVersion)),
      m_sources(std::move(sources)),
      m_baseOptions(std::move(baseOptions)) {}

ProgramKey ProgramCache::makeKey(std::string_view name, std::string_view options,
                                 uint64_t hash) const {
    return ProgramKey{programBaseName(name), joinOptions(m_baseOptions, options),
                      reinterpret_cast<uintptr_t>(m_device), m_driverVersion, hash};
}

Status ProgramCache::build(Entry& e, const ProgramKey& key, const std::string* source) {
    std::string loaded;
    if (!source) {
        VS_ASSIGN_OR_RETURN(loaded, m_sources.load(key.name + ".cl"));
    } else {
        VS_ASSIGN_OR_RETURN(loaded, m_sources.resolveIncludes(key.name + ".cl", *source));
    }
    source = &loaded;
    const char* text = source->c_str();
    size_t length = source->size();
    cl_int err = CL_SUCCESS;
    ClHandle<cl_program> program(clCreateProgramWithSource(m_context, 1, &text, &length, &err));
    VS_CL_RETURN_IF_ERROR("clCreateProgramWithSource", err, key.name);
    err = clBuildProgram(program.get(), 1, &m_device, key.options.c_str(), nullptr, nullptr);
    if (err != CL_SUCCESS) {
        Status s = clError("clBuildProgram", err, key.name);
        // The log is what a person needs; the options explain many failures by themselves.
        return Status(s.code(), s.message() + " (options '" + key.options + "', sources from " +
                                    m_sources.describe() + "); build log:\n" +
                                    buildLog(program.get(), m_device));
    }
    e.program = std::move(program);
    return Status();
}

Result<ProgramCache::Entry*> ProgramCache::entry(const ProgramKey& key, const std::string* source) {
    Entry* e = nullptr;
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        auto& slot = m_entries[key];
        if (!slot) slot = std::make_unique<Entry>();
        e = slot.get();
    }
    std::lock_guard<std::mutex> buildLock(e->mutex);
    if (e->program) {
        std::lock_guard<std::mutex> lock(m_mutex);
        ++m_stats.hits;
        return e;
    }
    Status s = build(*e, key, source);
    std::lock_guard<std::mutex> lock(m_mutex);
    if (!s.ok()) {
        ++m_stats.failedBuilds;
        return s;
    }
    ++m_stats.builds;
    return e;
}

Result<cl_program> ProgramCache::program(std::string_view name, std::string_view options) {
    VS_ASSIGN_OR_RETURN(Entry * e, entry(makeKey(name, options, 0), nullptr));
    return e->program.get();
}

Result<cl_program> ProgramCache::programFromSource(std::string_view name, std::string_view source,
                                                   std::string_view options) {
    std::string text(source);
    VS_ASSIGN_OR_RETURN(Entry * e, entry(makeKey(name, options, fnv1a(text)), &text));
    return e->program.get();
}

Result<ClKernel*> ProgramCache::kernelOf(Entry& e, std::string_view programName,
                                         std::string_view kernel) {
    // The entry's build mutex also guards its kernel map (builds are rare; lookups are short).
    std::lock_guard<std::mutex> lock(e.mutex);
    auto it = e.kernels.find(kernel);
    if (it != e.kernels.end()) return it->second.get();
    std::string kname(kernel);
    std::string what = kname + " in " + std::string(programName);
    cl_int err = CL_SUCCESS;
    ClHandle<cl_kernel> k(clCreateKernel(e.program.get(), kname.c_str(), &err));
    VS_CL_RETURN_IF_ERROR("clCreateKernel", err, what);
    size_t wg = 0, multiple = 1;
    VS_CL_RETURN_IF_ERROR("clGetKernelWorkGroupInfo",
                          clGetKernelWorkGroupInfo(k.get(), m_device, CL_KERNEL_WORK_GROUP_SIZE,
                                                   sizeof(wg), &wg, nullptr),
                          what);
    VS_CL_RETURN_IF_ERROR(
        "clGetKernelWorkGroupInfo",
        clGetKernelWorkGroupInfo(k.get(), m_device, CL_KERNEL_PREFERRED_WORK_GROUP_SIZE_MULTIPLE,
                                 sizeof(multiple), &multiple, nullptr),
        what);
    auto owned = std::make_unique<ClKernel>(kname, std::move(k), wg, multiple);
    ClKernel* raw = owned.get();
    e.kernels.emplace(kname, std::move(owned));
    {
        std::lock_guard<std::mutex> statsLock(m_mutex);
        ++m_stats.kernelsCreated;
    }
    return raw;
}

Result<ClKernel*> ProgramCache::kernel(std::string_view program, std::string_view kernel,
                                       std::string_view options) {
    VS_ASSIGN_OR_RETURN(Entry * e, entry(makeKey(program, options, 0), nullptr));
    return kernelOf(*e, programBaseName(program), kernel);
}

Result<ClKernel*> ProgramCache::kernelFromSource(std::string_view programName,
                                                 std::string_view source, std::string_view kernel,
                                                 std::string_view options) {
    std::string text(source);
    VS_ASSIGN_OR_RETURN(Entry * e, entry(makeKey(programName, options, fnv1a(text)), &text));
    return kernelOf(*e, programName, kernel);
}

ProgramCacheStats ProgramCache::stats() const {
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_stats;
}

}  // namespace vs
