#include "mpic/mpc/prediction.hpp"

#include "validate.hpp"

namespace mpic {

DiscreteModel::DiscreteModel(int m_, double dt_) : m(m_), dt(dt_) {
  if (!(dt > 0.0) || !std::isfinite(dt)) detail::fail("dt: must be > 0 and finite, got " + detail::num(dt));
  const int n = 3 * m;
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(m, m);
  Ac = Eigen::MatrixXd::Zero(n, n);
  Bc = Eigen::MatrixXd::Zero(n, m);
  Ac.block(m, 0, m, m) = I;  // ṗ integrates into p (eq. 7)
  Bc.block(0, 0, m, m) = I;  // u = p̈ (eq. 4)
  // Exact ZOH (eq. 13); A_c is nilpotent (A_c² = 0) so the exponential series stops.
  A = Eigen::MatrixXd::Identity(n, n) + Ac * dt;
  B = (Eigen::MatrixXd::Identity(n, n) * dt + Ac * (0.5 * dt * dt)) * Bc;
}

}  // namespace mpic
