// The dual active-set solver against the KKT conditions and against qpOASES on random QPs.
#include <gtest/gtest.h>

#include <random>

#include "common.hpp"
#include "hard_first.hpp"

namespace {

struct RandomQp {
  Eigen::MatrixXd P, G;
  Eigen::VectorXd q, lb, ub, lbA, ubA;
};

RandomQp make_qp(int n, int nc, std::mt19937& rng) {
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

double kkt_residual(const RandomQp& p, const Eigen::VectorXd& z, const Eigen::VectorXd& y) {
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

}  // namespace

constexpr mpic::QpFactorization kFactorizations[] = {mpic::QpFactorization::kNullSpace,
                                                     mpic::QpFactorization::kRangeSpace};

TEST(DualActiveSet, KktOnRandomFeasibleQps) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 600; ++trial) {
    const int n = 2 + trial % 25, nc = trial % 40;
    RandomQp p = make_qp(n, nc, rng);
    mpic::DualActiveSetSolver s;
    mpic::QpSettings qs;
    qs.max_iterations = 1000;
    qs.factorization = kFactorizations[trial % 2];
    s.setup(p.P, p.G, qs);
    Eigen::VectorXd z(n), y(n + nc);
    auto r = s.solve(p.q, p.lb, p.ub, p.lbA, p.ubA, z, y);
    ASSERT_EQ(r.status, mpic::QpStatus::kOptimal) << "trial " << trial;
    EXPECT_LT(kkt_residual(p, z, y), 1e-8) << "trial " << trial;
  }
}

TEST(DualActiveSet, DetectsInfeasibility) {
  Eigen::MatrixXd P = Eigen::MatrixXd::Identity(2, 2), G(1, 2);
  G << 1, 1;
  Eigen::VectorXd q = Eigen::VectorXd::Zero(2), lb = Eigen::VectorXd::Constant(2, -1), ub = -lb;
  Eigen::VectorXd lbA(1), ubA(1);
  lbA << 3.0;  // x1 + x2 >= 3 with |x| <= 1: infeasible
  ubA << mpic::kInf;
  mpic::DualActiveSetSolver s;
  s.setup(P, G, {});
  Eigen::VectorXd z(2), y(3);
  EXPECT_EQ(s.solve(q, lb, ub, lbA, ubA, z, y).status, mpic::QpStatus::kInfeasible);
}

#ifdef MPIC_WITH_QPOASES
TEST(DualActiveSet, AgreesWithQpOases) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 3 + trial % 20, nc = trial % 30;
    RandomQp p = make_qp(n, nc, rng);
    auto a = mpic::make_qp_solver(mpic::QpBackend::kDualActiveSet);
    auto b = mpic::make_qp_solver(mpic::QpBackend::kQpOases);
    mpic::QpSettings qs;
    qs.max_iterations = 1000;
    qs.factorization = kFactorizations[trial % 2];
    a->setup(p.P, p.G, qs);
    b->setup(p.P, p.G, qs);
    Eigen::VectorXd za(n), zb(n), ya(n + nc), yb(n + nc);
    ASSERT_EQ(a->solve(p.q, p.lb, p.ub, p.lbA, p.ubA, za, ya).status, mpic::QpStatus::kOptimal);
    ASSERT_EQ(b->solve(p.q, p.lb, p.ub, p.lbA, p.ubA, zb, yb).status, mpic::QpStatus::kOptimal);
    EXPECT_LT((za - zb).cwiseAbs().maxCoeff(), 1e-7) << "trial " << trial;
  }
}
#endif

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

