// mpic::ArmController: the safety paths of the step: the external-torque observer and the
// collision / model-mismatch detection with its reactions, the MPIC's joint-limit rows, the
// braking command and the output stage (see arm_controller.hpp).
#include "arm_controller_impl.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mpic {

using arm_internal::all_finite;
using arm_internal::kGravity;
using arm_internal::seconds_since;
using detail::fail;

// The generalized-momentum observer (OB1)–(OB2) on the measured state of this step, with the
// torque that acted over the last period: the last command (+ G when the robot adds it) less
// the model's joint friction.
void ArmController::observe(ArmOutput& out) noexcept {
  if (obs_.dof() == 0) return;
  if (!have_tau_m_) {
    tau_m_ = dyn_.nle;  // nothing applied yet: start the observer at rest on the model
  }
  if (settings_.robot_adds_gravity && have_tau_m_) tau_m_ += dyn_.gravity;
  tau_m_.array() -= damping_.array() * dq_.array();
  tau_m_.array() -= coulomb_.array() * (dq_.array() / settings_.friction_velocity).tanh();
  if (!have_tau_m_) {
    obs_.reset();
    mon_.reset();
    jtf_filt_.setZero();  // r restarts at 0: so does the sensor's share
  }
  if (obs_.update(dyn_.M, dq_, dyn_.nle, tau_m_)) {
    out.tau_ext = obs_.residual();
    // eq. 1: −Jᵀ f acts on the arm; the sensor's share through the observer's own first-order
    // response (ṙ = K_O (τ_ext − r), explicit Euler as in (OB2)), so that a contact the F/T
    // sensor measures cancels in the difference also while it changes (CD0). Like τ_m, the
    // sample of the last step: the momentum of this step holds the force over the last period.
    if (have_tau_m_) jtf_filt_ += obs_alpha_ * (jtf_ - jtf_filt_);
    jtf_.noalias() = dyn_.J.transpose() * f_ff_;
    out.tau_unexplained = out.tau_ext;
    out.tau_unexplained += jtf_filt_;
  }
}

// Collision and model-mismatch detection (CD1)–(CD4) on the unexplained torque, once per
// episode each; the reactions latch until reset().
void ArmController::detect(const ArmInput& in, ArmOutput& out) noexcept {
  if (mon_.dof() == 0) return;
  const bool reacting = collision_stop_ || collision_compliant_ || mismatch_stop_;
  if (!reacting) {
    unsigned ev = mon_.update(out.tau_unexplained);
    const double t = std::isfinite(in.t) ? in.t : static_cast<double>(episode_steps_) * settings_.dt;
    int j = -1;
    double dj = 0.0;
    if (ev & kDetectCollision) {
      // (CD3'): the threshold widened by the sensor's own innovation |Jᵀ f_ff − s| (CD0): while
      // the F/T sensor sees a fast change (an impact at the tool), its sample explains the
      // momentum of the period only to about that much. A touch on a link leaves it at 0.
      const double a = settings_.dt / settings_.detection.baseline_time;
      const Eigen::VectorXd& b = mon_.baseline();
      const Eigen::VectorXd& thr = mon_.collision_thresholds();
      double worst = 1.0;
      for (int i = 0; i < n_; ++i) {
        const double d = (out.tau_unexplained[i] - b[i]) / (1.0 - a);  // (CD2) from the updated b
        const double r = std::abs(d) / (thr[i] + std::abs(jtf_[i] - jtf_filt_[i]));
        if (r > worst) worst = r, j = i, dj = d;
      }
      if (j < 0) ev &= ~static_cast<unsigned>(kDetectCollision);
    }
    if (ev & kDetectCollision) {
      events_.collision_t = t;
      events_.collision_joint = j;
      events_.collision_torque = dj;
      events_.collision_threshold = mon_.collision_thresholds()[j];  // the nominal τ_c,j
      if (settings_.detection.collision_compliant)
        collision_compliant_ = true;
      else
        collision_stop_ = true;
    }
    if (ev & kDetectMismatch) {
      out.flags |= kArmFlagModelMismatch;
      if (events_.mismatch_steps++ == 0) {
        j = mon_.mismatch_joint();
        events_.mismatch_t = t;
        events_.mismatch_joint = j;
        events_.mismatch_torque = mon_.mismatch_torque();
        events_.mismatch_threshold = mon_.mismatch_thresholds()[j];
      }
      if (settings_.detection.mismatch_stop && !(ev & kDetectCollision)) mismatch_stop_ = true;
    }
  }
  if (collision_stop_ || collision_compliant_) out.flags |= kArmFlagCollision;
  if (mismatch_stop_) out.flags |= kArmFlagModelMismatch;
}

