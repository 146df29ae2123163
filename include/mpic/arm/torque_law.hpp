// mpic arm controller: the task-space linearization of eqs. 1–4 on given dynamics terms, and the
// torque output stage. Pure math on Eigen; no robot model inside (ArmController fills
// TaskDynamics from Pinocchio, a driver may fill it from a vendor library).
//
//   M(q) q̈ + C(q, q̇) + G(q) = τ − Jᵀ f_ext                                   (1)
//   τ = M ν + C + G + Jᵀ f_ext   ⇒   q̈ = ν                                    (2)
//   p̈ = J q̈ + J̇ q̇                                                            (3)
//   ν = J⁺ (u − J̇ q̇)             ⇒   p̈ = u                                    (4)
//
// J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ with λ = λ_max (1 − w / w₀) while the manipulability
// w = √det(J Jᵀ) is below w₀ (λ = 0 above). The posture torque τ₀ enters through the
// dynamically consistent nullspace projector, Nᵀ τ₀ = τ₀ − Jᵀ (J M⁻¹ Jᵀ)⁻¹ J M⁻¹ τ₀, so it
// produces no task acceleration.
//
// Allocation: the constructors allocate; every other function allocates nothing.
#pragma once

#include <Eigen/Dense>

namespace mpic {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Matrix6Xd = Eigen::Matrix<double, 6, Eigen::Dynamic>;

/// Dynamics and kinematics terms of eqs. 1–3 at one joint state (n joints).
struct TaskDynamics {
  explicit TaskDynamics(int n = 0);
  Eigen::MatrixXd M;         ///< inertia matrix with armature, n×n [kg m²], full symmetric
  Eigen::MatrixXd Minv;      ///< M⁻¹, n×n, full symmetric
  Eigen::VectorXd nle;       ///< C(q, q̇) q̇ + G(q) [N m]
  Eigen::VectorXd gravity;   ///< G(q) [N m] (ArmController computes it only with robot_adds_gravity)
  Matrix6Xd J;               ///< 6×n ee Jacobian, world axes, rows [linear; angular]
  Vector6d Jdot_qdot;        ///< J̇ q̇ of the ee frame (classical acceleration) [m/s²; rad/s²]
  Eigen::Vector3d position;  ///< ee position in the world [m]
  Eigen::Matrix3d rotation;  ///< ee orientation in the world
  int dof() const { return static_cast<int>(M.rows()); }
};

/// Damped pseudo-inverse settings (eq. 4).
struct PseudoInverseSettings {
  double damping = 0.05;     ///< λ_max [-]
  double threshold = 1e-3;   ///< w₀: manipulability below which damping starts
};

/// Eqs. 2–4 with a preallocated workspace.
class TorqueLaw {
 public:
  explicit TorqueLaw(int n, const PseudoInverseSettings& s = {});
  int dof() const { return n_; }

  /// ν = J⁺ (u − J̇ q̇) (eq. 4). Returns false when J Jᵀ + λ² I is not positive definite
  /// (then ν is untouched). manipulability() gives w of this call.
  bool joint_acceleration(const TaskDynamics& d, const Vector6d& u, Eigen::Ref<Eigen::VectorXd> nu);
  /// τ = M ν + h + Jᵀ f (eq. 2 with eq. 1's wrench term); h = C q̇ + G (or C q̇ alone for a
  /// robot that adds gravity itself).
  void inverse_dynamics(const TaskDynamics& d, const Eigen::Ref<const Eigen::VectorXd>& nu,
                        const Eigen::Ref<const Eigen::VectorXd>& h, const Vector6d& f,
                        Eigen::Ref<Eigen::VectorXd> tau) const;
  /// τ += Nᵀ τ₀. Returns false (τ unchanged) when J M⁻¹ Jᵀ is singular.
  bool add_nullspace(const TaskDynamics& d, const Eigen::Ref<const Eigen::VectorXd>& tau0,
                     Eigen::Ref<Eigen::VectorXd> tau);
  double manipulability() const { return w_; }
  /// Smallest singular value σ_min of J at the last joint_acceleration, by inverse iteration
  /// on its factor of J Jᵀ (+ λ² I), warm-started from the last call (3 iterations, no
  /// allocation). An estimate from above; exact for a converged direction.
  double smallest_singular_value();
  /// λ² used by the last joint_acceleration (0 above the threshold).
  double damping_squared() const { return lambda2_; }

 private:
  int n_;
  PseudoInverseSettings s_;
  Matrix6d A_;
  Eigen::LLT<Matrix6d> llt_;
  Vector6d y_, sv_ = Vector6d::Constant(0.40824829046386307);  // 1/√6
  Eigen::Matrix<double, 6, Eigen::Dynamic> JMinv_;
  double w_ = 0.0, lambda2_ = 0.0;
};

/// libfranka's first-order torque low-pass: τ ← g τ + (1 − g) τ_last, g = dt / (dt + 1/(2π f_c)).
/// cutoff ≤ 0 or ≥ 1/dt leaves τ unchanged.
void torque_lowpass(double cutoff, double dt, const Eigen::Ref<const Eigen::VectorXd>& tau_last,
                    Eigen::Ref<Eigen::VectorXd> tau);
/// Torque rate limit: |τ − τ_last| ≤ max_rate · dt per joint. Returns true when it clipped.
bool torque_rate_limit(double max_rate, double dt, const Eigen::Ref<const Eigen::VectorXd>& tau_last,
                       Eigen::Ref<Eigen::VectorXd> tau);
/// Clips τ to ±limits. Returns true when it clipped.
bool torque_clip(const Eigen::Ref<const Eigen::VectorXd>& limits, Eigen::Ref<Eigen::VectorXd> tau);

}  // namespace mpic
