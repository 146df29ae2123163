// The clamped IC fallback (ClampedIc, src/control/fallback.cpp; docs/theory.md 8.6) keeps what it
// promises, checked by evaluating the limits directly on its commands: on seeded random limits,
// states and references (pulling far beyond the limits, in both its modes), every command lies in
// the Δu box around u₋₁ and is finite, the acceleration bounds hold from a u₋₁ within them, and
// in closed loop on the exact double integrator (eq. 13: ṗ ← ṗ + T_s u) the velocity box and the
// speed polytope hold at every step from a state at rest.
#include "common.hpp"

#include "control/qp_strategy.hpp"

#include <gtest/gtest.h>

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

struct Case {
  int m;
  double dt;
  mpic::Limits lim;
};

// Random limits: an asymmetric Δu box, velocity and acceleration boxes (0 inside each, some
// sides infinite) and, with dirs, a speed polytope on the first two or three axes.
Case random_case(int m, bool dirs, std::mt19937& rng) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  Case c{m, U(rng) < 0.5 ? 0.001 : 0.002, mpic::Limits(m)};
  mpic::Limits& L = c.lim;
  for (int i = 0; i < m; ++i) {
    L.delta_u_min[i] = -(0.02 + 0.5 * U(rng));
    L.delta_u_max[i] = (0.02 + 0.5 * U(rng));
    if (U(rng) < 0.8) L.velocity_max[i] = 0.01 + 0.2 * U(rng);
    if (U(rng) < 0.8) L.velocity_min[i] = -(0.01 + 0.2 * U(rng));
    if (U(rng) < 0.6) L.acceleration_max[i] = 0.2 + 3.0 * U(rng);
    if (U(rng) < 0.6) L.acceleration_min[i] = -(0.2 + 3.0 * U(rng));
  }
  L.soft_velocity = false;
  if (dirs) {
    const int k = m >= 3 && U(rng) < 0.5 ? 3 : 2, nd = 4 + static_cast<int>(5 * U(rng));
    MatrixXd d = MatrixXd::Zero(nd, m);
    for (int j = 0; j < nd; ++j) {
      const double a = 2.0 * M_PI * (j + 0.3 * U(rng)) / nd, e = k == 3 ? 0.6 * (U(rng) - 0.5) : 0.0;
      const double scale = 0.5 + U(rng);  // rows need not be unit
      d(j, 0) = scale * std::cos(a) * std::cos(e);
      d(j, 1) = scale * std::sin(a) * std::cos(e);
      if (k == 3) d(j, 2) = scale * std::sin(e);
    }
    VectorXd dmax(nd);
    for (int j = 0; j < nd; ++j) dmax[j] = d.row(j).norm() * (0.02 + 0.1 * U(rng));
    L.set_velocity_directions(d, dmax);
  }
  return c;
}

// The random target of a step: references far beyond the limits, in random directions.
void random_reference(std::mt19937& rng, mpic::detail::ClampedIc& ic) {
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const int m = static_cast<int>(ic.u.size());
  for (int i = 0; i < m; ++i) {
    ic.xr[i] = 2.0 * U(rng);        // ṗ_r [m/s]
    ic.xr[m + i] = 0.5 * U(rng);    // p_r [m]
    ic.xr[2 * m + i] = 0.0;
    ic.ur[i] = 20.0 * U(rng);       // p̈_r [m/s²]
  }
}

constexpr double kTol = 1e-12;

