// mpic: the strategy for a problem (coupled or split), the settings it resolves.
#include "qp_strategy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "validate.hpp"

namespace mpic {
namespace detail {

using Eigen::MatrixXd;
using Eigen::VectorXd;


bool all_finite(const double* a, Eigen::Index size) {
  if (size <= 16) {  // short vectors (an axis' plan): a plain loop beats the packet setup
    bool ok = true;
    for (Eigen::Index i = 0; i < size; ++i) ok &= std::abs(a[i]) <= std::numeric_limits<double>::max();
    return ok;
  }
  return (Eigen::Map<const Eigen::ArrayXd>(a, size) * 0.0).sum() == 0.0;  // a·0 sums to 0
}

int resolve_lookahead(const MpicSettings& s, const Limits& lim) {
  if (s.lookahead_steps >= 0) return s.lookahead_steps;
  if (!lim.has_delta_u() ||
      !(lim.has_position() || lim.has_velocity() || lim.has_velocity_directions()))
    return 0;
  const int L = std::max(0, static_cast<int>(std::ceil(0.040 / s.dt)) - s.horizon);
  // speed rows: at least H look-ahead stages, the terminal condition of docs/theory.md 8.2
  // (a held-input stage far enough out that the next step can still brake within the box)
  return (lim.has_velocity() || lim.has_velocity_directions()) ? std::max(L, s.horizon) : L;
}

CondensedSettings condensed_settings(const MpicSettings& s, const Limits& lim) {
  CondensedSettings c;
  c.dt = s.dt;
  c.horizon = s.horizon;
  c.weight = s.weight;
  c.soft_penalty_linear = s.soft_penalty_linear;
  c.soft_penalty_quadratic = s.soft_penalty_quadratic;
  c.lookahead_steps = resolve_lookahead(s, lim);
  return c;
}

// ---------------------------------------------------------------- the strategy for a problem
CondensedProblem make_problem(const Impedance& imp, const Limits& limits, const MpicSettings& s) {
  return CondensedProblem(imp, limits, condensed_settings(s, limits));
}

std::unique_ptr<QpStrategy> make_qp_strategy(const CondensedProblem& p, const Impedance& imp, const Limits& limits,
                                             MpicSettings& s) {
  std::vector<std::vector<int>> groups = group_axes(imp, limits, p.R());
  const bool separable = groups.size() > 1;
  if (s.decouple == 1 && !separable)
    fail("decouple: the problem does not split (needs diagonal M_v, D_v, K_v, R, and direction rows on "
         "fewer than all axes)");
  if (separable && s.decouple != 0) {
    auto split = std::make_unique<SplitQp>(p, imp, limits, s, std::move(groups));
    if (s.max_iterations <= 0) s.max_iterations = split->max_iterations();
    return split;
  }
  auto coupled = std::make_unique<CoupledQp>(p, imp, limits, s, true);
  s.max_iterations = coupled->max_iterations();
  return coupled;
}

}  // namespace detail
}  // namespace mpic
