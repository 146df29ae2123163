// Collision and model-mismatch detection (CD1)–(CD4); see include/mpic/arm/collision.hpp.
#include "mpic/arm/collision.hpp"

#include "../validate.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace mpic {

void DetectionSettings::validate() const {
  auto positive = [](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) detail::fail(std::string(name) + ": must be finite and > 0, got " + detail::num(v));
  };
  auto nonneg = [](const char* name, double v) {
    if (!(v >= 0.0) || !std::isfinite(v)) detail::fail(std::string(name) + ": must be finite and >= 0, got " + detail::num(v));
  };
  positive("collision_fraction", collision_fraction);
  positive("collision_min [N m]", collision_min);
  positive("collision_max [N m]", collision_max);
  if (collision_max < collision_min)
    detail::fail("collision_max [N m]: must be >= collision_min (" + detail::num(collision_min) + "), got " +
                 detail::num(collision_max));
  nonneg("compliant_damping [N m s/rad]", compliant_damping);
  positive("mismatch_fraction", mismatch_fraction);
  positive("mismatch_min [N m]", mismatch_min);
  positive("mismatch_max [N m]", mismatch_max);
  if (mismatch_max < mismatch_min)
    detail::fail("mismatch_max [N m]: must be >= mismatch_min (" + detail::num(mismatch_min) + "), got " +
                 detail::num(mismatch_max));
  positive("mismatch_time [s]", mismatch_time);
  positive("baseline_time [s]", baseline_time);
  nonneg("warmup_time [s]", warmup_time);
}

ResidualMonitor::ResidualMonitor(const DetectionSettings& s, const Eigen::VectorXd& tau_max, double dt) {
  s.validate();
  if (!(dt > 0.0) || !std::isfinite(dt)) detail::fail("dt [s]: must be finite and > 0, got " + detail::num(dt));
  if (s.baseline_time < 2.0 * dt)
    detail::fail("baseline_time [s]: must be >= 2 dt (" + detail::num(2.0 * dt) + "), got " + detail::num(s.baseline_time));
  const Eigen::Index n = tau_max.size();
  if (n < 1) detail::fail("detection: the arm has no joints");
  b_ = Eigen::VectorXd::Zero(n);
  thr_c_.resize(n);
  thr_m_.resize(n);
  for (Eigen::Index j = 0; j < n; ++j) {
    const double t = tau_max[j];
    const bool lim = std::isfinite(t) && t > 0.0;
    thr_c_[j] = lim ? std::clamp(s.collision_fraction * t, s.collision_min, s.collision_max) : s.collision_max;
    thr_m_[j] = lim ? std::clamp(s.mismatch_fraction * t, s.mismatch_min, s.mismatch_max) : s.mismatch_max;
  }
  alpha_ = dt / s.baseline_time;
  warmup_steps_ = static_cast<std::uint64_t>(std::ceil(s.warmup_time / dt - 1e-9));
  mismatch_need_ = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::ceil(s.mismatch_time / dt - 1e-9)));
  use_c_ = s.collision;
  use_m_ = s.mismatch;
}

unsigned ResidualMonitor::update(const Eigen::VectorXd& e) noexcept {
  const Eigen::Index n = b_.size();
  if (n == 0 || e.size() != n || !e.allFinite()) return kDetectNone;
  if (steps_ < warmup_steps_ || steps_ == 0) {  // (re)start: the baseline follows e
    b_ = e;
    ++steps_;
    mismatch_steps_ = 0;
    return kDetectNone;
  }
  ++steps_;
  unsigned ev = kDetectNone;
  double worst_c = 0.0, worst_m = 0.0;
  c_joint_ = m_joint_ = -1;
  for (Eigen::Index j = 0; j < n; ++j) {
    const double d = e[j] - b_[j];                    // (CD2)
    const double rc = std::abs(d) / thr_c_[j];
    if (rc > worst_c) worst_c = rc, c_joint_ = static_cast<int>(j), c_value_ = d;
    b_[j] += alpha_ * d;                              // (CD1)
    const double rm = std::abs(b_[j]) / thr_m_[j];
    if (rm > worst_m) worst_m = rm, m_joint_ = static_cast<int>(j), m_value_ = b_[j];
  }
  if (use_c_ && worst_c > 1.0) ev |= kDetectCollision;  // (CD3)
  if (worst_m > 1.0) {
    if (++mismatch_steps_ >= mismatch_need_ && use_m_) ev |= kDetectMismatch;  // (CD4)
  } else {
    mismatch_steps_ = 0;
  }
  return ev;
}

}  // namespace mpic