namespace {

TEST(DualActiveSet, WarmStartDoesNotDrift) {
  // 30,000 closed-loop steps with random pushes (thousands of active-set changes) on one
  // controller that never cold-starts (the period is 100,000), against a second controller
  // reset before each compared solve, i.e. solved cold from the unconstrained point.
  mpic::Limits L = mpic_test::paper_limits(true);
  L.velocity_min[0] = L.velocity_min[1] = -0.02;
  mpic::MpicSettings s;
  s.horizon = 20;
  s.force_feedthrough = false;  // the QP of the caller's u_prev (the feedthrough: test_feedthrough.cpp)
  const mpic::Impedance imp = mpic_test::paper_impedance();
  mpic::MPIC warm(imp, L, s), cold(imp, L, s);
  mpic::MpicInput iw = warm.make_input(), ic = cold.make_input();
  mpic::MpicOutput ow = warm.make_output(), oc = cold.make_output();
  const auto& A = warm.problem().model().A;
  const auto& B = warm.problem().model().B;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> F(-8.0, 8.0);
  double worst = 0.0;
  long changes = 0;
  for (int k = 0; k < 30000; ++k) {
    if (k % 400 == 0)
      for (int i = 12; i < 15; ++i) x[i] = F(rng);
    iw.x0 = x;
    iw.u_prev = u;
    ASSERT_TRUE(mpic::is_solved(warm.update(iw, ow))) << "step " << k;
    changes += ow.iterations;
    if (k % 50 == 0) {
      cold.reset(u);
      ic.x0 = x;
      ic.u_prev = u;
      ASSERT_TRUE(mpic::is_solved(cold.update(ic, oc)));
      worst = std::max(worst, (ow.du - oc.du).cwiseAbs().maxCoeff());
    }
    u = ow.u;
    x = A * x + B * u;
  }
  EXPECT_GT(changes, 3000);  // the loop did exercise the active set
  EXPECT_LT(worst, 1e-9);
}

}  // namespace

namespace {

TEST(DualActiveSet, WrongSizesGiveErrorStatus) {
  // the real-time entry points report a status for mis-sized arguments instead of reading past them
  std::mt19937 rng(3);
  mpic::DualActiveSetSolver s;
  const Eigen::MatrixXd P = mpic_test::random_spd(4, rng, 1.0, 2.0), G = Eigen::MatrixXd::Ones(2, 4);
  s.setup(P, G, mpic::QpSettings{});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(4), lb = Eigen::VectorXd::Constant(4, -1.0), ub = -lb,
                  lbA = Eigen::VectorXd::Constant(2, -1.0), ubA = -lbA, z(4), y;
  EXPECT_EQ(s.solve(q, lb, ub, lbA, ubA, z, y).status, mpic::QpStatus::kOptimal);
  Eigen::VectorXd q3 = Eigen::VectorXd::Zero(3), lbA3 = Eigen::VectorXd::Zero(3);
  EXPECT_EQ(s.solve(q3, lb, ub, lbA, ubA, z, y).status, mpic::QpStatus::kError);
  EXPECT_EQ(s.solve(q, lb, ub, lbA3, ubA, z, y).status, mpic::QpStatus::kError);
  EXPECT_EQ(s.solve_from_unconstrained(q3, lb, ub, lbA, ubA, z, y).status, mpic::QpStatus::kError);
  EXPECT_EQ(s.solve_from_unconstrained(q, lb, ub, lbA, ubA, z, y).status, mpic::QpStatus::kOptimal);
  EXPECT_THROW(s.set_cold_start_phase(-1), std::invalid_argument);
}

}  // namespace

