// One FRI control tick in C++ (the iiwa driver's per-tick path): receive one robot datagram on
// the Link (bounded wait), decode it and run the session logic (Client), and in
// COMMANDING_ACTIVE the ArmController step, the answer's encoding and its sending, then a record
// of the tick for the caller's log. Nothing allocates; every call after setup is noexcept.
//
// The tick steps by itself only when nothing needs the caller: `armed` (the caller has started
// commanding: reference and controller set up), COMMANDING_ACTIVE without a state change, the
// quality above POOR, an answer due, TORQUE mode, and the reference rows of the tick at hand
// (set_reference). Otherwise it returns kAccepted (or kNeedReference) and the caller decides:
// prints, ends the run, answers another state, or steps on its own path.
//
// Warm-up (set_warm_up, off by default): the tick after a 2 ms gap runs every piece 2-2.5x
// slower than one right after the previous tick (caches, TLBs and branch predictors cold after
// the gap). With a lead L, a stepping tick first waits until L before the next datagram is due
// (the last one's arrival + the send period), then runs the tick's work once on the last
// datagram into scratch outputs: the decode and the answer's encoding on a copy of the client
// (the session untouched), the arm's dynamics of the last measured q (ArmController::task_state:
// the dynamics the step recomputes from its own q anyway), the wrench, the next reference rows
// and the step's input and output read. Nothing is sent and no controller state changes. Then it
// waits for the datagram (best with busy-poll spin >= L, so that the core does not idle again).
//
// Controller time (the robot's clock): the robot's sequence counter since the first stepped
// COMMANDING_ACTIVE datagram times the send period, so that a lost datagram is a time gap for
// the controller's velocity estimate (exactly 1.5 dt after a lost datagram under receive
// multiplier 2); never repeated or backwards (a reordered datagram gets the last time + dt).
#pragma once

#include "mpic/arm/arm_controller.hpp"
#include "mpic/fri/client.hpp"
#include "mpic/fri/link.hpp"
#include "mpic/log_columns.hpp"

#include <cstdint>

namespace mpic {
namespace fri {

enum class TickResult : int {
  kTimeout = 0,        ///< no datagram from the robot within the wait
  kMalformed = 1,      ///< a malformed datagram (counted by the client; not answered)
  kAccepted = 2,       ///< a valid datagram the caller must handle (nothing sent)
  kStepped = 3,        ///< COMMANDING_ACTIVE: stepped, answered, recorded
  kNeedReference = 4,  ///< as kStepped, but the tick's reference rows are not set: time advanced,
                       ///< call set_reference() and step() for it
};

/// Wrench source of the C++ step.
enum class TickWrench : int {
  kExternalTorque = 0,  ///< f = -(J Jᵀ + 1e-9 I)⁻¹ J tau_ext, J of the previous step (FRI's fallback)
  kNone = 1,            ///< zero
};

/// The record of a stepped tick: the log's task columns (mpic/log_columns.hpp, mpic simulate's
/// layout), then the joint columns and the FRI columns.
namespace rec {
namespace c = logcols;
constexpr int kT = c::kT, kPos = c::kP, kVel = c::kV, kAcc = c::kA, kU = c::kU, kF = c::kF, kPRef = c::kPRef,
              kVRef = c::kVRef, kARef = c::kARef, kStatus = c::kStatus, kSlack = c::kSlack,
              kSolveTime = c::kSolveTime, kRot = c::kO, kVRot = c::kW, kURot = c::kURot, kFRot = c::kM,
              kQ = c::kTaskColumns, kDq = kQ + 7, kTau = kDq + 7, kCompute = kTau + 7, kState = kCompute + 1,
              kQuality = kState + 1, kSize = kQuality + 1;
}

struct TickStatus {
  TickResult result = TickResult::kTimeout;
  Error error = Error::kOk;  ///< of a malformed datagram
  double t = 0.0;            ///< controller time of the tick (kStepped, kNeedReference, advance_time)
  long tick = 0;             ///< round(t / dt)
  double compute = 0.0;      ///< kStepped: receive (datagram there) -> decode -> step -> encode -> send [s]
  /// kStepped: the pieces of `compute` [s]: 0 read (recvfrom), 1 decode and session logic,
  /// 2 wrench and reference rows, 3 ArmController step, 4 encode, 5 send, 6 record
  double piece[7] = {0, 0, 0, 0, 0, 0, 0};
};

class DriverTick {
 public:
  DriverTick(Link& link, Client& client) noexcept : link_(link), client_(client) {}

