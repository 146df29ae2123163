// The allocation counter of alloc_tracker.hpp, for the test files other than the one that
// defines it: while a Tracker lives, every heap allocation (any thread) is counted.
#pragma once

struct Tracker {
  Tracker();
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;
  long count() const;
};
