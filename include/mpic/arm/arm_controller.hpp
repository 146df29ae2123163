// mpic arm controller (target mpic::arm): one control tick from joint measurements to joint
// torques, for any serial arm and any loop (simulation, libfranka, ros2_control, KUKA FRI).
//
// One step():
//   1. checks: sizes, time stamp (stale / gap), finite q, q̇, wrench and reference;
//   2. dynamics of the measured state (Pinocchio, or ArmInput::dynamics from the caller):
//      M, M⁻¹, C q̇ + G, G, J, J̇ q̇, ee pose;
//   3. task state p = [x − task_origin; log₃(R R_refᵀ)], ṗ = J q̇ (q̇ measured, or estimated
//      from q by a first-order filtered derivative, the paper's 50 Hz);
//   4. impedance law: IC u = p̈_r + M_v⁻¹(D_v(ṗ_r − ṗ) + K_v(p_r − p) − f_ext) (eq. 6, 14), or
//      an mpic::MPIC update (eq. 15–25) on x = [ṗ; p; f_ext] (eq. 7);
//   5. torque law τ = M ν + C q̇ + G + Jᵀ f_ext + Nᵀ τ₀ (+ friction), ν = J⁺(u − J̇ q̇) (eqs. 1–4,
//      see torque_law.hpp), τ₀ = K_q (q₀ − q) − D_q q̇ the posture term;
//   6. output stage: torque limits, then the optional low-pass and rate limit (libfranka's order).
// Safety: stale or non-finite joint data, wrong sizes, a caller's brake request, a non-finite
// command or torque give the braking command: the joint state is dead-reckoned from the last
// valid sample and decelerated, q̇ → q̇ e^{−t/T_b}, with gravity (and the tool's weight) held.
//
// Allocation: the constructor, make_input() and make_output() allocate; step() allocates
// nothing, never throws, and returns a finite torque within the limits with a status.
#pragma once

#include "mpic/arm/collision.hpp"
#include "mpic/arm/joint_limits.hpp"
#include "mpic/arm/observer.hpp"
#include "mpic/arm/small_cholesky.hpp"
#include "mpic/arm/arm_model.hpp"
#include "mpic/control/controller.hpp"
#include "mpic/mpc/impedance.hpp"
#include "mpic/control/status.hpp"
#include "mpic/arm/torque_law.hpp"

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>