namespace {

namespace {
// The bounds of a problem at (x0, u_{−1}) on demand, counting the soft QP's (held: offer the
// held QP's bounds or decline them).
struct CountingSource final : mpic::QpBoundsSource {
  const mpic::CondensedProblem& p;
  const Eigen::VectorXd &x0, &u_prev;
  bool offer_held;
  mutable int soft_calls = 0;
  CountingSource(const mpic::CondensedProblem& p_, const Eigen::VectorXd& x, const Eigen::VectorXd& u, bool held)
      : p(p_), x0(x), u_prev(u), offer_held(held) {}
  void bounds(Eigen::VectorXd& lb, Eigen::VectorXd& ub, Eigen::VectorXd& lbA, Eigen::VectorXd& ubA) const override {
    ++soft_calls;
    p.bounds(x0, u_prev, lb, ub, lbA, ubA);
  }
  bool held_bounds(Eigen::VectorXd& lb, Eigen::VectorXd& ub, Eigen::VectorXd& lbA,
                   Eigen::VectorXd& ubA) const override {
    return offer_held && p.held_bounds(x0, u_prev, lb, ub, lbA, ubA);
  }
};
}  // namespace

TEST(HardFirstSolver, EagerAndLazyBoundsGiveTheSoftQpSolution) {
  // Three HardFirstSolvers on the same sequence of soft QPs: bounds given (eager), bounds asked
  // from a source with the held QP's (lazy), and from a source that declines them (the lazy
  // path's fallback). Oracle: the soft QP solved directly by a cold DualActiveSetSolver. The
  // three take identical data, so they agree exactly; the lazy one computes the soft QP's
  // bounds only on the steps where the held QP does not solve the soft one.
  mpic::Limits L = mpic_test::paper_limits(true);
  L.velocity_min[0] = L.velocity_min[1] = -0.02;
  L.position_max[1] = 0.004;
  const mpic::Impedance imp = mpic_test::paper_impedance();
  for (int H : {5, 12}) {
    mpic::CondensedSettings cs;
    cs.horizon = H, cs.lookahead_steps = 10;
    mpic::CondensedProblem P(imp, L, cs);
    ASSERT_GT(P.n_slack(), 0);
    mpic::QpSettings qs;
    qs.max_iterations = 10000;
    auto make = [&] {
      auto h = std::make_unique<mpic::HardFirstSolver>(mpic::make_qp_solver(mpic::QpBackend::kDualActiveSet),
                                                       mpic::make_qp_solver(mpic::QpBackend::kDualActiveSet),
                                                       P.row_structure(), 1e3);
      h->setup(P.P(), P.G(), qs);
      h->set_row_structure(P.row_structure());
      return h;
    };
    auto eager = make(), lazy = make(), fallback = make();
    mpic::DualActiveSetSolver direct;
    direct.setup(P.P(), P.G(), qs);
    direct.set_warm_start(false);
    const int nv = P.n_var(), nr = P.n_rows(), nu = P.n_du();
    Eigen::VectorXd c(nu), q(nv), lb(nv), ub(nv), lbA(nr), ubA(nr), zu(nv), z0(nv), z1(nv), z2(nv), zd(nv), y(0);
    Eigen::VectorXd lb1(nv), ub1(nv), lbA1(nr), ubA1(nr), lb2(nv), ub2(nv), lbA2(nr), ubA2(nr);
    mpic::RowMatrixXd xr = mpic::RowMatrixXd::Zero(H, 18), ur = mpic::RowMatrixXd::Zero(H, 6);
    std::mt19937 rng(23);
    std::normal_distribution<double> N(0.0, 1.0);
    int asked = 0, not_asked = 0;
    double worst = 0.0;
    for (int k = 0; k < 400; ++k) {
      Eigen::VectorXd x0(18), up(6);
      for (int i = 0; i < 6; ++i) {
        x0[i] = 0.02 * N(rng);        // velocities around the bounds
        x0[6 + i] = 0.004 * N(rng);   // positions around the bounds
        x0[12 + i] = 4.0 * N(rng);    // forces that push into them
        up[i] = 0.05 * N(rng);        // inside the hard a_y row's reach
      }
      P.unconstrained_point(x0, up, xr, ur, zu);
      P.bounds(x0, up, lb, ub, lbA, ubA);
      const mpic::QpResult r0 = eager->solve_from_unconstrained(zu, lb, ub, lbA, ubA, z0, y);
      CountingSource s1(P, x0, up, true), s2(P, x0, up, false);
      const mpic::QpResult r1 = lazy->solve_from_unconstrained_lazy(zu, s1, lb1, ub1, lbA1, ubA1, z1, y);
      const mpic::QpResult r2 = fallback->solve_from_unconstrained_lazy(zu, s2, lb2, ub2, lbA2, ubA2, z2, y);
      ASSERT_EQ(r0.status, mpic::QpStatus::kOptimal) << "step " << k;
      EXPECT_EQ(r1.status, r0.status);
      EXPECT_EQ(r2.status, r0.status);
      EXPECT_EQ(r1.iterations, r0.iterations) << "step " << k;
      EXPECT_EQ(r2.iterations, r0.iterations) << "step " << k;
      for (int j = 0; j < nv; ++j) {
        ASSERT_EQ(z1[j], z0[j]) << "step " << k << " entry " << j;
        ASSERT_EQ(z2[j], z0[j]) << "step " << k << " entry " << j;
      }
      EXPECT_EQ(s2.soft_calls, 1);  // declined: the soft QP's bounds first, as the eager path
      (s1.soft_calls ? asked : not_asked) += 1;
      EXPECT_LE(s1.soft_calls, 1);
      P.residual_offset(x0, up, xr, ur, c);
      P.linear_term(c, q);
      ASSERT_EQ(direct.solve(q, lb, ub, lbA, ubA, zd, y).status, mpic::QpStatus::kOptimal);
      worst = std::max(worst, (z0 - zd).cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst, 1e-9) << "H " << H;
    EXPECT_GT(asked, 20) << "H " << H;      // steps whose soft QP had to be solved
    EXPECT_GT(not_asked, 20) << "H " << H;  // steps the held QP solved alone
  }
}

TEST(MPIC, HardFirstEqualsTheSoftQp) {
  // The controller solves the soft problem hard first and keeps that plan (σ = 0) when the
  // slacks' multipliers allow it. Against the soft QP of the same problem solved directly
  // (P, G, q = [𝓕θ; w₁ 1] and the bounds, one cold DualActiveSetSolver): closed loops with
  // pushes and velocity kicks (some the soft bounds cannot absorb), an exact and a weak
  // penalty, coupled and split paths.
  mpic::Limits L = mpic_test::paper_limits(true);
  L.velocity_min[0] = L.velocity_min[1] = -0.02;
  const mpic::Impedance imp = mpic_test::paper_impedance();
  for (double w1 : {1e3, 0.02})
    for (int decouple : {0, -1}) {
      mpic::MpicSettings s;
      s.horizon = 5;
      s.soft_penalty_linear = w1;
      s.decouple = decouple;
      s.force_feedthrough = false;  // compared with the QP of the caller's u_prev
      mpic::MPIC c(imp, L, s);
      ASSERT_EQ(c.decoupled(), decouple != 0);
      const mpic::CondensedProblem& P = c.problem();
      mpic::DualActiveSetSolver direct;
      mpic::QpSettings qs;
      qs.max_iterations = 10000;
      direct.setup(P.P(), P.G(), qs);
      direct.set_warm_start(false);
      const int nv = P.n_var(), nr = P.n_rows(), nu = P.n_du();
      Eigen::VectorXd cvec(nu), q(nv), lb(nv), ub(nv), lbA(nr), ubA(nr), z(nv), y(0);
      mpic::MpicInput in = c.make_input();
      mpic::MpicOutput out = c.make_output();
      const auto& A = P.model().A;
      const auto& B = P.model().B;
      Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6);
      std::mt19937 rng(9);
      std::uniform_real_distribution<double> F(-12.0, 12.0), V(-0.06, 0.06);
      double worst = 0.0;
      int relaxed = 0, held = 0;
      for (int k = 0; k < 3000; ++k) {
        if (k % 300 == 0)
          for (int i = 12; i < 14; ++i) x[i] = F(rng);
        if (k % 300 == 150)  // an impact: a velocity kick the Δu box cannot brake in time
          for (int i = 0; i < 2; ++i) x[i] += V(rng);
        in.x0 = x;
        in.u_prev = u;
        const mpic::Status st = c.update(in, out);
        ASSERT_TRUE(mpic::is_solved(st)) << "step " << k;
        P.residual_offset(x, u, in.x_ref, in.u_ref, cvec);
        P.linear_term(cvec, q);
        P.bounds(x, u, lb, ub, lbA, ubA);
        ASSERT_EQ(direct.solve(q, lb, ub, lbA, ubA, z, y).status, mpic::QpStatus::kOptimal);
        worst = std::max(worst, (out.du - z.head(nu)).cwiseAbs().maxCoeff());
        worst = std::max(worst, (out.slack_variables - z.tail(nv - nu)).cwiseAbs().maxCoeff());
        if (st == mpic::Status::kSoftConstraintsRelaxed) ++relaxed;
        else if (out.active_constraints > 0) ++held;
        u = out.u;
        x = A * x + B * u;
      }
      EXPECT_LT(worst, 1e-9) << "w1 " << w1 << " decouple " << decouple;
      EXPECT_GT(relaxed, 50) << "w1 " << w1 << " decouple " << decouple;
      EXPECT_GT(held, 50) << "w1 " << w1 << " decouple " << decouple;
    }
}

}  // namespace

