// mpic: a per-axis box family (internal header): lo_i ≤ y_i ≤ hi_i for each axis i with a finite
// side, from a kMin/kMax pair of kLimitFields (eq. 25). What position, velocity, acceleration and
// Δu share: the bounds per tick, the check of a change, the copy, and the rows on a state entry.
#pragma once

#include <cmath>

#include "mpc/rows/row_family.hpp"

namespace mpic {
namespace detail {

/// values / same / take of the box (Lo, Hi) of Limits, named by its kLimitFields entries.
template <Eigen::VectorXd Limits::*Lo, Eigen::VectorXd Limits::*Hi>
struct BoxFields {
  static_assert(limit_field(Lo) != nullptr && limit_field(Hi) != nullptr, "a box of kLimitFields");

  static void values(const Limits& lim, int axis, double& lo, double& hi) noexcept {
    lo = (lim.*Lo)[axis];
    hi = (lim.*Hi)[axis];
  }
  static bool same(const Limits& mine, const Limits& next, int axis, std::string* why) {
    return same_finite(mine.*Lo, next.*Lo, axis, limit_field(Lo)->name, why) &&
           same_finite(mine.*Hi, next.*Hi, axis, limit_field(Hi)->name, why);
  }
  static void take(Limits& mine, const Limits& next, int axis) noexcept {
    take_values(mine.*Lo, next.*Lo, axis);
    take_values(mine.*Hi, next.*Hi, axis);
  }
};

/// The rows of a box on one entry of the predicted state x_k = [ṗ; p; f] (eq. 13) at every
/// bounded stage: entry `offset + i` of x_k for axis i (0: ṗ, m: p), one slack per axis when
/// `soft`; s1 = ∂y_1/∂Δu_0 is the slack unit.
inline void add_state_box_rows(RowSink& s, RowKind kind, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi,
                               bool soft, int offset, double s1) {
  const ExtendedPrediction& e = s.pred;
  const int n = 3 * s.m;
  for (int i = 0; i < s.m; ++i) {
    if (!std::isfinite(lo[i]) && !std::isfinite(hi[i])) continue;
    const int slack = s.new_slack(soft);
    for (int k : e.state_steps) {
      const int r = k * n + offset + i;
      s.add(kind, i, k, slack, e.Sdu.row(r).transpose(), e.Sx.row(r).transpose(), e.Su.row(r).transpose(), lo[i],
            hi[i], s1);
    }
  }
}

}  // namespace detail
}  // namespace mpic