namespace mpic {

/// Bits of ArmOutput::flags (several may be set at once).
enum ArmFlag : unsigned {
  kArmFlagNone = 0,
  kArmFlagJointInvalid = 1u << 0,     ///< q or q̇ non-finite or beyond max_abs_input: braking
  kArmFlagWrenchInvalid = 1u << 1,    ///< wrench non-finite or out of range: last valid one held
  kArmFlagReferenceInvalid = 1u << 2, ///< reference non-finite or out of range: last valid one held
  kArmFlagMalformed = 1u << 3,        ///< an input had the wrong size: braking
  kArmFlagStale = 1u << 4,            ///< time stamp not after the previous one: braking
  kArmFlagTimeGap = 1u << 5,          ///< time stamp more than max_time_gap after the previous one
  kArmFlagBrake = 1u << 6,            ///< the braking command was applied
  kArmFlagBrakeRequested = 1u << 7,   ///< ArmInput::brake was set
  kArmFlagCommandNonFinite = 1u << 8, ///< the impedance law gave a non-finite u: braking
  kArmFlagTorqueNonFinite = 1u << 9,  ///< the torque law gave a non-finite τ: braking
  kArmFlagSaturated = 1u << 10,       ///< at least one joint torque was clipped at its limit
  kArmFlagRateLimited = 1u << 11,     ///< the torque rate limit clipped at least one joint
  kArmFlagSingular = 1u << 12,        ///< the damped pseudo-inverse was active (w < w₀), or σ_min < ε (the singular zone)
  kArmFlagNoDynamics = 1u << 13,      ///< external model without ArmInput::dynamics: braking
  kArmFlagJointLimit = 1u << 14,      ///< a joint's braking-distance bound (JL1) held ν back (ArmOutput::limit_joint)
  kArmFlagJointVelocityLimit = 1u << 15,  ///< a joint's velocity limit (JL1) held ν back
  kArmFlagTaskVelocityLimit = 1u << 26,   ///< IC: the task speed bound (TV1)–(TV2) held u back
  kArmFlagCollision = 1u << 24,       ///< a collision (CD3) was detected in this episode: its reaction is active
  kArmFlagModelMismatch = 1u << 25,   ///< a sustained unexplained torque (CD4) this step: model mismatch
  kArmFlagJointLimitRows = 1u << 27,      ///< MPIC: the joint-limit rows (JR3) shrank the QP's task velocity box
};

/// What held the arm back in this episode (since construction or reset()): the first time of
/// each, for the messages "joint N at its limit from t = … s" / "singular pose from t = … s".
/// Times are ArmInput::t, or steps × dt since the episode began when t is NaN.
struct ArmEvents {
  double joint_limit_t = std::numeric_limits<double>::quiet_NaN();     ///< first kArmFlagJointLimit
  int joint_limit_joint = -1;                                          ///< its joint (0-based)
  double joint_velocity_t = std::numeric_limits<double>::quiet_NaN();  ///< first kArmFlagJointVelocityLimit
  int joint_velocity_joint = -1;
  double singular_t = std::numeric_limits<double>::quiet_NaN();        ///< first kArmFlagSingular
  std::uint64_t joint_limit_steps = 0, joint_velocity_steps = 0, singular_steps = 0;  ///< steps with each flag
  double task_velocity_t = std::numeric_limits<double>::quiet_NaN();   ///< first kArmFlagTaskVelocityLimit
  std::uint64_t task_velocity_steps = 0;
  double collision_t = std::numeric_limits<double>::quiet_NaN();  ///< the collision (CD3), once per episode
  int collision_joint = -1;              ///< the joint whose fast residual crossed its threshold
  double collision_torque = 0.0;         ///< its fast residual d_j [N m]
  double collision_threshold = 0.0;      ///< its threshold τ_c,j [N m]
  double mismatch_t = std::numeric_limits<double>::quiet_NaN();   ///< first kArmFlagModelMismatch
  int mismatch_joint = -1;
  double mismatch_torque = 0.0;          ///< its sustained residual b_j [N m] at mismatch_t
  double mismatch_threshold = 0.0;       ///< τ_m,j [N m]
  std::uint64_t mismatch_steps = 0;      ///< steps with kArmFlagModelMismatch
};

struct ArmSettings {
  double dt = 0.002;                 ///< control period [s]
  PseudoInverseSettings pinv;        ///< damped J⁺ of eq. 4
  bool compensate_damping = false;   ///< add D_q (q̇ + velocity_lead ν_prev), D_q = model damping
  double velocity_lead = 0.0;        ///< [s] look-ahead of the damping compensation
  bool compensate_coulomb = false;   ///< add F_c tanh(q̇ / friction_velocity), F_c = model Coulomb friction
  double friction_velocity = 0.005;  ///< [rad/s] smoothing of the Coulomb term
  bool robot_adds_gravity = false;   ///< the robot adds G itself (Franka): G is left out of τ
  double velocity_cutoff = 0.0;      ///< [Hz] > 0: q̇ estimated from q (filtered derivative); 0: q̇ as given
  double torque_cutoff = 0.0;        ///< [Hz] libfranka-style low-pass on τ; 0 = off
  double max_torque_rate = std::numeric_limits<double>::infinity();  ///< [N m/s]; inf = off
  double brake_time_constant = 0.1;  ///< [s] T_b of the braking command
  double max_time_gap = 0.0;         ///< [s] a larger step between stamps brakes; 0 = auto (5 dt), inf = off
  double max_abs_input = 1e6;        ///< plausibility bound on every input entry
  /// Joint position and velocity limits of the model (ArmModel::position_lower/upper,
  /// velocity_limits) as the rows (JL1)–(JL3) of include/mpic/arm/joint_limits.hpp, applied to
  /// ν after the impedance law, IC and MPIC alike. enabled = false switches them off.
  JointLimitSettings joint_limits;
  /// K_O [1/s] of the generalized-momentum observer (include/mpic/arm/observer.hpp) of the
  /// external joint torque (ArmOutput::tau_ext, tau_unexplained); 0 = off.
  double observer_gain = 50.0;
  /// IC: the task speed bound (set_task_velocity_limits) as the safety filter (TV1)–(TV2) of
  /// include/mpic/arm/joint_limits.hpp (the MPIC keeps it in its QP, eq. 25). Off by default:
  /// the paper's IC has no bounds.
  bool task_velocity_filter = false;
  double task_correction_acceleration = 5.0;  ///< [m/s², rad/s²] a_c of (TV1): an axis beyond its bound slows at it
  /// Collision and model-mismatch detection on the observer's unexplained torque
  /// (include/mpic/arm/collision.hpp, docs/safety-edges.md); off with observer_gain = 0.
  DetectionSettings detection;
  void validate() const;             ///< throws std::invalid_argument naming the field
};

/// Inputs of one step (sized by ArmController::make_input()).
struct ArmInput {
  double t = std::numeric_limits<double>::quiet_NaN();  ///< measurement time [s]; NaN = unchecked
  Eigen::VectorXd q;          ///< n joint angles [rad]
  Eigen::VectorXd dq;         ///< n joint velocities [rad/s] (ignored with velocity_cutoff > 0)
  Eigen::VectorXd wrench;     ///< f_ext (6): wrench the ee exerts on the environment, world axes, about the ee point [N; N m]
  Eigen::VectorXd wrench_ff;  ///< (6) wrench for the Jᵀf term of eq. 1 when use_wrench_ff (e.g. raw sensor wrench, tool removed)
  bool use_wrench_ff = false;
  RowMatrixXd p_ref;          ///< H × 6 reference pose p_r [m; rad] (H = 1 for IC)
  RowMatrixXd v_ref;          ///< H × 6 reference velocity ṗ_r [m/s; rad/s]
  RowMatrixXd a_ref;          ///< H × 6 reference acceleration p̈_r [m/s²; rad/s²]
  bool brake = false;         ///< request the braking command (e.g. a sensor timeout)
  Vector6d u_command = Vector6d::Zero();  ///< the caller's own impedance law: this u replaces IC/MPIC when use_u_command
  bool use_u_command = false;
  Eigen::VectorXd tau_last;   ///< (n) last command the robot reports, for low-pass / rate limit, when use_tau_last
  bool use_tau_last = false;
  bool malformed = false;     ///< set by a caller that could not fill the input: braking
  TaskDynamics dynamics;      ///< terms from the caller when use_dynamics (required by ArmModel::external)
  bool use_dynamics = false;
};

/// Result of one step (sized by ArmController::make_output()).
struct ArmOutput {
  Eigen::VectorXd tau;        ///< joint torque command (n) [N m], finite, within the limits
  Eigen::VectorXd nu;         ///< joint acceleration ν of eq. 2–4 (n) [rad/s²]
  Vector6d u = Vector6d::Zero();  ///< task acceleration the impedance law asked for [m/s²; rad/s²]
  /// the task acceleration applied, J ν + J̇ q̇: u unless the joint-limit rows changed ν (then
  /// the MPIC's next u₋₁)
  Vector6d u_applied = Vector6d::Zero();
  Vector6d p = Vector6d::Zero();  ///< task pose [m; rad]
  Vector6d v = Vector6d::Zero();  ///< task velocity [m/s; rad/s]
  Status status = Status::kOptimal;
  unsigned flags = 0;         ///< bitwise OR of ArmFlag
  unsigned mpic_flags = 0;    ///< MpicOutput::flags of the MPIC update (0 for IC)
  int iterations = 0;         ///< QP iterations (0 for IC)
  double slack = 0.0;         ///< MpicOutput::slack (0 for IC)
  double solve_time = 0.0;    ///< wall time of the impedance law [s]
  double step_time = 0.0;     ///< wall time of step() [s]
  double manipulability = 0.0;  ///< w = √det(J Jᵀ)
  int limit_joint = -1;         ///< the first joint (0-based) its position bound held back this step, −1 none
  double min_singular_value = 0.0;  ///< σ_min of J (estimate; 0 when the joint-limit rows are off) [m or rad]
  /// (n) the observer's external joint torque r (OB1) [N m]: everything eq. 1 with the model's
  /// friction does not explain, low-passed at observer_gain (0 while braking or off)
  Eigen::VectorXd tau_ext;
  /// (n) r + Jᵀ f_ff: the part the measured wrench does not explain (a touch on a link, a wrong
  /// model or payload) [N m]
  Eigen::VectorXd tau_unexplained;
};

class ArmController {
 public:
  /// mpic: nullptr = IC (eq. 6) with `impedance`; otherwise that MPIC (not owned, must outlive
  /// this controller and serve no other caller meanwhile: its warm start follows this
  /// controller's steps; its impedance must equal `impedance`, its dimension must be 6).
  ArmController(const ArmModel& model, const Impedance& impedance, const ArmSettings& settings = {},
                MPIC* mpic = nullptr);
  ~ArmController();
  ArmController(const ArmController&) = delete;
  ArmController& operator=(const ArmController&) = delete;