// faces: check the speed polytope's faces in the closed loop too (KeepsASpeedPolytope)
void check_case(int m, bool dirs, unsigned seed, bool faces = false) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0), S(-1.0, 1.0);
  const Case c = random_case(m, dirs, rng);
  const mpic::Limits& L = c.lim;
  mpic::MpicSettings s;
  s.dt = c.dt;
  s.horizon = 4;
  VectorXd Mv(m), Dv(m), Kv(m);
  for (int i = 0; i < m; ++i) {
    Mv[i] = 1.0 + 5.0 * U(rng);
    Dv[i] = 20.0 + 70.0 * U(rng);
    Kv[i] = 50.0 + 550.0 * U(rng);
  }
  const mpic::CondensedProblem p = mpic::detail::make_problem(mpic::Impedance::diagonal(Mv, Dv, Kv), L, s);
  mpic::detail::ClampedIc ic(m);
  mpic::MpicOutput out;
  out.u.setZero(m);
  out.du.setZero(m * s.horizon);
  out.x_pred.setZero(s.horizon, 3 * m);
  out.slack_variables.setZero(p.n_slack());
  const int nd = static_cast<int>(L.velocity_directions.rows());

  // closed loop from rest: the velocity rows hold at every step
  VectorXd x = VectorXd::Zero(3 * m), u = VectorXd::Zero(m);
  int braking = 0, at_speed_limit = 0;
  for (int step = 0; step < 600; ++step) {
    if (step % 40 == 0) random_reference(rng, ic);  // a new pull every 40 steps
    const bool brake = U(rng) < 0.1;
    ic.x = x;
    ic.u = u;
    Eigen::internal::set_is_malloc_allowed(false);
    ic.command(p, c.dt, brake, out);
    Eigen::internal::set_is_malloc_allowed(true);
    ASSERT_TRUE(out.u.allFinite() && out.du.allFinite() && out.x_pred.allFinite()) << "step " << step;
    for (int i = 0; i < m; ++i) {
      EXPECT_GE(out.du[i], L.delta_u_min[i] - kTol) << "step " << step << ", axis " << i;
      EXPECT_LE(out.du[i], L.delta_u_max[i] + kTol) << "step " << step << ", axis " << i;
      EXPECT_EQ(out.u[i], u[i] + out.du[i]) << "step " << step << ", axis " << i;
      // u₋₁ within the acceleration box (it started at 0): so is the command
      EXPECT_GE(out.u[i], L.acceleration_min[i] - kTol) << "step " << step << ", axis " << i;
      EXPECT_LE(out.u[i], L.acceleration_max[i] + kTol) << "step " << step << ", axis " << i;
    }
    for (int i = m; i < m * s.horizon; ++i) EXPECT_EQ(out.du[i], 0.0);  // the rest of the plan holds u₀
    // the plant: the exact double integrator of eq. 13
    x.segment(m, m) += c.dt * x.head(m) + 0.5 * c.dt * c.dt * out.u;
    x.head(m) += c.dt * out.u;
    u = out.u;
    const double vtol = 1e-12 * (1.0 + x.head(m).cwiseAbs().maxCoeff());
    for (int i = 0; i < m; ++i) {
      EXPECT_LE(x[i], L.velocity_max[i] + vtol) << "step " << step << ", axis " << i;
      EXPECT_GE(x[i], L.velocity_min[i] - vtol) << "step " << step << ", axis " << i;
      at_speed_limit += std::isfinite(L.velocity_max[i]) && x[i] > 0.9 * L.velocity_max[i];
    }
    for (int j = 0; j < nd; ++j) {
      const double sp = L.velocity_directions.row(j).dot(x.head(m));
      if (faces) EXPECT_LE(sp, L.velocity_direction_max[j] + vtol) << "step " << step << ", direction " << j;
      at_speed_limit += sp > 0.9 * L.velocity_direction_max[j];
    }
    braking += brake;
  }
  EXPECT_GT(braking, 0);
  EXPECT_GT(at_speed_limit, 0) << "the speed never came near a limit: the clamp went untested";

  // any state and u₋₁ (also beyond every limit): the command is finite and in the Δu box
  for (int trial = 0; trial < 300; ++trial) {
    random_reference(rng, ic);
    for (int i = 0; i < m; ++i) {
      ic.x[i] = 1.0 * S(rng);
      ic.x[m + i] = 0.5 * S(rng);
      ic.x[2 * m + i] = 50.0 * S(rng);
      ic.u[i] = 10.0 * S(rng);
    }
    ic.command(p, c.dt, U(rng) < 0.2, out);
    ASSERT_TRUE(out.u.allFinite() && out.du.allFinite() && out.x_pred.allFinite()) << "trial " << trial;
    for (int i = 0; i < m; ++i) {
      EXPECT_GE(out.du[i], L.delta_u_min[i] - kTol) << "trial " << trial;
      EXPECT_LE(out.du[i], L.delta_u_max[i] + kTol) << "trial " << trial;
      EXPECT_EQ(out.u[i], ic.u[i] + out.du[i]) << "trial " << trial;
    }
  }
}

}  // namespace

