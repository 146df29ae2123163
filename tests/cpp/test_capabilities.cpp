// Backends declare their capabilities (QpSolver::capabilities()): the controller builds the
// hard-first and relaxed-hard paths from them, not from the backend's name. A backend without
// them degrades as QpCapabilities documents: it solves the soft QP itself (the same solution),
// and an infeasible QP falls back on the clamped IC command.
#include <gtest/gtest.h>

#include <random>

#include "common.hpp"
#include "control/hard_first.hpp"
#include "mpic/qp/dual_active_set.hpp"
#include "control/qp_strategy.hpp"

namespace {

// The built-in solver behind the public interface alone, declaring no capability.
class ForwardingBackend : public mpic::QpSolver {
 public:
  mpic::QpCapabilities capabilities() const noexcept override {
    mpic::QpCapabilities c;
    c.hard_first = c.relaxed_hard = c.allocation_free = false;
    return c;
  }
  void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const mpic::QpSettings& s) override {
    inner_.setup(P, G, s);
  }
  mpic::QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                       const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                       Eigen::VectorXd& y) override {
    ++plain_solves;
    return inner_.solve(q, lb, ub, lbA, ubA, z, y);
  }
  void reset() override { inner_.reset(); }
  const char* name() const override { return "plain"; }
  void set_max_iterations(int n) override { inner_.set_max_iterations(n); }
  int plain_solves = 0;

 protected:
  mpic::DualActiveSetSolver inner_;
};

class PlainBackend final : public ForwardingBackend {};

mpic::Limits hard_position_soft_velocity() {
  mpic::Limits L = mpic_test::paper_limits(false);
  L.soft_velocity = true;  // soft rows: the hard-first path
  L.position_max[1] = 0.01;
  return L;
}

struct Built {
  mpic::CondensedProblem p;
  std::unique_ptr<mpic::detail::CoupledQp> q;
};

Built build(const mpic::Limits& L, bool plain, int H = 10) {
  mpic::MpicSettings s;
  s.horizon = H;
  s.decouple = 0;
  s.validate();
  const mpic::Impedance imp = mpic_test::paper_impedance();
  Built b{mpic::detail::make_problem(imp, L, s), nullptr};
  b.q = std::make_unique<mpic::detail::CoupledQp>(b.p, imp, L, s, true,
                                                  plain ? std::make_unique<PlainBackend>() : nullptr);
  return b;
}

mpic::MpicInput input_for(const mpic::CondensedProblem& p) {
  mpic::MpicInput in;
  const int m = p.m(), H = p.horizon();
  in.x0 = Eigen::VectorXd::Zero(3 * m);
  in.u_prev = Eigen::VectorXd::Zero(m);
  in.x_ref = mpic::RowMatrixXd::Zero(H, 3 * m);
  in.u_ref = mpic::RowMatrixXd::Zero(H, m);
  return in;
}

mpic::MpicOutput output_for(const mpic::CondensedProblem& p) {
  mpic::MpicOutput out;
  const int m = p.m(), H = p.horizon();
  out.u = Eigen::VectorXd::Zero(m);
  out.du = Eigen::VectorXd::Zero(m * H);
  out.x_pred = mpic::RowMatrixXd::Zero(H, 3 * m);
  out.slack_variables = Eigen::VectorXd::Zero(p.n_slack());
  return out;
}

}  // namespace

TEST(Capabilities, BuiltInDeclaresEveryPathQpOasesNone) {
  const mpic::QpCapabilities das = mpic::make_qp_solver(mpic::QpBackend::kDualActiveSet)->capabilities();
  EXPECT_TRUE(das.hard_first && das.relaxed_hard && das.allocation_free);
#ifdef MPIC_WITH_QPOASES
  const mpic::QpCapabilities qpo = mpic::make_qp_solver(mpic::QpBackend::kQpOases)->capabilities();
  EXPECT_FALSE(qpo.hard_first || qpo.relaxed_hard || qpo.allocation_free);
#endif
}