  /// Setup (after the first datagram): the controller and its preallocated input / output, the
  /// send period and the control period dt = period x receive multiplier [s], the wrench
  /// source and the log status value of a braking step.
  void configure(ArmController* arm, ArmInput* in, ArmOutput* out, double period, double dt, TickWrench wrench,
                 double status_brake) noexcept;
  /// At the start of commanding: the robot's clock restarts, the last torque sent is zero.
  void start_commanding() noexcept;
  /// Reference rows of ticks k0 .. k0 + count - 1: P, V, A each (count, H, 6) row-major, kept
  /// by pointer (the caller keeps them alive and unchanged). count 0: none.
  void set_reference(const double* P, const double* V, const double* A, long k0, long count, int H) noexcept;
  bool covers(long tick) const noexcept { return count_ > 0 && tick >= k0_ && tick < k0_ + count_; }

  /// One tick: wait up to timeout [s] for a datagram from the robot, decode, and step by itself
  /// when it can (see the header comment); `record` (rec::kSize) receives a stepped tick.
  TickStatus tick(double timeout, bool armed, bool brake, double* record) noexcept;
  /// The controller time of the current COMMANDING_ACTIVE datagram, advanced once per datagram
  /// (for a caller that steps on its own path).
  TickStatus advance_time() noexcept;
  /// Step, answer and send the current datagram at the time advance_time() / tick() gave it;
  /// false when its reference rows are not set or no answer is due (nothing sent).
  bool step(bool brake, double* record, TickStatus& status) noexcept;
  /// Record a step the caller made itself (its output in `out`, wrench f): the record, the last
  /// torque sent (rate limit), the finite differences.
  void record(const double* f, double compute, double* record) noexcept;

  /// Warm-up lead [s] before the next datagram's due time (<= 0: off); see the header comment.
  void set_warm_up(double lead) noexcept { warm_lead_ = lead > 0.0 && lead < 1.0 ? lead : 0.0; }
  double warm_up() const noexcept { return warm_lead_; }
  std::uint64_t warm_ups() const noexcept { return warm_count_; }  ///< warm-ups run
  /// The warm-up's work once, now (what tick() runs at the lead); false when there is nothing
  /// to warm yet (no stepped tick before).
  bool warm() noexcept;

  const double* tau_sent() const noexcept { return tau_sent_; }
  double* tau_sent_mut() noexcept { return tau_sent_; }
  std::uint8_t* buffer() noexcept { return buf_; }

 private:
  Link& link_;
  Client& client_;
  ArmController* arm_ = nullptr;
  ArmInput* in_ = nullptr;
  ArmOutput* out_ = nullptr;
  double period_ = 0.0, dt_ = 0.0, status_brake_ = 0.0;
  TickWrench wrench_ = TickWrench::kExternalTorque;
  const double *P_ = nullptr, *V_ = nullptr, *A_ = nullptr;
  long k0_ = 0, count_ = 0;
  int H_ = 1;
  bool have_seq0_ = false, have_last_ = false;
  std::uint32_t seq0_ = 0;
  double prev_t_ = -1.0, t_ = 0.0, t_decoded_ = 0.0;
  long tick_ = 0;
  double f_[6] = {0, 0, 0, 0, 0, 0};
  double warm_lead_ = 0.0;
  std::uint64_t warm_count_ = 0;
  std::size_t last_n_ = 0;  // size of the datagram in buf_
  Client warm_client_;      // the warm-up's copy of the client
  Vector6d warm_p_ = Vector6d::Zero(), warm_v_ = Vector6d::Zero();
  double warm_f_[6] = {0, 0, 0, 0, 0, 0};
  volatile double warm_sink_ = 0.0;
  void wrench(double* f) const noexcept;
  long receive(double timeout, bool armed) noexcept;
  double v_last_[6] = {0, 0, 0, 0, 0, 0};
  double q_last_[kJoints] = {0, 0, 0, 0, 0, 0, 0};
  double tau_sent_[kJoints] = {0, 0, 0, 0, 0, 0, 0};
  std::uint8_t buf_[2048];       // receive (a datagram beyond 1500 bytes is seen as too long)
  std::uint8_t out_buf_[kMaxDatagram];
  std::uint8_t warm_buf_[kMaxDatagram];
};

}  // namespace fri
}  // namespace mpic
