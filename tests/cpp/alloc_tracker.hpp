// Counts heap allocations: malloc/calloc/realloc/posix_memalign/aligned_alloc of the C library
// are interposed (which also catches operator new and anything a library allocates), and Eigen's
// EIGEN_RUNTIME_NO_MALLOC assertion is armed where the code under test was compiled with it.
// Include in exactly one translation unit of a test executable (it defines the C functions).
#pragma once

#include <Eigen/Core>

#include <atomic>
#include <cstddef>

#include "alloc_tracker_decl.hpp"

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
}

static std::atomic<long> g_allocs{0};
static std::atomic<bool> g_tracking{false};

extern "C" void* malloc(size_t n) {
  if (g_tracking.load(std::memory_order_relaxed)) g_allocs.fetch_add(1);
  return __libc_malloc(n);
}
extern "C" void* calloc(size_t a, size_t b) {
  if (g_tracking.load(std::memory_order_relaxed)) g_allocs.fetch_add(1);
  return __libc_calloc(a, b);
}
extern "C" void* realloc(void* p, size_t n) {
  if (g_tracking.load(std::memory_order_relaxed)) g_allocs.fetch_add(1);
  return __libc_realloc(p, n);
}
extern "C" int posix_memalign(void** p, size_t a, size_t n) {
  if (g_tracking.load(std::memory_order_relaxed)) g_allocs.fetch_add(1);
  *p = __libc_memalign(a, n);
  return *p ? 0 : 12;
}
extern "C" void* aligned_alloc(size_t a, size_t n) {
  if (g_tracking.load(std::memory_order_relaxed)) g_allocs.fetch_add(1);
  return __libc_memalign(a, n);
}

Tracker::Tracker() {
  g_allocs = 0;
#ifdef EIGEN_RUNTIME_NO_MALLOC
  Eigen::internal::set_is_malloc_allowed(false);
#endif
  g_tracking = true;
}
Tracker::~Tracker() {
  g_tracking = false;
#ifdef EIGEN_RUNTIME_NO_MALLOC
  Eigen::internal::set_is_malloc_allowed(true);
#endif
}
long Tracker::count() const { return g_allocs.load(); }
