// Random QPs and their KKT residual: the oracle of the QP solver tests.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "common.hpp"

namespace mpic_test {


struct RandomQp {
  Eigen::MatrixXd P, G;
  Eigen::VectorXd q, lb, ub, lbA, ubA;
};

inline RandomQp make_qp(int n, int nc, std::mt19937& rng) {
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  RandomQp p;
  p.P = mpic_test::random_spd(n, rng, 0.1, 10.0);
  p.G.resize(nc, n);
  for (int i = 0; i < nc; ++i)
    for (int j = 0; j < n; ++j) p.G(i, j) = N(rng);
  p.q.resize(n);
  for (int i = 0; i < n; ++i) p.q[i] = 3 * N(rng);
  // feasible by construction: bounds around a random point z0
  Eigen::VectorXd z0(n);
  for (int i = 0; i < n; ++i) z0[i] = 0.3 * N(rng);
  p.lb = z0.array() - U(rng) - 0.01;
  p.ub = z0.array() + U(rng) + 0.01;
  for (int i = 0; i < n; ++i)
    if (U(rng) < 0.3) p.ub[i] = mpic::kInf;
  Eigen::VectorXd g0 = p.G * z0;
  p.lbA.resize(nc);
  p.ubA.resize(nc);
  for (int i = 0; i < nc; ++i) {
    p.lbA[i] = U(rng) < 0.5 ? g0[i] - 0.5 * U(rng) : -mpic::kInf;
    p.ubA[i] = U(rng) < 0.7 ? g0[i] + 0.5 * U(rng) : mpic::kInf;
  }
  return p;
}

inline double kkt_residual(const RandomQp& p, const Eigen::VectorXd& z, const Eigen::VectorXd& y) {
  const int n = static_cast<int>(z.size()), nc = static_cast<int>(p.G.rows());
  double res = (p.P * z + p.q - y.head(n) - p.G.transpose() * y.tail(nc)).cwiseAbs().maxCoeff();
  Eigen::VectorXd gz = p.G * z;
  for (int i = 0; i < n; ++i) {
    res = std::max(res, std::max(p.lb[i] - z[i], z[i] - p.ub[i]));  // primal
    if (y[i] > 0) res = std::max(res, std::abs(y[i] * (z[i] - p.lb[i])));  // complementarity
    if (y[i] < 0) res = std::max(res, std::abs(y[i] * (p.ub[i] - z[i])));
  }
  for (int j = 0; j < nc; ++j) {
    res = std::max(res, std::max(p.lbA[j] - gz[j], gz[j] - p.ubA[j]));
    if (y[n + j] > 0) res = std::max(res, std::abs(y[n + j] * (gz[j] - p.lbA[j])));
    if (y[n + j] < 0) res = std::max(res, std::abs(y[n + j] * (p.ubA[j] - gz[j])));
  }
  return res;
}

inline constexpr mpic::QpFactorization kFactorizations[] = {mpic::QpFactorization::kNullSpace,
                                                            mpic::QpFactorization::kRangeSpace};

}  // namespace mpic_test
