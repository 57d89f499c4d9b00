// HostBuffer<T>: a growable array whose new elements are not zero-filled, and whose big
// allocations are 2 MiB-aligned with a huge-page hint: buffers that pread, a device or a copy
// fills right after they grow (faulting in and zeroing 4 KiB pages cost more than the fill).
#pragma once

#include <sys/mman.h>

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <type_traits>
#include <utility>

#include "volstream/core/check.h"

namespace vs {

/// Vector-like storage of trivially copyable T. resize() keeps the contents and leaves new
/// elements uninitialised; growth is geometric; clear() keeps the capacity. Allocations of
/// kHugeBytes or more start on a kHugeBytes boundary and are advised MADV_HUGEPAGE.
template <typename T>
class HostBuffer {
    static_assert(std::is_trivially_copyable_v<T>, "HostBuffer holds trivially copyable types");

  public:
    static constexpr size_t kHugeBytes = size_t(2) << 20;

    HostBuffer() = default;
    /// `n` uninitialised elements.
    explicit HostBuffer(size_t n) { resize(n); }
    HostBuffer(const HostBuffer& o) { *this = o; }
    HostBuffer(HostBuffer&& o) noexcept { swap(o); }
    HostBuffer& operator=(const HostBuffer& o) {
        if (this == &o) return *this;
        clear();
        reserve(o.m_size);
        if (o.m_size) std::memcpy(m_data, o.m_data, o.m_size * sizeof(T));
        m_size = o.m_size;
        return *this;
    }
    HostBuffer& operator=(HostBuffer&& o) noexcept {
        HostBuffer(std::move(o)).swap(*this);
        return *this;
    }
    ~HostBuffer() { std::free(m_data); }

    void swap(HostBuffer& o) noexcept {
        std::swap(m_data, o.m_data);
        std::swap(m_size, o.m_size);
        std::swap(m_capacity, o.m_capacity);
    }

    T* data() { return m_data; }
    const T* data() const { return m_data; }
    size_t size() const { return m_size; }
    size_t capacity() const { return m_capacity; }
    bool empty() const { return m_size == 0; }
    T& operator[](size_t i) {
        VS_DCHECK(i < m_size);
        return m_data[i];
    }
    const T& operator[](size_t i) const {
        VS_DCHECK(i < m_size);
        return m_data[i];
    }
    T* begin() { return m_data; }
    T* end() { return m_data + m_size; }
    const T* begin() const { return m_data; }
    const T* end() const { return m_data + m_size; }

    /// Room for at least `n` elements without another allocation.
    void reserve(size_t n) {
        if (n > m_capacity) reallocate(n);
    }
    /// `n` elements: the first min(n, size()) as they were, any others uninitialised.
    void resize(size_t n) {
        if (n > m_capacity) reallocate(std::max(n, 2 * m_capacity));
        m_size = n;
    }
    /// Size 0; the memory stays for the next fill.
    void clear() { m_size = 0; }
    void push_back(const T& v) {
        if (m_size == m_capacity) {
            const T copy = v;  // v may live in this buffer
            reallocate(std::max<size_t>(2 * m_capacity, 16));
            m_data[m_size++] = copy;
            return;
        }
        m_data[m_size++] = v;
    }

  private:
    void reallocate(size_t n) {
        const size_t align =
            n * sizeof(T) >= kHugeBytes ? kHugeBytes : std::max<size_t>(alignof(T), 64);
        const size_t bytes = (n * sizeof(T) + align - 1) / align * align;
        T* p = static_cast<T*>(std::aligned_alloc(align, bytes));
        VS_CHECK(p != nullptr);
        if (align == kHugeBytes) (void)::madvise(p, bytes, MADV_HUGEPAGE);  // only costs speed
        if (m_size) std::memcpy(p, m_data, m_size * sizeof(T));
        std::free(m_data);
        m_data = p;
        m_capacity = bytes / sizeof(T);
    }

    T* m_data = nullptr;
    size_t m_size = 0;
    size_t m_capacity = 0;
};

}  // namespace vs
