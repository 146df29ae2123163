#include "sim_loop.hpp"

#include <mpic/log_columns.hpp>

#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

namespace mpic::sim {

SimLoop::SimLoop(const LoopSettings& s, ArmController* arm, ArmInput* in, ArmOutput* out, SimSensors* sensors,
                 CoulombFriction* friction, const MujocoApi* api, const mjModel* m, mjData* d)
    : s_(s), arm_(arm), in_(in), out_(out), sensors_(sensors), friction_(friction), api_(api), m_(m), d_(d),
      n_(arm->dof()), H_(arm->horizon()) {
  if (!(s.dt > 0.0)) throw std::invalid_argument("dt: must be > 0 [s]");
  if (s.nsub < 1) throw std::invalid_argument("nsub: must be >= 1");
  if (m->nu < n_) throw std::invalid_argument("the MuJoCo model has " + std::to_string(m->nu) +
                                              " actuators, the arm " + std::to_string(n_) + " joints");
  if (sensors->dof() != n_) throw std::invalid_argument("sensors: joint count differs from the arm's");
  constexpr int kTask = logcols::kTaskColumns;
  const int need = std::max({kTask, s.col_q + n_, s.col_dq + n_, s.col_tau + n_, s.col_flags + 1, s.col_ctrl_flags + 1});
  if (s.col_q < kTask || s.col_dq < kTask || s.col_tau < kTask || s.columns < need)
    throw std::invalid_argument("columns: the log layout does not hold the task and joint columns");
  if (in->p_ref.rows() != H_ || out->tau.size() != n_) throw std::invalid_argument("in/out: not the arm's");
}

bool SimLoop::brake_due() const noexcept {
  const Measurement& me = sensors_->last();
  return (me.stale && me.age >= s_.stale_timeout) || me.ft_age > s_.ft_timeout;
}

void SimLoop::control(const double* p_ref, const double* v_ref, const double* a_ref, const Vector6d* u) noexcept {
  const Measurement& me = sensors_->last();
  unsigned flags = me.flags;
  if (me.ft_age > s_.ft_timeout) flags |= kSimFlagFtTimeout;
  const bool brake = brake_due();
  ArmInput& in = *in_;
  in.t = s_.controller_time ? me.stamp : std::numeric_limits<double>::quiet_NaN();
  in.q = me.q;
  in.dq = me.dq;
  in.wrench = me.f;
  in.use_wrench_ff = s_.feed_raw;
  if (s_.feed_raw) in.wrench_ff = me.f_ff;
  const std::size_t bytes = sizeof(double) * 6 * static_cast<std::size_t>(H_);
  std::memcpy(in.p_ref.data(), p_ref, bytes);
  std::memcpy(in.v_ref.data(), v_ref, bytes);
  std::memcpy(in.a_ref.data(), a_ref, bytes);
  in.brake = brake;
  in.use_u_command = u != nullptr;
  if (u) in.u_command = *u;
  in.use_tau_last = false;
  in.use_dynamics = false;
  in.malformed = false;
  arm_->step(in, *out_);
  flags_ = flags;
}

void SimLoop::post() noexcept {
  const unsigned af = out_->flags;
  if (af & kArmFlagBrake) flags_ |= kSimFlagBrake;
  if (af & kArmFlagCommandNonFinite) flags_ |= kSimFlagCmdNonFinite;
  if (af & kArmFlagTorqueNonFinite) flags_ |= kSimFlagTauNonFinite;
  if (af & kArmFlagSaturated) flags_ |= kSimFlagTauSaturated;
  if (af & kArmFlagJointLimit) flags_ |= kSimFlagJointLimit;
  if (af & kArmFlagJointVelocityLimit) flags_ |= kSimFlagJointVelocity;
  if (af & kArmFlagSingular) flags_ |= kSimFlagSingular;
  if (af & kArmFlagCollision) flags_ |= kSimFlagCollision;
  if (af & kArmFlagModelMismatch) flags_ |= kSimFlagModelMismatch;
  status_ = (af & kArmFlagBrake) ? s_.status_brake : static_cast<double>(static_cast<int>(out_->status));
  const Vector6d& v = out_->v;
  if (flags_ & kSimFlagTimeGap) {
    a_filt_.setZero();
    v_prev_ = v;
  }
  // the logged acceleration: a first-order low-pass of the difference of v
  a_filt_ += s_.accel_alpha * ((v - v_prev_) / s_.dt - a_filt_);
  a_ = a_filt_;
  v_prev_ = v;
}

void SimLoop::physics() noexcept {
  for (int i = 0; i < n_; ++i) d_->ctrl[i] = out_->tau[i];
  if (friction_ != nullptr && s_.friction_every_step) {
    for (int k = 0; k < s_.nsub; ++k) {
      friction_->apply(m_, d_);
      api_->step(m_, d_);
    }
    return;
  }
  if (friction_ != nullptr) friction_->apply(m_, d_);
  for (int k = 0; k < s_.nsub; ++k) api_->step(m_, d_);
}

void SimLoop::log(long k, double* row, const double* pr, const double* vr, const double* ar) const noexcept {
  const ArmOutput& o = *out_;
  const Measurement& me = sensors_->last();
  namespace c = logcols;
  row[c::kT] = static_cast<double>(k) * s_.dt;
  for (int j = 0; j < 3; ++j) {
    row[c::kP + j] = o.p[j];
    row[c::kV + j] = o.v[j];
    row[c::kA + j] = a_[j];
    row[c::kU + j] = o.u[j];
    row[c::kF + j] = me.f[j];
    row[c::kPRef + j] = pr[j];
    row[c::kVRef + j] = vr[j];
    row[c::kARef + j] = ar[j];
    row[c::kO + j] = o.p[3 + j];
    row[c::kW + j] = o.v[3 + j];
    row[c::kURot + j] = o.u[3 + j];
    row[c::kM + j] = me.f[3 + j];
  }
  row[c::kStatus] = status_;
  row[c::kSlack] = o.slack;
  row[c::kSolveTime] = o.solve_time;
  for (int i = 0; i < n_; ++i) {
    row[s_.col_q + i] = me.q[i];
    row[s_.col_dq + i] = me.dq[i];
    row[s_.col_tau + i] = o.tau[i];
  }
  if (s_.col_flags >= 0) row[s_.col_flags] = static_cast<double>(flags_);
  if (s_.col_ctrl_flags >= 0) row[s_.col_ctrl_flags] = static_cast<double>(o.mpic_flags);
}

long SimLoop::run(long k0, long count, const double* p_ref, const double* v_ref, const double* a_ref, double* rows,
                  std::int64_t* flags, std::int64_t* ctrl_flags) noexcept {
  const long stride = 6L * H_;
  for (long i = 0; i < count; ++i) {
    const double* P = p_ref + i * stride;
    const double* V = v_ref + i * stride;
    const double* A = a_ref + i * stride;
    sense();
    control(P, V, A, nullptr);
    post();
    physics();
    log(k0 + i, rows + i * s_.columns, P, V, A);
    flags[i] = flags_;
    ctrl_flags[i] = out_->mpic_flags;
  }
  return count;
}

}  // namespace mpic::sim