TEST(Fallback, KeepsTheBoxesAndTheVelocityBoundsPerAxis) {
  for (unsigned seed = 1; seed <= 8; ++seed) check_case(1 + static_cast<int>(seed % 6), false, seed);
}

// With a speed polytope: the Δu box, the acceleration bounds and finiteness at every step.
TEST(Fallback, KeepsTheBoxesWithASpeedPolytope) {
  for (unsigned seed = 31; seed <= 38; ++seed) check_case(seed % 2 ? 3 : 6, true, seed);
}

// The speed polytope's faces hold at every step of the closed loop too (theory 8.6: the command is
// blended with the braking of u₋₁ until the next speed and the braking's stop speed keep every
// row). This failed before the certificate: up to 25 % of the bound past a face on these seeds.
TEST(Fallback, KeepsASpeedPolytope) {
  for (unsigned seed = 31; seed <= 38; ++seed) check_case(seed % 2 ? 3 : 6, true, seed, true);
}

namespace {

// The oracle of a start state (v, u₋₁): roll the uniform braking out step by step (every axis of
// the polytope lowered by the same fraction of u₋₁ per period, the largest the Δu box allows,
// until it is zero) on the exact double integrator, and check every speed row at every step.
bool braking_rollout_keeps(const mpic::Limits& L, double dt, const VectorXd& v0, const VectorXd& a0, double tol) {
  const int m = static_cast<int>(v0.size());
  double frac = 1e300;
  for (int i = 0; i < m; ++i) {
    if (a0[i] > 0.0) frac = std::min(frac, -L.delta_u_min[i] / a0[i]);
    if (a0[i] < 0.0) frac = std::min(frac, L.delta_u_max[i] / -a0[i]);
  }
  VectorXd v = v0;
  for (double lam = 1.0; lam > 0.0;) {
    lam = std::max(0.0, lam - frac);
    v += dt * lam * a0;
    for (int i = 0; i < m; ++i)
      if (v[i] > L.velocity_max[i] + tol || v[i] < L.velocity_min[i] - tol) return false;
    for (int j = 0; j < L.velocity_directions.rows(); ++j)
      if (L.velocity_directions.row(j).dot(v) > L.velocity_direction_max[j] + tol) return false;
  }
  return true;
}

}  // namespace