// The compliant reaction: the impedance with zero stiffness and no reference,
// u = M_v⁻¹ (−D_v ṗ − f_ext) (eq. 6 with K_v = 0, ṗ_r = p̈_r = 0), through the torque law (gravity
// and the tool held, eq. 1), plus the joint damping −D_c q̇.
void ArmController::compliant(ArmOutput& out) noexcept {
  const Impedance& imp = impedance();
  const Eigen::Matrix<double, 6, 6> Mv = imp.mass(), Dv = imp.damping();
  const Vector6d rhs = -(Dv * out.v) - f_;
  out.u = Mv.ldlt().solve(rhs);
  out.status = Status::kOptimal;
  out.mpic_flags = 0;
  out.iterations = 0;
  out.slack = 0.0;
}


// MPIC: the joint-limit rows (JR1)–(JR4). The joint bounds (JL1) of the next tick, mapped
// through the damped J⁺ into the largest inner box of the setup's velocity box: every ṗ in the
// box gives q̇ = J⁺ ṗ within (JL1). The MPIC's velocity rows take that box (in place, no
// allocation). Returns true when the box is smaller than the setup's.
bool ArmController::joint_limit_rows(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, const Vector6d& v) noexcept {
  jl_.bounds(q, dq);
  jl_bounds_fresh_ = true;  // the torque law of this step reuses them
  const double lam = settings_.joint_limits.row_damping;
  Eigen::Matrix<double, 6, 6> A;
  A.noalias() = dyn_.J * dyn_.J.transpose();
  A.diagonal().array() += lam * lam;
  // J⁺ = Jᵀ (JJᵀ + λ²I)⁻¹                                                                  (JR1)
  // (a 6 × 6 Cholesky in plain loops, include/mpic/arm/small_cholesky.hpp); a non-finite or
  // not positive definite A (a non-finite J) gives a NaN J⁺ and, below, the setup's box
  if (jr_chol_.factor(A)) {
    jr_P_ = dyn_.J.transpose();
    jr_chol_.solve_right_in_place(jr_P_);  // Jᵀ (JJᵀ + λ²I)⁻¹
  } else {
    jr_P_.setConstant(std::numeric_limits<double>::quiet_NaN());
  }
  Vector6d lo = Vector6d::Zero(), hi = Vector6d::Zero();  // the axes without rows: 0, unused
  for (int a = 0; a < 6; ++a)
    if (jr_axis_[a]) lo[a] = jr_lo0_[a], hi[a] = jr_hi0_[a];
  jr_joint_ = -1;
  const Eigen::VectorXd& vlo = jl_.v_min();
  const Eigen::VectorXd& vhi = jl_.v_max();
  bool shrunk = false;
  for (int i = 0; i < n_; ++i) {
    // (JR2): the row's extremes over the box, the axes without rows at their current speed
    double rest = 0.0, cp = 0.0, cm = 0.0;
    for (int a = 0; a < 6; ++a) {
      const double p = jr_P_(i, a);
      if (!jr_axis_[a]) {
        rest += p * v[a];
      } else if (p > 0.0) {
        cp += p * hi[a], cm += p * lo[a];
      } else {
        cp += p * lo[a], cm += p * hi[a];
      }
    }
    // (JR3): the sides that reach the bound scaled onto it (0 in the box: a joint beyond its
    // bound stops moving toward it; the filter brings it back)
    const double bh = std::max(0.0, vhi[i] - rest), bl = std::min(0.0, vlo[i] - rest);
    const double vl = jl_.velocity()[i];
    if (cp > bh) {
      if (jr_joint_ < 0 && vhi[i] < vl) jr_joint_ = i;  // its range (the braking bound), not its speed
      const double f = bh / cp;
      for (int a = 0; a < 6; ++a)
        if (jr_axis_[a]) (jr_P_(i, a) > 0.0 ? hi[a] : lo[a]) *= f;
      shrunk = true;
    }
    if (cm < bl) {
      if (jr_joint_ < 0 && vlo[i] > -vl) jr_joint_ = i;
      const double f = bl / cm;
      for (int a = 0; a < 6; ++a)
        if (jr_axis_[a]) (jr_P_(i, a) > 0.0 ? lo[a] : hi[a]) *= f;
      shrunk = true;
    }
  }
  if (!lo.allFinite() || !hi.allFinite()) {  // a non-finite J or bound: the setup's box
    for (int a = 0; a < 6; ++a)
      if (jr_axis_[a]) lo[a] = jr_lo0_[a], hi[a] = jr_hi0_[a];
    shrunk = false;
    jr_joint_ = -1;
  }
  bool same = true;  // the box of the last write: nothing to tell the QP
  for (int a = 0; a < 6; ++a)
    if (jr_axis_[a]) same &= jr_lim_.velocity_min[a] == lo[a] && jr_lim_.velocity_max[a] == hi[a];
  if (same) return shrunk;
  for (int a = 0; a < 6; ++a)
    if (jr_axis_[a]) jr_lim_.velocity_min[a] = lo[a], jr_lim_.velocity_max[a] = hi[a];
  try {
    mpic_->set_limits(jr_lim_);  // (JR4): the same rows, new values (no allocation)
  } catch (...) {
    return false;
  }
  return shrunk;
}

