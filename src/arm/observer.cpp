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
  if (!started_) {
    p_.noalias() = M * dq;  // p = M q̇
    p0_ = p_;
    I_.setZero();
    r_.setZero();
    M_prev_ = M;
    started_ = true;
    return true;
  }
  // (OB2): I += dt (τ_m + Ṁ q̇ − h + r), Ṁ q̇ = (M − M_prev) q̇ / dt. p = M q̇ and M_prev q̇ in
  // one pass over the columns, and M_prev takes M in the same pass (n is small: plain loops
  // beat two dynamic-size matrix-vector products and a copy)
  p_.setZero();
  w_.setZero();
  for (Eigen::Index j = 0; j < n; ++j) {
    const double v = dq[j];
    const double* Mj = M.col(j).data();
    double* Pj = M_prev_.col(j).data();
    for (Eigen::Index i = 0; i < n; ++i) {
      p_[i] += Mj[i] * v;
      w_[i] += Pj[i] * v;
      Pj[i] = Mj[i];
    }
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    I_[i] += p_[i] - w_[i];  // dt Ṁ q̇ = p − M_prev q̇
    I_[i] += dt_ * (tau_m[i] - h[i] + r_[i]);
    r_[i] = K_ * (p_[i] - p0_[i] - I_[i]);
  }
  return true;
}

}  // namespace mpic