// Seeded property test: random polytopes (3 or 6 axes, 4-8 faces on the first two or three, rows
// not unit), random Δu boxes, random start states inside (v in the polytope, u₋₁ whose braking
// rollout keeps it: a state the arm can still stop from), random references pulling far beyond,
// both modes: in closed loop on the exact double integrator no speed row is passed by more than
// 1e-12 m/s (relative to the speed) and every command lies in the Δu box.
TEST(Fallback, NeverPassesAFaceFromAStateThatCanStop) {
  int starts = 0, near = 0;
  for (unsigned seed = 101; seed <= 140; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> U(0.0, 1.0), S(-1.0, 1.0);
    const int m = seed % 2 ? 3 : 6;
    const Case c = random_case(m, true, rng);
    const mpic::Limits& L = c.lim;
    mpic::MpicSettings st;
    st.dt = c.dt;
    st.horizon = 3;
    VectorXd Mv(m), Dv(m), Kv(m);
    for (int i = 0; i < m; ++i) {
      Mv[i] = 1.0 + 5.0 * U(rng);
      Dv[i] = 20.0 + 70.0 * U(rng);
      Kv[i] = 50.0 + 550.0 * U(rng);
    }
    const mpic::CondensedProblem p = mpic::detail::make_problem(mpic::Impedance::diagonal(Mv, Dv, Kv), L, st);
    mpic::detail::ClampedIc ic(m);
    mpic::MpicOutput out;
    out.u.setZero(m);
    out.du.setZero(m * st.horizon);
    out.x_pred.setZero(st.horizon, 3 * m);
    out.slack_variables.setZero(p.n_slack());
    for (int trial = 0; trial < 10; ++trial) {
      // a start state: rejection-sampled against the oracle
      VectorXd x = VectorXd::Zero(3 * m), u = VectorXd::Zero(m);
      bool found = false;
      for (int k = 0; k < 2000 && !found; ++k) {
        for (int i = 0; i < m; ++i) {
          const double lo = std::isfinite(L.velocity_min[i]) ? L.velocity_min[i] : -0.3;
          const double hi = std::isfinite(L.velocity_max[i]) ? L.velocity_max[i] : 0.3;
          x[i] = lo + (hi - lo) * U(rng);
          x[m + i] = 0.2 * S(rng);
          const double amax = std::isfinite(L.acceleration_max[i]) ? L.acceleration_max[i] : 3.0;
          const double amin = std::isfinite(L.acceleration_min[i]) ? L.acceleration_min[i] : -3.0;
          u[i] = k % 4 == 3 ? 0.0 : amin + (amax - amin) * U(rng);
        }
        found = braking_rollout_keeps(L, c.dt, x.head(m), VectorXd::Zero(m), 0.0) &&
                braking_rollout_keeps(L, c.dt, x.head(m), u, 0.0);
      }
      ASSERT_TRUE(found) << "seed " << seed << ": no start state";
      ++starts;
      for (int step = 0; step < 200; ++step) {
        if (step % 25 == 0) random_reference(rng, ic);
        ic.x = x;
        ic.u = u;
        ic.command(p, c.dt, U(rng) < 0.1, out);
        ASSERT_TRUE(out.u.allFinite()) << "seed " << seed << ", step " << step;
        for (int i = 0; i < m; ++i) {
          ASSERT_GE(out.du[i], L.delta_u_min[i] - kTol) << "seed " << seed << ", step " << step;
          ASSERT_LE(out.du[i], L.delta_u_max[i] + kTol) << "seed " << seed << ", step " << step;
        }
        x.segment(m, m) += c.dt * x.head(m) + 0.5 * c.dt * c.dt * out.u;
        x.head(m) += c.dt * out.u;
        u = out.u;
        const double vtol = 1e-12 * (1.0 + x.head(m).cwiseAbs().maxCoeff());
        for (int i = 0; i < m; ++i) {
          ASSERT_LE(x[i], L.velocity_max[i] + vtol) << "seed " << seed << ", step " << step << ", axis " << i;
          ASSERT_GE(x[i], L.velocity_min[i] - vtol) << "seed " << seed << ", step " << step << ", axis " << i;
        }
        for (int j = 0; j < L.velocity_directions.rows(); ++j) {
          const double sp = L.velocity_directions.row(j).dot(x.head(m));
          ASSERT_LE(sp, L.velocity_direction_max[j] + vtol) << "seed " << seed << ", step " << step << ", face " << j;
          near += sp > 0.95 * L.velocity_direction_max[j];
        }
      }
    }
  }
  EXPECT_EQ(starts, 400);
  EXPECT_GT(near, 1000) << "the speed never came near a face: the certificate went untested";
}
