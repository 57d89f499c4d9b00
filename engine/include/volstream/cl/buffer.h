// ClBuffer: a device buffer with its size and an optional host copy, one type for both sides
// (NanoVDB's GridHandle); RAII, with checked upload/download helpers.
#pragma once

#include <CL/cl.h>

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "volstream/cl/handle.h"
#include "volstream/core/status.h"

namespace vs {

class ClContext;

/// How kernels use a buffer (a hint to the driver; CL_MEM_READ_ONLY etc.).
enum class BufferAccess : uint8_t { kReadWrite, kReadOnly, kWriteOnly };

/// Move-only. Transfers go through the context's queue and are timed as "[upload]" and
/// "[download]" in its profiler.
class ClBuffer {
  public:
    ClBuffer() = default;
    ClBuffer(ClBuffer&&) noexcept = default;
    ClBuffer& operator=(ClBuffer&&) noexcept = default;

    /// A device buffer of `bytes`. Refuses 0 bytes and sizes past CL_DEVICE_MAX_MEM_ALLOC_SIZE
    /// (ResourceExhausted) before asking the driver.
    static Result<ClBuffer> create(ClContext& ctx, size_t bytes,
                                   BufferAccess access = BufferAccess::kReadWrite);
    /// A device buffer holding a copy of `bytes` at `data` (blocking upload).
    static Result<ClBuffer> fromHost(ClContext& ctx, const void* data, size_t bytes,
                                     BufferAccess access = BufferAccess::kReadWrite);
    /// A buffer over host memory the caller keeps alive and unchanged while commands use it
    /// (CL_MEM_USE_HOST_PTR): CPU devices read it in place, without a copy; other drivers
    /// copy it on use. Not for memory the host writes while the device may read it.
    static Result<ClBuffer> wrapHost(ClContext& ctx, const void* data, size_t bytes,
                                     BufferAccess access = BufferAccess::kReadOnly);
    template <typename T>
    static Result<ClBuffer> fromVector(ClContext& ctx, const std::vector<T>& v,
                                       BufferAccess access = BufferAccess::kReadWrite) {
        return fromHost(ctx, v.data(), v.size() * sizeof(T), access);
    }

    bool valid() const { return static_cast<bool>(m_mem); }
    cl_mem mem() const { return m_mem.get(); }
    size_t size() const { return m_size; }

    /// Copies `bytes` from host `src` to device offset `offset`; waits until done.
    Status upload(const void* src, size_t bytes, size_t offset = 0);
    /// Enqueues the copy without waiting: `src` must stay untouched until `done` completes (or
    /// until the queue is finished when `done` is null).
    Status uploadAsync(const void* src, size_t bytes, size_t offset = 0, ClEvent* done = nullptr);
    /// Copies `bytes` at device offset `offset` into `dst`; waits until done.
    Status download(void* dst, size_t bytes, size_t offset = 0) const;
    /// Enqueues the read without waiting: `dst` is valid once `done` (or the queue) completes.
    Status downloadAsync(void* dst, size_t bytes, size_t offset = 0, ClEvent* done = nullptr) const;
    /// Sets every byte of the buffer to `value` (clEnqueueFillBuffer; blocking).
    Status fill(uint8_t value);

    // --- The host copy -----------------------------------------------------------------------
    /// Allocates (zeroed) the host copy of size() bytes; no-op if it exists.
    void allocateHost();
    bool hasHost() const { return !m_host.empty(); }
    void releaseHost() { std::vector<std::byte>().swap(m_host); }
    std::span<std::byte> host() { return m_host; }
    template <typename T>
    std::span<T> hostAs() {
        return {reinterpret_cast<T*>(m_host.data()), m_host.size() / sizeof(T)};
    }
    /// Host copy -> device (blocking). Allocates the host copy first if there is none.
    Status toDevice();
    /// Device -> host copy (blocking), allocating it if needed.
    Status toHost();

  private:
    ClBuffer(ClContext* ctx, ClMem mem, size_t size)
        : m_ctx(ctx), m_mem(std::move(mem)), m_size(size) {}
    Status checkRange(const char* call, size_t bytes, size_t offset) const;

    ClContext* m_ctx = nullptr;
    ClMem m_mem;
    size_t m_size = 0;
    std::vector<std::byte> m_host;
};

}  // namespace vs
