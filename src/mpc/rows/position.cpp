// mpic: the position family: position_min ≤ p_k ≤ position_max on the predicted states
// (eq. 25), per axis; soft with one slack per axis unless Limits::soft_position is false.
#include "mpc/rows/box_rows.hpp"

namespace mpic {
namespace detail {
namespace {

void build(RowSink& s) {
  // p of axis i in x_k = [ṗ; p; f]; s₁ = ∂p_1/∂Δu_0 = dt²/2
  add_state_box_rows(s, RowKind::kPosition, s.lim.position_min, s.lim.position_max, s.lim.soft_position, s.m,
                     0.5 * s.dt * s.dt);
}

using Box = BoxFields<&Limits::position_min, &Limits::position_max>;

}  // namespace

extern const RowFamily kPositionRows = {"position", build, Box::values, Box::same, Box::take, &Limits::soft_position};

}  // namespace detail
}  // namespace mpic
