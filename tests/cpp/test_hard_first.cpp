// HardFirstSolver (docs/theory.md 8.1) against the soft QP solved directly.
#include <gtest/gtest.h>

#include <limits>
#include <random>

#include "common.hpp"
#include "control/hard_first.hpp"
#include "random_qp.hpp"

using namespace mpic_test;

namespace {

namespace {
// The bounds of a problem at (x0, u_{−1}) on demand, counting the soft QP's (held: offer the
// held QP's bounds or decline them).
struct CountingSource final : mpic::detail::QpBoundsSource {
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
                                                       P.row_structure(), 1e3, /*speed_first=*/false);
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
      s.soft_speed_first = false;  // the w1-weighed soft QP, speed rows too (theory 8.1)
      s.decouple = decouple;
      s.force_feedthrough = false;  // compared with the QP of the caller's u_prev
      mpic::MPIC c(imp, L, s);
      ASSERT_EQ(c.decoupled(), decouple != 0);
      const mpic::CondensedProblem& P = c.problem();
      mpic_test::ColdQp direct(P);
      const int nv = P.n_var(), nu = P.n_du();
      const Eigen::VectorXd& z = direct.z;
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
        ASSERT_EQ(direct.solve(x, u, in.x_ref, in.u_ref), mpic::QpStatus::kOptimal);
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

TEST(MPIC, SoftSpeedRowsFirstKeepWhatTheHardQpKeeps) {
  // soft_speed_first (theory 8.1): with a weak w1 the soft velocity rows are still kept whenever
  // the QP with them hard is feasible. Oracle: that hard QP (the same limits with
  // soft_velocity = false), solved directly by a cold DualActiveSetSolver: where it solves,
  // the controller's plan is its solution with sigma = 0.
  mpic::Limits L = mpic_test::paper_limits(true);
  L.velocity_min[0] = L.velocity_min[1] = -0.02;
  L.position_min[0] = -std::numeric_limits<double>::infinity();  // velocity rows only
  mpic::Limits Lh = L;
  Lh.soft_velocity = false;
  const mpic::Impedance imp = mpic_test::paper_impedance();
  mpic::MpicSettings s;
  s.horizon = 5;
  s.soft_penalty_linear = 0.02;  // weak: the w1-weighed QP relaxes where the rows could hold
  s.decouple = 0;
  s.force_feedthrough = false;
  mpic::MPIC c(imp, L, s), ch(imp, Lh, s);
  const mpic::CondensedProblem& P = ch.problem();
  mpic_test::ColdQp direct(P);
  ASSERT_EQ(P.n_var(), P.n_du());
  const Eigen::VectorXd& z = direct.z;
  mpic::MpicInput in = c.make_input();
  mpic::MpicOutput out = c.make_output();
  const auto& A = P.model().A;
  const auto& B = P.model().B;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> F(-12.0, 12.0), V(-0.06, 0.06);
  double worst = 0.0;
  int kept = 0, infeasible = 0;
  for (int k = 0; k < 3000; ++k) {
    if (k % 300 == 0)
      for (int i = 12; i < 14; ++i) x[i] = F(rng);
    if (k % 300 == 150)
      for (int i = 0; i < 2; ++i) x[i] += V(rng);
    in.x0 = x;
    in.u_prev = u;
    const mpic::Status st = c.update(in, out);
    ASSERT_TRUE(mpic::is_solved(st)) << "step " << k;
    if (direct.solve(x, u, in.x_ref, in.u_ref) == mpic::QpStatus::kOptimal) {
      ++kept;
      worst = std::max(worst, (out.du - z).cwiseAbs().maxCoeff());
      EXPECT_LE(out.slack_variables.cwiseAbs().maxCoeff(), 1e-12) << "step " << k;
    } else {
      ++infeasible;
    }
    u = out.u;
    x = A * x + B * u;
  }
  EXPECT_LT(worst, 1e-8);
  EXPECT_GT(kept, 1000);
  EXPECT_GT(infeasible, 5);  // the kicks the box cannot brake: relaxed there
}
