// mpic: the Δu (jerk) box: delta_u_min ≤ Δu_k ≤ delta_u_max (eq. 25), per axis; always hard.
// It bounds the QP's variables (CondensedProblem::bounds), so it adds no rows; its finite
// entries still decide the QP (has_constraints), hence same().
#include "mpc/rows/row_family.hpp"

namespace mpic {
namespace detail {
namespace {

void build(RowSink&) {}

void values(const Limits& lim, int axis, double& lo, double& hi) noexcept {
  lo = lim.delta_u_min[axis];
  hi = lim.delta_u_max[axis];
}

bool same(const Limits& mine, const Limits& next, int axis, std::string* why) {
  return same_finite(mine.delta_u_min, next.delta_u_min, axis, "delta_u_min", why) &&
         same_finite(mine.delta_u_max, next.delta_u_max, axis, "delta_u_max", why);
}

void take(Limits& mine, const Limits& next, int axis) noexcept {
  take_values(mine.delta_u_min, next.delta_u_min, axis);
  take_values(mine.delta_u_max, next.delta_u_max, axis);
}

}  // namespace

extern const RowFamily kDeltaUBox = {"delta_u", build, values, same, take, nullptr, ""};

}  // namespace detail
}  // namespace mpic