TEST(Capabilities, PathsFollowTheDeclaredCapabilities) {
  const mpic::Limits L = hard_position_soft_velocity();
  Built full = build(L, false), plain = build(L, true);
  ASSERT_GT(full.p.n_slack(), 0);
  EXPECT_NE(dynamic_cast<const mpic::HardFirstSolver*>(&full.q->solver()), nullptr);
  EXPECT_TRUE(full.q->has_relaxed_path());
  EXPECT_EQ(dynamic_cast<const mpic::HardFirstSolver*>(&plain.q->solver()), nullptr);
  EXPECT_FALSE(plain.q->has_relaxed_path());
}

TEST(Capabilities, WithoutHardFirstTheSoftQpHasTheSameSolution) {
  // The soft QP is strictly convex: the hard-first path and the backend alone must agree.
  const mpic::Limits L = hard_position_soft_velocity();
  Built full = build(L, false), plain = build(L, true);
  std::mt19937 rng(3301);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  mpic::MpicInput in = input_for(full.p);
  mpic::MpicOutput a = output_for(full.p), b = output_for(plain.p);
  int relaxed = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const int m = full.p.m();
    for (int i = 0; i < m; ++i) {
      in.x0[i] = 0.03 * U(rng);                    // speeds around the 0.02 m/s bounds
      in.x0[m + i] = 0.004 * U(rng);               // inside the position bounds
      in.u_prev[i] = 0.05 * U(rng);
    }
    Eigen::VectorXd xr = Eigen::VectorXd::Zero(3 * m), ur = Eigen::VectorXd::Zero(m);
    for (int i = 0; i < m; ++i) xr[m + i] = 0.2 * U(rng);  // a far reference: the speed rows act
    in.set_constant_reference(xr, ur);
    mpic::detail::StepReport ra, rb;
    const mpic::Status sa = full.q->solve(full.p, in.x0, in, a, ra);
    const mpic::Status sb = plain.q->solve(plain.p, in.x0, in, b, rb);
    if (!mpic::is_solved(sa)) continue;
    ASSERT_TRUE(mpic::is_solved(sb)) << "trial " << trial;
    relaxed += sa == mpic::Status::kSoftConstraintsRelaxed;
    EXPECT_NEAR((a.du - b.du).cwiseAbs().maxCoeff(), 0.0, 1e-8) << "trial " << trial;
  }
  EXPECT_GT(relaxed, 0);  // some trials needed slack: the soft QP was really solved
}

TEST(Capabilities, WithoutRelaxedHardAnInfeasibleQpFallsBack) {
  // Far past a hard position bound and moving away: the hard rows cannot hold within the Δu box.
  const mpic::Limits L = hard_position_soft_velocity();
  Built full = build(L, false), plain = build(L, true);
  mpic::MpicInput in = input_for(full.p);
  const int m = full.p.m();
  in.x0[1] = 0.02;       // ṗ_y away from the bound
  in.x0[m + 1] = 0.05;   // p_y far above position_max = 0.01
  in.x_ref.col(m + 1).setConstant(0.05);
  mpic::MpicOutput a = output_for(full.p), b = output_for(plain.p);
  mpic::detail::StepReport ra, rb;
  EXPECT_EQ(full.q->solve(full.p, in.x0, in, a, ra), mpic::Status::kInfeasible);
  EXPECT_TRUE(ra.relaxed);
  EXPECT_EQ(plain.q->solve(plain.p, in.x0, in, b, rb), mpic::Status::kInfeasible);
  EXPECT_FALSE(rb.relaxed);
  // the clamped IC command: finite, inside the Δu box around u_{−1} and the acceleration bounds
  ASSERT_TRUE(b.u.allFinite());
  for (int i = 0; i < m; ++i) {
    EXPECT_GE(b.u[i], in.u_prev[i] + L.delta_u_min[i] - 1e-12) << i;
    EXPECT_LE(b.u[i], in.u_prev[i] + L.delta_u_max[i] + 1e-12) << i;
    EXPECT_GE(b.u[i], L.acceleration_min[i] - 1e-12) << i;
    EXPECT_LE(b.u[i], L.acceleration_max[i] + 1e-12) << i;
  }
  // the relaxed QP brakes the axis at least as hard as the box allows toward the bound
  EXPECT_NEAR(a.u[1], in.u_prev[1] + L.delta_u_min[1], 1e-9);
}

