// mpic: the direction-speed family: d_jᵀ ṗ_k ≤ velocity_direction_max[j] on the predicted
// velocities (a general row of eq. 25; a polytope of such rows bounds the speed norm); one
// slack for the whole family unless Limits::soft_velocity is false. Couples the axes.
#include "mpc/rows/row_family.hpp"

#include <cmath>

namespace mpic {
namespace detail {
namespace {

void build(RowSink& s) {
  const Limits& lim = s.lim;
  const ExtendedPrediction& e = s.pred;
  const int n = 3 * s.m, m = s.m;
  const int nd = static_cast<int>(lim.velocity_directions.rows());
  if (nd == 0) return;
  const int slack = s.new_slack(lim.soft_velocity);
  for (int j = 0; j < nd; ++j) {
    const Eigen::VectorXd d = lim.velocity_directions.row(j).transpose();
    for (int k : e.state_steps) {
      const auto rows = Eigen::seqN(k * n, m);  // ṗ in x_k
      s.add(RowKind::kVelocityDirection, j, k, slack, e.Sdu(rows, Eigen::all).transpose() * d,
            e.Sx(rows, Eigen::all).transpose() * d, e.Su(rows, Eigen::all).transpose() * d, -kInf,
            lim.velocity_direction_max[j], s.dt * d.norm());
    }
  }
}

void values(const Limits& lim, int j, double& lo, double& hi) noexcept {
  lo = -kInf;
  hi = lim.velocity_direction_max[j];
}

bool same(const Limits& mine, const Limits& next, int axis, std::string* why) {
  const Eigen::MatrixXd& a = mine.velocity_directions;
  const Eigen::MatrixXd& b = next.velocity_directions;
  if (axis >= 0) return b.rows() == 0 && a.rows() == 0;  // a one-axis problem has no direction rows
  if (b.rows() != a.rows() || b.cols() != a.cols() || (b.rows() > 0 && b != a)) {
    if (why) *why = "velocity_directions change (the rows of G)";
    return false;
  }
  for (Eigen::Index j = 0; j < next.velocity_direction_max.size(); ++j)
    if (std::isnan(next.velocity_direction_max[j]) ||
        std::isfinite(next.velocity_direction_max[j]) != std::isfinite(mine.velocity_direction_max[j])) {
      if (why) *why = "velocity_direction_max[" + std::to_string(j) + "] turns finite or infinite";
      return false;
    }
  return true;
}

void take(Limits& mine, const Limits& next, int axis) noexcept {
  if (axis < 0) mine.velocity_direction_max = next.velocity_direction_max;  // same size (same())
}

}  // namespace

extern const RowFamily kVelocityDirectionRows = {"velocity_direction", build, values, same, take,
                                                 &Limits::soft_velocity};

}  // namespace detail
}  // namespace mpic