  int dof() const;
  int horizon() const;              ///< H of the reference rows (1 for IC)
  bool is_mpic() const { return mpic_ != nullptr; }
  ArmInput make_input() const;
  ArmOutput make_output() const;

  /// One control tick. Never throws; see the header comment for the safety paths.
  Status step(const ArmInput& in, ArmOutput& out) noexcept;
  /// The F/T sensor: a frame rigidly attached to the ee joint, and the tool beyond it (mass [kg],
  /// centre of mass in the sensor frame [m]) whose weight the sensor reads. Setup, throws.
  void set_ft_sensor(const std::string& frame, double tool_mass, const Eigen::Vector3d& tool_com_in_sensor);
  /// A wrench as the F/T sensor reports it (w_s: [force; torque] the robot exerts on the tool, in
  /// the sensor frame, about its origin) at joint angles q, expressed for eq. 1 and 5:
  ///   f_ff  = the same wrench at the ee point, world axes (the Jᵀf term when the model leaves
  ///           the tool out, ArmInput::wrench_ff);
  ///   f_ext = f_ff + the tool's weight moved likewise, i.e. what the tool exerts on the
  ///           environment (the paper's f_ext, ArmInput::wrench).
  /// F_w = R_s F_s, M_w = R_s M_s + (p_s − p_ee) × F_w; the weight in sensor axes is
  /// [R_sᵀ m g; c × R_sᵀ m g]. False (outputs untouched) without set_ft_sensor or for a
  /// non-finite q. No allocation.
  bool sensor_wrench(const Eigen::VectorXd& q, const Vector6d& w_s, Vector6d& f_ext, Vector6d& f_ff) noexcept;
  /// What the F/T sensor reads at joint angles q with the tool at rest in free space: minus the
  /// tool's weight in the sensor frame, −[R_sᵀ m g; c × R_sᵀ m g] (so that sensor_wrench gives
  /// f_ext = 0). False (w_s untouched) without set_ft_sensor or for a non-finite q. No allocation.
  bool sensor_rest_reading(const Eigen::VectorXd& q, Vector6d& w_s) noexcept;
  /// Task state p, ṗ at joint state (q, q̇) (step 3 alone, e.g. for a caller's own impedance law
  /// that then passes ArmInput::u_command). False, p and v untouched, for invalid input or an
  /// external model. No allocation.
  bool task_state(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, Vector6d& p, Vector6d& v) noexcept;