namespace {
// A closed loop of the safety scenario (coupled SPD impedance, speed polytope, hard acceleration
// rows) with its recorded QPs: (x0, u_prev) per step.
struct Recorded {
  std::vector<Eigen::VectorXd> x, u;
};
Recorded record_loop(mpic::MPIC& ctrl, int steps, unsigned seed) {
  const int m = ctrl.dim();
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  std::mt19937 rng(seed);
  std::normal_distribution<double> N(0.0, 1.0);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * m), u = Eigen::VectorXd::Zero(m), xr(3 * m), ur(m);
  Recorded r;
  for (int k = 0; k < steps; ++k) {
    xr.setZero();
    ur.setZero();
    for (int i = 0; i < 3; ++i) {
      const double ph = 6.0 * k * ctrl.settings().dt + 2.0 * i;
      xr[i] = 0.9 * std::cos(ph);
      xr[m + i] = 0.15 * std::sin(ph);
    }
    if (k % 50 == 0) x[2 * m] = (k / 50) % 2 ? 40.0 : 0.0;  // pushes on and off
    x[2 * m + 1] = 5.0 * N(rng);
    in.x0 = x;
    in.u_prev = u;
    in.set_constant_reference(xr, ur);
    ctrl.update(in, out);
    r.x.push_back(x);
    r.u.push_back(u);
    u = out.u;
    x = ctrl.problem().model().A * x + ctrl.problem().model().B * u;
  }
  return r;
}
}  // namespace

