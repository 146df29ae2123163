// mpic arm controller: collision and model-mismatch detection on the unexplained joint torque
// of the generalized-momentum observer (include/mpic/arm/observer.hpp, docs/theory.md §11).
//
// e = r + F(Jᵀ f_ff) is the observer's residual r (OB1) less what the F/T sensor explains, the
// sensor's torque passed through the observer's own first-order filter F (so that a contact the
// sensor measures cancels in e at every frequency the observer passes). Two time scales split e:
//
//   b_k = b_{k−1} + (dt / T_b) (e_k − b_{k−1})          the slow part (baseline), T_b [s]   (CD1)
//   d_k = e_k − b_{k−1}                                  the fast part                        (CD2)
//
//   collision       ⇔ |d_{k,j}| > τ_c,j for some joint j                                         (CD3)
//   model mismatch  ⇔ |b_{k,j}| > τ_m,j for some joint j, on every step for T_m [s]              (CD4)
//
// τ_c,j = clamp(collision_fraction τ_max,j, collision_min, collision_max) (τ_max,j the joint's
// torque limit), τ_m,j likewise with the mismatch_ fields. A contact on a link (which the F/T
// sensor does not see) raises r within a few observer time constants 1/K_O, much faster than
// T_b: (CD3). A wrong payload, a wrong model or unexpected friction gives a residual that stays
// (or follows the motion slowly): (CD4). For the first warmup_time after a (re)start the
// baseline follows e exactly and nothing is detected (the observer starts at r = 0 and rises to
// a mismatch that is present from the start: not a collision).
//
// Allocation: the constructor only.
#pragma once

#include <Eigen/Dense>

#include <cstdint>

namespace mpic {

/// Settings of the detection (fields of ArmSettings::detection; validate() names each one).
struct DetectionSettings {
  bool collision = true;              ///< collision detection (CD3) on (needs observer_gain > 0)
  bool collision_compliant = false;   ///< reaction: false = stop (the braking path), true = compliant
  double collision_fraction = 0.06;   ///< τ_c,j = collision_fraction × τ_max,j, clamped to [min, max]
  double collision_min = 2.0;         ///< [N m]
  double collision_max = 25.0;        ///< [N m] (also the threshold of a joint without a torque limit)
  double compliant_damping = 5.0;     ///< [N m s/rad] joint damping of the compliant reaction
  bool mismatch = true;               ///< model-mismatch detection (CD4) on
  bool mismatch_stop = false;         ///< reaction: false = keep running and flag, true = stop
  double mismatch_fraction = 0.03;    ///< τ_m,j = mismatch_fraction × τ_max,j, clamped to [min, max]
  double mismatch_min = 1.5;          ///< [N m]
  double mismatch_max = 15.0;         ///< [N m]
  double mismatch_time = 0.5;         ///< [s] T_m: how long (CD4) must hold
  double baseline_time = 1.0;         ///< [s] T_b of the baseline (CD1)
  double warmup_time = 0.3;           ///< [s] after a (re)start: no detection, the baseline follows e
  void validate() const;              ///< throws std::invalid_argument naming the field
};

/// Bits of ResidualMonitor::update().
enum DetectionEvent : unsigned { kDetectNone = 0, kDetectCollision = 1u << 0, kDetectMismatch = 1u << 1 };

class ResidualMonitor {
 public:
  ResidualMonitor() = default;
  /// tau_max: the joints' torque limits (inf allowed), dt the control period. Throws.
  ResidualMonitor(const DetectionSettings& s, const Eigen::VectorXd& tau_max, double dt);
  /// One step on e (the unexplained torque, n): DetectionEvent bits. No allocation, never throws;
  /// a non-finite or wrongly sized e gives 0 and keeps the state.
  unsigned update(const Eigen::VectorXd& e) noexcept;
  void reset() noexcept { steps_ = 0; mismatch_steps_ = 0; }
  int dof() const { return static_cast<int>(b_.size()); }
  const Eigen::VectorXd& collision_thresholds() const { return thr_c_; }  ///< τ_c [N m]
  const Eigen::VectorXd& mismatch_thresholds() const { return thr_m_; }   ///< τ_m [N m]
  const Eigen::VectorXd& baseline() const { return b_; }                  ///< b (CD1) [N m]
  /// the joint with the largest |d_j| / τ_c,j of the last update, and d_j [N m]
  int collision_joint() const { return c_joint_; }
  double collision_torque() const { return c_value_; }
  /// the joint with the largest |b_j| / τ_m,j of the last update, and b_j [N m]
  int mismatch_joint() const { return m_joint_; }
  double mismatch_torque() const { return m_value_; }

 private:
  Eigen::VectorXd b_, thr_c_, thr_m_;
  double alpha_ = 0.0;
  std::uint64_t steps_ = 0, warmup_steps_ = 0, mismatch_steps_ = 0, mismatch_need_ = 0;
  bool use_c_ = false, use_m_ = false;
  int c_joint_ = -1, m_joint_ = -1;
  double c_value_ = 0.0, m_value_ = 0.0;
};

}  // namespace mpic
