// mpic::ArmController: one control tick from joint measurements to joint torques (see
// arm_controller.hpp for the steps and the safety paths).
#include "mpic/arm_controller.hpp"

#include "../validate.hpp"
#include "arm_model_impl.hpp"

#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>

namespace mpic {

using detail::fail;

namespace {

constexpr double kGravity[3] = {0.0, 0.0, -9.81};  // [m/s²], world

template <class V>
bool all_finite(const V& v, double bound) {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    if (!(std::abs(v.data()[i]) <= bound)) return false;
  return true;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Pinocchio's configuration of the neutral pose (cos θ = 1, sin θ = 0 for continuous joints).
Eigen::VectorXd neutral_configuration(const ArmModel::Impl& m) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(m.model.nq);
  for (std::size_t j = 0; j < m.idx_q.size(); ++j)
    if (m.continuous[j]) q[m.idx_q[j]] = 1.0;
  return q;
}

}  // namespace

void ArmSettings::validate() const {
  auto positive = [](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) fail(std::string(name) + ": must be finite and > 0, got " + detail::num(v));
  };
  auto nonneg = [](const char* name, double v, bool allow_inf) {
    if (!(v >= 0.0) || (!allow_inf && !std::isfinite(v)))
      fail(std::string(name) + ": must be " + (allow_inf ? "" : "finite and ") + ">= 0, got " + detail::num(v));
  };
  positive("dt [s]", dt);
  nonneg("pinv.damping", pinv.damping, false);
  positive("pinv.threshold", pinv.threshold);
  nonneg("velocity_lead [s]", velocity_lead, false);
  positive("friction_velocity [rad/s]", friction_velocity);
  nonneg("velocity_cutoff [Hz]", velocity_cutoff, false);
  nonneg("torque_cutoff [Hz]", torque_cutoff, false);
  if (!(max_torque_rate > 0.0)) fail("max_torque_rate [N m/s]: must be > 0 (inf = off), got " + detail::num(max_torque_rate));
  positive("brake_time_constant [s]", brake_time_constant);
  nonneg("max_time_gap [s]", max_time_gap, true);
  positive("max_abs_input", max_abs_input);
  joint_limits.validate();
  nonneg("observer_gain [1/s]", observer_gain, false);
  positive("task_correction_acceleration [m/s^2]", task_correction_acceleration);
  detection.validate();
}


/// Pinocchio workspace of one controller.
struct ArmController::Kinematics {
  explicit Kinematics(const ArmModel::Impl& m)
      : arm(m), data(m.model), qpin(neutral_configuration(m)), zero(Eigen::VectorXd::Zero(m.n)) {}
  const ArmModel::Impl& arm;  // owned by ArmController::model_
  pinocchio::Data data;
  Eigen::VectorXd qpin, zero;

  /// Fills every term of eqs. 1–3 at (q, q̇). No allocation. G only when `gravity`.
  void update(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, TaskDynamics& d, bool gravity) {
    const auto& m = arm.model;
    arm.configuration(q, qpin);
    pinocchio::crba(m, data, qpin, pinocchio::Convention::LOCAL);  // M with armature (upper triangle)
    pinocchio::nonLinearEffects(m, data, qpin, dq);                // C(q, q̇) q̇ + G(q)
    if (gravity) pinocchio::computeGeneralizedGravity(m, data, qpin);
    pinocchio::forwardKinematics(m, data, qpin, dq, zero);         // q̈ = 0: the drift J̇ q̇ (eq. 3)
    pinocchio::computeJointJacobians(m, data);                     // at the placements just computed
    const auto& X = pinocchio::updateFramePlacement(m, data, arm.ee_id);
    d.J.setZero();
    pinocchio::getFrameJacobian(m, data, arm.ee_id, pinocchio::LOCAL_WORLD_ALIGNED, d.J);
    d.Jdot_qdot =
        pinocchio::getFrameClassicalAcceleration(m, data, arm.ee_id, pinocchio::LOCAL_WORLD_ALIGNED).toVector();
    pinocchio::cholesky::decompose(m, data);                       // M = U D Uᵀ
    pinocchio::cholesky::computeMinv(m, data, d.Minv);             // M⁻¹ from the factor
    // Pinocchio fills the upper triangles only
    d.M.triangularView<Eigen::Upper>() = data.M.triangularView<Eigen::Upper>();
    d.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    d.Minv.triangularView<Eigen::StrictlyLower>() = d.Minv.transpose().triangularView<Eigen::StrictlyLower>();
    d.nle = data.nle;
    if (gravity) d.gravity = data.g;
    d.position = X.translation();
    d.rotation = X.rotation();
  }
};

