// The condensed problem (eq. 19-25) and its row structure against their dense definitions.
#include <gtest/gtest.h>

#include <random>

#include "common.hpp"
#include "control/hard_first.hpp"
#include "random_qp.hpp"

using namespace mpic_test;

namespace {

TEST(RowStructure, EqualsDenseG) {
  // The trajectory recursion of row_structure.hpp against the dense G it stands for, on random
  // problems: every row family, soft and hard, look-ahead stages, direction rows, m = 1..6.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  for (int trial = 0; trial < 60; ++trial) {
    const int m = 1 + trial % 6, H = 1 + static_cast<int>(U(rng) * 12);
    const double dt = U(rng) < 0.5 ? 0.001 : 0.002;
    Eigen::VectorXd M(m), D(m), K(m);
    for (int i = 0; i < m; ++i) {
      M[i] = 1 + 4 * U(rng);
      D[i] = 20 + 60 * U(rng);
      K[i] = 50 + 300 * U(rng);
    }
    mpic::Limits L(m);
    for (int i = 0; i < m; ++i) {
      if (U(rng) < 0.6) L.position_min[i] = -0.01 * U(rng);
      if (U(rng) < 0.6) L.velocity_max[i] = 0.05 * U(rng) + 0.01;
      if (U(rng) < 0.4) L.velocity_min[i] = -0.05 * U(rng) - 0.01;
      if (U(rng) < 0.5) L.acceleration_min[i] = -U(rng) - 0.1;
      L.delta_u_min[i] = -0.1;
      L.delta_u_max[i] = 0.1;
    }
    L.soft_position = U(rng) < 0.5;
    L.soft_velocity = U(rng) < 0.5;
    if (trial % 3 == 0) {
      Eigen::MatrixXd dirs(4, m);
      for (int j = 0; j < 4; ++j)
        for (int i = 0; i < m; ++i) dirs(j, i) = N(rng);
      L.set_velocity_directions(dirs, Eigen::VectorXd::Constant(4, 0.1));
    }
    const int lookahead = static_cast<int>(U(rng) * 30);
    mpic::CondensedSettings cs;
    cs.dt = dt, cs.horizon = H, cs.lookahead_steps = lookahead;
    mpic::CondensedProblem p(mpic::Impedance::diagonal(M, D, K), L, cs);
    Eigen::VectorXd z(p.n_var());
    for (int i = 0; i < z.size(); ++i) z[i] = N(rng);
    Eigen::VectorXd dense = p.G() * z, fast(p.n_rows());
    p.row_structure().apply(z, fast);
    ASSERT_EQ(p.row_structure().rows(), p.n_rows());
    const double tol = 1e-12 * (1.0 + dense.cwiseAbs().maxCoeff());
    EXPECT_LE((dense - fast).cwiseAbs().maxCoeff(), tol) << "trial " << trial << " m=" << m << " H=" << H;
    Eigen::VectorXd du_only = p.G().leftCols(p.n_du()) * z.head(p.n_du());
    p.row_structure().apply(z, fast, false);
    EXPECT_LE((du_only - fast).cwiseAbs().maxCoeff(), tol) << "trial " << trial;
  }
}

}  // namespace

