// mpic::ArmController: one control tick from joint measurements to joint torques (see
// arm_controller.hpp for the steps and the safety paths): the checks, the dynamics, the
// impedance law, the torque law and step() itself. Setup: arm_controller_setup.cpp; the
// observer, detection, joint-limit rows, braking and output stage: arm_controller_safety.cpp.
#include "arm_controller_impl.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mpic {

using arm_internal::all_finite;
using arm_internal::kGravity;
using arm_internal::seconds_since;
using detail::fail;

void ArmController::note_events(const ArmInput& in, ArmOutput& out) noexcept {
  const double t = std::isfinite(in.t) ? in.t : static_cast<double>(episode_steps_) * settings_.dt;
  ++episode_steps_;
  if (out.flags & kArmFlagJointLimit) {
    if (events_.joint_limit_steps++ == 0) events_.joint_limit_t = t, events_.joint_limit_joint = out.limit_joint;
  }
  if (out.flags & kArmFlagJointVelocityLimit) {
    if (events_.joint_velocity_steps++ == 0)
      events_.joint_velocity_t = t, events_.joint_velocity_joint = jl_.first_velocity_hold();
  }
  if (out.flags & kArmFlagTaskVelocityLimit) {
    if (events_.task_velocity_steps++ == 0) events_.task_velocity_t = t;
  }
  if (out.flags & kArmFlagSingular) {
    if (events_.singular_steps++ == 0) events_.singular_t = t;
  }
}

// 1. checks. Returns false when the joint data cannot be used (then the step brakes).
bool ArmController::inputs_valid(const ArmInput& in, unsigned& flags) noexcept {
  const double bound = settings_.max_abs_input;
  if (in.malformed || in.q.size() != n_ || in.dq.size() != n_ || in.wrench.size() != 6 ||
      (in.use_wrench_ff && in.wrench_ff.size() != 6) || in.p_ref.rows() != H_ || in.p_ref.cols() != 6 ||
      in.v_ref.rows() != H_ || in.v_ref.cols() != 6 || in.a_ref.rows() != H_ || in.a_ref.cols() != 6 ||
      (in.use_tau_last && in.tau_last.size() != n_) ||
      (in.use_dynamics && (in.dynamics.M.rows() != n_ || in.dynamics.M.cols() != n_ || in.dynamics.Minv.rows() != n_ ||
                           in.dynamics.Minv.cols() != n_ || in.dynamics.nle.size() != n_ ||
                           in.dynamics.gravity.size() != n_ || in.dynamics.J.cols() != n_))) {
    flags |= kArmFlagMalformed;
    return false;
  }
  bool ok = true;
  const detail::TimeOrder order = detail::time_order(in.t, last_t_, settings_.max_time_gap);
  if (order == detail::TimeOrder::kBackwards) {
    flags |= kArmFlagStale;
    ok = false;
  } else if (order == detail::TimeOrder::kGap) {
    flags |= kArmFlagTimeGap;
  }
  if (!all_finite(in.q, bound) || (settings_.velocity_cutoff <= 0.0 && !all_finite(in.dq, bound))) {
    flags |= kArmFlagJointInvalid;
    ok = false;
  }
  if (in.use_dynamics) {
    const TaskDynamics& d = in.dynamics;
    if (!all_finite(d.M, bound) || !all_finite(d.Minv, bound) || !all_finite(d.nle, bound) ||
        !all_finite(d.gravity, bound) || !all_finite(d.J, bound) || !all_finite(d.Jdot_qdot, bound) ||
        !all_finite(d.position, bound) || !all_finite(d.rotation, bound)) {
      flags |= kArmFlagJointInvalid;
      ok = false;
    }
  } else if (!kin_) {
    flags |= kArmFlagNoDynamics;
    ok = false;
  }
  // the wrench: the last valid one is held
  if (all_finite(in.wrench, bound) && (!in.use_wrench_ff || all_finite(in.wrench_ff, bound))) {
    f_ = in.wrench;
    f_ff_ = in.use_wrench_ff ? Vector6d(in.wrench_ff) : f_;
    f_valid_ = f_;
    f_ff_valid_ = f_ff_;
    have_f_ = true;
  } else {
    flags |= kArmFlagWrenchInvalid;
    if (have_f_) {
      f_ = f_valid_;
      f_ff_ = f_ff_valid_;
    } else {
      f_.setZero();
      f_ff_.setZero();
    }
  }
  return ok;
}

