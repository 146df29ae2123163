// The stage-structured interior-point probe (benchmarks/stage_ipm.hpp) solves the library's QP:
// on seeded random states and references of the safety scenario's kind (Δu box, a soft speed
// polytope with look-ahead rows, a push), its plan agrees with the dual active-set solver's, and
// its solve allocates nothing. Its timings are the real-time issue's measurement of the
// stage-structured route, so they are only worth something if this holds.
#include "common.hpp"

#include "../../benchmarks/stage_ipm.hpp"

#include <gtest/gtest.h>

namespace {

template <int M>
void check_against_dual_active_set(bool coupled, double dt, int H, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  mpic::Impedance imp = [&] {
    if (!coupled) {
      Eigen::VectorXd Mv = Eigen::VectorXd::Constant(M, 5.0), D = Eigen::VectorXd::Constant(M, 77.5),
                      K = Eigen::VectorXd::Constant(M, 300.0);
      return mpic::Impedance::diagonal(Mv, D, K);
    }
    return mpic_test::random_impedance(M, rng);
  }();
  mpic::Limits lim(M);
  lim.delta_u_min.setConstant(-0.1);
  lim.delta_u_max.setConstant(0.1);
  const Eigen::MatrixXd dirs = mpic_test::spatial_directions().leftCols(M);
  lim.set_velocity_directions(dirs, Eigen::VectorXd::Constant(dirs.rows(), 0.2));
  mpic::MpicSettings s;
  s.dt = dt;
  s.horizon = H;
  s.soft_speed_first = false;  // the w1-weighed soft QP, the one the interior-point method solves
  mpic::MPIC ctrl(imp, lim, s);
  ASSERT_GT(ctrl.problem().n_rows(), 0);
  probe::StageIpm<M> ipm;
  ipm.setup(ctrl.problem());
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  Eigen::VectorXd du(M * H);
  int compared = 0, relaxed = 0;
  for (int trial = 0; trial < 12; ++trial) {
    for (int i = 0; i < M; ++i) {
      in.x0[i] = 0.25 * U(rng);       // ṗ [m/s], up to beyond the 0.2 m/s faces
      in.x0[M + i] = 0.1 * U(rng);    // p [m]
      in.x0[2 * M + i] = 40 * U(rng); // f_ext [N]
      in.u_prev[i] = 0.5 * U(rng);    // [m/s²]
    }
    const double w = 6.0, ph = 3.0 * U(rng);
    for (int j = 0; j < H; ++j)
      for (int i = 0; i < M; ++i) {
        const double a = 0.15, tj = ph + w * j * dt + 2.0 * i;
        in.x_ref(j, i) = a * w * std::cos(tj);
        in.x_ref(j, M + i) = a * std::sin(tj);
        in.u_ref(j, i) = -a * w * w * std::sin(tj);
      }
    ctrl.reset(in.u_prev);
    ctrl.update(in, out);
    ASSERT_TRUE(out.status == mpic::Status::kOptimal || out.status == mpic::Status::kSoftConstraintsRelaxed)
        << "trial " << trial << ": status " << static_cast<int>(out.status);
    relaxed += out.status == mpic::Status::kSoftConstraintsRelaxed;
    Eigen::internal::set_is_malloc_allowed(false);
    const probe::StageIpmInfo info = ipm.solve(in.x0, in.u_prev, in.x_ref, in.u_ref, du);
    Eigen::internal::set_is_malloc_allowed(true);
    ASSERT_TRUE(info.converged) << "trial " << trial << ": " << info.iterations << " iterations, primal "
                                << info.primal_residual << ", dual " << info.dual_residual << ", gap " << info.gap;
    // the applied command (Δu_0) and the objective; the plan's late stages lie along the
    // Hessian's flat directions, where a 1e-12 relative objective difference moves Δu by 1e-5
    EXPECT_LT((du.head<M>() - out.du.head<M>()).cwiseAbs().maxCoeff(), 1e-8) << "trial " << trial;
    {
      const auto& pb = ctrl.problem();
      Eigen::VectorXd c(M * H), q(pb.n_var()), lb(pb.n_var()), ub(pb.n_var()), lbA(pb.n_rows()), ubA(pb.n_rows());
      pb.residual_offset(in.x0, in.u_prev, in.x_ref, in.u_ref, c);
      pb.linear_term(c, q);
      pb.bounds(in.x0, in.u_prev, lb, ub, lbA, ubA);
      Eigen::VectorXd zl(pb.n_var()), zi(pb.n_var());
      zl << out.du, out.slack_variables;
      zi << du, ipm.slack();
      auto J = [&](const Eigen::VectorXd& z) { return 0.5 * z.dot(pb.P() * z) + q.dot(z); };
      const Eigen::VectorXd gi = pb.G() * zi;
      EXPECT_LE(std::abs(J(zi) - J(zl)), 1e-9 * (1.0 + std::abs(J(zl)))) << "trial " << trial;
      const double viol = std::max((gi - ubA).maxCoeff(), (lbA - gi).maxCoeff());
      EXPECT_LE(viol, 1e-9) << "trial " << trial;
      EXPECT_LE((zi - ub).maxCoeff(), 1e-12) << "trial " << trial;
      EXPECT_LE((lb - zi).maxCoeff(), 1e-12) << "trial " << trial;
    }
    ++compared;
  }
  EXPECT_EQ(compared, 12);
  EXPECT_GT(relaxed, 0) << "no trial reached the speed faces: the soft rows went untested";
}

TEST(StageIpm, SolvesTheXyzGroupQp) { check_against_dual_active_set<3>(false, 0.002, 20, 1); }
TEST(StageIpm, SolvesTheXyzGroupQpWithLookAheadRows) { check_against_dual_active_set<3>(false, 0.001, 20, 2); }
TEST(StageIpm, SolvesTheCoupledQp) { check_against_dual_active_set<6>(true, 0.002, 20, 3); }
TEST(StageIpm, SolvesTheCoupledQpAtH50) { check_against_dual_active_set<6>(true, 0.001, 50, 4); }

}  // namespace