ArmController::ArmController(const ArmModel& model, const Impedance& impedance, const ArmSettings& settings,
                             MPIC* mpic)
    : model_(model),
      imp_(impedance),
      settings_(settings),
      mpic_(mpic),
      n_(model.dof()),
      H_(mpic ? mpic->horizon() : 1),
      ic_(impedance),
      law_(model.dof(), settings.pinv),
      dyn_(model.dof()) {
  settings_.validate();
  if (imp_.dim() != 6) fail("impedance: the arm controller needs a 6-D impedance, got m=" + std::to_string(imp_.dim()));
  if (mpic_) {
    if (mpic_->dim() != 6) fail("controller: the MPIC must be 6-D, got m=" + std::to_string(mpic_->dim()));
    const Impedance& mi = mpic_->impedance();
    if (mi.mass() != imp_.mass() || mi.damping() != imp_.damping() || mi.stiffness() != imp_.stiffness())
      fail("controller: the MPIC's impedance differs from `impedance`");
    if (std::abs(mpic_->settings().dt - settings_.dt) > 1e-12 * settings_.dt)
      fail("dt: " + detail::num(settings_.dt) + " s differs from the MPIC's dt " + detail::num(mpic_->settings().dt) + " s");
    mpic_in_ = mpic_->make_input();
    mpic_out_ = mpic_->make_output();
  }
  if (settings_.max_time_gap == 0.0) settings_.max_time_gap = 5.0 * settings_.dt;
  const ArmModel::Impl& mi = model_.impl();
  if (mi.kinematic) kin_ = std::make_unique<Kinematics>(mi);
  tau_max_ = mi.tau_max;
  damping_ = mi.damping;
  coulomb_ = mi.coulomb;
  tool_mass_ = mi.tool_mass;
  tool_com_ = mi.tool_com;
  q0_ = Eigen::VectorXd::Zero(n_);
  kq_ = dq_gain_ = Eigen::VectorXd::Zero(n_);
  q_ = dq_ = h_ = tau0_ = nu_prev_ = tau_last_ = Eigen::VectorXd::Zero(n_);
  q_prev_ = dq_filt_ = q_valid_ = dq_valid_ = q_brake_ = dq_brake_ = Eigen::VectorXd::Zero(n_);
  x0_ = xr_ = Eigen::VectorXd::Zero(18);
  ur_ = uic_ = Eigen::VectorXd::Zero(6);
  p_ref_valid_ = v_ref_valid_ = a_ref_valid_ = RowMatrixXd::Zero(H_, 6);
  f_.setZero();
  f_ff_.setZero();
  f_valid_.setZero();
  f_ff_valid_.setZero();
  u_prev_.setZero();
  jl_ = JointLimitFilter(model_.position_lower(), model_.position_upper(), model_.velocity_limits(),
                         settings_.joint_limits, settings_.dt);
  nu_post_ = tau_post_ = nu_f_ = nu_reg_ = tau_m_ = nu_s_ = Eigen::VectorXd::Zero(n_);
  // MPIC: the joint-limit rows (JR1)–(JR4) on the axes whose velocity box is finite
  jr_axis_.setConstant(false);
  if (mpic_ && jl_.enabled() && settings_.joint_limits.qp_rows) {
    const Limits& L = mpic_->limits();
    for (int a = 0; a < 6; ++a) {
      jr_lo0_[a] = L.velocity_min[a];
      jr_hi0_[a] = L.velocity_max[a];
      jr_axis_[a] = std::isfinite(jr_lo0_[a]) && std::isfinite(jr_hi0_[a]) && jr_lo0_[a] <= 0.0 && jr_hi0_[a] >= 0.0;
    }
    jr_on_ = jr_axis_.any();
    if (jr_on_) {
      jr_lim_ = L;
      jr_P_.setZero(n_, 6);
    }
  }
  if (settings_.observer_gain > 0.0) {
    obs_ = MomentumObserver(n_, settings_.observer_gain, settings_.dt);
    if (settings_.detection.collision || settings_.detection.mismatch)
      mon_ = ResidualMonitor(settings_.detection, tau_max_, settings_.dt);
    obs_alpha_ = std::min(1.0, settings_.observer_gain * settings_.dt);  // (OB2)'s step response
  }
  jtf_ = jtf_filt_ = Eigen::VectorXd::Zero(n_);
  alpha_v_ = settings_.velocity_cutoff > 0.0 ? 1.0 - std::exp(-2.0 * M_PI * settings_.velocity_cutoff * settings_.dt)
                                             : 1.0;
}

