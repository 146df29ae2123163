// The closed-loop simulation's control tick in C++ (python/mpic/sim/simulation.py sets it up
// and drives it; the Python hooks of a tick run between its phases):
//
//   1. sense      the sensors' packet → q, q̇, f_ext, f_ff                (SimSensors)
//   2. control    brake on a stale packet or a F/T timeout; ArmController::step (IC / MPIC,
//                 eqs. 1–4, output stage)
//   3. post       the loop's flags; the logged acceleration estimate a = LP((v − v_prev)/dt)
//   4. physics    ctrl ← τ; the explicit tool friction; nsub × mj_step      (the torques held)
//   5. log        one row of the simulation log
//
// run() does 1–5 for a block of steps with the reference rows given; a tick with hooks calls
// the phases one by one. Allocation: the constructor; everything else allocates nothing.
#pragma once

#include "coulomb_friction.hpp"
#include "sim_sensors.hpp"

namespace mpic::sim {

struct LoopSettings {
  double dt = 0.002;              ///< control period [s]
  int nsub = 2;                   ///< physics steps per control period
  double ft_timeout = 0.25;       ///< [s] brake when no F/T sample was accepted for this long
  double stale_timeout = 0.0;     ///< [s] brake once the newest packet is this old
  bool controller_time = false;   ///< pass the packet stamp to the arm controller (its stale check)
  bool feed_raw = false;          ///< ArmInput::wrench_ff = the raw reading (the model has no tool)
  bool friction_every_step = false;  ///< recompute the friction before every physics step
  double accel_alpha = 1.0;       ///< α of the acceleration estimate's low-pass (log only)
  double status_brake = 0.0;      ///< the status column's value of a braking step
  // log columns (row-major rows of `columns` doubles): q, q̇, τ start; flags, ctrl_flags or -1
  int columns = 0, col_q = -1, col_dq = -1, col_tau = -1, col_flags = -1, col_ctrl_flags = -1;
};

class SimLoop {
 public:
  /// Every pointer must outlive the loop; friction may be null. in/out: the arm's preallocated
  /// step input and output (ArmController::make_input / make_output).
  SimLoop(const LoopSettings& s, ArmController* arm, ArmInput* in, ArmOutput* out, SimSensors* sensors,
          CoulombFriction* friction, const MujocoApi* api, const mjModel* m, mjData* d);

  /// 1. sensing without fault injection (with it, the caller runs SimSensors::measure on the
  /// altered packet: the loop reads the sensors' last measurement).
  void sense() noexcept { sensors_->measure(m_, d_); }
  /// The loop brakes on the last measurement: a stale packet at least stale_timeout old, or no
  /// accepted F/T sample for longer than ft_timeout.
  bool brake_due() const noexcept;
  /// p_ref, v_ref, a_ref: H × 6 row-major; u: the caller's own task acceleration or null.
  void control(const double* p_ref, const double* v_ref, const double* a_ref, const Vector6d* u) noexcept;
  void post() noexcept;
  void physics() noexcept;
  /// Row of step k (t = k dt) with the reference rows of the step's first stage.
  void log(long k, double* row, const double* p_ref, const double* v_ref, const double* a_ref) const noexcept;
  /// Steps k0 .. k0 + count − 1: references (count, H, 6) each, rows (count, columns), the two
  /// flag columns (count) as int64. Returns the number of steps done (count).
  long run(long k0, long count, const double* p_ref, const double* v_ref, const double* a_ref, double* rows,
           std::int64_t* flags, std::int64_t* ctrl_flags) noexcept;

  const Measurement& measurement() const { return sensors_->last(); }
  const ArmOutput& output() const { return *out_; }
  unsigned flags() const { return flags_; }       ///< SimFlag bits of the last tick
  double status() const { return status_; }       ///< the status column of the last tick
  const Vector6d& acceleration() const { return a_; }
  const LoopSettings& settings() const { return s_; }

 private:
  LoopSettings s_;
  ArmController* arm_;
  ArmInput* in_;
  ArmOutput* out_;
  SimSensors* sensors_;
  CoulombFriction* friction_;
  const MujocoApi* api_;
  const mjModel* m_;
  mjData* d_;
  int n_, H_;
  unsigned flags_ = 0;
  double status_ = 0.0;
  Vector6d a_ = Vector6d::Zero(), a_filt_ = Vector6d::Zero(), v_prev_ = Vector6d::Zero();
};

}  // namespace mpic::sim