namespace {

// A backend with the internal fast path (detail::QpSolverInternals::solve_from_unconstrained),
// named like no built-in one, which counts how the controller reaches it.
class CountingFastBackend final : public ForwardingBackend, public mpic::detail::QpSolverInternals {
 public:
  mpic::QpResult solve_from_unconstrained(const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                          const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                          const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                                          Eigen::VectorXd& y) override {
    ++fast_solves;
    return inner_.solve_from_unconstrained(z_unc, lb, ub, lbA, ubA, z, y);
  }
  bool accepts_unconstrained_point() const override { return true; }
  const char* name() const override { return "counting"; }
  int fast_solves = 0;
};

}  // namespace

TEST(Capabilities, FastPathsFollowTheInternalInterfaceNotTheName) {
  // The controller takes the unconstrained-point start of any solver that implements
  // detail::QpSolverInternals, and solves a public-only backend through QpSolver::solve; both
  // give the built-in solver's plan (oracle: the built-in path, a cold solve of the same QP).
  const mpic::Limits L = hard_position_soft_velocity();
  mpic::MpicSettings s;
  s.horizon = 10;
  s.decouple = 0;
  s.validate();
  const mpic::Impedance imp = mpic_test::paper_impedance();
  auto counting = std::make_unique<CountingFastBackend>();
  CountingFastBackend* c = counting.get();
  mpic::CondensedProblem pc = mpic::detail::make_problem(imp, L, s);
  mpic::detail::CoupledQp fast(pc, imp, L, s, true, std::move(counting));
  Built plain = build(L, true);
  EXPECT_TRUE(fast.takes_unconstrained_point());
  EXPECT_FALSE(plain.q->takes_unconstrained_point());
  EXPECT_FALSE(mpic::detail::accepts_unconstrained_point(plain.q->solver()));
  EXPECT_EQ(mpic::detail::internals(plain.q->solver()), nullptr);
  std::mt19937 rng(3302);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  mpic::MpicInput in = input_for(pc);
  mpic::MpicOutput a = output_for(pc), b = output_for(plain.p);
  int solved = 0;
  for (int trial = 0; trial < 30; ++trial) {
    const int m = pc.m();
    for (int i = 0; i < m; ++i) {
      in.x0[i] = 0.03 * U(rng);
      in.x0[m + i] = 0.004 * U(rng);
      in.u_prev[i] = 0.05 * U(rng);
    }
    Eigen::VectorXd xr = Eigen::VectorXd::Zero(3 * m), ur = Eigen::VectorXd::Zero(m);
    for (int i = 0; i < m; ++i) xr[m + i] = 0.2 * U(rng);
    in.set_constant_reference(xr, ur);
    mpic::detail::StepReport ra, rb;
    const mpic::Status sa = fast.solve(pc, in.x0, in, a, ra);
    const mpic::Status sb = plain.q->solve(plain.p, in.x0, in, b, rb);
    ASSERT_EQ(mpic::is_solved(sa), mpic::is_solved(sb)) << "trial " << trial;
    if (!mpic::is_solved(sa)) continue;
    ++solved;
    EXPECT_NEAR((a.du - b.du).cwiseAbs().maxCoeff(), 0.0, 1e-8) << "trial " << trial;
  }
  EXPECT_GT(solved, 10);
  EXPECT_GT(c->fast_solves, 0);
  EXPECT_EQ(c->plain_solves, 0);
}
