// ClBuffer: checked device allocation and transfers, timed through the context's profiler.
#include "volstream/cl/buffer.h"

#include <string>

#include "volstream/cl/context.h"
#include "volstream/cl/error.h"

namespace vs {
namespace {

cl_mem_flags flagsOf(BufferAccess a) {
    switch (a) {
        case BufferAccess::kReadOnly:
            return CL_MEM_READ_ONLY;
        case BufferAccess::kWriteOnly:
            return CL_MEM_WRITE_ONLY;
        case BufferAccess::kReadWrite:
            break;
    }
    return CL_MEM_READ_WRITE;
}

std::string bytesText(size_t n) { return std::to_string(n) + " bytes"; }

}  // namespace

Result<ClBuffer> ClBuffer::create(ClContext& ctx, size_t bytes, BufferAccess access) {
    if (bytes == 0) return invalidArgument("device buffer of 0 bytes requested");
    if (bytes > ctx.info().maxAllocBytes)
        return resourceExhausted("device buffer of " + bytesText(bytes) + " exceeds the largest " +
                                 "allocation of " + ctx.info().deviceName + " (" +
                                 bytesText(ctx.info().maxAllocBytes) +
                                 ", CL_DEVICE_MAX_MEM_ALLOC_SIZE)");
    cl_int err = CL_SUCCESS;
    ClMem mem(clCreateBuffer(ctx.context(), flagsOf(access), bytes, nullptr, &err));
    VS_CL_RETURN_IF_ERROR("clCreateBuffer", err, bytesText(bytes));
    return ClBuffer(&ctx, std::move(mem), bytes);
}

Result<ClBuffer> ClBuffer::wrapHost(ClContext& ctx, const void* data, size_t bytes,
                                    BufferAccess access) {
    if (bytes == 0 || data == nullptr)
        return invalidArgument("host-memory buffer of 0 bytes or at null requested");
    if (bytes > ctx.info().maxAllocBytes)
        return resourceExhausted("host-memory buffer of " + bytesText(bytes) +
                                 " exceeds the largest allocation of " + ctx.info().deviceName +
                                 " (" + bytesText(ctx.info().maxAllocBytes) +
                                 ", CL_DEVICE_MAX_MEM_ALLOC_SIZE)");
    cl_int err = CL_SUCCESS;
    // OpenCL takes a void*; a read-only buffer is never written through it.
    ClMem mem(clCreateBuffer(ctx.context(), flagsOf(access) | CL_MEM_USE_HOST_PTR, bytes,
                             const_cast<void*>(data), &err));
    VS_CL_RETURN_IF_ERROR("clCreateBuffer", err, "host memory, " + bytesText(bytes));
    return ClBuffer(&ctx, std::move(mem), bytes);
}

Result<ClBuffer> ClBuffer::fromHost(ClContext& ctx, const void* data, size_t bytes,
                                    BufferAccess access) {
    VS_ASSIGN_OR_RETURN(ClBuffer b, create(ctx, bytes, access));
    VS_RETURN_IF_ERROR(b.upload(data, bytes));
    return b;
}

Status ClBuffer::checkRange(const char* call, size_t bytes, size_t offset) const {
    if (!valid()) return invalidArgument(std::string(call) + ": buffer was never created");
    if (offset > m_size || bytes > m_size - offset)
        return outOfRange(std::string(call) + ": " + bytesText(bytes) + " at offset " +
                          std::to_string(offset) + " past the end of a " + bytesText(m_size) +
                          " buffer");
    return Status();
}

Status ClBuffer::uploadAsync(const void* src, size_t bytes, size_t offset, ClEvent* done) {
    VS_RETURN_IF_ERROR(checkRange("clEnqueueWriteBuffer", bytes, offset));
    if (bytes == 0) return Status();
    ClEvent ev;
    VS_CL_RETURN_IF_ERROR("clEnqueueWriteBuffer",
                          clEnqueueWriteBuffer(m_ctx->queue(), m_mem.get(), CL_FALSE, offset, bytes,
                                               src, 0, nullptr, ev.out()),
                          bytesText(bytes));
    if (done) *done = ev;
    m_ctx->profiler().record("[upload]", std::move(ev));
    return Status();
}

Status ClBuffer::upload(const void* src, size_t bytes, size_t offset) {
    ClEvent ev;
    VS_RETURN_IF_ERROR(uploadAsync(src, bytes, offset, &ev));
    if (!ev) return Status();
    cl_event e = ev.get();
    return clCheck(clWaitForEvents(1, &e), "clWaitForEvents", "upload of " + bytesText(bytes));
}

Status ClBuffer::downloadAsync(void* dst, size_t bytes, size_t offset, ClEvent* done) const {
    VS_RETURN_IF_ERROR(checkRange("clEnqueueReadBuffer", bytes, offset));
    if (bytes == 0) return Status();
    ClEvent ev;
    VS_CL_RETURN_IF_ERROR("clEnqueueReadBuffer",
                          clEnqueueReadBuffer(m_ctx->queue(), m_mem.get(), CL_FALSE, offset, bytes,
                                              dst, 0, nullptr, ev.out()),
                          bytesText(bytes));
    if (done) *done = ev;
    m_ctx->profiler().record("[download]", std::move(ev));
    return Status();
}

Status ClBuffer::download(void* dst, size_t bytes, size_t offset) const {
    ClEvent ev;
    VS_RETURN_IF_ERROR(downloadAsync(dst, bytes, offset, &ev));
    if (!ev) return Status();
    cl_event e = ev.get();
    return clCheck(clWaitForEvents(1, &e), "clWaitForEvents", "download of " + bytesText(bytes));
}

Status ClBuffer::fill(uint8_t value) {
    VS_RETURN_IF_ERROR(checkRange("clEnqueueFillBuffer", m_size, 0));
    ClEvent ev;
    VS_CL_RETURN_IF_ERROR("clEnqueueFillBuffer",
                          clEnqueueFillBuffer(m_ctx->queue(), m_mem.get(), &value, 1, 0, m_size, 0,
                                              nullptr, ev.out()),
                          bytesText(m_size));
    cl_event e = ev.get();
    return clCheck(clWaitForEvents(1, &e), "clWaitForEvents", "fill of " + bytesText(m_size));
}

void ClBuffer::allocateHost() {
    if (m_host.size() != m_size) m_host.assign(m_size, std::byte{0});
}

Status ClBuffer::toDevice() {
    allocateHost();
    return upload(m_host.data(), m_size);
}

Status ClBuffer::toHost() {
    allocateHost();
    return download(m_host.data(), m_size);
}

}  // namespace vs
