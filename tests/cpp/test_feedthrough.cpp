// MpicSettings::force_feedthrough: the Δu box passes the impedance law's answer to a change of
// the measured force, −M_v⁻¹ Δf (eq. 6). Oracles: the paper's box at the shifted input (a second
// controller), the IC law itself on a stiff wall, and the physical steady state of eq. 5.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "common.hpp"

namespace {

mpic::MpicSettings settings(bool feedthrough, int horizon = 5) {
  mpic::MpicSettings s;
  s.horizon = horizon;
  s.force_feedthrough = feedthrough;
  return s;
}

// The shifted last input of the feedthrough, written out from the definition: u₋₁ − M_v⁻¹ Δf,
// stopped at a_min − Δu_max and a_max − Δu_min unless u₋₁ is already beyond them.
Eigen::VectorXd shifted(const Eigen::VectorXd& u, const Eigen::VectorXd& df, const mpic::Impedance& imp,
                        const mpic::Limits& L) {
  Eigen::VectorXd v = u - imp.mass().inverse() * df;
  for (int i = 0; i < v.size(); ++i) {
    const double lo = std::min(L.acceleration_min[i] - L.delta_u_max[i], u[i]);
    const double hi = std::max(L.acceleration_max[i] - L.delta_u_min[i], u[i]);
    v[i] = std::clamp(v[i], lo, hi);
  }
  return v;
}

TEST(Feedthrough, EqualsThePaperBoxAtTheShiftedInput) {
  // A seeded closed loop with force steps, ramps and noise, diagonal and coupled impedance: the
  // command equals that of a controller with the paper's box given u₋₁ − M_v⁻¹ Δf.
  std::mt19937 rng(11);
  for (int trial = 0; trial < 4; ++trial) {
    const mpic::Impedance imp = trial % 2 == 0
                                    ? mpic_test::paper_impedance()
                                    : mpic::Impedance(mpic_test::random_spd(6, rng, 2, 6),
                                                      mpic_test::random_spd(6, rng, 30, 90),
                                                      mpic_test::random_spd(6, rng, 50, 500));
    mpic::Limits L = mpic_test::paper_limits(true);
    L.acceleration_min.setConstant(-3.0);
    L.acceleration_max.setConstant(3.0);
    mpic::MPIC fed(imp, L, settings(true)), paper(imp, L, settings(false));
    mpic::MpicInput in = fed.make_input(), ip = paper.make_input();
    mpic::MpicOutput of = fed.make_output(), op = paper.make_output();
    const auto& A = fed.problem().model().A;
    const auto& B = fed.problem().model().B;
    std::normal_distribution<double> N(0.0, 1.0);
    Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6), f_last(6);
    int compared = 0, clamped = 0;
    double worst = 0.0;
    for (int k = 0; k < 1500; ++k) {
      for (int i = 0; i < 6; ++i) {
        const double step = (k / 250) % 2 ? 12.0 * std::cos(i + trial) : 0.0;  // steps of up to 12 N
        x[12 + i] = step + std::fmod(0.02 * k, 0.7) + 0.05 * N(rng);  // + a sawtooth ramp and noise
      }
      in.x0 = x;
      in.u_prev = u;
      ASSERT_TRUE(mpic::is_solved(fed.update(in, of))) << "trial " << trial << " step " << k;
      if (k > 0) {
        ASSERT_TRUE(of.flags & mpic::kFlagForceFeedthrough) << "step " << k;
        ip.x0 = x;
        ip.u_prev = shifted(u, x.segment(12, 6) - f_last, imp, L);
        if ((ip.u_prev - (u - imp.mass().inverse() * (x.segment(12, 6) - f_last))).cwiseAbs().maxCoeff() > 0)
          ++clamped;
        ASSERT_TRUE(mpic::is_solved(paper.update(ip, op)));
        worst = std::max(worst, (of.u - op.u).cwiseAbs().maxCoeff());
        ++compared;
      }
      f_last = x.segment(12, 6);
      u = of.u;
      x = A * x + B * u;
    }
    EXPECT_LT(worst, 1e-9) << "trial " << trial;
    EXPECT_GT(compared, 1000);
    EXPECT_GT(clamped, 0) << "the acceleration bounds stopped no shift: the clamp is untested";
  }
}