bool ArmController::compute_dynamics(const ArmInput& in, const Eigen::VectorXd& q, const Eigen::VectorXd& dq) noexcept {
  if (in.use_dynamics) {
    const TaskDynamics& d = in.dynamics;
    dyn_.M = d.M;
    dyn_.Minv = d.Minv;
    dyn_.nle = d.nle;
    dyn_.gravity = d.gravity;
    dyn_.J = d.J;
    dyn_.Jdot_qdot = d.Jdot_qdot;
    dyn_.position = d.position;
    dyn_.rotation = d.rotation;
    return true;
  }
  if (!kin_) return false;
  kin_->update(q, dq, dyn_, settings_.robot_adds_gravity);
  return true;
}

// 4. the impedance law on x = [ṗ; p; f_ext] (eq. 7): IC (eq. 6, 14) or MPIC (eq. 15–25).
void ArmController::impedance_law(const ArmInput& in, ArmOutput& out) noexcept {
  const auto t0 = std::chrono::steady_clock::now();
  // reference: the last valid one is held
  const double bound = settings_.max_abs_input;
  if (all_finite(in.p_ref, bound) && all_finite(in.v_ref, bound) && all_finite(in.a_ref, bound)) {
    p_ref_valid_ = in.p_ref;
    v_ref_valid_ = in.v_ref;
    a_ref_valid_ = in.a_ref;
    have_ref_ = true;
  } else {
    out.flags |= kArmFlagReferenceInvalid;
    if (!have_ref_) {  // nothing valid yet: hold the current pose
      for (int k = 0; k < H_; ++k) p_ref_valid_.row(k) = out.p.transpose();
      v_ref_valid_.setZero();
      a_ref_valid_.setZero();
      have_ref_ = true;
    }
  }
  x0_.segment<6>(0) = out.v;
  x0_.segment<6>(6) = out.p;
  x0_.segment<6>(12) = f_;
  out.mpic_flags = 0;
  out.iterations = 0;
  out.slack = 0.0;
  if (in.use_u_command) {  // the caller's own law
    out.u = in.u_command;
    out.status = Status::kOptimal;
  } else if (mpic_) {
    mpic_in_.x0 = x0_;
    mpic_in_.u_prev = u_prev_;
    mpic_in_.x_ref.leftCols(6) = v_ref_valid_;
    mpic_in_.x_ref.middleCols(6, 6) = p_ref_valid_;
    mpic_in_.x_ref.rightCols(6).setZero();
    mpic_in_.u_ref = a_ref_valid_;
    mpic_in_.t = std::numeric_limits<double>::quiet_NaN();  // time is checked here, not twice
    out.status = mpic_->update(mpic_in_, mpic_out_);
    out.u = mpic_out_.u;
    out.mpic_flags = mpic_out_.flags;
    out.iterations = mpic_out_.iterations;
    out.slack = mpic_out_.slack;
  } else {
    xr_.segment<6>(0) = v_ref_valid_.row(0).transpose();
    xr_.segment<6>(6) = p_ref_valid_.row(0).transpose();
    xr_.segment<6>(12).setZero();
    ur_ = a_ref_valid_.row(0).transpose();
    ic_.update(x0_, xr_, ur_, uic_);  // u = u_r + K (x_r − x) (eq. 8–11)
    out.u = uic_;
    out.status = Status::kOptimal;
  }
  out.solve_time = seconds_since(t0);
}