ArmController::~ArmController() = default;

int ArmController::dof() const { return n_; }
int ArmController::horizon() const { return H_; }

void ArmController::set_impedance(const Impedance& imp) {
  if (imp.dim() != 6) fail("impedance: the arm controller needs a 6-D impedance, got m=" + std::to_string(imp.dim()));
  if (mpic_) mpic_->set_impedance(imp);  // throws first (nothing changed) when the MPIC refuses
  imp_.assign(imp);
  ic_.set_impedance(imp);
}

ArmInput ArmController::make_input() const {
  ArmInput in;
  in.q = in.dq = Eigen::VectorXd::Zero(n_);
  in.wrench = in.wrench_ff = Eigen::VectorXd::Zero(6);
  in.p_ref = in.v_ref = in.a_ref = RowMatrixXd::Zero(H_, 6);
  in.tau_last = Eigen::VectorXd::Zero(n_);
  in.dynamics = TaskDynamics(n_);
  return in;
}

ArmOutput ArmController::make_output() const {
  ArmOutput out;
  out.tau = out.nu = out.tau_ext = out.tau_unexplained = Eigen::VectorXd::Zero(n_);
  return out;
}

void ArmController::set_task_velocity_limits(const Vector6d& lo, const Vector6d& hi) {
  tv_.set_limits(lo, hi, settings_.dt, settings_.task_correction_acceleration);
}

void ArmController::set_task_origin(const Eigen::Vector3d& origin) {
  detail::check_finite("task_origin", origin);
  origin_ = origin;
}

void ArmController::set_R_ref(const Eigen::Matrix3d& R) {
  detail::check_finite("R_ref", R);
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0)
    fail("R_ref: must be a 3x3 rotation matrix (orthonormal, det +1)");
  R_ref_ = R;
}

void ArmController::set_posture(const Eigen::VectorXd& q0, const Eigen::VectorXd& stiffness,
                                const Eigen::VectorXd& damping) {
  if (q0.size() != 0) {
    detail::check_size("posture q0", q0.size(), n_);
    detail::check_finite("posture q0", q0);
  }
  detail::check_size("posture stiffness", stiffness.size(), n_);
  detail::check_size("posture damping", damping.size(), n_);
  for (int i = 0; i < n_; ++i) {
    if (!(stiffness[i] >= 0.0) || !std::isfinite(stiffness[i]))
      fail("posture stiffness[" + std::to_string(i) + "]: must be finite and >= 0 [N m/rad], got " + detail::num(stiffness[i]));
    if (!(damping[i] >= 0.0) || !std::isfinite(damping[i]))
      fail("posture damping[" + std::to_string(i) + "]: must be finite and >= 0 [N m s/rad], got " + detail::num(damping[i]));
  }
  posture_q_from_first_ = q0.size() == 0;
  if (!posture_q_from_first_) q0_ = q0;
  kq_ = stiffness;
  dq_gain_ = damping;
  posture_on_ = (kq_.array() != 0.0).any() || (dq_gain_.array() != 0.0).any();
}