TEST(DualActiveSet, DeadlineStopsAtTheFirstExpiredClockRead) {
  // With a deadline the solver reads the clock before iteration 0, check_every, 2·check_every, …
  // and starts no iteration after a read at or past the deadline, nor after a read t from which
  // the next interval, estimated as 1.5 × the average of the measured ones, would end past it.
  // A StepClock whose j-th read returns j makes that exact: the intervals are 1, so a fresh
  // solver stops at read j = 1 if D ≤ 1 and else at the first j ≥ 2 with j + 1.5 > D, i.e. at
  // read max(2, D − 1), after (that read − 1)·check_every iterations. A solve that needs fewer
  // returns the very same solution as without a deadline.
  std::mt19937 rng(11);
  const mpic::Limits L = mpic_test::hard_speed_limits(mpic_test::spatial_directions(), 0.2);
  mpic::Impedance imp = mpic_test::random_impedance(6, rng);
  mpic::MpicSettings s;
  s.horizon = 10;
  mpic::MPIC ctrl(imp, L, s);
  const Recorded rec = record_loop(ctrl, 300, 3);
  const auto& pb = ctrl.problem();
  mpic::QpSettings qs;
  qs.max_iterations = 100000;
  int cut = 0, whole = 0;
  for (mpic::QpFactorization f : kFactorizations)
  for (int every : {1, 3, 4}) {
    qs.factorization = f;
    for (int D = 1; D <= 6; ++D) {
      for (size_t k = 0; k < rec.x.size(); k += 7) {
        mpic::MpicInput in = ctrl.make_input();
        mpic::DualActiveSetSolver ref, timed;
        ref.setup(pb.P(), pb.G(), qs);
        timed.setup(pb.P(), pb.G(), qs);
        Eigen::VectorXd lb, ub, lbA, ubA, c, q, z0(pb.n_var()), z1(pb.n_var()), y;
        lb.resize(pb.n_var()); ub.resize(pb.n_var()); lbA.resize(pb.n_rows()); ubA.resize(pb.n_rows());
        c.resize(pb.n_du()); q.resize(pb.n_var());
        pb.bounds(rec.x[k], rec.u[k], lb, ub, lbA, ubA);
        pb.residual_offset(rec.x[k], rec.u[k], in.x_ref, in.u_ref, c);
        pb.linear_term(c, q);
        const mpic::QpResult r0 = ref.solve(q, lb, ub, lbA, ubA, z0, y);
        ASSERT_EQ(r0.status, mpic::QpStatus::kOptimal);
        mpic::StepClock clock(1.0, 1.0);  // reads 1, 2, 3, …
        mpic::Deadline d;
        d.clock = &clock;
        d.at = D;
        d.check_every = every;
        timed.set_deadline(d);
        const mpic::QpResult r1 = timed.solve(q, lb, ub, lbA, ubA, z1, y);
        const int stop_read = D <= 1 ? 1 : std::max(2, D - 1);
        const int allowed = (stop_read - 1) * every;
        if (r0.iterations > allowed) {
          ++cut;
          EXPECT_EQ(r1.status, mpic::QpStatus::kTimeLimit);
          EXPECT_EQ(r1.iterations, allowed) << "every " << every << " D " << D;
          EXPECT_EQ(clock.reads(), static_cast<std::uint64_t>(stop_read));
        } else {
          ++whole;
          EXPECT_EQ(r1.status, mpic::QpStatus::kOptimal);
          EXPECT_EQ(r1.iterations, r0.iterations);
          EXPECT_LE((z1 - z0).cwiseAbs().maxCoeff(), 0.0);
        }
      }
    }
  }
  EXPECT_GT(cut, 50);
  EXPECT_GT(whole, 5);
}

