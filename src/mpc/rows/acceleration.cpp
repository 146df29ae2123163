// mpic: the acceleration family: acceleration_min ≤ u_k ≤ acceleration_max on the inputs
// u_0..u_{H−1} (eq. 25), per axis; always hard.
#include "mpc/rows/box_rows.hpp"

#include <cmath>

namespace mpic {
namespace detail {
namespace {

void build(RowSink& s) {
  const Limits& lim = s.lim;
  const Eigen::VectorXd zero_n = Eigen::VectorXd::Zero(3 * s.m);
  for (int i = 0; i < s.m; ++i) {
    const double lo = lim.acceleration_min[i], hi = lim.acceleration_max[i];
    if (!std::isfinite(lo) && !std::isfinite(hi)) continue;
    for (int k = 0; k < s.H; ++k)  // u_k = u_{−1} + T_k Δu: no x0 term
      s.add(RowKind::kAcceleration, i, k, -1, s.T.row(k * s.m + i).transpose(), zero_n,
            Eigen::VectorXd::Unit(s.m, i), lo, hi, 0.0);
  }
}

using Box = BoxFields<&Limits::acceleration_min, &Limits::acceleration_max>;

}  // namespace

extern const RowFamily kAccelerationRows = {"acceleration", build, Box::values, Box::same, Box::take, nullptr};

}  // namespace detail
}  // namespace mpic
