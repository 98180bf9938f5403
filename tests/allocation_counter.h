#pragma once
// Counts heap allocations made between two points of a test, by replacing the global
// operator new. Include from exactly one translation unit of a test executable (the
// replacements are ordinary definitions, as the standard requires).
//
//   facerelay::test::AllocationCounter counter;
//   filler.fill(positions, validity);
//   EXPECT_EQ(counter.count(), 0u);

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

namespace facerelay::test {

inline std::atomic<std::size_t> allocation_count{0};

/// Allocations since construction.
class AllocationCounter {
 public:
  AllocationCounter() : start_(allocation_count.load()) {}
  std::size_t count() const { return allocation_count.load() - start_; }

 private:
  std::size_t start_;
};

}  // namespace facerelay::test

// GCC cannot see that these news and deletes pair up and warns on the free() calls.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  ++facerelay::test::allocation_count;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return ::operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
// The nothrow forms too (std::stable_sort's temporary buffer takes one): left to the
// runtime, they allocate where the free() above does not return (AddressSanitizer reported
// alloc-dealloc-mismatch in every GapFiller test).
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  ++facerelay::test::allocation_count;
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t& tag) noexcept {
  return ::operator new(size, tag);
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
#pragma GCC diagnostic pop
