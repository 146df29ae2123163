// mpic::ArmController: setup (settings, construction, the setters and the F/T sensor's and task
// state's helpers); the step is in arm_controller.cpp, its safety paths in arm_controller_safety.cpp.
#include "arm_controller_impl.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mpic {

using arm_internal::all_finite;
using arm_internal::kGravity;
using arm_internal::seconds_since;
using detail::fail;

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

}  // namespace mpic
