// FRI client session (the controller PC's side): decodes the robot's monitoring datagrams,
// mirrors the session state the robot decides, reflects sequence counters, applies the receive
// multiplier and builds the answer of each state. Joint-torque (TORQUE) client command mode.
//
// Rules (protocol facts, sections 7-10):
//  * the robot sends first; the client answers only a received monitoring message, never in IDLE;
//  * answer rate: a counter rises by 1 per non-IDLE message; the client answers when it reaches
//    receiveMultiplier (an absent multiplier reads 0: every message), then resets it;
//  * command header: id 0x34001, sequenceCounter = own counter from 0, +1 per answer sent
//    (uint32, wraps); reflectedSequenceCounter = sequenceCounter of the message answered;
//  * MONITORING_WAIT / _READY: 1.x echoes monitorData.commandedJointPosition as
//    commandData.jointPosition, 2.x sends the header only;
//  * COMMANDING_WAIT: jointPosition = ipoData.jointPosition (the interpolator set-point) and,
//    in TORQUE mode, jointTorque = zeros (present for the robot's consistency checks, not applied);
//  * COMMANDING_ACTIVE: jointPosition (the set-point, or the caller's) and the caller's torques.
// Version: set, or detected from the first datagrams (2.7 = a valid length/CRC frame; unframed:
// 1.x when monitorData.commandedJointPosition is present, else 2.5; an undecided 2.5 is revised
// while the session has not reached commanding).
// A malformed datagram (any codec::Error) is counted by kind and flagged, never answered, and
// leaves the last valid state in place. Nothing allocates; every call is noexcept.
#pragma once

#include "mpic/fri/codec.hpp"
#include "mpic/fri/messages.hpp"

#include <cstddef>
#include <cstdint>

namespace mpic {
namespace fri {

enum class VersionMode : std::uint8_t { kAuto = 0, k1x = 1, k25 = 25, k27 = 27 };

/// How the client fills commandData.jointPosition in COMMANDING_ACTIVE.
enum class PositionCommand : std::uint8_t {
  kIpo = 0,       ///< the interpolator set-point ipoData.jointPosition (the vendor client's default)
  kMeasured = 1,  ///< the measured joint position (keeps the command on the arm in torque mode)
};

struct ClientCounters {
  std::uint64_t received = 0;        ///< datagrams given to receive()
  std::uint64_t accepted = 0;        ///< decoded without error
  std::uint64_t malformed = 0;       ///< rejected (sum of by_error)
  std::uint64_t by_error[kErrorCount] = {0};
  std::uint64_t answered = 0;        ///< answers built
  std::uint64_t skipped = 0;         ///< accepted non-IDLE messages not answered (receive multiplier)
  std::uint64_t state_changes = 0;
  std::uint64_t missing_ipo = 0;     ///< commanding without ipoData.jointPosition (measured used)
  std::uint64_t mode_mismatch = 0;   ///< commanding with a clientCommandMode other than TORQUE
  std::uint64_t torque_replaced = 0; ///< non-finite torques / positions from the caller replaced
  std::uint64_t malformed_in_a_row = 0;
};

class Client {
 public:
  explicit Client(VersionMode mode = VersionMode::kAuto,
                  PositionCommand position = PositionCommand::kIpo) noexcept;
  void reset() noexcept;  ///< a new session: counters, state and version detection (not the mode)

  /// One datagram from the robot. kOk when accepted; otherwise the error, counted.
  Error receive(const std::uint8_t* data, std::size_t n) noexcept;
  bool answer_due() const noexcept { return answer_due_; }
  /// Build the answer to the last accepted message (call when answer_due()). tau: 7 torques
  /// [N m] applied in COMMANDING_ACTIVE (nullptr = zeros); q_cmd: 7 positions [rad] to send in
  /// COMMANDING_ACTIVE instead of the PositionCommand rule (nullptr = the rule). Non-finite
  /// entries are replaced (torque 0, position by the rule) and counted. Returns the datagram
  /// size, 0 when nothing is due or cap is too small.
  std::size_t answer(const double* tau, const double* q_cmd, std::uint8_t* out, std::size_t cap) noexcept;

  const MonitoringMessage& message() const noexcept { return msg_; }  ///< last accepted message
  int session_state() const noexcept { return state_; }
  int previous_state() const noexcept { return prev_state_; }
  bool state_changed() const noexcept { return changed_; }
  int quality() const noexcept { return quality_; }
  bool version_known() const noexcept { return version_known_; }
  bool version_sure() const noexcept { return version_sure_; }
  Version version() const noexcept { return version_; }
  VersionMode mode() const noexcept { return mode_; }
  Error last_error() const noexcept { return last_error_; }
  std::uint32_t sequence_counter() const noexcept { return seq_; }  ///< of the next answer
  /// header.sequenceCounter of the last accepted monitoring datagram (the robot's clock in send periods)
  std::uint32_t robot_sequence_counter() const noexcept { return msg_.header.sequence_counter; }
  double sample_time() const noexcept;  ///< sendPeriod [s] (0 when not reported)
  std::uint32_t receive_multiplier() const noexcept { return msg_.connection_info.receive_multiplier; }
  bool torque_mode() const noexcept;    ///< ipoData.clientCommandMode is TORQUE (or absent)
  /// Joint arrays kept from the last message that carried them (the previous values otherwise).
  const double* measured_position() const noexcept { return q_msr_; }
  const double* ipo_position() const noexcept { return q_ipo_; }
  const double* external_torque() const noexcept { return tau_ext_; }
  const double* measured_torque() const noexcept { return tau_msr_; }
  bool has_measured_position() const noexcept { return have_q_msr_; }
  bool has_external_torque() const noexcept { return have_tau_ext_; }
  const ClientCounters& counters() const noexcept { return counters_; }

 private:
  VersionMode mode_;
  PositionCommand position_;
  Version version_ = Version::k25;
  bool version_known_ = false, version_sure_ = false, commanded_ = false;
  MonitoringMessage msg_, scratch_;
  CommandMessage cmd_;
  int state_ = IDLE, prev_state_ = IDLE, quality_ = POOR;
  bool changed_ = false, answer_due_ = false;
  std::uint32_t seq_ = 0, send_counter_ = 0;
  Error last_error_ = Error::kOk;
  double q_msr_[kJoints] = {0}, q_ipo_[kJoints] = {0}, q_cmd_echo_[kJoints] = {0}, tau_ext_[kJoints] = {0},
         tau_msr_[kJoints] = {0};
  bool have_q_msr_ = false, have_q_ipo_ = false, have_q_echo_ = false, have_tau_ext_ = false;
  ClientCounters counters_;
};

}  // namespace fri
}  // namespace mpic