void ArmController::reset() {
  last_t_ = std::numeric_limits<double>::quiet_NaN();
  have_q_prev_ = have_valid_ = braking_ = have_f_ = have_ref_ = have_tau_last_ = false;
  dq_filt_.setZero();
  nu_prev_.setZero();
  u_prev_.setZero();
  events_ = ArmEvents{};
  episode_steps_ = 0;
  obs_.reset();
  have_tau_m_ = false;
  mon_.reset();
  jtf_filt_.setZero();
  collision_stop_ = collision_compliant_ = mismatch_stop_ = false;
  if (mpic_) mpic_->reset(Eigen::VectorXd::Zero(6));
}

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
    const JointLimitSettings& js = settings_.joint_limits;
    const double sigma = js.singular_value_threshold > 0.0 ? law_.smallest_singular_value() : 1.0;
    out.min_singular_value = sigma;
    if (sigma < js.singular_value_threshold) {  // the singular zone: damped, and the hidden motion damped
      out.flags |= kArmFlagSingular;
      const double r = sigma / js.singular_value_threshold;
      const double lam = settings_.pinv.damping;
      const double rho = std::max(js.regularization, lam * lam * (1.0 - r * r));
      nu_reg_ = nu_f_ - out.nu;  // the posture's share, and the hidden motion damped
      nu_reg_ -= dq / js.singular_damping_time;
      filtered = jl_.solve(dyn_.J, a, nu_f_, rho, nu_reg_);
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

void ArmController::set_ft_sensor(const std::string& frame, double tool_mass, const Eigen::Vector3d& com) {
  if (!kin_) fail("set_ft_sensor: the model has no kinematics (ArmModel::external)");
  const auto& m = kin_->arm.model;
  const auto fid = kin_->arm.frame_id(frame, "frame");
  if (m.frames[fid].parentJoint != m.frames[kin_->arm.ee_id].parentJoint)
    fail("frame='" + frame + "': must be rigidly attached to the joint of the ee frame");
  if (!(tool_mass >= 0.0) || !std::isfinite(tool_mass))
    fail("tool_mass: must be finite and >= 0 [kg], got " + detail::num(tool_mass));
  detail::check_finite("tool_com_in_sensor", com);
  ft_frame_ = static_cast<long>(fid);
  ft_tool_mass_ = tool_mass;
  ft_tool_com_ = com;
}

bool ArmController::sensor_wrench(const Eigen::VectorXd& q, const Vector6d& w_s, Vector6d& f_ext,
                                  Vector6d& f_ff) noexcept {
  if (ft_frame_ < 0 || q.size() != n_ || !all_finite(q, settings_.max_abs_input)) return false;
  const auto& m = kin_->arm.model;
  auto& data = kin_->data;
  kin_->arm.configuration(q, kin_->qpin);
  pinocchio::forwardKinematics(m, data, kin_->qpin);
  const auto fs = static_cast<pinocchio::FrameIndex>(ft_frame_);
  const auto& Xs = pinocchio::updateFramePlacement(m, data, fs);
  const auto& Xe = pinocchio::updateFramePlacement(m, data, kin_->arm.ee_id);
  const Eigen::Matrix3d& R = Xs.rotation();
  const Eigen::Vector3d r = Xs.translation() - Xe.translation();  // sensor origin from the ee point
  f_ff.head<3>().noalias() = R * w_s.head<3>();                      // F_w = R_s F_s
  f_ff.tail<3>().noalias() = R * w_s.tail<3>();
  f_ff.tail<3>() += r.cross(f_ff.head<3>());                         // M_w = R_s M_s + r × F_w
  const Eigen::Vector3d g_s = R.transpose() * (ft_tool_mass_ * Eigen::Vector3d(kGravity[0], kGravity[1], kGravity[2]));
  const Eigen::Vector3d Fg = R * g_s, Mg = R * ft_tool_com_.cross(g_s);  // the tool's weight, world axes
  f_ext.head<3>() = f_ff.head<3>() + Fg;
  f_ext.tail<3>() = f_ff.tail<3>() + Mg + r.cross(Fg);
  return true;
}

bool ArmController::sensor_rest_reading(const Eigen::VectorXd& q, Vector6d& w_s) noexcept {
  if (ft_frame_ < 0 || q.size() != n_ || !all_finite(q, settings_.max_abs_input)) return false;
  const auto& m = kin_->arm.model;
  auto& data = kin_->data;
  kin_->arm.configuration(q, kin_->qpin);
  pinocchio::forwardKinematics(m, data, kin_->qpin);
  const auto& Xs = pinocchio::updateFramePlacement(m, data, static_cast<pinocchio::FrameIndex>(ft_frame_));
  const Eigen::Vector3d g_s = Xs.rotation().transpose() *
                              (ft_tool_mass_ * Eigen::Vector3d(kGravity[0], kGravity[1], kGravity[2]));
  w_s.head<3>() = -g_s;
  w_s.tail<3>() = -ft_tool_com_.cross(g_s);
  return true;
}

bool ArmController::task_state(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, Vector6d& p, Vector6d& v) noexcept {
  if (!kin_ || q.size() != n_ || dq.size() != n_ || !all_finite(q, settings_.max_abs_input) ||
      !all_finite(dq, settings_.max_abs_input))
    return false;
  kin_->update(q, dq, dyn_, settings_.robot_adds_gravity);
  p.head<3>() = dyn_.position - origin_;
  p.tail<3>() = pinocchio::log3(dyn_.rotation * R_ref_.transpose());
  v.noalias() = dyn_.J * dq;
  return true;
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
