// One FRI control tick in C++ (see include/mpic/fri/driver_tick.hpp).
#include "mpic/fri/driver_tick.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace mpic {
namespace fri {

void DriverTick::configure(ArmController* arm, ArmInput* in, ArmOutput* out, double period, double dt,
                           TickWrench wrench, double status_brake) noexcept {
  arm_ = arm;
  in_ = in;
  out_ = out;
  period_ = period;
  dt_ = dt;
  wrench_ = wrench;
  status_brake_ = status_brake;
  start_commanding();
}

void DriverTick::start_commanding() noexcept {
  have_seq0_ = have_last_ = false;
  prev_t_ = -1.0;
  t_ = 0.0;
  tick_ = 0;
  for (double& x : tau_sent_) x = 0.0;
  for (double& x : f_) x = 0.0;
}

void DriverTick::set_reference(const double* P, const double* V, const double* A, long k0, long count,
                               int H) noexcept {
  P_ = P;
  V_ = V;
  A_ = A;
  k0_ = k0;
  count_ = (P && V && A && count > 0) ? count : 0;
  H_ = H;
}

TickStatus DriverTick::advance_time() noexcept {
  const std::uint32_t rseq = client_.robot_sequence_counter();
  if (!have_seq0_) {
    seq0_ = rseq;
    have_seq0_ = true;
  }
  double t = static_cast<double>(static_cast<std::uint32_t>(rseq - seq0_)) * period_;
  if (!(t > prev_t_)) t = prev_t_ + dt_;  // never repeated or backwards
  prev_t_ = t_ = t;
  tick_ = std::lround(t / dt_);
  TickStatus s;
  s.result = TickResult::kNeedReference;
  s.t = t;
  s.tick = tick_;
  return s;
}

void DriverTick::wrench(double* out) const noexcept {
  Eigen::Map<Eigen::Matrix<double, 6, 1>> f(out);
  if (wrench_ == TickWrench::kExternalTorque) {
    // f = -(J Jᵀ + 1e-9 I)⁻¹ J tau_ext: the damped (Jᵀ)⁺ of the environment's torque on the
    // joints, J of the previous step (fixed-size Eigen: no allocation)
    const Matrix6Xd& J = arm_->dynamics().J;
    Eigen::Map<const Eigen::Matrix<double, 7, 1>> te(client_.external_torque());
    if (J.cols() == 7 && J.allFinite() && te.allFinite()) {
      Eigen::Matrix<double, 6, 6> M = J * J.transpose();
      M.diagonal().array() += 1e-9;
      Eigen::Matrix<double, 6, 1> b = J * te;
      f = -M.ldlt().solve(b);
      if (!f.allFinite()) f.setZero();
    } else {
      f.setZero();
    }
  } else {
    f.setZero();
  }
}

// The receive of a tick: with the warm-up on (and a stepped tick before), wait until the lead
// before the next datagram's due time, warm, then wait for the datagram (same overall timeout).
long DriverTick::receive(double timeout, bool armed) noexcept {
  if (!(warm_lead_ > 0.0) || !armed || !have_last_ || arm_ == nullptr || last_n_ == 0 || link_.t_last() < 0.0)
    return link_.receive(timeout, buf_, sizeof buf_);
  const double t0 = Link::now();
  const double t_warm = link_.t_last() + period_ - warm_lead_;
  // a datagram already there (or one before the lead) is taken at once, without warming
  long n = link_.receive(std::min(timeout, t_warm - t0), buf_, sizeof buf_);
  if (n >= 0) return n;
  const double left = timeout - (Link::now() - t0);
  if (!(left > 0.0)) return -1;
  warm();
  return link_.receive(timeout - (Link::now() - t0), buf_, sizeof buf_);
}

bool DriverTick::warm() noexcept {
  if (arm_ == nullptr || in_ == nullptr || out_ == nullptr || last_n_ == 0) return false;
  ++warm_count_;
  // decode and encode on a copy of the client: the last datagram again, the last torques
  warm_client_ = client_;
  if (warm_client_.receive(buf_, last_n_) == Error::kOk && warm_client_.answer_due())
    warm_client_.answer(tau_sent_, nullptr, warm_buf_, sizeof warm_buf_);
  // the arm's dynamics of the last measured q (the step recomputes them from its own q; J of
  // the same q, so the wrench's J is unchanged)
  ArmInput& in = *in_;
  std::memcpy(in.q.data(), client_.measured_position(), sizeof(double) * kJoints);
  in.dq.setZero();
  arm_->task_state(in.q, in.dq, warm_p_, warm_v_);
  wrench(warm_f_);
  // the next tick's reference rows and the step's input and output: read
  double sink = warm_f_[0] + warm_p_[0];
  const long i = tick_ + 1 - k0_;
  if (count_ > 0 && i >= 0 && i < count_) {
    const std::size_t rows = static_cast<std::size_t>(H_) * 6;
    for (std::size_t k = 0; k < rows; k += 8) sink += P_[i * rows + k] + V_[i * rows + k] + A_[i * rows + k];
  }
  const ArmOutput& o = *out_;
  sink += o.tau.sum() + o.p.sum() + o.v.sum() + o.u.sum() + o.nu.sum() + in.p_ref.sum() + in.tau_last.sum();
  warm_sink_ = sink;
  return true;
}

TickStatus DriverTick::tick(double timeout, bool armed, bool brake, double* record) noexcept {
  TickStatus s;
  const long n = receive(timeout, armed);
  if (n < 0) return s;  // kTimeout
  last_n_ = static_cast<std::size_t>(n);
  const Error e = client_.receive(buf_, static_cast<std::size_t>(n));
  t_decoded_ = Link::now();
  if (e != Error::kOk) {
    s.result = TickResult::kMalformed;
    s.error = e;
    return s;
  }
  s.result = TickResult::kAccepted;
  if (!armed || arm_ == nullptr || client_.session_state() != COMMANDING_ACTIVE || client_.state_changed() ||
      client_.quality() == POOR || !client_.answer_due() || !client_.torque_mode())
    return s;
  s = advance_time();
  if (!covers(s.tick)) return s;  // kNeedReference
  s.piece[0] = link_.t_read() - link_.t_rx();
  s.piece[1] = t_decoded_ - link_.t_read();
  step(brake, record, s);
  return s;
}

bool DriverTick::step(bool brake, double* rec_out, TickStatus& s) noexcept {
  if (!covers(tick_) || !client_.answer_due() || arm_ == nullptr) return false;
  const double t0 = Link::now();
  ArmInput& in = *in_;
  in.t = t_;
  std::memcpy(in.q.data(), client_.measured_position(), sizeof(double) * kJoints);
  in.dq.setZero();
  wrench(f_);
  Eigen::Map<const Eigen::Matrix<double, 6, 1>> f(f_);
  in.wrench = f;
  in.use_wrench_ff = false;
  const long i = tick_ - k0_;
  const std::size_t rows = static_cast<std::size_t>(H_) * 6;
  bool ok = in.p_ref.rows() == H_ && in.p_ref.cols() == 6;
  if (ok) {
    std::memcpy(in.p_ref.data(), P_ + i * rows, sizeof(double) * rows);
    std::memcpy(in.v_ref.data(), V_ + i * rows, sizeof(double) * rows);
    std::memcpy(in.a_ref.data(), A_ + i * rows, sizeof(double) * rows);
  }
  in.use_tau_last = true;
  std::memcpy(in.tau_last.data(), tau_sent_, sizeof tau_sent_);
  in.use_dynamics = false;
  in.use_u_command = false;
  in.brake = brake;
  in.malformed = !ok;
  const double t1 = Link::now();
  arm_->step(in, *out_);
  const double t2 = Link::now();
  const std::size_t n = client_.answer(out_->tau.data(), nullptr, out_buf_, sizeof out_buf_);
  const double t3 = Link::now();
  if (n) link_.send(out_buf_, n);
  const double t4 = Link::now();
  s.result = TickResult::kStepped;
  s.t = t_;
  s.tick = tick_;
  s.compute = t4 - link_.t_rx();
  s.piece[2] = t1 - t0;
  s.piece[3] = t2 - t1;
  s.piece[4] = t3 - t2;
  s.piece[5] = t4 - t3;
  record(f_, s.compute, rec_out);
  s.piece[6] = Link::now() - t4;
  return true;
}

void DriverTick::record(const double* f, double compute, double* r) noexcept {
  const ArmOutput& o = *out_;
  std::memcpy(tau_sent_, o.tau.data(), sizeof tau_sent_);
  if (r == nullptr) return;
  const double* q = client_.measured_position();
  r[rec::kT] = t_;
  for (int k = 0; k < 3; ++k) {
    const double a = have_last_ ? (o.v[k] - v_last_[k]) / dt_ : 0.0;
    r[rec::kPos + k] = o.p[k];
    r[rec::kVel + k] = o.v[k];
    r[rec::kAcc + k] = a;
    r[rec::kU + k] = o.u[k];
    r[rec::kF + k] = f[k];
    r[rec::kRot + k] = o.p[3 + k];
    r[rec::kVRot + k] = o.v[3 + k];
    r[rec::kURot + k] = o.u[3 + k];
    r[rec::kFRot + k] = f[3 + k];
  }
  const long i = tick_ - k0_;
  const bool ref = covers(tick_);
  for (int k = 0; k < 3; ++k) {  // the tick's first reference row
    r[rec::kPRef + k] = ref ? P_[i * H_ * 6 + k] : 0.0;
    r[rec::kVRef + k] = ref ? V_[i * H_ * 6 + k] : 0.0;
    r[rec::kARef + k] = ref ? A_[i * H_ * 6 + k] : 0.0;
  }
  r[rec::kStatus] = (o.flags & kArmFlagBrake) ? status_brake_ : static_cast<double>(o.status);
  r[rec::kSlack] = o.slack;
  r[rec::kSolveTime] = o.solve_time;
  for (int k = 0; k < kJoints; ++k) {
    r[rec::kQ + k] = q[k];
    r[rec::kDq + k] = have_last_ ? (q[k] - q_last_[k]) / dt_ : 0.0;  // finite difference (FRI sends no q')
    r[rec::kTau + k] = o.tau[k];
  }
  r[rec::kCompute] = compute;
  r[rec::kState] = client_.session_state();
  r[rec::kQuality] = client_.quality();
  for (int k = 0; k < 6; ++k) v_last_[k] = o.v[k];
  std::memcpy(q_last_, q, sizeof q_last_);
  have_last_ = true;
}

}  // namespace fri
}  // namespace mpic
