// mpic arm controller: the joint-limit rows and their safety filter (docs/theory.md, "Joint
// limits and singular poses").
//
// The torque law (eqs. 1–4) makes the joints accelerate at q̈ = ν. Over one period the joint
// velocity becomes q̇⁺ = q̇ + dt ν, and every joint i must keep
//
//   v̲ᵢ ≤ q̇ᵢ⁺ ≤ v̄ᵢ,                                                            (JL1)
//   v̄ᵢ = min(s v_max,i, b(q̄ᵢ − qᵢ)),   v̲ᵢ = max(−s v_max,i, −b(qᵢ − q̲ᵢ)),
//   b(d) = −a dt/2 + √((a dt/2)² + 2 a d')  for d ≥ 0,   b(d) = −√(2 a |d|)  for d < 0,
//   d' = max(0, d − a dt²/8),
//
// with q̲, q̄ the joint range shrunk by the margin, v_max the velocity limit, s = 1 − the
// velocity margin and a the braking deceleration. b(d) is the largest speed from which a
// braking at a per period stops within the distance d (the discrete-time braking distance
// dt Σ_k max(v − k a dt, 0) ≤ v²/(2a) + v dt/2 + a dt²/8 ≤ d); beyond the margin (d < 0) it asks for a return at the speed a fall of
// |d| under a would reach. (JL1) is a box on ν,
//
//   (v̲ᵢ − q̇ᵢ)/dt ≤ νᵢ ≤ (v̄ᵢ − q̇ᵢ)/dt,                                          (JL2)
//
// widened where needed so that no joint is asked for more than the correction acceleration
// a_c (a joint above its bound then slows at a_c). The filter keeps a commanded ν_ref that
// satisfies (JL2) as it is; otherwise it solves the small strictly convex QP
//
//   min_ν ½‖J ν − (u − J̇ q̇)‖² + ½ ρ ‖ν − ν_ref‖²   s.t. (JL2)                   (JL3)
//
// exactly (primal active set on the box, at most 3n + 3 iterations, each a Cholesky of H on
// the free joints):
// the task acceleration closest to u that the joints can give within their limits, and the
// commanded ν where that is not unique (the nullspace, a singular pose). ρ also damps the
// inverse of J there. Allocation: the constructor only.
#pragma once

#include "mpic/arm/small_cholesky.hpp"

#include <Eigen/Dense>
#include <limits>

namespace mpic {

/// Settings of the joint-limit rows (ArmSettings::joint_limits).
struct JointLimitSettings {
  bool enabled = true;                ///< false: no rows (the model's limits are ignored)
  double position_margin = 0.05;      ///< [rad] (or [m], prismatic) the range is shrunk by, each side
  double velocity_margin = 0.1;       ///< [-] fraction of the velocity limit kept in reserve
  double brake_acceleration = 3.0;    ///< [rad/s²] a of the braking-distance bound b(d)
  double correction_acceleration = 10.0;  ///< [rad/s²] a_c: the most (JL2) asks of a joint above its bound
  double regularization = 1e-3;       ///< ρ of (JL3) [-]
  /// Singular zone: below this smallest singular value σ_min of J [m] (translation and
  /// rotation rows alike), (JL3) runs every tick with ρ = max(ρ, λ_max² (1 − (σ_min/ε)²))
  /// (λ_max = pinv.damping) and ν_ref replaced by the posture's share minus q̇ / T_s: a damped
  /// least squares that also damps the joint motion the task cannot see. 0 = off.
  double singular_value_threshold = 0.05;
  double singular_damping_time = 0.1;  ///< [s] T_s
  /// [rad/s²] A_s: in the singular zone (JL3) is solved on the box (JL2) ∩ [−A_s, A_s] (a joint
  /// already outside that intersection keeps its own (JL2) side), so |ν_i| ≤ A_s there whatever
  /// σ_min, λ or u are (docs/safety-edges.md). Must be ≥ correction_acceleration.
  double singular_acceleration = 20.0;
  /// MPIC: the joint bounds (JL1) also as rows of the QP, the task velocity box of the axes
  /// with a finite bound shrunk each tick to the largest box whose image under the damped J⁺
  /// keeps (JL1) (docs/theory.md §9, (JR1)–(JR4)). Needs a finite velocity bound on the axis.
  bool qp_rows = true;
  /// false: the filter (JL3) is not applied outside the singular zone (the rows and the
  /// singular zone's least squares only; for tests). The bounds (JL1) are still computed.
  bool filter = true;
  double row_damping = 0.01;          ///< λ of the rows' J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹ [m]
  void validate() const;              ///< throws std::invalid_argument naming the field
};

/// Which side of a joint's bound held it (JointLimitFilter::held()).
enum JointHold : signed char {
  kJointFree = 0,
  kJointPosition = 1,  ///< the braking-distance bound of the position range
  kJointVelocity = 2,  ///< the velocity limit
};

class JointLimitFilter {
 public:
  JointLimitFilter() = default;
  /// lower/upper: the range from the model [rad] (±inf = none), velocity: the velocity limit
  /// [rad/s] (> 0, inf = none). Throws std::invalid_argument (parameter, index, value).
  JointLimitFilter(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper, const Eigen::VectorXd& velocity,
                   const JointLimitSettings& s, double dt);
  int dof() const { return n_; }
  bool enabled() const { return s_.enabled && n_ > 0; }

