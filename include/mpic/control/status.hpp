// mpic: Model Predictive Impedance Control.
// Status codes returned by every real-time call.
#pragma once

#include <cstdint>

namespace mpic {

/// Outcome of one controller update. Every status comes with a finite command.
enum class Status : int {
  kOptimal = 0,             ///< QP solved; every constraint holds (soft ones with zero slack).
  kSoftConstraintsRelaxed,  ///< QP solved; some soft position/velocity bounds needed slack.
  kInfeasible,              ///< hard bounds cannot all hold: the QP with the hard position/velocity
                            ///< rows made soft (kFlagRelaxedHard), else the clamped IC command.
  kIterationLimit,          ///< the solver hit its iteration cap: clamped IC command applied.
  kInvalidInput,            ///< non-finite or out-of-range input: clamped IC on the last valid data;
                            ///< wrongly sized input (kFlagBadSize): the braking command on the last
                            ///< valid state (nothing written when the output is wrongly sized).
  kSolverError,             ///< the backend reported an error: clamped IC command applied.
  kStaleInput,              ///< timestamp went backwards, repeated or jumped: braking command applied.
  kTimeLimit,               ///< MpicSettings::max_solve_time cut the solver short: the last step's
                            ///< solution shifted by one stage (kFlagShiftedPlan) if it keeps every row
                            ///< of the QP, else the first-stage safety QP's command (kFlagSafeCut),
                            ///< which keeps every first-stage row the full QP keeps (docs/theory.md
                            ///< 8.10); the clamped IC command (kFlagFallback) only when the Δu box and
                            ///< the acceleration bounds leave no command.
};

/// Number of distinct statuses (for counters).
inline constexpr int kStatusCount = 8;

/// Bits of MpicOutput::flags: what the input checks found (several may be set at once).
enum Flag : unsigned {
  kFlagNone = 0,
  kFlagNonFinite = 1u << 0,      ///< a NaN/Inf entry was replaced by its last valid value
  kFlagOutOfRange = 1u << 1,     ///< an entry beyond max_abs_input was replaced
  kFlagForceJump = 1u << 2,      ///< a force sample jumped beyond max_force_jump and was rejected
  kFlagTimeBackwards = 1u << 3,  ///< timestamp not after the previous one (stale or reordered)
  kFlagTimeGap = 1u << 4,        ///< timestamp jumped by more than max_time_gap
  kFlagFallback = 1u << 5,       ///< the command is a fallback, not the optimizer's
  kFlagForceLimit = 1u << 6,     ///< the reference was shaped by Limits::force_max
  kFlagShiftedPlan = 1u << 7,    ///< the command is the previous plan shifted by one stage (kTimeLimit)
  kFlagRelaxedHard = 1u << 8,    ///< kInfeasible: the command solves the QP with the hard state rows soft
  kFlagForceFeedthrough = 1u << 9,  ///< the Δu box passed the answer to a force change (MpicSettings::force_feedthrough)
  kFlagFeedthroughWithheld = 1u << 10,  ///< ... but that made the hard rows infeasible: the paper's box was used
  kFlagSafeCut = 1u << 11,       ///< kTimeLimit: the command is the first-stage safety QP's (docs/theory.md 8.10)
  kFlagCutRelaxed = 1u << 12,    ///< ... whose first-stage rows cannot all hold: their largest violation is minimal
  kFlagBadSize = 1u << 13,       ///< kInvalidInput: an input or output of update() has the wrong size
};

/// Short, stable name of a status ("optimal", "infeasible", ...).
const char* to_string(Status s) noexcept;

/// True when the command came from the optimizer (optimal or with relaxed soft bounds).
inline bool is_solved(Status s) noexcept {
  return s == Status::kOptimal || s == Status::kSoftConstraintsRelaxed;
}

}  // namespace mpic
