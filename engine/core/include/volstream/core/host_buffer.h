// TEMPORARY shim (replaced by the builder branch's HostBuffer on merge).
#pragma once
#include <cstddef>
#include <memory>
#include <vector>
namespace vs {
template <typename T>
struct NoInitAllocatorShim : std::allocator<T> {
    template <typename U>
    struct rebind {
        using other = NoInitAllocatorShim<U>;
    };
    template <typename U>
    void construct(U* p) noexcept {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};
template <typename T>
class HostBuffer : public std::vector<T, NoInitAllocatorShim<T>> {
  public:
    T* begin() { return this->data(); }
    T* end() { return this->data() + this->size(); }
    const T* begin() const { return this->data(); }
    const T* end() const { return this->data() + this->size(); }
};
}  // namespace vs
