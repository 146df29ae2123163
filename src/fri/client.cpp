// FRI client session (see include/mpic/fri/client.hpp).
#include "mpic/fri/client.hpp"

#include <cmath>
#include <cstring>

namespace mpic {
namespace fri {

Client::Client(VersionMode mode, PositionCommand position) noexcept : mode_(mode), position_(position) { reset(); }

void Client::reset() noexcept {
  version_known_ = mode_ != VersionMode::kAuto;
  version_sure_ = version_known_;
  if (version_known_) version_ = static_cast<Version>(static_cast<std::uint8_t>(mode_));
  commanded_ = false;
  msg_ = MonitoringMessage{};
  state_ = prev_state_ = IDLE;
  quality_ = POOR;
  changed_ = answer_due_ = false;
  seq_ = send_counter_ = 0;
  last_error_ = Error::kOk;
  have_q_msr_ = have_q_ipo_ = have_q_echo_ = have_tau_ext_ = false;
  for (int i = 0; i < kJoints; ++i) q_msr_[i] = q_ipo_[i] = q_cmd_echo_[i] = tau_ext_[i] = tau_msr_[i] = 0.0;
  counters_ = ClientCounters{};
}

double Client::sample_time() const noexcept { return msg_.connection_info.send_period * 1e-3; }

bool Client::torque_mode() const noexcept {
  return !msg_.ipo_data.has_client_command_mode || msg_.ipo_data.client_command_mode == TORQUE;
}

Error Client::receive(const std::uint8_t* data, std::size_t n) noexcept {
  ++counters_.received;
  answer_due_ = false;
  changed_ = false;
  Error e;
  if (!version_known_ || (!version_sure_ && mode_ == VersionMode::kAuto && !commanded_)) {
    Version v;
    bool sure = false;
    const std::uint8_t* payload = nullptr;
    std::size_t length = 0;
    if (unframe(data, n, Version::k27, &payload, &length) == Error::kOk) {
      // a valid length + CRC-32 frame is 2.7 even when its content fails (a NaN, a bad enum):
      // the error then names what is wrong, not a generic protobuf error
      version_ = Version::k27;
      version_sure_ = version_known_ = true;
    } else if (detect_version(data, n, scratch_, v, sure)) {
      // an undecided guess is only replaced by a sure one
      if (!version_known_ || sure) {
        version_ = v;
        version_sure_ = sure;
        version_known_ = true;
      }
    }
  }
  e = version_known_ ? decode_monitoring(data, n, version_, scratch_)
                     : decode_monitoring(data, n, Version::k25, scratch_);
  if (e != Error::kOk && version_known_ && !version_sure_ && mode_ == VersionMode::kAuto && !commanded_) {
    // an unsure guess the datagram does not decode under: the version it does decode under
    Version v;
    bool sure = false;
    if (detect_version(data, n, scratch_, v, sure) && v != version_ &&
        decode_monitoring(data, n, v, scratch_) == Error::kOk) {
      version_ = v;
      version_sure_ = sure;
      e = Error::kOk;
    }
  }
  if (!version_known_ && e == Error::kOk) e = Error::kProtobuf;  // undetectable: not accepted
  last_error_ = e;
  if (e != Error::kOk) {
    ++counters_.malformed;
    ++counters_.by_error[static_cast<int>(e)];
    ++counters_.malformed_in_a_row;
    return e;
  }
  counters_.malformed_in_a_row = 0;
  ++counters_.accepted;
  msg_ = scratch_;
  const MonitorData& md = msg_.monitor_data;
  if (md.measured_joint_position.has) { std::memcpy(q_msr_, md.measured_joint_position.value, sizeof q_msr_); have_q_msr_ = true; }
  if (md.external_torque.has) { std::memcpy(tau_ext_, md.external_torque.value, sizeof tau_ext_); have_tau_ext_ = true; }
  if (md.measured_torque.has) std::memcpy(tau_msr_, md.measured_torque.value, sizeof tau_msr_);
  if (md.commanded_joint_position.has) { std::memcpy(q_cmd_echo_, md.commanded_joint_position.value, sizeof q_cmd_echo_); have_q_echo_ = true; }
  if (msg_.ipo_data.joint_position.has) { std::memcpy(q_ipo_, msg_.ipo_data.joint_position.value, sizeof q_ipo_); have_q_ipo_ = true; }
  // an absent connectionInfo reads as IDLE / POOR (proto2 defaults)
  const int s = msg_.connection_info.has ? msg_.connection_info.session_state : IDLE;
  quality_ = msg_.connection_info.has ? msg_.connection_info.quality : POOR;
  prev_state_ = state_;
  changed_ = s != state_;
  if (changed_) ++counters_.state_changes;
  state_ = s;
  if (s == COMMANDING_WAIT || s == COMMANDING_ACTIVE) commanded_ = true;
  if (s != IDLE) {
    ++send_counter_;
    if (send_counter_ >= msg_.connection_info.receive_multiplier) {
      send_counter_ = 0;
      answer_due_ = true;
    } else {
      ++counters_.skipped;
    }
  }
  return Error::kOk;
}

std::size_t Client::answer(const double* tau, const double* q_cmd, std::uint8_t* out, std::size_t cap) noexcept {
  if (!answer_due_) return 0;
  CommandMessage& c = cmd_;
  c.header.message_identifier = kCommandMessageId;
  c.header.sequence_counter = seq_;
  c.header.reflected_sequence_counter = msg_.header.sequence_counter;
  CommandData& d = c.command_data;
  d.has = false;
  d.joint_position.has = false;
  d.joint_torque.has = false;
  d.cartesian_wrench_feed_forward.has = false;
  d.commanded_transformation_count = 0;
  d.write_io_count = 0;
  d.cartesian_pose.has = false;
  d.redundancy_information.has = false;
  c.end_of_message_data.has = false;
  if (state_ == MONITORING_WAIT || state_ == MONITORING_READY) {
    if (!schema2(version_)) {  // always: zeros before the first commandedJointPosition, then sticky
      d.has = true;
      d.joint_position.has = true;
      std::memcpy(d.joint_position.value, q_cmd_echo_, sizeof q_cmd_echo_);
    }
  } else if (state_ == COMMANDING_WAIT || state_ == COMMANDING_ACTIVE) {
    d.has = true;
    d.joint_position.has = true;
    const double* rule = (position_ == PositionCommand::kMeasured || !have_q_ipo_) ? q_msr_ : q_ipo_;
    if (!have_q_ipo_ || !msg_.ipo_data.joint_position.has) ++counters_.missing_ipo;
    const bool active = state_ == COMMANDING_ACTIVE;
    if (!active) rule = have_q_ipo_ ? q_ipo_ : q_msr_;  // WAIT: the set-point, as the vendor client
    for (int i = 0; i < kJoints; ++i) {
      double q = rule[i];
      if (active && q_cmd) {
        if (std::isfinite(q_cmd[i])) q = q_cmd[i]; else ++counters_.torque_replaced;
      }
      d.joint_position.value[i] = q;
    }
    if (!torque_mode()) {
      ++counters_.mode_mismatch;
    } else {
      d.joint_torque.has = true;
      for (int i = 0; i < kJoints; ++i) {
        double t = 0.0;
        if (active && tau) {
          if (std::isfinite(tau[i])) t = tau[i]; else ++counters_.torque_replaced;
        }
        d.joint_torque.value[i] = t;
      }
    }
  }
  std::size_t n = encode_command(c, version_, out, cap);
  if (n == 0) return 0;
  ++seq_;
  ++counters_.answered;
  answer_due_ = false;
  return n;
}

}  // namespace fri
}  // namespace mpic
