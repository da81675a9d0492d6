#pragma once
// Replacement global operator new/delete that count calls per thread (see alloc_counter.h).
// Include in exactly ONE source file of a test executable; it defines non-inline functions.
#include <cstdint>
#include <cstdlib>
#include <new>

#include "support/alloc_counter.h"

namespace robustcap::test::alloc_counter_detail {
// constinit: no dynamic initialisation, so the counters work in operator new calls made before main.
constinit thread_local std::int64_t allocations = 0;
constinit thread_local std::int64_t deallocations = 0;

inline void* allocate(std::size_t size) {
  ++allocations;
  void* p = std::malloc(size == 0 ? 1 : size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
inline void* allocate_aligned(std::size_t size, std::align_val_t alignment) {
  ++allocations;
  const auto align = static_cast<std::size_t>(alignment);
  const std::size_t rounded = (size + align - 1) / align * align;
  void* p = std::aligned_alloc(align, rounded == 0 ? align : rounded);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
inline void release(void* p) noexcept {
  if (p == nullptr) return;
  ++deallocations;
  std::free(p);
}
}  // namespace robustcap::test::alloc_counter_detail

namespace robustcap::test {
std::int64_t thread_allocation_count() noexcept { return alloc_counter_detail::allocations; }
std::int64_t thread_deallocation_count() noexcept { return alloc_counter_detail::deallocations; }
}  // namespace robustcap::test

namespace acd = robustcap::test::alloc_counter_detail;

void* operator new(std::size_t size) { return acd::allocate(size); }
void* operator new[](std::size_t size) { return acd::allocate(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return acd::allocate(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return acd::allocate(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new(std::size_t size, std::align_val_t alignment) { return acd::allocate_aligned(size, alignment); }
void* operator new[](std::size_t size, std::align_val_t alignment) { return acd::allocate_aligned(size, alignment); }
void* operator new(std::size_t size, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  try {
    return acd::allocate_aligned(size, alignment);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  try {
    return acd::allocate_aligned(size, alignment);
  } catch (...) {
    return nullptr;
  }
}

void operator delete(void* p) noexcept { acd::release(p); }
void operator delete[](void* p) noexcept { acd::release(p); }
void operator delete(void* p, std::size_t) noexcept { acd::release(p); }
void operator delete[](void* p, std::size_t) noexcept { acd::release(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { acd::release(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { acd::release(p); }
void operator delete(void* p, std::align_val_t) noexcept { acd::release(p); }
void operator delete[](void* p, std::align_val_t) noexcept { acd::release(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { acd::release(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { acd::release(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { acd::release(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { acd::release(p); }