namespace {
// The QP of recorded step k of a controller's closed loop.
struct StepQp {
  Eigen::VectorXd q, lb, ub, lbA, ubA;
};
StepQp step_qp(const mpic::MPIC& ctrl, const Recorded& rec, size_t k) {
  const auto& pb = ctrl.problem();
  mpic::MpicInput in = const_cast<mpic::MPIC&>(ctrl).make_input();
  StepQp s;
  s.lb.resize(pb.n_var()); s.ub.resize(pb.n_var()); s.lbA.resize(pb.n_rows()); s.ubA.resize(pb.n_rows());
  s.q.resize(pb.n_var());
  Eigen::VectorXd c(pb.n_du());
  pb.bounds(rec.x[k], rec.u[k], s.lb, s.ub, s.lbA, s.ubA);
  pb.residual_offset(rec.x[k], rec.u[k], in.x_ref, in.u_ref, c);
  pb.linear_term(c, s.q);
  return s;
}
double kkt_of(const mpic::CondensedProblem& pb, const StepQp& s, const Eigen::VectorXd& z, const Eigen::VectorXd& y) {
  RandomQp p{pb.P(), pb.G(), s.q, s.lb, s.ub, s.lbA, s.ubA};
  return kkt_residual(p, z, y);
}
}  // namespace

