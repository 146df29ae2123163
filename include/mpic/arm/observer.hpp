// mpic arm controller: the generalized-momentum observer of the external joint torque
// (A. De Luca, R. Mattone, "Actuator failure detection and isolation using generalized
// momenta", ICRA 2003; A. De Luca, A. Albu-Schäffer, S. Haddadin, G. Hirzinger, "Collision
// detection and safe reaction with the DLR-III lightweight manipulator arm", IROS 2006;
// S. Haddadin, A. De Luca, A. Albu-Schäffer, "Robot collisions: a survey on detection,
// isolation, and identification", IEEE T-RO 33(6), 2017). docs/theory.md §10.
//
// With p = M(q) q̇ and eq. 1 written as M q̈ + C q̇ + G = τ_m + τ_ext (τ_ext everything the
// model does not explain: a contact anywhere on the arm, a wrong payload or model, friction),
// ṗ = τ_m + Cᵀ q̇ − G + τ_ext, and Cᵀ q̇ = Ṁ q̇ − C q̇. The residual
//
//   r(t) = K_O ( p(t) − p(0) − ∫₀ᵗ (τ_m + Ṁ q̇ − (C q̇ + G) + r) ds )             (OB1)
//
// obeys ṙ = K_O (τ_ext − r): a first-order low-pass of τ_ext with bandwidth K_O [1/s], using
// no joint acceleration. Discretely (period dt, Ṁ by the difference of M over one period,
// τ_m the torque applied over the last period):
//
//   I_k = I_{k−1} + dt (τ_{m,k−1} + Ṁ_k q̇_k − h_k + r_{k−1}),   r_k = K_O (M_k q̇_k − p_0 − I_k).   (OB2)
//
// Allocation: the constructor only.
#pragma once

#include <Eigen/Dense>

namespace mpic {

class MomentumObserver {
 public:
  MomentumObserver() = default;
  /// n joints, gain K_O [1/s] (> 0), period dt [s]. Throws std::invalid_argument.
  MomentumObserver(int n, double gain, double dt);
  int dof() const { return static_cast<int>(r_.size()); }
  /// One update at (M, q̇, h = C q̇ + G) with τ_m the torque applied over the period that just
  /// ended. The first call after construction or reset() only initializes (r = 0). Returns
  /// false (state kept) for non-finite input. No allocation, never throws.
  bool update(const Eigen::MatrixXd& M, const Eigen::VectorXd& dq, const Eigen::VectorXd& h,
              const Eigen::VectorXd& tau_m) noexcept;
  void reset() noexcept { started_ = false; r_.setZero(); }
  const Eigen::VectorXd& residual() const { return r_; }  ///< r ≈ τ_ext (filtered) [N m]
  double gain() const { return K_; }

 private:
  double K_ = 0.0, dt_ = 0.0;
  bool started_ = false;
  Eigen::MatrixXd M_prev_;
  Eigen::VectorXd r_, I_, p0_, p_, w_;
};

}  // namespace mpic
