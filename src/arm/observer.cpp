// The generalized-momentum observer (OB1)–(OB2); see include/mpic/arm/observer.hpp.
#include "mpic/arm/observer.hpp"

#include "../validate.hpp"

#include <cmath>

namespace mpic {

MomentumObserver::MomentumObserver(int n, double gain, double dt) : K_(gain), dt_(dt) {
  if (n < 1) detail::fail("observer dof: must be >= 1, got " + std::to_string(n));
  if (!(gain > 0.0) || !std::isfinite(gain))
    detail::fail("observer_gain [1/s]: must be finite and > 0, got " + detail::num(gain));
  if (!(dt > 0.0) || !std::isfinite(dt)) detail::fail("dt [s]: must be finite and > 0, got " + detail::num(dt));
  M_prev_ = Eigen::MatrixXd::Zero(n, n);
  r_ = I_ = p0_ = p_ = w_ = Eigen::VectorXd::Zero(n);
}

bool MomentumObserver::update(const Eigen::MatrixXd& M, const Eigen::VectorXd& dq, const Eigen::VectorXd& h,
                              const Eigen::VectorXd& tau_m) noexcept {
  const Eigen::Index n = r_.size();
  if (n == 0 || M.rows() != n || M.cols() != n || dq.size() != n || h.size() != n || tau_m.size() != n) return false;
  if (!M.allFinite() || !dq.allFinite() || !h.allFinite() || !tau_m.allFinite()) return false;
  p_.noalias() = M * dq;  // p = M q̇
  if (!started_) {
    p0_ = p_;
    I_.setZero();
    r_.setZero();
    M_prev_ = M;
    started_ = true;
    return true;
  }
  // (OB2): I += dt (τ_m + Ṁ q̇ − h + r), Ṁ q̇ = (M − M_prev) q̇ / dt
  w_ = p_;
  w_.noalias() -= M_prev_ * dq;  // dt Ṁ q̇
  I_ += w_;
  I_ += dt_ * (tau_m - h + r_);
  r_ = K_ * (p_ - p0_ - I_);
  M_prev_ = M;
  return true;
}

}  // namespace mpic