TEST(Feedthrough, ConstantForceIsThePaperStep) {
  // With the same force at every step nothing is shifted: bitwise the paper's command.
  const mpic::Impedance imp = mpic_test::paper_impedance();
  const mpic::Limits L = mpic_test::paper_limits(true);
  mpic::MPIC fed(imp, L, settings(true)), paper(imp, L, settings(false));
  mpic::MpicInput in = fed.make_input();
  mpic::MpicOutput of = fed.make_output(), op = paper.make_output();
  const auto& A = fed.problem().model().A;
  const auto& B = fed.problem().model().B;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6);
  for (int k = 0; k < 600; ++k) {
    x.segment(12, 6).setConstant(7.5);
    in.x0 = x;
    in.u_prev = u;
    fed.update(in, of);
    paper.update(in, op);
    ASSERT_EQ((of.u - op.u).cwiseAbs().maxCoeff(), 0.0) << "step " << k;
    ASSERT_FALSE(of.flags & mpic::kFlagForceFeedthrough);
    u = of.u;
    x = A * x + B * u;
  }
}

TEST(Feedthrough, ResetForgetsTheLastForce) {
  const mpic::Impedance imp = mpic_test::paper_impedance();
  const mpic::Limits L = mpic_test::paper_limits(true);
  mpic::MPIC fed(imp, L, settings(true)), paper(imp, L, settings(false));
  mpic::MpicInput in = fed.make_input();
  mpic::MpicOutput of = fed.make_output(), op = paper.make_output();
  in.x0[12] = 3.0;
  fed.update(in, of);   // the first update has no last force: the paper's step
  EXPECT_FALSE(of.flags & mpic::kFlagForceFeedthrough);
  in.x0[12] = 9.0;
  fed.update(in, of);
  EXPECT_TRUE(of.flags & mpic::kFlagForceFeedthrough);
  fed.reset(Eigen::VectorXd::Zero(6));
  paper.reset(Eigen::VectorXd::Zero(6));
  in.x0[12] = 20.0;
  fed.update(in, of);
  paper.update(in, op);
  EXPECT_FALSE(of.flags & mpic::kFlagForceFeedthrough);
  EXPECT_EQ((of.u - op.u).cwiseAbs().maxCoeff(), 0.0);
}

TEST(Feedthrough, HardRowsKeepPriority) {
  // Hard velocity bounds near their limit and a large force step: the shifted box would make the
  // hard rows infeasible, so the paper's box is used (FEEDTHROUGH_WITHHELD), and the command is
  // the paper controller's; with the hard rows soft the same step passes the answer through.
  const mpic::Impedance imp = mpic_test::paper_impedance();
  for (bool soft : {false, true}) {
    mpic::Limits L(6);
    L.delta_u_min.setConstant(-0.1);
    L.delta_u_max.setConstant(0.1);
    L.velocity_max[0] = 0.02;
    L.velocity_min[0] = -0.02;
    L.soft_velocity = soft;
    mpic::MpicSettings s = settings(true);
    s.lookahead_steps = 0;
    mpic::MPIC fed(imp, L, s);
    s.force_feedthrough = false;
    mpic::MPIC paper(imp, L, s);
    mpic::MpicInput in = fed.make_input();
    mpic::MpicOutput of = fed.make_output(), op = paper.make_output();
    in.x0[0] = 0.0199;  // at the velocity bound
    fed.update(in, of);
    paper.update(in, op);
    in.x0[12] = -400.0;  // a 400 N pull along +x: −M⁻¹Δf = +80 m/s² would leave the bound at once
    in.u_prev = of.u;
    fed.update(in, of);
    paper.update(in, op);
    EXPECT_TRUE(of.flags & mpic::kFlagForceFeedthrough) << "soft " << soft;
    if (!soft) {
      EXPECT_TRUE(of.flags & mpic::kFlagFeedthroughWithheld);
      EXPECT_TRUE(mpic::is_solved(of.status));
      EXPECT_LT((of.u - op.u).cwiseAbs().maxCoeff(), 1e-12);
    } else {
      EXPECT_FALSE(of.flags & mpic::kFlagFeedthroughWithheld);
      EXPECT_GT(of.u[0], op.u[0] + 1.0);  // the pull is answered beyond the box
    }
  }
}

