#pragma once
// A counting global operator new, for the tests that prove "no heap allocation in step": every
// C++ heap allocation of the process goes through it (Eigen's own are also caught by
// EIGEN_RUNTIME_NO_MALLOC). Include it in exactly one translation unit of a test program.

#include <atomic>
#include <cstdlib>
#include <new>

namespace pi_robust_test {
inline std::atomic<long> g_news{0};
inline void* counted_malloc(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
// Out of line: inlined into a delete expression, free() meets a pointer g++ knows came from
// operator new, and at -O1 g++ 12 warns about this valid replacement pair
// (-Wmismatched-new-delete, an error under the tests' -Werror).
#if defined(__GNUC__)
__attribute__((noinline))
#endif
inline void counted_free(void* p) noexcept {
  std::free(p);
}
}  // namespace pi_robust_test

void* operator new(std::size_t n) { return pi_robust_test::counted_malloc(n); }
void* operator new[](std::size_t n) { return pi_robust_test::counted_malloc(n); }
void operator delete(void* p) noexcept { pi_robust_test::counted_free(p); }
void operator delete[](void* p) noexcept { pi_robust_test::counted_free(p); }
void operator delete(void* p, std::size_t) noexcept { pi_robust_test::counted_free(p); }
void operator delete[](void* p, std::size_t) noexcept { pi_robust_test::counted_free(p); }
