// The simulated robot's sensors, one packet per control period (the model and its reasons are in
// python/mpic/sim/sensors.py, whose RobotSensors sets this class up and wraps it):
//
//   encoders     q = round(q_true / r) r                  (r the resolution; none when r = 0)
//   velocity     q̇ₖ = q̇ₖ₋₁ + α_v ((qₖ − qₖ₋₁)/dt − q̇ₖ₋₁)    (first-order low-pass, paper: 50 Hz)
//   F/T          w = w_true + bias + noise − tare offset  (noise: rows given by push_noise)
//
// and the checks a real loop makes on each packet: a packet that does not advance (sequence or
// stamp) or has non-finite encoders is not used (the last fresh values are returned, flagged);
// after a gap the velocity restarts from the difference over the gap; a non-finite F/T sample or
// one that jumps by more than max_jump from the last accepted one is held (a jump is accepted
// when the next sample confirms it, or after jump_hold rejections). The accepted reading becomes
// f_ext and f_ff at the ee point through ArmController::sensor_wrench, then the optional force
// low-pass.
//
// Allocation: the constructor; reset(), read_packet(), measure() and push_noise() allocate nothing.
#pragma once

#include <mpic/arm/arm_controller.hpp>

#include "mujoco_api.hpp"

#include <cstdint>
#include <vector>

namespace mpic::sim {

/// Bits of Measurement::flags and of the simulation's `flags` log column (mpic.sim.FaultFlag).
enum SimFlag : unsigned {
  kSimFlagNone = 0,
  kSimFlagFtNonFinite = 1u << 0,   ///< F/T reading had NaN/Inf: last accepted value held
  kSimFlagFtJump = 1u << 1,        ///< F/T sample failed the jump plausibility bound: held
  kSimFlagStale = 1u << 2,         ///< packet did not advance (sequence / stamp): not used
  kSimFlagQInvalid = 1u << 3,      ///< encoder values non-finite: packet not used
  kSimFlagTimeGap = 1u << 4,       ///< fresh packet after a gap: velocity filter restarted
  kSimFlagFtTimeout = 1u << 5,     ///< no valid F/T sample for longer than the loop's ft_timeout
  kSimFlagBrake = 1u << 6,         ///< the loop applied its braking command
  kSimFlagCmdNonFinite = 1u << 7,  ///< the controller returned a non-finite command (replaced)
  kSimFlagTauNonFinite = 1u << 8,  ///< the torque law gave a non-finite torque (replaced)
  kSimFlagTauSaturated = 1u << 9,  ///< at least one joint torque was clipped at its limit
  kSimFlagJointLimit = 1u << 10,   ///< a joint's braking-distance bound held the arm back
  kSimFlagJointVelocity = 1u << 11,  ///< a joint's velocity limit held the arm back
  kSimFlagSingular = 1u << 12,     ///< the damped pseudo-inverse was active (singular pose)
  kSimFlagCollision = 1u << 20,    ///< a collision was detected: its reaction (stop / compliant) is active
  kSimFlagModelMismatch = 1u << 21,  ///< a sustained unexplained joint torque (model mismatch)
};

struct SensorSettings {
  std::vector<int> qpos_address;  ///< the arm's joints in mjData::qpos (n)
  int sensordata_address = 0;     ///< the F/T force (3) then torque (3) in mjData::sensordata
  double dt = 0.002;              ///< control period [s]
  double velocity_alpha = 1.0;    ///< α_v = 1 − e^{−2π f_c dt} of the velocity filter
  double resolution = 0.0;        ///< encoder quantum [rad]; 0 = none
  double force_alpha = 0.0;       ///< α of the force low-pass; 0 = none (the raw wrench)
  Vector6d bias = Vector6d::Zero();      ///< F/T bias [N, N m]
  Vector6d offset = Vector6d::Zero();    ///< F/T tare offset [N, N m]
  Vector6d max_jump = Vector6d::Constant(1e300);  ///< plausibility bound per channel [N, N m]
  int jump_hold = 2;              ///< at most this many rejections in a row
  bool ft_fresh = false;          ///< mj_forward before reading (F/T sample of the tick's state)
  int noise_capacity = 8192;      ///< rows of the noise ring
};

/// One packet of the robot's interface.
struct Packet {
  std::int64_t seq = 0;
  double stamp = 0.0;       ///< [s]
  Eigen::VectorXd q;        ///< (n) raw encoder positions [rad]
  Vector6d wrench = Vector6d::Zero();  ///< F/T output, sensor frame [N; N m]
};

/// What the controller sees at one control step.
struct Measurement {
  Eigen::VectorXd q, dq;               ///< (n) [rad], [rad/s]
  Vector6d f = Vector6d::Zero();       ///< f_ext at the ee point, world axes [N; N m]
  Vector6d f_ff = Vector6d::Zero();    ///< the reading itself at the ee point (robot on tool)
  Vector6d wrench_raw = Vector6d::Zero();  ///< the accepted sensor output [N; N m]
  double stamp = 0.0;
  std::int64_t seq = 0;
  bool stale = false;
  double age = 0.0;     ///< [s] since the last fresh packet
  double ft_age = 0.0;  ///< [s] since the last accepted F/T sample
  unsigned flags = 0;   ///< SimFlag bits
};

class SimSensors {
 public:
  /// arm: gives sensor_wrench (set_ft_sensor before) and must outlive this object.
  SimSensors(const SensorSettings& s, ArmController* arm, const MujocoApi* api);
  /// Start the estimators at q (at rest) and the stream at time t.
  void reset(const Eigen::VectorXd& q, double t) noexcept;
  /// The packet the interface delivers now (before fault injection); consumes one noise row.
  void read_packet(const mjModel* m, mjData* d, Packet& pk) noexcept;
  /// One control step of sensing on a delivered packet; `now` = the simulation time [s].
  const Measurement& measure(const Packet& pk, double now) noexcept;
  /// read_packet then measure (no fault injection).
  const Measurement& measure(const mjModel* m, mjData* d) noexcept;
  /// Append noise rows (count × 6, row-major, already scaled); false when they do not fit. A
  /// packet read while the ring is empty gets no noise.
  bool push_noise(const double* rows, long count) noexcept;
  long noise_available() const { return noise_count_; }
  const Measurement& last() const { return meas_; }
  const Eigen::VectorXd& q() const { return q_; }
  int dof() const { return n_; }
  const SensorSettings& settings() const { return s_; }

 private:
  void quantize(const Eigen::VectorXd& q_in, Eigen::VectorXd& q_out) const noexcept;
  unsigned check_wrench(const Vector6d& w, Vector6d& accepted) noexcept;
  void init_force_filters() noexcept;

  SensorSettings s_;
  ArmController* arm_;
  const MujocoApi* api_;
  int n_;
  Packet pk_;
  Measurement meas_;
  // joints
  Eigen::VectorXd q_, q_prev_, dq_, qtmp_;
  // stream
  std::int64_t seq_ = 0;
  bool have_fresh_ = false, have_meas_ = false;
  double fresh_stamp_ = 0.0;
  std::int64_t fresh_seq_ = 0;
  // F/T plausibility
  bool have_ok_ = false, have_rejected_ = false;
  Vector6d w_ok_ = Vector6d::Zero(), w_rejected_ = Vector6d::Zero();
  double w_ok_stamp_ = 0.0;
  int n_rejected_ = 0;
  // force filters
  Vector6d f_filt_ = Vector6d::Zero(), ff_filt_ = Vector6d::Zero();
  // noise ring
  std::vector<double> noise_;
  long noise_head_ = 0, noise_count_ = 0;
};

}  // namespace mpic::sim