// The stiff wall: the task-space double integrator (eqs. 1–4 cancel the sampled contact force,
// so the true force acts through the arm's inertia Λ only for the sample's age) approaching a
// wall of stiffness k at x = 0.01 m, reference 5 cm beyond it at 0.1 m/s.
struct WallRun {
  double peak = 0, final_force = 0, late_std = 0;
};

template <class Law>
WallRun wall_run(Law&& law, double T = 3.0) {
  const double dt = 0.002, k_env = 4e5, lambda = 3.0, v0 = 0.1, wall = 0.01;
  const int steps = static_cast<int>(T / dt), sub = 20;
  Eigen::VectorXd p = Eigen::VectorXd::Zero(6), v = Eigen::VectorXd::Zero(6), x(18), xr = Eigen::VectorXd::Zero(18);
  std::vector<double> F;
  for (int k = 0; k < steps; ++k) {
    const double t = k * dt;
    xr.setZero();
    xr[6] = std::min(v0 * t, wall + 0.05);
    xr[0] = v0 * t < wall + 0.05 ? v0 : 0.0;
    const double f = p[0] > wall ? k_env * (p[0] - wall) : 0.0;  // what the ee exerts on the wall
    x << v, p, Eigen::VectorXd::Zero(6);
    x[12] = f;
    const Eigen::VectorXd u = law(x, xr);
    for (int s = 0; s < sub; ++s) {  // the true force during the hold, against the sampled one
      const double h = dt / sub, ft = p[0] > wall ? k_env * (p[0] - wall) : 0.0;
      Eigen::VectorXd a = u;
      a[0] += (f - ft) / lambda;
      v += h * a;
      p += h * v;
    }
    F.push_back(f);
  }
  WallRun r;
  r.peak = *std::max_element(F.begin(), F.end());
  r.final_force = F.back();
  const int n = steps / 3;
  double mean = 0, var = 0;
  for (int i = steps - n; i < steps; ++i) mean += F[i] / n;
  for (int i = steps - n; i < steps; ++i) var += (F[i] - mean) * (F[i] - mean) / n;
  r.late_std = std::sqrt(var);
  return r;
}

TEST(Feedthrough, StiffWallImpactIsTheImpedanceLaws) {
  const mpic::Impedance imp = mpic_test::paper_impedance();
  mpic::ImpedanceController ic(imp);
  Eigen::VectorXd ur = Eigen::VectorXd::Zero(6), uic(6);
  const WallRun r_ic = wall_run([&](const Eigen::VectorXd& x, const Eigen::VectorXd& xr) {
    ic.update(x, xr, ur, uic);
    return Eigen::VectorXd(uic);
  });
  const double steady = 300.0 * 0.05;  // eq. 5 at rest: f = K_v (p_r − p), p at the wall
  EXPECT_NEAR(r_ic.final_force, steady, 0.01 * steady);
  mpic::Limits L(6);
  L.delta_u_min.setConstant(-0.1);  // the paper's box, 50 m/s³ at 500 Hz
  L.delta_u_max.setConstant(0.1);
  for (bool feedthrough : {true, false}) {
    mpic::MPIC c(imp, L, settings(feedthrough));
    mpic::MpicInput in = c.make_input();
    mpic::MpicOutput out = c.make_output();
    const WallRun r = wall_run([&](const Eigen::VectorXd& x, const Eigen::VectorXd& xr) {
      in.x0 = x;
      in.set_constant_reference(xr, ur);
      c.update(in, out);
      in.u_prev = out.u;
      return Eigen::VectorXd(out.u);
    });
    if (feedthrough) {  // the impact and the rest of IC
      EXPECT_LT(r.peak, 1.05 * r_ic.peak);
      EXPECT_NEAR(r.final_force, steady, 0.01 * steady);
      EXPECT_LT(r.late_std, 0.5);
    } else {  // the paper's box: a harder impact and a bouncing that does not end
      EXPECT_GT(r.peak, 2.0 * r_ic.peak);
      EXPECT_GT(r.late_std, 10.0);
    }
  }
}

}  // namespace
