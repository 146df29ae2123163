// mpic: the position family: position_min ≤ p_k ≤ position_max on the predicted states
// (eq. 25), per axis; soft with one slack per axis unless Limits::soft_position is false.
#include "mpc/rows/row_family.hpp"

#include <cmath>

namespace mpic {
namespace detail {
namespace {

void build(RowSink& s) {
  const Limits& lim = s.lim;
  const ExtendedPrediction& e = s.pred;
  const int n = 3 * s.m;
  for (int i = 0; i < s.m; ++i) {
    const double lo = lim.position_min[i], hi = lim.position_max[i];
    if (!std::isfinite(lo) && !std::isfinite(hi)) continue;
    const int slack = s.new_slack(lim.soft_position);
    for (int k : e.state_steps) {
      const int r = k * n + s.m + i;  // p of axis i in x_k = [ṗ; p; f]
      // s₁ = ∂p_1/∂Δu_0 = dt²/2
      s.add(RowKind::kPosition, i, k, slack, e.Sdu.row(r).transpose(), e.Sx.row(r).transpose(),
            e.Su.row(r).transpose(), lo, hi, 0.5 * s.dt * s.dt);
    }
  }
}

void values(const Limits& lim, int axis, double& lo, double& hi) noexcept {
  lo = lim.position_min[axis];
  hi = lim.position_max[axis];
}

bool same(const Limits& mine, const Limits& next, int axis, std::string* why) {
  return same_finite(mine.position_min, next.position_min, axis, "position_min", why) &&
         same_finite(mine.position_max, next.position_max, axis, "position_max", why);
}

void take(Limits& mine, const Limits& next, int axis) noexcept {
  take_values(mine.position_min, next.position_min, axis);
  take_values(mine.position_max, next.position_max, axis);
}

}  // namespace

extern const RowFamily kPositionRows = {"position", build, values, same, take, &Limits::soft_position, "soft_position"};

}  // namespace detail
}  // namespace mpic