  // Setup (not real time, validate and throw std::invalid_argument).
  void set_task_origin(const Eigen::Vector3d& origin);    ///< [m], world; default 0
  void set_R_ref(const Eigen::Matrix3d& R_ref);           ///< reference orientation; default I
  /// Posture τ₀ = stiffness (q₀ − q) − damping q̇ [N m] in the nullspace; q₀ empty = the first
  /// measured q. stiffness = damping = 0 switches the term off (the default).
  void set_posture(const Eigen::VectorXd& q0, const Eigen::VectorXd& stiffness, const Eigen::VectorXd& damping);
  const Eigen::Vector3d& task_origin() const { return origin_; }
  const Eigen::Matrix3d& R_ref() const { return R_ref_; }
  const Eigen::VectorXd& posture_q() const { return q0_; }
  const Eigen::VectorXd& posture_stiffness() const { return kq_; }
  const Eigen::VectorXd& posture_damping() const { return dq_gain_; }
  /// Forgets the time stamp, filters, brake state and warm start; u_prev = 0.
  void reset();

  const ArmSettings& settings() const { return settings_; }
  /// The impedance in use (the MPIC's, when there is one: it may have taken a request).
  const Impedance& impedance() const { return mpic_ ? mpic_->impedance() : imp_; }
  /// Online impedance (6-D), on the control thread: the next step() uses it, with IC or with
  /// the MPIC (MPIC::set_impedance: no allocation). Throws std::invalid_argument and keeps the
  /// old impedance when it is not 6-D (or not diagonal for a per-axis MPIC).
  void set_impedance(const Impedance& imp);
  const ArmModel& model() const { return model_; }
  MPIC* mpic() const { return mpic_; }
  const Eigen::VectorXd& torque_limits() const { return tau_max_; }
  /// How often each Status was returned since construction (index = int(Status)).
  const std::array<std::uint64_t, kStatusCount>& status_counts() const { return counts_; }
  /// The dynamics terms of the last step (Pinocchio's or the caller's).
  const TaskDynamics& dynamics() const { return dyn_; }
  /// The external-torque observer (ArmSettings::observer_gain).
  const MomentumObserver& observer() const { return obs_; }
  /// The joint-limit rows in use (ArmSettings::joint_limits on the model's limits).
  const JointLimitFilter& joint_limit_filter() const { return jl_; }
  /// What held the arm back since construction or reset() (the episode).
  const ArmEvents& events() const { return events_; }
  /// The task speed bound of the IC's safety filter (ArmSettings::task_velocity_filter), per
  /// task axis [m/s; rad/s], ±inf = none, lo ≤ 0 ≤ hi. Setup, throws std::invalid_argument.
  void set_task_velocity_limits(const Vector6d& lo, const Vector6d& hi);
  const TaskVelocityFilter& task_velocity_filter() const { return tv_; }
  /// true when step() applies (TV1)–(TV2): the setting on, limits set, IC.
  bool task_velocity_filter_active() const {
    return settings_.task_velocity_filter && tv_.active() && mpic_ == nullptr;
  }
  /// The collision / model-mismatch detection (ArmSettings::detection; dof() 0 when off).
  const ResidualMonitor& residual_monitor() const { return mon_; }