TEST(DualActiveSet, RangeSpaceTakesTheNullSpacesIterations) {
  // The two factorizations of the same method, warm-started along the same recorded closed loops
  // of the safety scenario (speed polytope, Δu box, acceleration rows; coupled SPD and diagonal
  // impedance): the same status, iterations and active set at every step, the same solution to
  // 1e-9, and each solution satisfies the KKT conditions to 1e-9. Then a new impedance in place
  // (update_hessian) against solvers set up afresh on it.
  std::mt19937 rng(5);
  const mpic::Limits L = mpic_test::hard_speed_limits(mpic_test::spatial_directions(), 0.2);
  int changes = 0, infeasible = 0, compared = 0;
  for (bool coupled : {true, false})
    for (int H : {5, 20}) {
      const mpic::Impedance imp =
          coupled ? mpic_test::random_impedance(6, rng)
                  : mpic_test::paper_impedance();
      const mpic::Impedance imp2 = mpic_test::random_impedance(6, rng);
      mpic::MpicSettings s;
      s.horizon = H;
      s.decouple = 0;
      mpic::MPIC ctrl(imp, L, s), ctrl2(imp2, L, s);
      const Recorded rec = record_loop(ctrl, 250, 7 + H);
      const auto& pb = ctrl.problem();
      mpic::QpSettings qs;
      qs.max_iterations = 100000;
      mpic::DualActiveSetSolver ns, rs, ns2, rs2;
      ns.setup(pb.P(), pb.G(), qs);
      ns2.setup(ctrl2.problem().P(), ctrl2.problem().G(), qs);
      qs.factorization = mpic::QpFactorization::kRangeSpace;
      rs.setup(pb.P(), pb.G(), qs);
      rs2.setup(ctrl2.problem().P(), ctrl2.problem().G(), qs);
      ASSERT_EQ(rs.factorization(), mpic::QpFactorization::kRangeSpace);
      ASSERT_EQ(ns.factorization(), mpic::QpFactorization::kNullSpace);
      for (auto* solver : {&ns, &rs, &ns2, &rs2}) solver->set_row_structure(pb.row_structure());
      const int nv = pb.n_var(), nr = pb.n_rows();
      Eigen::VectorXd z0(nv), z1(nv), y0(nv + nr), y1(nv + nr);
      double worst = 0.0, worst_kkt = 0.0;
      for (size_t k = 0; k < rec.x.size(); ++k) {
        if (k == rec.x.size() / 2) {  // the second impedance in place, from here on
          ASSERT_TRUE(ns.update_hessian(ctrl2.problem().P()));
          ASSERT_TRUE(rs.update_hessian(ctrl2.problem().P()));
        }
        const bool second = k >= rec.x.size() / 2;
        const mpic::MPIC& c = second ? ctrl2 : ctrl;
        const StepQp qp = step_qp(c, rec, k);
        const mpic::QpResult r0 = ns.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z0, y0);
        const mpic::QpResult r1 = rs.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z1, y1);
        ASSERT_EQ(r1.status, r0.status) << "coupled " << coupled << " H " << H << " step " << k;
        ASSERT_EQ(r1.iterations, r0.iterations) << "coupled " << coupled << " H " << H << " step " << k;
        ASSERT_EQ(r1.n_active, r0.n_active) << "step " << k;
        changes += r0.iterations;
        if (r0.status != mpic::QpStatus::kOptimal) {  // a push beyond the hard rows' reach
          ++infeasible;
          continue;
        }
        worst = std::max(worst, (z1 - z0).cwiseAbs().maxCoeff());
        worst_kkt = std::max(worst_kkt, kkt_of(c.problem(), qp, z1, y1));
        if (second) {  // set up afresh on the second impedance (cold, then warm along the tail)
          Eigen::VectorXd z2(nv), y2(nv + nr);
          ASSERT_EQ(rs2.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z2, y2).status, mpic::QpStatus::kOptimal);
          ++compared;
          worst = std::max(worst, (z2 - z1).cwiseAbs().maxCoeff());
          ASSERT_EQ(ns2.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z2, y2).status, mpic::QpStatus::kOptimal);
          worst = std::max(worst, (z2 - z0).cwiseAbs().maxCoeff());
        }
      }
      EXPECT_LE(worst, 1e-9) << "coupled " << coupled << " H " << H;
      EXPECT_LE(worst_kkt, 1e-9) << "coupled " << coupled << " H " << H;
    }
  EXPECT_GT(changes, 1000);  // the active sets really change along the loops
  EXPECT_LT(infeasible, 100);
  EXPECT_GT(compared, 300);
}

TEST(DualActiveSet, RangeSpaceTablesHaveABoundedSize) {
  // 2 n (n + rows) doubles at most 64 MB: beyond, setup names the limit and the alternative
  const int n = 1200, nc = 2400;
  mpic::QpSettings qs;
  qs.factorization = mpic::QpFactorization::kRangeSpace;
  mpic::DualActiveSetSolver s;
  try {
    s.setup(Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Zero(nc, n), qs);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("range space"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("null space"), std::string::npos) << e.what();
  }
}

