// mpic: the velocity family: velocity_min ≤ ṗ_k ≤ velocity_max on the predicted states
// (eq. 25), per axis; soft with one slack per axis unless Limits::soft_velocity is false.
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
    const double lo = lim.velocity_min[i], hi = lim.velocity_max[i];
    if (!std::isfinite(lo) && !std::isfinite(hi)) continue;
    const int slack = s.new_slack(lim.soft_velocity);
    for (int k : e.state_steps) {
      const int r = k * n + i;  // ṗ of axis i in x_k = [ṗ; p; f]
      // s₁ = ∂ṗ_1/∂Δu_0 = dt
      s.add(RowKind::kVelocity, i, k, slack, e.Sdu.row(r).transpose(), e.Sx.row(r).transpose(),
            e.Su.row(r).transpose(), lo, hi, s.dt);
    }
  }
}

void values(const Limits& lim, int axis, double& lo, double& hi) noexcept {
  lo = lim.velocity_min[axis];
  hi = lim.velocity_max[axis];
}

bool same(const Limits& mine, const Limits& next, int axis, std::string* why) {
  return same_finite(mine.velocity_min, next.velocity_min, axis, "velocity_min", why) &&
         same_finite(mine.velocity_max, next.velocity_max, axis, "velocity_max", why);
}

void take(Limits& mine, const Limits& next, int axis) noexcept {
  take_values(mine.velocity_min, next.velocity_min, axis);
  take_values(mine.velocity_max, next.velocity_max, axis);
}

}  // namespace

extern const RowFamily kVelocityRows = {"velocity", build, values, same, take, &Limits::soft_velocity, "soft_velocity"};

}  // namespace detail
}  // namespace mpic
