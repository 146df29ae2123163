// mpic: Model Predictive Impedance Control.
// Status codes returned by every real-time call.
#pragma once

#include <cstdint>

namespace mpic {

/// Outcome of one controller update. Every status comes with a finite command.
enum class Status : int {
  kOptimal = 0,             ///< QP solved; every constraint holds (soft ones with zero slack).
  kSoftConstraintsRelaxed,  ///< QP solved; some soft position/velocity bounds needed slack.
  kInfeasible,              ///< hard bounds cannot all hold: closest admissible command applied.
  kIterationLimit,          ///< the solver hit its iteration cap: clamped IC command applied.
  kInvalidInput,            ///< non-finite or out-of-range input: clamped IC on the last valid data.
  kSolverError,             ///< the backend reported an error: clamped IC command applied.
};

/// Number of distinct statuses (for counters).
inline constexpr int kStatusCount = 6;

/// Short, stable name of a status ("optimal", "infeasible", ...).
const char* to_string(Status s) noexcept;

/// True when the command came from the optimizer (optimal or with relaxed soft bounds).
inline bool is_solved(Status s) noexcept {
  return s == Status::kOptimal || s == Status::kSoftConstraintsRelaxed;
}

}  // namespace mpic
