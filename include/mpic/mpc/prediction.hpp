// mpic: the task-space double integrator (eq. 4, 7) and its exact zero-order-hold discretization (eq. 13).
#pragma once

#include <Eigen/Dense>

namespace mpic {

/// State x = [ṗ; p; f_ext] ∈ R^{3m} (eq. 7), f_ext held constant over the horizon.
/// Continuous model ẋ = A_c x + B_c u with A_c = [0 0 0; I 0 0; 0 0 0], B_c = [I; 0; 0].
/// Because A_c² = 0 the ZOH discretization is exact in closed form (eq. 13):
///   A = e^{A_c dt} = I + A_c dt,   B = ∫_0^dt e^{A_c s} ds B_c = (I dt + A_c dt²/2) B_c.
struct DiscreteModel {
  DiscreteModel(int m, double dt);
  int m;
  double dt;            // [s]
  Eigen::MatrixXd Ac, Bc, A, B;
};

}  // namespace mpic
