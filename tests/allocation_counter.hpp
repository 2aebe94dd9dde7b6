// Counts heap allocations in a test executable (include it in exactly one of its files): the
// tests show that hot paths and moves allocate nothing. Sanitizer builds replace operator new
// themselves, so there the count is not available (SMC_TEST_COUNTS_ALLOCATIONS is 0 and the
// release run checks it).
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SMC_TEST_COUNTS_ALLOCATIONS 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SMC_TEST_COUNTS_ALLOCATIONS 0
#endif
#endif
#ifndef SMC_TEST_COUNTS_ALLOCATIONS
#define SMC_TEST_COUNTS_ALLOCATIONS 1
#endif

// g++ sees our operator delete (free) inlined against library allocations and warns; the
// pair is consistent (our new is malloc).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

inline std::atomic<std::uint64_t> g_allocations{0};
#if SMC_TEST_COUNTS_ALLOCATIONS
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#endif
