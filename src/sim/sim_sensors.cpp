#include "sim_sensors.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mpic::sim {

SimSensors::SimSensors(const SensorSettings& s, ArmController* arm, const MujocoApi* api)
    : s_(s), arm_(arm), api_(api), n_(static_cast<int>(s.qpos_address.size())) {
  if (arm_ == nullptr || api_ == nullptr) throw std::invalid_argument("SimSensors: arm and api are required");
  if (n_ != arm_->dof())
    throw std::invalid_argument("qpos_address: " + std::to_string(n_) + " joints, the arm controller has " +
                                std::to_string(arm_->dof()));
  if (!(s.dt > 0.0)) throw std::invalid_argument("dt: must be > 0 [s]");
  if (!(s.velocity_alpha > 0.0 && s.velocity_alpha <= 1.0)) throw std::invalid_argument("velocity_alpha: must be in (0, 1]");
  if (!(s.force_alpha >= 0.0 && s.force_alpha <= 1.0)) throw std::invalid_argument("force_alpha: must be in [0, 1]");
  if (!(s.resolution >= 0.0)) throw std::invalid_argument("resolution: must be >= 0 [rad]");
  if (s.jump_hold < 0) throw std::invalid_argument("jump_hold: must be >= 0");
  if (s.noise_capacity < 1) throw std::invalid_argument("noise_capacity: must be >= 1");
  pk_.q = Eigen::VectorXd::Zero(n_);
  meas_.q = meas_.dq = Eigen::VectorXd::Zero(n_);
  q_ = q_prev_ = dq_ = qtmp_ = Eigen::VectorXd::Zero(n_);
  noise_.assign(static_cast<std::size_t>(s.noise_capacity) * 6, 0.0);
}

bool SimSensors::push_noise(const double* rows, long count) noexcept {
  if (count < 0 || noise_count_ + count > s_.noise_capacity) return false;
  const long cap = s_.noise_capacity;
  for (long i = 0; i < count; ++i) {
    const long slot = (noise_head_ + noise_count_ + i) % cap;
    for (int j = 0; j < 6; ++j) noise_[6 * slot + j] = rows[6 * i + j];
  }
  noise_count_ += count;
  return true;
}

void SimSensors::quantize(const Eigen::VectorXd& q_in, Eigen::VectorXd& q_out) const noexcept {
  const double r = s_.resolution;
  if (r > 0.0) {
    for (int i = 0; i < n_; ++i) q_out[i] = std::nearbyint(q_in[i] / r) * r;  // half to even, as numpy
  } else {
    q_out = q_in;
  }
}

void SimSensors::init_force_filters() noexcept {
  f_filt_.setZero();
  // the raw reading at rest is minus the tool weight: f_ff = −f_ext(0)
  Vector6d fw, ffw, zero = Vector6d::Zero();
  if (arm_->sensor_wrench(q_, zero, fw, ffw)) ff_filt_ = -fw;
}

void SimSensors::reset(const Eigen::VectorXd& q, double t) noexcept {
  quantize(q, q_);
  q_prev_ = q_;
  dq_.setZero();
  seq_ = 0;
  have_fresh_ = have_meas_ = have_ok_ = have_rejected_ = false;
  w_ok_stamp_ = t;
  n_rejected_ = 0;
  if (s_.force_alpha > 0.0) init_force_filters();
}

void SimSensors::read_packet(const mjModel* m, mjData* d, Packet& pk) noexcept {
  if (s_.ft_fresh) api_->forward(m, d);
  for (int i = 0; i < n_; ++i) pk.q[i] = d->qpos[s_.qpos_address[i]];
  pk.seq = ++seq_;
  pk.stamp = d->time;
  const double* raw = d->sensordata + s_.sensordata_address;
  const double* e = nullptr;
  if (noise_count_ > 0) {
    e = &noise_[6 * noise_head_];
    noise_head_ = (noise_head_ + 1) % s_.noise_capacity;
    --noise_count_;
  }
  for (int j = 0; j < 6; ++j) pk.wrench[j] = ((raw[j] + s_.bias[j]) + (e ? e[j] : 0.0)) - s_.offset[j];
}

