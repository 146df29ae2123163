// mpic: the time source of the solve-time budget (MpicSettings::max_solve_time).
#pragma once

#include <cstdint>
#include <limits>

namespace mpic {

/// A monotonic clock read by the QP solver to keep MpicSettings::max_solve_time. now() is
/// called from the control loop: it must be cheap, noexcept and allocation-free. The default
/// is SteadyClock; tests inject their own (see StepClock) so that they do not depend on the
/// machine's timing.
class Clock {
 public:
  virtual ~Clock() = default;
  virtual double now() noexcept = 0;  ///< [s], monotonic
};

/// std::chrono::steady_clock (on Linux a vDSO call: about 20–30 ns per read).
class SteadyClock final : public Clock {
 public:
  double now() noexcept override;
  /// The process-wide instance (stateless).
  static SteadyClock& instance() noexcept;
};

/// A deterministic clock for tests: every now() returns the current value and then adds
/// `increment` [s], so that "time" is a count of clock reads.
class StepClock final : public Clock {
 public:
  explicit StepClock(double increment = 1e-6, double start = 0.0) : t_(start), increment_(increment) {}
  double now() noexcept override {
    const double t = t_;
    t_ += increment_;
    ++reads_;
    return t;
  }
  std::uint64_t reads() const noexcept { return reads_; }
  double value() const noexcept { return t_; }
  void set(double t) noexcept { t_ = t; }
  void set_increment(double dt) noexcept { increment_ = dt; }

 private:
  double t_;
  double increment_;
  std::uint64_t reads_ = 0;
};

/// A point in time by which the solver must stop: it reads `clock` once every `check_every`
/// iterations (and before its first one) and starts no iteration after a read at or past `at`.
struct Deadline {
  Clock* clock = nullptr;                               ///< nullptr: no deadline
  double at = std::numeric_limits<double>::infinity();  ///< [s] on clock's time axis
  int check_every = 4;                                  ///< iterations between clock reads
  bool active() const noexcept { return clock != nullptr && at < std::numeric_limits<double>::infinity(); }
};

}  // namespace mpic