// The braking command: q̇ → q̇ e^{−dt/T_b} per period on the dead-reckoned joint state,
// τ = M ν + C q̇ + G (+ damping) + Jᵀ f_tool, ν = −q̇ (1 − e^{−dt/T_b}) / dt.
void ArmController::brake(const ArmInput& in, ArmOutput& out) noexcept {
  out.flags |= kArmFlagBrake;
  out.iterations = 0;
  out.slack = 0.0;
  out.mpic_flags = 0;
  const double dt = settings_.dt;
  if (!braking_) {
    braking_ = true;
    q_brake_ = q_valid_;
    dq_brake_ = dq_valid_;
  }
  if (!have_valid_ || !compute_dynamics(in, q_brake_, dq_brake_) ||
      (in.use_dynamics && (out.flags & (kArmFlagJointInvalid | kArmFlagMalformed)))) {
    out.tau.setZero();  // no joint state was ever valid: nothing to hold
    out.nu.setZero();
    out.u.setZero();
    out.u_applied.setZero();
    return;
  }
  out.nu = -dq_brake_ * ((1.0 - std::exp(-dt / settings_.brake_time_constant)) / dt);
  h_ = dyn_.nle;
  if (settings_.robot_adds_gravity) h_ -= dyn_.gravity;
  Vector6d f_tool = Vector6d::Zero();
  if (tool_mass_ > 0.0) {  // the robot holds the tool: [−m g; (R c) × (−m g)] at the ee point
    const Eigen::Vector3d F = -tool_mass_ * Eigen::Vector3d(kGravity[0], kGravity[1], kGravity[2]);
    f_tool.head<3>() = F;
    f_tool.tail<3>() = (dyn_.rotation * tool_com_).cross(F);
  }
  law_.inverse_dynamics(dyn_, out.nu, h_, f_tool, out.tau);
  if (settings_.compensate_damping) out.tau.array() += damping_.array() * dq_brake_.array();
  out.u.noalias() = dyn_.J * out.nu;
  out.u += dyn_.Jdot_qdot;
  out.u_applied = out.u;
  q_brake_ += dq_brake_ * dt + 0.5 * dt * dt * out.nu;  // dead reckoning for the next period
  dq_brake_ += dt * out.nu;
  if (!all_finite(out.tau, 1e300) || !all_finite(out.u, 1e300)) {
    out.tau = h_;  // gravity (and C q̇) only
    out.u.setZero();
    out.u_applied.setZero();
    if (!all_finite(out.tau, 1e300)) out.tau.setZero();
  }
}

// 6. torque limits, then the optional low-pass and rate limit (libfranka's order).
void ArmController::output_stage(const ArmInput& in, ArmOutput& out) noexcept {
  if (!all_finite(out.tau, std::numeric_limits<double>::infinity())) {
    out.flags |= kArmFlagTorqueNonFinite;
    out.tau.setZero();
  }
  if (torque_clip(tau_max_, out.tau)) out.flags |= kArmFlagSaturated;
  const bool have_last = in.use_tau_last ? all_finite(in.tau_last, 1e300) : have_tau_last_;
  if (have_last) {
    const Eigen::VectorXd& last = in.use_tau_last ? in.tau_last : tau_last_;
    torque_lowpass(settings_.torque_cutoff, settings_.dt, last, out.tau);
    if (torque_rate_limit(settings_.max_torque_rate, settings_.dt, last, out.tau)) out.flags |= kArmFlagRateLimited;
    torque_clip(tau_max_, out.tau);
  }
  tau_last_ = out.tau;
  have_tau_last_ = true;
}

}  // namespace mpic
