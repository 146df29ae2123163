// mpic: the velocity family: velocity_min ≤ ṗ_k ≤ velocity_max on the predicted states
// (eq. 25), per axis; soft with one slack per axis unless Limits::soft_velocity is false.
#include "mpc/rows/box_rows.hpp"

namespace mpic {
namespace detail {
namespace {

void build(RowSink& s) {
  // ṗ of axis i in x_k = [ṗ; p; f]; s₁ = ∂ṗ_1/∂Δu_0 = dt
  add_state_box_rows(s, RowKind::kVelocity, s.lim.velocity_min, s.lim.velocity_max, s.lim.soft_velocity, 0, s.dt);
}

using Box = BoxFields<&Limits::velocity_min, &Limits::velocity_max>;

}  // namespace

extern const RowFamily kVelocityRows = {"velocity", build, Box::values, Box::same, Box::take, &Limits::soft_velocity};

}  // namespace detail
}  // namespace mpic