unsigned SimSensors::check_wrench(const Vector6d& w, Vector6d& accepted) noexcept {
  double sum = 0.0;
  for (int j = 0; j < 6; ++j) sum += w[j];
  unsigned flags = 0;
  if (!std::isfinite(sum)) {
    flags |= kSimFlagFtNonFinite;
  } else if (have_ok_ && ((w - w_ok_).cwiseAbs().array() > s_.max_jump.array()).any()) {
    const bool confirmed = have_rejected_ && ((w - w_rejected_).cwiseAbs().array() <= s_.max_jump.array()).all();
    if (confirmed || n_rejected_ >= s_.jump_hold) {  // a real step (or too many rejections): accept
      n_rejected_ = 0;
      have_rejected_ = false;
      accepted = w;
      return flags;
    }
    ++n_rejected_;
    w_rejected_ = w;
    have_rejected_ = true;
    flags |= kSimFlagFtJump;
  } else {
    n_rejected_ = 0;
    have_rejected_ = false;
    accepted = w;
    return flags;
  }
  if (!have_ok_) {  // nothing accepted yet: the reading at rest (the tool's weight)
    if (!arm_->sensor_rest_reading(q_, accepted)) accepted.setZero();
    return flags;
  }
  accepted = w_ok_;
  return flags;
}

const Measurement& SimSensors::measure(const mjModel* m, mjData* d) noexcept {
  read_packet(m, d, pk_);
  return measure(pk_, d->time);
}

const Measurement& SimSensors::measure(const Packet& pk, double now) noexcept {
  unsigned flags = 0;
  if (have_fresh_ && (pk.seq <= fresh_seq_ || !(pk.stamp > fresh_stamp_))) flags |= kSimFlagStale;
  double qsum = pk.q.size() == n_ ? 0.0 : std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < n_ && i < pk.q.size(); ++i) qsum += pk.q[i];
  if (!std::isfinite(qsum)) flags |= kSimFlagQInvalid;
  const Eigen::VectorXd* q_in = &pk.q;
  if ((flags & kSimFlagQInvalid) && !have_meas_) {
    qtmp_ = q_;  // nothing measured yet: the reset position
    q_in = &qtmp_;
  } else if (flags && have_meas_) {
    // no new information: the last fresh values, flagged
    meas_.stale = true;
    meas_.age = now - meas_.stamp;
    meas_.ft_age = now - w_ok_stamp_;
    meas_.flags = flags;
    return meas_;
  }
  const double gap = have_fresh_ ? pk.stamp - fresh_stamp_ : 0.0;
  have_fresh_ = true;
  fresh_stamp_ = pk.stamp;
  fresh_seq_ = pk.seq;
  if (gap > 1.5 * s_.dt) {
    // fresh data after a gap: the difference over the real elapsed time restarts the filter
    quantize(*q_in, q_);
    dq_ = (q_ - q_prev_) / gap;
    q_prev_ = q_;
    flags |= kSimFlagTimeGap;
  } else {
    quantize(*q_in, q_);
    const double a = s_.velocity_alpha;
    for (int i = 0; i < n_; ++i) dq_[i] += a * ((q_[i] - q_prev_[i]) / s_.dt - dq_[i]);
    q_prev_ = q_;
  }
  Vector6d raw;
  const unsigned wflags = check_wrench(pk.wrench, raw);
  flags |= wflags;
  if (!wflags) {
    w_ok_ = raw;
    have_ok_ = true;
    w_ok_stamp_ = pk.stamp;
  }
  // f_ff: the reading at the ee point, world axes; f: plus the tool weight
  arm_->sensor_wrench(q_, raw, meas_.f, meas_.f_ff);
  if (s_.force_alpha > 0.0) {
    const double a = s_.force_alpha;
    f_filt_ += a * (meas_.f - f_filt_);
    ff_filt_ += a * (meas_.f_ff - ff_filt_);
    meas_.f = f_filt_;
    meas_.f_ff = ff_filt_;
  }
  meas_.q = q_;
  meas_.dq = dq_;
  meas_.wrench_raw = raw;
  meas_.stamp = pk.stamp;
  meas_.seq = pk.seq;
  meas_.stale = false;
  meas_.age = 0.0;
  meas_.ft_age = pk.stamp - w_ok_stamp_;
  meas_.flags = flags;
  have_meas_ = true;
  return meas_;
}

}  // namespace mpic::sim
