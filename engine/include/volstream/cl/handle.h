// ClHandle<T>: an owning, move-only reference to an OpenCL object (released on destruction).
#pragma once

#include <CL/cl.h>

#include <utility>

namespace vs {

namespace detail {
template <typename T>
struct ClRelease;
#define VS_CL_RELEASE(T, retainFn, releaseFn)      \
    template <>                                    \
    struct ClRelease<T> {                          \
        static void retain(T h) { retainFn(h); }   \
        static void release(T h) { releaseFn(h); } \
    }
VS_CL_RELEASE(cl_context, clRetainContext, clReleaseContext);
VS_CL_RELEASE(cl_command_queue, clRetainCommandQueue, clReleaseCommandQueue);
VS_CL_RELEASE(cl_program, clRetainProgram, clReleaseProgram);
VS_CL_RELEASE(cl_kernel, clRetainKernel, clReleaseKernel);
VS_CL_RELEASE(cl_mem, clRetainMemObject, clReleaseMemObject);
VS_CL_RELEASE(cl_event, clRetainEvent, clReleaseEvent);
#undef VS_CL_RELEASE
}  // namespace detail

/// Owns one reference to a cl_* object. Release errors are ignored: there is nobody to tell and
/// nothing to undo at destruction time.
template <typename T>
class ClHandle {
  public:
    ClHandle() = default;
    /// Takes ownership of a reference the caller already holds (what clCreate* returns).
    explicit ClHandle(T h) : m_h(h) {}
    ~ClHandle() { reset(); }
    ClHandle(const ClHandle& o) : m_h(o.m_h) {
        if (m_h) detail::ClRelease<T>::retain(m_h);
    }
    ClHandle& operator=(const ClHandle& o) {
        if (this != &o) {
            reset();
            m_h = o.m_h;
            if (m_h) detail::ClRelease<T>::retain(m_h);
        }
        return *this;
    }
    ClHandle(ClHandle&& o) noexcept : m_h(std::exchange(o.m_h, nullptr)) {}
    ClHandle& operator=(ClHandle&& o) noexcept {
        if (this != &o) {
            reset();
            m_h = std::exchange(o.m_h, nullptr);
        }
        return *this;
    }

    T get() const { return m_h; }
    explicit operator bool() const { return m_h != nullptr; }
    /// For clCreate*-style out parameters (cl_event* of enqueue calls): releases the old object.
    T* out() {
        reset();
        return &m_h;
    }
    void reset() {
        if (m_h) detail::ClRelease<T>::release(m_h);
        m_h = nullptr;
    }

  private:
    T m_h = nullptr;
};

using ClEvent = ClHandle<cl_event>;
using ClMem = ClHandle<cl_mem>;

}  // namespace vs
