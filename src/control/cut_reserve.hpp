// mpic: the cut path's reserve of the time budget (MPIC::update, MPIC::calibrate_cut; docs/theory.md 8.10).
#pragma once

namespace mpic {
namespace detail {
// the largest share of max_solve_time kept back for the cut path (the solve keeps the rest)
// (with the setup's measure of the cut path; 0.5 without it)
constexpr double kCutReserveCap = 0.8;
// the peak hold's ceiling in units of that measure
constexpr double kCutHold = 2.0;
}  // namespace detail
}  // namespace mpic