  /// The box (JL2) on ν at the joint state (q, q̇). No allocation.
  void bounds(const Eigen::VectorXd& q, const Eigen::VectorXd& dq) noexcept;
  /// nu: in ν_ref, out the filtered ν. J, a = u − J̇ q̇ the task terms of (JL3). Returns true when
  /// ν_ref violated (JL2) and was replaced by the solution of (JL3). Call bounds() first.
  /// No allocation, never throws; a non-finite input leaves ν clipped to the box.
  bool apply(const Eigen::Matrix<double, 6, Eigen::Dynamic>& J, const Eigen::Matrix<double, 6, 1>& a,
             Eigen::Ref<Eigen::VectorXd> nu) noexcept;
  /// (JL3) solved whether or not ν_ref satisfies (JL2), with ρ = rho and the regularization
  /// toward nu_reg instead of ν_ref (the singular zone), on the box (JL2) narrowed to
  /// [−nu_abs_max, nu_abs_max] (nu_min()/nu_max() then report the narrowed box). Returns true.
  bool solve(const Eigen::Matrix<double, 6, Eigen::Dynamic>& J, const Eigen::Matrix<double, 6, 1>& a,
             Eigen::Ref<Eigen::VectorXd> nu, double rho, const Eigen::VectorXd& nu_reg,
             double nu_abs_max = std::numeric_limits<double>::infinity()) noexcept;

  const Eigen::VectorXd& nu_min() const { return lo_; }    ///< (JL2) lower side [rad/s²]
  const Eigen::VectorXd& nu_max() const { return hi_; }    ///< (JL2) upper side [rad/s²]
  const Eigen::VectorXd& v_min() const { return vlo_; }    ///< (JL1) v̲ [rad/s]
  const Eigen::VectorXd& v_max() const { return vhi_; }    ///< (JL1) v̄ [rad/s]
  /// Per joint, after apply(): the bound that the filtered ν sits on (kJointFree if none).
  const Eigen::Matrix<signed char, Eigen::Dynamic, 1>& held() const { return held_; }
  /// The first joint held by its position bound after apply() (−1: none); likewise velocity.
  int first_position_hold() const { return first_pos_; }
  int first_velocity_hold() const { return first_vel_; }
  int iterations() const { return iterations_; }           ///< active-set iterations of the last apply()
  const Eigen::VectorXd& lower() const { return q_lo_; }   ///< range with the margin [rad]
  const Eigen::VectorXd& upper() const { return q_hi_; }
  const Eigen::VectorXd& velocity() const { return v_lim_; }  ///< velocity limit with the margin [rad/s]
  const JointLimitSettings& settings() const { return s_; }
  /// b(d) of (JL1) for this filter's a and dt.
  double braking_speed(double d) const noexcept;