// 5. the torque law (eqs. 1–4), friction and the nullspace posture; the joint-limit rows
// (JL1)–(JL3) on the joint acceleration ν (+ the posture's share M⁻¹ Nᵀ τ₀).
bool ArmController::torque_law(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, ArmOutput& out) noexcept {
  const bool tv = task_velocity_filter_active();
  u_tv_ = out.u;
  if (tv) {  // (TV1): the IC's u into the task speed bound's box
    tv_.bounds(out.v);
    if (tv_.clip(u_tv_)) out.flags |= kArmFlagTaskVelocityLimit;
  }
  if (!law_.joint_acceleration(dyn_, u_tv_, out.nu) || !out.nu.allFinite()) return false;
  out.manipulability = law_.manipulability();
  if (law_.damping_squared() > 0.0) out.flags |= kArmFlagSingular;
  const JointLimitSettings& js = settings_.joint_limits;
  // σ_min of J from the factor of J Jᵀ (+ λ² I) that joint_acceleration left; read it here,
  // before add_nullspace refactors that storage with J M⁻¹ Jᵀ
  const double sigma = jl_.enabled() && js.singular_value_threshold > 0.0 ? law_.smallest_singular_value() : 1.0;
  h_ = dyn_.nle;
  if (settings_.robot_adds_gravity) h_ -= dyn_.gravity;
  bool post = false;  // τ_post = Nᵀ τ₀ computed
  if (posture_on_) {
    tau0_.array() = kq_.array() * (q0_ - q).array() - dq_gain_.array() * dq.array();  // τ₀ = K_q (q₀ − q) − D_q q̇
    tau_post_.setZero();
    post = law_.add_nullspace(dyn_, tau0_, tau_post_);
  }
  bool filtered = false;
  out.limit_joint = -1;
  out.u_applied = u_tv_;
  if (jl_.enabled()) {
    if (!jl_bounds_fresh_) jl_.bounds(q, dq);  // (the rows computed them at this (q, q̇) already)
    nu_f_ = out.nu;
    if (post) nu_f_.noalias() += dyn_.Minv * tau_post_;  // q̈ of the posture torque
    Vector6d a = u_tv_ - dyn_.Jdot_qdot;
    out.min_singular_value = sigma;
    if (sigma < js.singular_value_threshold) {  // the singular zone: damped, and the hidden motion damped
      out.flags |= kArmFlagSingular;
      const double r = sigma / js.singular_value_threshold;
      const double lam = settings_.pinv.damping;
      const double rho = std::max(js.regularization, lam * lam * (1.0 - r * r));
      nu_reg_ = nu_f_ - out.nu;  // the posture's share, and the hidden motion damped
      nu_reg_ -= dq / js.singular_damping_time;
      filtered = jl_.solve(dyn_.J, a, nu_f_, rho, nu_reg_, js.singular_acceleration);  // |ν_i| ≤ A_s
    } else if (js.filter) {
      filtered = jl_.apply(dyn_.J, a, nu_f_);
    }
    if (filtered) {
      out.nu = nu_f_;
      if (jl_.first_position_hold() >= 0) {
        out.flags |= kArmFlagJointLimit;
        out.limit_joint = jl_.first_position_hold();
      }
      if (jl_.first_velocity_hold() >= 0) out.flags |= kArmFlagJointVelocityLimit;
      out.u_applied.noalias() = dyn_.J * out.nu;  // the task acceleration the joints give (the MPIC's u₋₁)
      out.u_applied += dyn_.Jdot_qdot;
    }
  }
  if (tv) {  // (TV2): the applied task acceleration kept in (TV1), toward the braking ν_s
    const double beta = -std::expm1(-settings_.dt / settings_.brake_time_constant);
    nu_s_ = dq * (-beta / settings_.dt);
    if (jl_.enabled()) nu_s_ = nu_s_.cwiseMax(jl_.nu_min()).cwiseMin(jl_.nu_max());
    Vector6d u_f, u_s;
    u_f.noalias() = dyn_.J * out.nu;
    u_f += dyn_.Jdot_qdot;
    u_s.noalias() = dyn_.J * nu_s_;
    u_s += dyn_.Jdot_qdot;
    if (tv_.hold(u_s, u_f, out.nu, nu_s_) < 1.0) {
      out.flags |= kArmFlagTaskVelocityLimit;
      out.u_applied.noalias() = dyn_.J * out.nu;
      out.u_applied += dyn_.Jdot_qdot;
    }
  }
  law_.inverse_dynamics(dyn_, out.nu, h_, f_ff_, out.tau);  // τ = M ν + C q̇ + G + Jᵀ f_ext (eq. 1–2)
  if (settings_.compensate_damping)
    out.tau.array() += damping_.array() * (dq.array() + settings_.velocity_lead * nu_prev_.array());
  if (settings_.compensate_coulomb)
    out.tau.array() += coulomb_.array() * (dq.array() / settings_.friction_velocity).tanh();
  nu_prev_ = out.nu;
  if (post && !filtered) out.tau += tau_post_;  // filtered: the posture is in ν already
  return all_finite(out.tau, std::numeric_limits<double>::infinity());
}

