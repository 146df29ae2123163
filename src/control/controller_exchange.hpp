// mpic: the request/swap channel of the MPIC (request_impedance, request_limits; private).
#pragma once

#include <atomic>
#include <cstdint>
#include <mutex>

#include "mpic/control/controller.hpp"

namespace mpic {

// ---------------------------------------------------------------- online impedance and limits
// The staged controller of request_impedance / request_limits. The requesting thread builds
// it (allocating) and publishes it in `pending`; update() takes it with one atomic exchange,
// swaps it in, and pushes the swapped-out parts onto the `retired` list (a lock-free push),
// which the next request (or the destructor) frees. update() thus never frees, never waits and
// never defers a staged controller; the requesters serialize on `mutex`, which update() never
// touches.
struct MPIC::Exchange {
  Exchange(const Impedance& imp, const Limits& lim, const MpicSettings& s, int m)
      : imp(imp), lim(lim), settings(s), m(m) {}
  ~Exchange() {
    delete pending.exchange(nullptr);
    free_retired();
  }
  void free_retired() {
    MPIC* r = retired.exchange(nullptr, std::memory_order_acq_rel);
    while (r) {
      MPIC* next = r->retired_next_;
      delete r;
      r = next;
    }
  }
  // update(): push without allocation (the list is intrusive)
  void retire(MPIC* r) noexcept {
    MPIC* head = retired.load(std::memory_order_relaxed);
    do {
      r->retired_next_ = head;
    } while (!retired.compare_exchange_weak(head, r, std::memory_order_release, std::memory_order_relaxed));
  }
  std::mutex mutex;
  Impedance imp;          // what the next request builds from (requesters only)
  Limits lim;
  MpicSettings settings;  // as given to the constructor
  const int m;            // task dimension
  std::atomic<Clock*> clock{nullptr};  // set_clock's, for the staged controllers
  std::atomic<MPIC*> pending{nullptr};
  std::atomic<MPIC*> retired{nullptr};  // a list through MPIC::retired_next_
  std::atomic<std::uint64_t> applied{0};
};


}  // namespace mpic
