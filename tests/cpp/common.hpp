// Shared helpers for the C++ tests.
#pragma once

#include <mpic/mpic.hpp>

#include <cmath>
#include <random>

namespace mpic_test {

inline mpic::Impedance paper_impedance() {
  Eigen::VectorXd M(6), D(6), K(6);
  M << 5, 5, 5, 2, 2, 2;
  D << 77.5, 77.5, 31.6, 63.2, 63.2, 63.2;
  K << 300, 300, 50, 500, 500, 500;
  return mpic::Impedance::diagonal(M, D, K);
}

inline Eigen::MatrixXd random_spd(int m, std::mt19937& rng, double lo, double hi) {
  std::uniform_real_distribution<double> U(-1.0, 1.0), E(lo, hi);
  Eigen::MatrixXd A(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) A(i, j) = U(rng);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(A);
  Eigen::MatrixXd Q = qr.householderQ();
  Eigen::VectorXd ev(m);
  for (int i = 0; i < m; ++i) ev[i] = E(rng);
  return Q * ev.asDiagonal() * Q.transpose();
}

/// A random coupled impedance of dimension m: SPD M_v, D_v, K_v with eigenvalues in [2, 5] kg,
/// [30, 80] N s/m and [50, 500] N/m, drawn in that order.
inline mpic::Impedance random_impedance(int m, std::mt19937& rng) {
  const Eigen::MatrixXd M = random_spd(m, rng, 2, 5);
  const Eigen::MatrixXd D = random_spd(m, rng, 30, 80);
  const Eigen::MatrixXd K = random_spd(m, rng, 50, 500);
  return mpic::Impedance(M, D, K);
}

/// The paper's limits: Δu box, p_x ≥ −0.006, v_x, v_y ≤ 0.02, a_y ≥ −0.4.
inline mpic::Limits paper_limits(bool soft) {
  mpic::Limits L(6);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  L.position_min[0] = -0.006;
  L.velocity_max[0] = 0.02;
  L.velocity_max[1] = 0.02;
  L.acceleration_min[1] = -0.4;
  L.soft_position = soft;
  L.soft_velocity = soft;
  return L;
}

/// n speed directions in the x-y plane, 360°/n apart (rows of 6 entries).
inline Eigen::MatrixXd planar_directions(int n) {
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(n, 6);
  for (int j = 0; j < n; ++j) {
    d(j, 0) = std::cos(j * 2.0 * M_PI / n);
    d(j, 1) = std::sin(j * 2.0 * M_PI / n);
  }
  return d;
}

/// 12 speed directions in x, y, z: 30° apart in azimuth, at elevations −0.6, 0, 0.6 rad.
inline Eigen::MatrixXd spatial_directions() {
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(12, 6);
  for (int j = 0; j < 12; ++j) {
    const double a = j * M_PI / 6, b = (j % 3 - 1) * 0.6;
    d(j, 0) = std::cos(a) * std::cos(b);
    d(j, 1) = std::sin(a) * std::cos(b);
    d(j, 2) = std::sin(b);
  }
  return d;
}

/// Safety rows of the solver tests: Δu box ±0.1, acceleration ±2, hard speed bound vmax along
/// each row of dirs.
inline mpic::Limits hard_speed_limits(const Eigen::MatrixXd& dirs, double vmax) {
  mpic::Limits L(6);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  L.acceleration_min.setConstant(-2.0);
  L.acceleration_max.setConstant(2.0);
  L.soft_velocity = false;
  L.set_velocity_directions(dirs, Eigen::VectorXd::Constant(dirs.rows(), vmax));
  return L;
}

/// The oracle of the controller's QP at one step: the QP of eq. 23 that `P` builds at the state x,
/// the last command u and the reference (eq. 15–22: residual offset, linear term, bounds), solved
/// from scratch by a cold DualActiveSetSolver (no warm start, a 10,000-iteration cap).
struct ColdQp {
  explicit ColdQp(const mpic::CondensedProblem& problem)
      : P(problem), nv(P.n_var()), nr(P.n_rows()), nu(P.n_du()),
        cvec(nu), q(nv), lb(nv), ub(nv), lbA(nr), ubA(nr), z(nv), y(0) {
    mpic::QpSettings qs;
    qs.max_iterations = 10000;
    solver.setup(P.P(), P.G(), qs);
    solver.set_warm_start(false);
  }
  /// The QP at (x, u, x_ref, u_ref) solved into z.
  mpic::QpStatus solve(const Eigen::VectorXd& x, const Eigen::VectorXd& u, const mpic::RowMatrixXd& x_ref,
                       const mpic::RowMatrixXd& u_ref) {
    P.residual_offset(x, u, x_ref, u_ref, cvec);
    P.linear_term(cvec, q);
    P.bounds(x, u, lb, ub, lbA, ubA);
    return solver.solve(q, lb, ub, lbA, ubA, z, y).status;
  }

  const mpic::CondensedProblem& P;
  const int nv, nr, nu;
  mpic::DualActiveSetSolver solver;
  Eigen::VectorXd cvec, q, lb, ub, lbA, ubA, z, y;
};

}  // namespace mpic_test