 private:
  struct Kinematics;  // Pinocchio workspace (src/arm/arm_controller.cpp)
  bool inputs_valid(const ArmInput& in, unsigned& flags) noexcept;
  bool compute_dynamics(const ArmInput& in, const Eigen::VectorXd& q, const Eigen::VectorXd& dq) noexcept;
  void impedance_law(const ArmInput& in, ArmOutput& out) noexcept;
  bool torque_law(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, ArmOutput& out) noexcept;
  void brake(const ArmInput& in, ArmOutput& out) noexcept;
  void output_stage(const ArmInput& in, ArmOutput& out) noexcept;

  ArmModel model_;
  Impedance imp_;
  ArmSettings settings_;
  MPIC* mpic_;
  int n_, H_;
  std::unique_ptr<Kinematics> kin_;
  ImpedanceController ic_;
  TorqueLaw law_;
  TaskDynamics dyn_;
  MpicInput mpic_in_;
  MpicOutput mpic_out_;
  Eigen::VectorXd tau_max_, damping_, coulomb_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_ref_ = Eigen::Matrix3d::Identity();
  Eigen::VectorXd q0_, kq_, dq_gain_;
  bool posture_on_ = false, posture_q_from_first_ = true;
  double tool_mass_ = 0.0;
  Eigen::Vector3d tool_com_ = Eigen::Vector3d::Zero();
  // F/T sensor (set_ft_sensor): frame index (-1 = none), the tool's weight it reads
  long ft_frame_ = -1;
  double ft_tool_mass_ = 0.0;
  Eigen::Vector3d ft_tool_com_ = Eigen::Vector3d::Zero();
  // per-step workspace
  Eigen::VectorXd q_, dq_, h_, tau0_, nu_prev_, tau_last_;
  Eigen::VectorXd x0_, xr_, ur_, uic_;
  Vector6d f_, f_ff_, f_valid_, f_ff_valid_, u_prev_;
  RowMatrixXd p_ref_valid_, v_ref_valid_, a_ref_valid_;
  bool have_f_ = false, have_ref_ = false, have_tau_last_ = false;
  // time, velocity estimate
  double last_t_ = std::numeric_limits<double>::quiet_NaN();
  double alpha_v_ = 1.0;
  Eigen::VectorXd q_prev_, dq_filt_;
  bool have_q_prev_ = false;
  // braking: dead-reckoned joint state, last valid sample
  Eigen::VectorXd q_valid_, dq_valid_, q_brake_, dq_brake_;
  bool have_valid_ = false, braking_ = false;
  std::array<std::uint64_t, kStatusCount> counts_{};
  // joint-limit rows, the nullspace posture's share of ν, the episode's events
  JointLimitFilter jl_;
  MomentumObserver obs_;
  Eigen::VectorXd tau_m_;  // the torque that acted over the last period (observer input)
  bool have_tau_m_ = false;
  void observe(ArmOutput& out) noexcept;
  Eigen::VectorXd nu_post_, tau_post_, nu_f_, nu_reg_;
  ArmEvents events_;
  std::uint64_t episode_steps_ = 0;
  void note_events(const ArmInput& in, ArmOutput& out) noexcept;
  // the IC's task speed bound (TV1)–(TV2)
  TaskVelocityFilter tv_;
  Vector6d u_tv_ = Vector6d::Zero();
  Eigen::VectorXd nu_s_;
  // collision / model-mismatch detection (CD1)–(CD4) and its reaction
  ResidualMonitor mon_;
  Eigen::VectorXd jtf_, jtf_filt_;  // Jᵀ f_ff, and through the observer's filter
  double obs_alpha_ = 0.0;
  bool collision_stop_ = false, collision_compliant_ = false, mismatch_stop_ = false;
  void detect(const ArmInput& in, ArmOutput& out) noexcept;
  void compliant(ArmOutput& out) noexcept;
  // MPIC: the joint-limit rows (JR1)–(JR4) in the QP's velocity box
  bool jr_on_ = false;
  int jr_joint_ = -1;                          // the first joint whose range shrank the box
  Limits jr_lim_;                              // the MPIC's limits, velocity box rewritten per tick
  Vector6d jr_lo0_ = Vector6d::Zero(), jr_hi0_ = Vector6d::Zero();  // the box of the setup
  Eigen::Matrix<bool, 6, 1> jr_axis_;          // axes with rows (a finite bound at setup)
  Eigen::Matrix<double, Eigen::Dynamic, 6> jr_P_;  // damped J⁺ (n × 6)
  detail::FixedCholesky<6> jr_chol_;           // JJᵀ + λ²I
  bool jl_bounds_fresh_ = false;               // jl_.bounds() done at this step's (q, q̇)
  bool joint_limit_rows(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, const Vector6d& v) noexcept;

 public:
  /// MPIC: the joint-limit rows are in use (JointLimitSettings::qp_rows, a finite velocity bound).
  bool joint_limit_rows_active() const { return jr_on_; }
  /// The task velocity box the rows gave the QP at the last step [m/s; rad/s].
  const Eigen::VectorXd& joint_limit_rows_min() const { return jr_lim_.velocity_min; }
  const Eigen::VectorXd& joint_limit_rows_max() const { return jr_lim_.velocity_max; }
  /// The damped J⁺ of the rows at the last step (n × 6).
  const Eigen::Matrix<double, Eigen::Dynamic, 6>& joint_limit_rows_pinv() const { return jr_P_; }
};

}  // namespace mpic
