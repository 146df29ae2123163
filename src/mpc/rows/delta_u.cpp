// mpic: the Δu (jerk) box: delta_u_min ≤ Δu_k ≤ delta_u_max (eq. 25), per axis; always hard.
// It bounds the QP's variables (CondensedProblem::bounds), so it adds no rows; its finite
// entries still decide the QP (has_constraints), hence same().
#include "mpc/rows/box_rows.hpp"

namespace mpic {
namespace detail {
namespace {

void build(RowSink&) {}

using Box = BoxFields<&Limits::delta_u_min, &Limits::delta_u_max>;

}  // namespace

extern const RowFamily kDeltaUBox = {"delta_u", build, Box::values, Box::same, Box::take, nullptr};

}  // namespace detail
}  // namespace mpic