namespace {

TEST(CondensedProblem, HeldBoundsAreTheSoftRowsSides) {
  // held_bounds() (the QP with its soft rows held hard, as HardFirstSolver solves it first)
  // against the soft QP's bounds() gathered by RowStructure::held_hard: every held row takes the
  // lower bound of its lower side and the upper bound of its upper side, exactly; random
  // problems with every row family, one- and two-sided soft bounds, look-ahead, direction rows,
  // m = 1..4, and again after set_limit_values.
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  int merged = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const int m = 1 + trial % 4, H = 1 + static_cast<int>(U(rng) * 10);
    Eigen::VectorXd M = Eigen::VectorXd::Constant(m, 2.0), D = Eigen::VectorXd::Constant(m, 40.0),
                    K = Eigen::VectorXd::Constant(m, 200.0);
    mpic::Limits L(m);
    auto draw = [&](mpic::Limits& l) {
      for (int i = 0; i < m; ++i) {
        l.position_min[i] = U(rng) < 0.6 ? -0.01 * U(rng) - 0.001 : -mpic::kInf;
        l.position_max[i] = U(rng) < 0.5 ? 0.01 * U(rng) + 0.001 : mpic::kInf;
        l.velocity_max[i] = U(rng) < 0.6 ? 0.05 * U(rng) + 0.01 : mpic::kInf;
        l.velocity_min[i] = U(rng) < 0.5 ? -0.05 * U(rng) - 0.01 : -mpic::kInf;
        l.acceleration_min[i] = U(rng) < 0.5 ? -U(rng) - 0.1 : -mpic::kInf;
        l.delta_u_min[i] = -0.1 - U(rng);
        l.delta_u_max[i] = 0.1 + U(rng);
      }
    };
    draw(L);
    L.soft_position = true;
    L.soft_velocity = trial % 2 == 0;
    if (trial % 3 == 0 && m > 1) {
      Eigen::MatrixXd dirs(3, m);
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < m; ++i) dirs(j, i) = N(rng);
      L.set_velocity_directions(dirs, Eigen::VectorXd::Constant(3, 0.1));
    }
    const int lookahead = static_cast<int>(U(rng) * 20);
    mpic::CondensedSettings cs;
    cs.dt = 0.002, cs.horizon = H, cs.lookahead_steps = lookahead;
    mpic::CondensedProblem p(mpic::Impedance::diagonal(M, D, K), L, cs);
    std::vector<int> lower, upper;
    const mpic::RowStructure held = p.row_structure().held_hard(lower, upper);
    const int nu = p.n_du(), nv = p.n_var(), nr = p.n_rows(), nh = held.rows();
    Eigen::VectorXd lb(nv), ub(nv), lbA(nr), ubA(nr), hlb(nu), hub(nu), hlbA(nh), hubA(nh);
    for (int pass = 0; pass < 2; ++pass) {
      if (pass == 1) {  // new values, the same finite pattern
        mpic::Limits L2 = L;
        for (int i = 0; i < m; ++i) {
          auto scale = [&](double& v) { v *= 0.5 + U(rng); };
          scale(L2.position_min[i]), scale(L2.position_max[i]), scale(L2.velocity_min[i]);
          scale(L2.velocity_max[i]), scale(L2.acceleration_min[i]), scale(L2.delta_u_max[i]);
        }
        ASSERT_TRUE(p.set_limit_values(L2)) << "trial " << trial;
      }
      Eigen::VectorXd x0(3 * m), up(m);
      for (int i = 0; i < 3 * m; ++i) x0[i] = 0.05 * N(rng);
      for (int i = 0; i < m; ++i) up[i] = N(rng);
      p.bounds(x0, up, lb, ub, lbA, ubA);
      if (p.n_slack() == 0) {
        EXPECT_FALSE(p.held_bounds(x0, up, hlb, hub, hlbA, hubA)) << "trial " << trial;
        continue;
      }
      ASSERT_TRUE(p.held_bounds(x0, up, hlb, hub, hlbA, hubA)) << "trial " << trial;
      for (int j = 0; j < nu; ++j) {
        EXPECT_EQ(hlb[j], lb[j]);
        EXPECT_EQ(hub[j], ub[j]);
      }
      for (int r = 0; r < nh; ++r) {
        EXPECT_EQ(hlbA[r], lower[r] >= 0 ? lbA[lower[r]] : -mpic::kInf) << "trial " << trial << " row " << r;
        EXPECT_EQ(hubA[r], upper[r] >= 0 ? ubA[upper[r]] : mpic::kInf) << "trial " << trial << " row " << r;
        merged += lower[r] >= 0 && upper[r] >= 0 && lower[r] != upper[r];
      }
      Eigen::VectorXd short_lbA(nh + 1);
      EXPECT_FALSE(p.held_bounds(x0, up, hlb, hub, short_lbA, hubA));  // wrong size: nothing written
    }
  }
  EXPECT_GT(merged, 100);  // two-sided soft bounds were merged
}