Status ArmController::step(const ArmInput& in, ArmOutput& out) noexcept {
  const auto t0 = std::chrono::steady_clock::now();
  out.flags = 0;
  out.limit_joint = -1;
  out.status = Status::kOptimal;
  jl_bounds_fresh_ = false;
  if (out.tau.size() != n_ || out.nu.size() != n_) {  // an output not made by make_output(): nothing to write to
    out.status = Status::kInvalidInput;
    ++counts_[static_cast<int>(out.status)];
    return out.status;
  }
  const bool joints_ok = inputs_valid(in, out.flags);
  bool brake_now = !joints_ok;
  if (in.brake) {
    out.flags |= kArmFlagBrakeRequested;
    brake_now = true;
  }
  if (joints_ok) {
    // the joint state of this step: q̇ measured, or estimated from q (filtered derivative)
    q_ = in.q;
    if (settings_.velocity_cutoff > 0.0) {
      if (!have_q_prev_) {
        dq_filt_.setZero();
      } else if (out.flags & kArmFlagTimeGap) {
        dq_filt_ = (q_ - q_prev_) / (in.t - last_t_);  // restart over the real elapsed time
      } else {
        dq_filt_ += alpha_v_ * ((q_ - q_prev_) / settings_.dt - dq_filt_);
      }
      q_prev_ = q_;
      have_q_prev_ = true;
      dq_ = dq_filt_;
    } else {
      dq_ = in.dq;
    }
    if (std::isfinite(in.t)) last_t_ = in.t;
    q_valid_ = q_;
    dq_valid_ = dq_;
    have_valid_ = true;
    if (posture_q_from_first_) {
      q0_ = q_;
      posture_q_from_first_ = false;
    }
  }
  if (!brake_now) {
    braking_ = false;
    compute_dynamics(in, q_, dq_);                       // 2. dynamics of the measured state
    out.p.head<3>() = dyn_.position - origin_;            // 3. p = [x − origin; log₃(R R_refᵀ)]
    out.p.tail<3>() = pinocchio::log3(dyn_.rotation * R_ref_.transpose());
    out.v.noalias() = dyn_.J * dq_;                       //    ṗ = J q̇
    observe(out);                                         //    the external torque (OB2)
    detect(in, out);                                      //    collision, model mismatch (CD1)–(CD4)
    if (collision_stop_ || mismatch_stop_) {              //    their stop: braking on the measured state
      brake_now = true;
      braking_ = false;
    } else if (collision_compliant_) {
      compliant(out);                                     //    zero stiffness, gravity held
    } else {
      if (jr_on_ && joint_limit_rows(q_, dq_, out.v)) out.flags |= kArmFlagJointLimitRows;  // (JR1)–(JR4)
      impedance_law(in, out);                             // 4. u
    }
    if (brake_now) {
    } else if (!out.u.allFinite()) {  // ±inf too: the rows below must not turn it into a finite command
      out.flags |= kArmFlagCommandNonFinite;
      brake_now = true;
    } else if (!torque_law(q_, dq_, out)) {               // 5. τ
      out.flags |= kArmFlagTorqueNonFinite;
      brake_now = true;
    } else if (collision_compliant_) {
      out.tau.noalias() -= settings_.detection.compliant_damping * dq_;
    }
    if ((out.flags & kArmFlagJointLimitRows) && jr_joint_ >= 0 && !(out.flags & kArmFlagJointLimit)) {
      out.flags |= kArmFlagJointLimit;  // the rows hold a joint at its range (the filter did not need to)
      out.limit_joint = jr_joint_;
    }
    if (out.flags & (kArmFlagWrenchInvalid | kArmFlagReferenceInvalid)) out.status = Status::kInvalidInput;
  }
  if (brake_now) {
    out.solve_time = 0.0;
    brake(in, out);
    out.status = (out.flags & (kArmFlagJointInvalid | kArmFlagMalformed | kArmFlagNoDynamics))
                     ? Status::kInvalidInput
                     : Status::kStaleInput;
    if (out.flags & kArmFlagMalformed || !have_valid_) {
      // no usable state this step: p and v stay the last ones
    } else if (!(out.flags & (kArmFlagJointInvalid))) {
      out.p.head<3>() = dyn_.position - origin_;
      out.p.tail<3>() = pinocchio::log3(dyn_.rotation * R_ref_.transpose());
      out.v.noalias() = dyn_.J * dq_brake_;
    }
  }
  output_stage(in, out);                                  // 6. limits, filter, rate
  if (brake_now) {                                        // the observer restarts after braking
    obs_.reset();
    have_tau_m_ = false;
    mon_.reset();
    jtf_filt_.setZero();
    out.tau_ext.setZero();
    out.tau_unexplained.setZero();
  } else {
    tau_m_ = out.tau;                                     // acts over the next period
    have_tau_m_ = true;
  }
  note_events(in, out);
  u_prev_ = out.u_applied;
  ++counts_[static_cast<int>(out.status)];
  out.step_time = seconds_since(t0);
  return out.status;
}


}  // namespace mpic
