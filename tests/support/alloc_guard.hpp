#pragma once

// Heap-allocation counting for tests that prove a real-time path allocates nothing
// (STYLE.md practice 5):
//
//     armop::test::AllocationCounter counter;   // starts counting on this thread
//     for (...) status = solver.solve(...);
//     EXPECT_EQ(counter.allocations(), 0u);
//
// It interposes the C allocator (malloc, calloc, realloc, the aligned variants, free) rather than
// operator new, because Eigen allocates with std::malloc and would slip past an operator new
// hook; libstdc++'s operator new goes through malloc, so containers are seen too.
// Counting is per thread, so allocations of other threads (a logger, gtest internals) do not
// leak into a scope.
//
// Include this header from exactly ONE translation unit of a test executable (each
// tests/<module>/<name>_test.cpp is its own executable): it defines the allocator symbols.
// glibc only (it forwards to __libc_malloc and friends). Under AddressSanitizer or
// ThreadSanitizer (tests/sanitize.sh), which own the allocator, it counts through the sanitizer's
// allocation hooks instead, so the same assertions hold in the sanitized builds.

#include <cerrno>
#include <cstddef>
#include <cstdint>

#if !defined(__GLIBC__) && !defined(__linux__)
#error "alloc_guard.hpp forwards to glibc's __libc_malloc; port it before using it elsewhere"
#endif

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define ARMOP_ALLOC_GUARD_SANITIZER_HOOKS 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define ARMOP_ALLOC_GUARD_SANITIZER_HOOKS 1
#endif
#endif

extern "C" {
#ifdef ARMOP_ALLOC_GUARD_SANITIZER_HOOKS
// The sanitizers' runtimes export it (sanitizer/allocator_interface.h, not shipped with gcc 12).
int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*, std::size_t),
                                             void (*free_hook)(const volatile void*));
#endif
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* ptr, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
void __libc_free(void* ptr);
}

namespace armop::test {

namespace alloc_guard_detail {
// Plain thread_local integers need no dynamic initialisation, so touching them inside malloc
// cannot recurse into the allocator.
inline thread_local std::uint64_t allocations = 0;
inline thread_local std::uint64_t deallocations = 0;
inline thread_local std::uint64_t bytes = 0;

inline void count(std::size_t size) noexcept {
  ++allocations;
  bytes += size;
}
}  // namespace alloc_guard_detail

// Counts the heap allocations made by the current thread while it is alive. Scopes may nest;
// each reports only what happened since its own construction (or its last reset()).
class AllocationCounter {
 public:
  AllocationCounter() noexcept { reset(); }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;

  // Number of malloc/calloc/realloc/aligned allocations (operator new included) since start.
  [[nodiscard]] std::uint64_t allocations() const noexcept {
    return alloc_guard_detail::allocations - start_allocations_;
  }
  // Number of non-null frees since start.
  [[nodiscard]] std::uint64_t deallocations() const noexcept {
    return alloc_guard_detail::deallocations - start_deallocations_;
  }
  // Bytes requested by those allocations.
  [[nodiscard]] std::uint64_t bytes() const noexcept {
    return alloc_guard_detail::bytes - start_bytes_;
  }
  // Restarts the count, e.g. after a warm-up phase that may allocate once.
  void reset() noexcept {
    start_allocations_ = alloc_guard_detail::allocations;
    start_deallocations_ = alloc_guard_detail::deallocations;
    start_bytes_ = alloc_guard_detail::bytes;
  }

 private:
  std::uint64_t start_allocations_ = 0;
  std::uint64_t start_deallocations_ = 0;
  std::uint64_t start_bytes_ = 0;
};

}  // namespace armop::test

#ifdef ARMOP_ALLOC_GUARD_SANITIZER_HOOKS
// The sanitizer's allocator calls these for every allocation and free, of every thread; counting
// stays per thread. realloc shows as an allocation and a free.
namespace armop::test::alloc_guard_detail {
inline void on_malloc(const volatile void*, std::size_t size) { count(size); }
inline void on_free(const volatile void* ptr) {
  if (ptr != nullptr) ++deallocations;
}
inline const int hooks_installed = __sanitizer_install_malloc_and_free_hooks(on_malloc, on_free);
}  // namespace armop::test::alloc_guard_detail
#else
// Interposed allocator entry points. Declared exactly like glibc's (noexcept = __THROW).
extern "C" {
void* malloc(std::size_t size) noexcept {
  armop::test::alloc_guard_detail::count(size);
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
  armop::test::alloc_guard_detail::count(count * size);
  return __libc_calloc(count, size);
}
void* realloc(void* ptr, std::size_t size) noexcept {
  armop::test::alloc_guard_detail::count(size);
  return __libc_realloc(ptr, size);
}
void* memalign(std::size_t alignment, std::size_t size) noexcept {
  armop::test::alloc_guard_detail::count(size);
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  armop::test::alloc_guard_detail::count(size);
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  armop::test::alloc_guard_detail::count(size);
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
void free(void* ptr) noexcept {
  if (ptr != nullptr) ++armop::test::alloc_guard_detail::deallocations;
  __libc_free(ptr);
}
}
#endif