TEST(CondensedProblem, UnconstrainedPointEqualsDenseSolve) {
  // The rollout −Γ⁻¹c of unconstrained_point() against −P⁻¹q from the dense P, 𝓕 and θ of
  // eq. 22 (Cholesky solve here), for diagonal and full impedances, random weights R, slacks.
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  for (int trial = 0; trial < 40; ++trial) {
    const int m = 1 + trial % 6, H = 1 + static_cast<int>(U(rng) * 30);
    const double dt = U(rng) < 0.5 ? 0.001 : 0.002;
    Eigen::MatrixXd Mv = mpic_test::random_spd(m, rng, 1.0, 5.0), Dv = mpic_test::random_spd(m, rng, 20.0, 80.0),
                    Kv = mpic_test::random_spd(m, rng, 50.0, 400.0);
    const mpic::Impedance imp = trial % 2 == 0 ? mpic::Impedance::diagonal(Mv.diagonal(), Dv.diagonal(), Kv.diagonal())
                                               : mpic::Impedance(Mv, Dv, Kv);
    mpic::Limits L(m);
    L.velocity_max.setConstant(0.05);  // gives slack variables (soft by default)
    L.position_min.setConstant(-0.01);
    const Eigen::MatrixXd R = trial % 3 == 0 ? Eigen::MatrixXd() : mpic_test::random_spd(m, rng, 0.5, 2.0);
    const double w1 = 1e3 * (0.5 + U(rng)), w2 = 0.5 + U(rng);
    mpic::CondensedSettings cs;
    cs.dt = dt, cs.horizon = H, cs.weight = R, cs.soft_penalty_linear = w1, cs.soft_penalty_quadratic = w2;
    mpic::CondensedProblem p(imp, L, cs);
    Eigen::VectorXd x0(3 * m), u_prev(m);
    for (int i = 0; i < 3 * m; ++i) x0[i] = N(rng);
    for (int i = 0; i < m; ++i) u_prev[i] = N(rng);
    mpic::RowMatrixXd x_ref(H, 3 * m), u_ref(H, m);
    for (int k = 0; k < H; ++k) {
      for (int j = 0; j < 3 * m; ++j) x_ref(k, j) = N(rng);
      for (int j = 0; j < m; ++j) u_ref(k, j) = N(rng);
    }
    Eigen::VectorXd q(p.n_var());
    q.head(p.n_du()) = p.F() * p.theta(x0, u_prev, x_ref, u_ref);
    q.tail(p.n_slack()).setConstant(w1);
    const Eigen::VectorXd dense = -p.P().llt().solve(q);
    Eigen::VectorXd fast(p.n_var());
    p.unconstrained_point(x0, u_prev, x_ref, u_ref, fast);
    const double tol = 1e-8 * (1.0 + dense.cwiseAbs().maxCoeff());
    EXPECT_LE((dense - fast).cwiseAbs().maxCoeff(), tol) << "trial " << trial << " m=" << m << " H=" << H;
    // and the solver started from it gives the solve() result
    mpic::DualActiveSetSolver a, b;
    mpic::QpSettings qs;
    a.setup(p.P(), p.G(), qs);
    b.setup(p.P(), p.G(), qs);
    Eigen::VectorXd lb(p.n_var()), ub(p.n_var()), lbA(p.n_rows()), ubA(p.n_rows()), za(p.n_var()), zb(p.n_var()),
        ya(p.n_var() + p.n_rows()), yb(p.n_var() + p.n_rows());
    p.bounds(x0, u_prev, lb, ub, lbA, ubA);
    const mpic::QpResult ra = a.solve(q, lb, ub, lbA, ubA, za, ya);
    const mpic::QpResult rb = b.solve_from_unconstrained(fast, lb, ub, lbA, ubA, zb, yb);
    ASSERT_EQ(ra.status, rb.status) << "trial " << trial;
    EXPECT_LE((za - zb).cwiseAbs().maxCoeff(), 1e-7 * (1.0 + za.cwiseAbs().maxCoeff())) << "trial " << trial;
  }
}

}  // namespace
