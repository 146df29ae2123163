// Eqs. 2–4 on given dynamics terms, and the torque output stage (see torque_law.hpp).
#include "mpic/arm/torque_law.hpp"

#include "../validate.hpp"
#include "mpic/arm/small_cholesky.hpp"

#include <algorithm>
#include <cmath>

namespace mpic {

TaskDynamics::TaskDynamics(int n)
    : M(Eigen::MatrixXd::Zero(n, n)),
      Minv(Eigen::MatrixXd::Zero(n, n)),
      nle(Eigen::VectorXd::Zero(n)),
      gravity(Eigen::VectorXd::Zero(n)),
      J(Matrix6Xd::Zero(6, n)),
      Jdot_qdot(Vector6d::Zero()),
      position(Eigen::Vector3d::Zero()),
      rotation(Eigen::Matrix3d::Identity()) {}

TorqueLaw::TorqueLaw(int n, const PseudoInverseSettings& s) : n_(n), s_(s), JMinv_(6, n) {
  if (n < 1) detail::fail("n: must be >= 1, got " + std::to_string(n));
  if (!(s.damping >= 0.0) || !std::isfinite(s.damping))
    detail::fail("pinv.damping: must be finite and >= 0, got " + detail::num(s.damping));
  if (!(s.threshold > 0.0) || !std::isfinite(s.threshold))
    detail::fail("pinv.threshold: must be finite and > 0, got " + detail::num(s.threshold));
  A_.setZero();
  y_.setZero();
}

bool TorqueLaw::joint_acceleration(const TaskDynamics& d, const Vector6d& u, Eigen::Ref<Eigen::VectorXd> nu) {
  // damped pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (eq. 4)
  A_.noalias() = d.J * d.J.transpose();
  llt_.compute(A_);
  w_ = 0.0;
  if (llt_.info() == Eigen::Success) {
    const auto L = llt_.matrixLLT();
    w_ = 1.0;  // √det(J Jᵀ) = Π diag(L)
    for (int i = 0; i < 6; ++i) w_ *= L(i, i);
  }
  lambda2_ = 0.0;
  if (w_ < s_.threshold) {
    const double lam = s_.damping * (1.0 - w_ / s_.threshold);
    lambda2_ = lam * lam;
    A_.diagonal().array() += lambda2_;
    llt_.compute(A_);
    if (llt_.info() != Eigen::Success) return false;
  }
  y_ = u - d.Jdot_qdot;  // u − J̇ q̇ (eq. 4)
  llt_.solveInPlace(y_);
  nu.noalias() = d.J.transpose() * y_;  // ν = J⁺ (u − J̇ q̇)
  return true;
}

double TorqueLaw::smallest_singular_value() {
  if (llt_.info() != Eigen::Success || !(w_ > 0.0)) return 0.0;
  // inverse iteration: the largest eigenvalue μ of (J Jᵀ + λ² I)⁻¹ is 1 / (σ_min² + λ²)
  double mu = 0.0;
  const Matrix6d& L = llt_.matrixLLT();  // the factor in use (lower triangle)
  for (int it = 0; it < 3; ++it) {
    detail::cholesky_solve_in_place<6>(L, sv_.data());  // the solve of llt_, in plain loops
    mu = sv_.norm();
    if (!(mu > 0.0) || !std::isfinite(mu)) {
      sv_.setConstant(0.40824829046386307);
      return 0.0;
    }
    sv_ /= mu;
  }
  const double s2 = 1.0 / mu - lambda2_;
  return s2 > 0.0 ? std::sqrt(s2) : 0.0;
}

void TorqueLaw::inverse_dynamics(const TaskDynamics& d, const Eigen::Ref<const Eigen::VectorXd>& nu,
                                 const Eigen::Ref<const Eigen::VectorXd>& h, const Vector6d& f,
                                 Eigen::Ref<Eigen::VectorXd> tau) const {
  tau.noalias() = d.M * nu;               // M ν (eq. 2)
  tau += h;                               // + C q̇ + G
  tau.noalias() += d.J.transpose() * f;   // + Jᵀ f_ext (eq. 1)
}

bool TorqueLaw::add_nullspace(const TaskDynamics& d, const Eigen::Ref<const Eigen::VectorXd>& tau0,
                              Eigen::Ref<Eigen::VectorXd> tau) {
  // Nᵀ τ₀ = τ₀ − Jᵀ (J M⁻¹ Jᵀ)⁻¹ J M⁻¹ τ₀ (dynamically consistent)
  JMinv_.noalias() = d.J * d.Minv;
  A_.noalias() = JMinv_ * d.J.transpose();
  llt_.compute(A_);
  if (llt_.info() != Eigen::Success) return false;
  y_.noalias() = JMinv_ * tau0;
  llt_.solveInPlace(y_);
  tau += tau0;
  tau.noalias() -= d.J.transpose() * y_;
  return true;
}

void torque_lowpass(double cutoff, double dt, const Eigen::Ref<const Eigen::VectorXd>& tau_last,
                    Eigen::Ref<Eigen::VectorXd> tau) {
  if (!(cutoff > 0.0) || cutoff * dt >= 1.0) return;
  const double g = dt / (dt + 1.0 / (2.0 * M_PI * cutoff));
  tau = g * tau + (1.0 - g) * tau_last;
}

bool torque_rate_limit(double max_rate, double dt, const Eigen::Ref<const Eigen::VectorXd>& tau_last,
                       Eigen::Ref<Eigen::VectorXd> tau) {
  if (!std::isfinite(max_rate)) return false;
  const double step = max_rate * dt;
  bool clipped = false;
  for (Eigen::Index i = 0; i < tau.size(); ++i) {
    const double d = tau[i] - tau_last[i];
    const double c = std::min(std::max(d, -step), step);
    if (c != d) clipped = true;
    tau[i] = tau_last[i] + c;
  }
  return clipped;
}

bool torque_clip(const Eigen::Ref<const Eigen::VectorXd>& limits, Eigen::Ref<Eigen::VectorXd> tau) {
  bool clipped = false;
  for (Eigen::Index i = 0; i < tau.size(); ++i) {
    const double c = std::min(std::max(tau[i], -limits[i]), limits[i]);
    if (c != tau[i]) clipped = true;
    tau[i] = c;
  }
  return clipped;
}

}  // namespace mpic