TEST(DualActiveSet, DeadlineKnowsTheIntervalOfEarlierSolves) {
  // The estimate of the time between two clock reads carries over from one solve to the next,
  // so that the first read of a solve already stops it when the next interval would end past
  // the deadline; a fresh solver, which has measured nothing yet, starts one interval of
  // iterations and stops at the next read. Then the warm start: its read comes before the
  // restore, and a cut there keeps the active set for the next solve.
  std::mt19937 rng(13);
  const mpic::Limits L = mpic_test::hard_speed_limits(mpic_test::planar_directions(8), 0.2);
  mpic::Impedance imp = mpic_test::random_impedance(6, rng);
  mpic::MpicSettings s;
  s.horizon = 10;
  mpic::MPIC ctrl(imp, L, s);
  const Recorded rec = record_loop(ctrl, 200, 5);
  const auto& pb = ctrl.problem();
  int tested = 0;
  for (mpic::QpFactorization f : kFactorizations)
    for (int every : {1, 2}) {
      mpic::QpSettings qs;
      qs.max_iterations = 100000;
      qs.factorization = f;
      for (size_t k = 0; k < rec.x.size(); k += 5) {
        const StepQp qp = step_qp(ctrl, rec, k);
        mpic::DualActiveSetSolver ref;
        ref.setup(pb.P(), pb.G(), qs);
        const int nv = pb.n_var();
        Eigen::VectorXd z0(nv), z1(nv), z2(nv), y;
        const mpic::QpResult r0 = ref.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z0, y);
        if (r0.status != mpic::QpStatus::kOptimal || r0.iterations < 2 * every) continue;
        ++tested;
        mpic::StepClock clock(1.0, 1.0);  // reads 1, 2, 3, …: one unit per interval
        mpic::Deadline d;
        d.clock = &clock;
        d.check_every = every;
        mpic::DualActiveSetSolver seasoned, fresh;
        seasoned.setup(pb.P(), pb.G(), qs);
        fresh.setup(pb.P(), pb.G(), qs);
        // 1. a whole solve measures the interval (1 per read)
        d.at = 1e12;
        seasoned.set_deadline(d);
        ASSERT_EQ(seasoned.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z1, y).status, mpic::QpStatus::kOptimal);
        seasoned.reset();  // cold again: the same solve from the start
        // 2. half an interval left at the first read: the seasoned solver starts nothing
        d.at = clock.value() + 0.5;
        seasoned.set_deadline(d);
        std::uint64_t before = clock.reads();
        mpic::QpResult r1 = seasoned.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z1, y);
        EXPECT_EQ(r1.status, mpic::QpStatus::kTimeLimit);
        EXPECT_EQ(r1.iterations, 0);
        EXPECT_EQ(clock.reads() - before, 1u);
        //    the fresh one runs one interval's iterations and stops at its second read
        d.at = clock.value() + 0.5;
        fresh.set_deadline(d);
        before = clock.reads();
        const mpic::QpResult r2 = fresh.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z2, y);
        EXPECT_EQ(r2.status, mpic::QpStatus::kTimeLimit);
        EXPECT_EQ(r2.iterations, every);
        EXPECT_EQ(clock.reads() - before, 2u);
        // 3. warm: solved whole, then cut at the read before the restore, then whole again from
        //    the kept active set, which is the solution's: no iteration
        d.at = std::numeric_limits<double>::infinity();
        seasoned.set_deadline(d);
        ASSERT_EQ(seasoned.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z1, y).status, mpic::QpStatus::kOptimal);
        const int kept = seasoned.warm_start().size;
        d.at = clock.value() + 0.5;
        seasoned.set_deadline(d);
        r1 = seasoned.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z1, y);
        EXPECT_EQ(r1.status, mpic::QpStatus::kTimeLimit);
        EXPECT_EQ(r1.iterations, 0);
        EXPECT_EQ(seasoned.warm_start().size, kept);
        seasoned.set_deadline(mpic::Deadline{});
        r1 = seasoned.solve(qp.q, qp.lb, qp.ub, qp.lbA, qp.ubA, z1, y);
        EXPECT_EQ(r1.status, mpic::QpStatus::kOptimal);
        EXPECT_EQ(r1.iterations, 0);
        EXPECT_LE((z1 - z0).cwiseAbs().maxCoeff(), 1e-9);
      }
    }
  EXPECT_GT(tested, 20);
}