 private:
  JointLimitSettings s_;
  double dt_ = 0.002;
  int n_ = 0;
  Eigen::VectorXd q_lo_, q_hi_, v_lim_;
  Eigen::VectorXd lo_, hi_, vlo_, vhi_;
  Eigen::Matrix<signed char, Eigen::Dynamic, 1> pos_side_;  // which (JL1) side came from the range: bit 1 lo, bit 2 hi
  Eigen::Matrix<signed char, Eigen::Dynamic, 1> held_;
  Eigen::Matrix<signed char, Eigen::Dynamic, 1> state_;     // active set: −1 at lo, +1 at hi, 0 free
  Eigen::MatrixXd H_;
  Eigen::VectorXd g_, x_, y_, r_, grad_, ref_;
  Eigen::VectorXi free_;                                    // the free joints of an active-set step
  detail::JointCholesky chol_;                              // H on them
  bool qp(const Eigen::Matrix<double, 6, Eigen::Dynamic>& J, const Eigen::Matrix<double, 6, 1>& a,
          Eigen::Ref<Eigen::VectorXd> nu, double rho, const Eigen::VectorXd* nu_reg) noexcept;
  int first_pos_ = -1, first_vel_ = -1, iterations_ = 0;
};

/// The task speed bound as a safety filter (for IC, which has no QP of eq. 25; docs/theory.md
/// §9, (TV1)–(TV2)). Over one period the task velocity becomes ṗ⁺ = ṗ + dt u (eq. 4, the
/// double integrator), and every bounded axis i must keep v̲ᵢ ≤ ṗᵢ⁺ ≤ v̄ᵢ, a box on u:
///
///   (v̲ᵢ − ṗᵢ)/dt ≤ uᵢ ≤ (v̄ᵢ − ṗᵢ)/dt,                                          (TV1)
///
/// widened so that an axis found beyond its bound slows at no more than a_c. clip() puts the
/// impedance law's u into (TV1) before the torque law. The joint-limit filter (JL3) may then
/// change the task acceleration the joints give, u_a = J ν + J̇ q̇; hold() keeps u_a in (TV1) by
///
///   ν ← ν_s + t* (ν − ν_s),  t* = the largest t ∈ [0, 1] with u_a(t) in (TV1),           (TV2)
///
/// ν_s = the braking acceleration −β q̇/dt (β = 1 − e^{−dt/T_b}) clipped into (JL2): both
/// boxes are convex, so ν stays in (JL2), and u_a(t) is affine in t (exact, O(6 n)).
/// Allocation: none after set_limits().
class TaskVelocityFilter {
 public:
  /// lo, hi [m/s; rad/s] per task axis (±inf = unbounded), lo ≤ 0 ≤ hi; correction a_c
  /// [m/s², rad/s²] > 0. Throws std::invalid_argument naming the index.
  void set_limits(const Eigen::Matrix<double, 6, 1>& lo, const Eigen::Matrix<double, 6, 1>& hi, double dt,
                  double correction);
  void clear() noexcept { active_ = false; }
  bool active() const { return active_; }
  /// The box (TV1) at the task velocity v. No allocation.
  void bounds(const Eigen::Matrix<double, 6, 1>& v) noexcept;
  /// u into (TV1); true when it changed. Call bounds() first.
  bool clip(Eigen::Matrix<double, 6, 1>& u) const noexcept;
  /// (TV2): u_s = J ν_s + J̇q̇, u_f = J ν + J̇q̇ (u_a of ν and of ν_s). Returns t* (1 = ν kept);
  /// nu ← ν_s + t* (ν − ν_s).
  double hold(const Eigen::Matrix<double, 6, 1>& u_s, const Eigen::Matrix<double, 6, 1>& u_f,
              Eigen::Ref<Eigen::VectorXd> nu, const Eigen::VectorXd& nu_s) const noexcept;
  const Eigen::Matrix<double, 6, 1>& v_min() const { return v_lo_; }   ///< [m/s; rad/s]
  const Eigen::Matrix<double, 6, 1>& v_max() const { return v_hi_; }
  const Eigen::Matrix<double, 6, 1>& u_min() const { return u_lo_; }   ///< (TV1) at the last bounds()
  const Eigen::Matrix<double, 6, 1>& u_max() const { return u_hi_; }

 private:
  bool active_ = false;
  double dt_ = 0.002, ac_ = 10.0;
  Eigen::Matrix<double, 6, 1> v_lo_ = Eigen::Matrix<double, 6, 1>::Zero(), v_hi_ = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> u_lo_ = Eigen::Matrix<double, 6, 1>::Zero(), u_hi_ = Eigen::Matrix<double, 6, 1>::Zero();
};

}  // namespace mpic
