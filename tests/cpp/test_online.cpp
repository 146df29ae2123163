// Online impedance and limits (MPIC::set_impedance / set_limits / request_*, EnergyTank):
// no allocation in the control thread, the same command as a controller built fresh, and no
// torn state when another thread requests changes while update() runs.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "alloc_tracker_decl.hpp"
#include "closed_loop.hpp"
#include "common.hpp"

namespace {

mpic::Impedance random_diag(std::mt19937& rng, int m) {
  std::uniform_real_distribution<double> Mv(1, 8), Dv(20, 90), Kv(50, 800);
  Eigen::VectorXd M(m), D(m), K(m);
  for (int i = 0; i < m; ++i) M[i] = Mv(rng), D[i] = Dv(rng), K[i] = Kv(rng);
  return mpic::Impedance::diagonal(M, D, K);
}

mpic::Impedance random_full(std::mt19937& rng, int m) {
  return mpic::Impedance(mpic_test::random_spd(m, rng, 1, 8), mpic_test::random_spd(m, rng, 20, 90),
                         mpic_test::random_spd(m, rng, 50, 800));
}

// closed loop on the discrete model; every `every` steps the impedance (and the limits, when
// given) switches among the prebuilt ones, inside the tracked region together with update()
long allocations_switching(mpic::MPIC& ctrl, const std::vector<mpic::Impedance>& imps,
                           const std::vector<mpic::Limits>& lims, int steps, int every) {
  mpic_test::ClosedLoop loop(ctrl, steps);
  ctrl.update(loop.in, loop.out);
  long allocs = 0;
  for (int k = 0; k < steps; ++k) {
    loop.load(k);
    {
      Tracker t;
      if (k % every == 0) {
        ctrl.set_impedance(imps[(k / every) % imps.size()]);
        if (!lims.empty()) ctrl.set_limits(lims[(k / every) % lims.size()]);
      }
      ctrl.update(loop.in, loop.out);
      allocs += t.count();
    }
    EXPECT_TRUE(loop.out.u.allFinite());
    loop.advance();
  }
  return allocs;
}

std::vector<mpic::Limits> scaled_limits(const mpic::Limits& base) {
  std::vector<mpic::Limits> v;
  for (double s : {1.0, 0.5, 2.0}) {
    mpic::Limits L = base;
    auto scale = [s](Eigen::VectorXd& a) {
      for (Eigen::Index i = 0; i < a.size(); ++i)
        if (std::isfinite(a[i])) a[i] *= s;
    };
    scale(L.position_min), scale(L.position_max), scale(L.velocity_min), scale(L.velocity_max);
    scale(L.acceleration_min), scale(L.acceleration_max), scale(L.delta_u_min), scale(L.delta_u_max);
    v.push_back(L);
  }
  return v;
}

}  // namespace

TEST(NoAlloc, SetImpedanceSplitPaperLimits) {
  std::mt19937 rng(11);
  for (int H : {5, 20}) {
    mpic::MpicSettings s;
    s.horizon = H;
    mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(true), s);
    ASSERT_TRUE(ctrl.decoupled());
    std::vector<mpic::Impedance> imps{random_diag(rng, 6), random_diag(rng, 6), mpic_test::paper_impedance()};
    EXPECT_EQ(allocations_switching(ctrl, imps, scaled_limits(mpic_test::paper_limits(true)), 600, 7), 0) << H;
  }
}

TEST(NoAlloc, SetImpedanceCoupledHardAndSoftRowsForceLimit) {
  std::mt19937 rng(12);
  const int m = 3;
  mpic::Limits L(m);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  L.velocity_max.setConstant(0.02);
  L.position_min.setConstant(-0.03);
  L.acceleration_min.setConstant(-0.5);
  L.force_max.setConstant(8.0);
  for (bool soft : {true, false}) {
    L.soft_position = L.soft_velocity = soft;
    mpic::MpicSettings s;
    s.horizon = 10;
    mpic::MPIC ctrl(random_full(rng, m), L, s);
    ASSERT_FALSE(ctrl.decoupled());
    std::vector<mpic::Impedance> imps{random_full(rng, m), random_full(rng, m), random_diag(rng, m)};
    EXPECT_EQ(allocations_switching(ctrl, imps, scaled_limits(L), 400, 5), 0) << soft;
  }
}

TEST(NoAlloc, ImpedanceControllerAndEnergyTank) {
  std::mt19937 rng(13);
  const int m = 6;
  mpic::Impedance a = random_full(rng, m), b = random_full(rng, m);
  mpic::ImpedanceController ic(a);
  mpic::EnergyTank tank(1.0, 0.1, 5.0, a);
  Eigen::VectorXd x = Eigen::VectorXd::Random(3 * m), xr = Eigen::VectorXd::Random(3 * m),
                  ur = Eigen::VectorXd::Zero(m), u(m);
  Tracker t;
  for (int k = 0; k < 200; ++k) {
    ic.set_impedance(k % 2 ? a : b);
    ic.update(x, xr, ur, u);
    EXPECT_TRUE(tank.step(k % 3 ? a : b, x, xr, 0.002));
  }
  EXPECT_EQ(t.count(), 0);
}

TEST(NoAlloc, RequestedControllerIsSwappedInWithoutAllocation) {
  std::mt19937 rng(14);
  mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(false));
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  ctrl.update(in, out);
  for (int r = 0; r < 5; ++r) {
    ctrl.request_impedance(random_diag(rng, 6));  // allocates: the requester's thread
    mpic::Limits L = mpic_test::paper_limits(r % 2 == 0);
    if (r == 3) ctrl.request_limits(L);
    EXPECT_TRUE(ctrl.request_pending());
    {
      Tracker t;
      ctrl.update(in, out);
      EXPECT_EQ(t.count(), 0);
    }
    EXPECT_FALSE(ctrl.request_pending());
  }
  EXPECT_EQ(ctrl.requests_applied(), 5u);
}

TEST(Online, SetImpedanceEqualsFreshControllerUnderConstraints) {
  // the QP is strictly convex: after set_impedance the command equals that of a controller
  // built with the new impedance (other warm start, same solution)
  std::mt19937 rng(15);
  const int m = 3;
  mpic::Limits L(m);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  L.velocity_max.setConstant(0.02);
  L.position_max.setConstant(0.01);
  for (bool coupled : {false, true}) {
    mpic::MpicSettings s;
    s.horizon = 8;
    mpic::MPIC ctrl(coupled ? random_full(rng, m) : random_diag(rng, m), L, s);
    mpic::MpicInput in = ctrl.make_input();
    mpic::MpicOutput out = ctrl.make_output(), ref_out = ctrl.make_output();
    Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * m), u = Eigen::VectorXd::Zero(m), xr = Eigen::VectorXd::Zero(3 * m);
    double worst = 0.0;
    for (int k = 0; k < 300; ++k) {
      if (k % 50 == 25) ctrl.set_impedance(coupled ? random_full(rng, m) : random_diag(rng, m));
      for (int i = 0; i < m; ++i) xr[m + i] = 0.04 * std::sin(0.02 * k + i);
      in.x0 = x;
      in.u_prev = u;
      in.set_constant_reference(xr, Eigen::VectorXd::Zero(m));
      ctrl.update(in, out);
      mpic::MPIC fresh(ctrl.impedance(), L, s);
      fresh.update(in, ref_out);
      worst = std::max(worst, (out.u - ref_out.u).cwiseAbs().maxCoeff());
      u = out.u;
      const auto& A = ctrl.problem().model().A;
      const auto& B = ctrl.problem().model().B;
      Eigen::VectorXd xn = A * x + B * u;
      x = xn;
    }
    EXPECT_LT(worst, 1e-9) << coupled;
  }
}

TEST(Online, SetLimitsEqualsFreshControllerOnTheSplitPath) {
  // New limit values in place (same pattern: no rebuild) on the per-axis split, whose axes
  // without rows keep their Δu box between steps: the command equals that of a controller built
  // with the new limits, on a reference that drives every axis against the Δu box, also on the
  // axes with the box alone (z and the rotations of the paper's limits).
  const std::vector<mpic::Limits> limits = scaled_limits(mpic_test::paper_limits(true));
  mpic::MpicSettings s;
  s.horizon = 5;
  mpic::MPIC ctrl(mpic_test::paper_impedance(), limits[0], s);
  ASSERT_TRUE(ctrl.decoupled());
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output(), ref_out = ctrl.make_output();
  const int m = 6;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * m), u = Eigen::VectorXd::Zero(m), xr = Eigen::VectorXd::Zero(3 * m);
  const auto& A = ctrl.problem().model().A;
  const auto& B = ctrl.problem().model().B;
  double worst = 0.0;
  int binding = 0, current = 0;
  for (int k = 0; k < 600; ++k) {
    if (k % 60 == 30) {
      current = (current + 1) % static_cast<int>(limits.size());
      ctrl.set_limits(limits[current]);
    }
    for (int i = 0; i < m; ++i) xr[m + i] = (k / 40 % 2 ? 0.02 : -0.02) * (1 + i % 3);  // steps
    in.x0 = x;
    in.u_prev = u;
    in.set_constant_reference(xr, Eigen::VectorXd::Zero(m));
    ctrl.update(in, out);
    mpic::MPIC fresh(ctrl.impedance(), limits[current], s);
    fresh.update(in, ref_out);
    worst = std::max(worst, (out.u - ref_out.u).cwiseAbs().maxCoeff());
    for (int i = 2; i < m; ++i)  // a box-only axis at its Δu bound
      binding += std::abs(out.u[i] - u[i]) > limits[current].delta_u_max[i] - 1e-12;
    u = out.u;
    Eigen::VectorXd xn = A * x + B * u;
    x = xn;
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(binding, 100);
}

TEST(Online, RequestsFromAnotherThreadAreNeverTorn) {
  // 10,000 requests alternate between two impedances while the control thread updates. Every
  // command must be that of one of the two controllers built fresh (never a mix), and every
  // request must arrive.
  std::mt19937 rng(16);
  const int m = 3;
  mpic::Limits L(m);
  L.delta_u_min.setConstant(-0.2);
  L.delta_u_max.setConstant(0.2);
  L.velocity_max.setConstant(0.05);
  mpic::MpicSettings s;
  s.horizon = 5;
  const mpic::Impedance a = random_full(rng, m), b = random_full(rng, m);
  mpic::MPIC ctrl(a, L, s), ref_a(a, L, s), ref_b(b, L, s);
  constexpr int kRequests = 10000;
  std::atomic<bool> done{false};
  std::thread requester([&] {
    for (int r = 0; r < kRequests; ++r) ctrl.request_impedance(r % 2 ? a : b);
    done = true;
  });
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output(), oa = ctrl.make_output(), ob = ctrl.make_output();
  std::mt19937 xr_rng(17);
  std::normal_distribution<double> N(0.0, 0.02);
  long updates = 0, torn = 0;
  while (!done.load() || ctrl.request_pending()) {
    for (int i = 0; i < 3 * m; ++i) in.x0[i] = N(xr_rng);
    for (int i = 0; i < m; ++i) in.u_prev[i] = 10 * N(xr_rng);
    ctrl.update(in, out);
    ref_a.update(in, oa);
    ref_b.update(in, ob);
    const double da = (out.u - oa.u).cwiseAbs().maxCoeff(), db = (out.u - ob.u).cwiseAbs().maxCoeff();
    const mpic::Impedance& now = ctrl.impedance();
    const double dk = std::min((now.stiffness() - a.stiffness()).cwiseAbs().maxCoeff(),
                               (now.stiffness() - b.stiffness()).cwiseAbs().maxCoeff());
    if (!(std::min(da, db) < 1e-9) || dk != 0.0) ++torn;
    ++updates;
  }
  requester.join();
  EXPECT_EQ(torn, 0) << "of " << updates << " updates";
  EXPECT_GT(ctrl.requests_applied(), 0u);
  EXPECT_LE(ctrl.requests_applied(), static_cast<std::uint64_t>(kRequests));
  // the last request is the one in use: r = 9999 is odd, so a
  EXPECT_EQ((ctrl.impedance().stiffness() - a.stiffness()).cwiseAbs().maxCoeff(), 0.0);
}

TEST(Online, BadChangesAreRejectedAndKeepTheOldOnes) {
  mpic::MPIC split(mpic_test::paper_impedance(), mpic_test::paper_limits(true));
  std::mt19937 rng(18);
  const Eigen::MatrixXd K0 = split.impedance().stiffness();
  EXPECT_THROW(split.set_impedance(random_diag(rng, 3)), std::invalid_argument);  // wrong dimension
  EXPECT_EQ((split.impedance().stiffness() - K0).cwiseAbs().maxCoeff(), 0.0);
  mpic::Limits bad = mpic_test::paper_limits(true);
  bad.position_min[1] = 1.0;
  bad.position_max[1] = 0.0;  // min > max
  EXPECT_THROW(split.set_limits(bad), std::invalid_argument);
  EXPECT_EQ(split.limits().position_min[1], -mpic::kInf);
  mpic::Impedance imp = mpic_test::paper_impedance();
  EXPECT_THROW(mpic::EnergyTank(1.0, 2.0, 5.0, imp), std::invalid_argument);  // energy < energy_min
  EXPECT_THROW(mpic::EnergyTank(6.0, 0.0, 5.0, imp), std::invalid_argument);  // energy > energy_max
  EXPECT_THROW(mpic::EnergyTank(1.0, -1.0, 5.0, imp), std::invalid_argument);
}

TEST(Online, StructureChangesBuildTheProblemAnewAndMatchAFreshController) {
  // a coupled impedance on a per-axis controller, and limits that add rows: set_* builds the
  // new problem (allocating) and the command equals that of a controller built with them
  std::mt19937 rng(19);
  mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(true));
  ASSERT_TRUE(ctrl.decoupled());
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output(), ref = ctrl.make_output();
  Eigen::VectorXd xr = Eigen::VectorXd::Zero(18);
  xr[6] = 0.05;
  in.set_constant_reference(xr, Eigen::VectorXd::Zero(6));
  ctrl.update(in, out);
  const mpic::Impedance full = random_full(rng, 6);
  ctrl.set_impedance(full);
  EXPECT_FALSE(ctrl.decoupled());
  mpic::Limits more = mpic_test::paper_limits(true);
  more.position_max[2] = 0.1;  // a new row family
  more.set_velocity_directions(Eigen::MatrixXd::Identity(2, 6), Eigen::VectorXd::Constant(2, 0.05));
  ctrl.set_limits(more);
  in.u_prev = out.u;
  ctrl.update(in, out);
  mpic::MPIC fresh(full, more);
  fresh.update(in, ref);
  EXPECT_LT((out.u - ref.u).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(ctrl.status_counts()[0] + ctrl.status_counts()[1], 2u);  // the run-time state carried over
  // a later request builds from what is in use now (the coupled impedance, the new limits)
  ctrl.request_limits(more);
  ctrl.update(in, out);
  EXPECT_EQ((ctrl.impedance().stiffness() - full.stiffness()).cwiseAbs().maxCoeff(), 0.0);
  mpic::MpicSettings per_axis;
  per_axis.decouple = 1;
  mpic::MPIC strict(mpic_test::paper_impedance(), mpic_test::paper_limits(true), per_axis);
  EXPECT_THROW(strict.set_impedance(full), std::invalid_argument);
}

// An output made before set_limits added soft families is shorter than the new slack vector:
// update() fills what it has, allocates nothing and writes nowhere else (split and coupled).
TEST(NoAlloc, OutputMadeBeforeNewSoftFamilies) {
  for (const bool coupled : {false, true}) {
    mpic::MpicSettings s;
    s.decouple = coupled ? 0 : 1;
    mpic::Limits few = mpic_test::paper_limits(true);
    few.position_min[0] = -std::numeric_limits<double>::infinity();   // one soft family fewer
    mpic::MPIC ctrl(mpic_test::paper_impedance(), few, s);
    mpic::MpicInput in = ctrl.make_input();
    mpic::MpicOutput out = ctrl.make_output();
    const long before = out.slack_variables.size();
    ctrl.set_limits(mpic_test::paper_limits(true));                    // rebuilt: more slacks
    ASSERT_GT(ctrl.problem().n_slack(), before);
    Eigen::VectorXd xr = Eigen::VectorXd::Zero(18);
    xr[6] = -0.05;                                                      // beyond p_x >= -6 mm
    in.set_constant_reference(xr, Eigen::VectorXd::Zero(6));
    in.x0[6] = -0.0059;
    in.x0[0] = -0.05;                                                   // moving into the bound
    mpic::MpicOutput fresh = ctrl.make_output();
    long n = 0;
    {
      Tracker t;
      ctrl.update(in, out);
      n = t.count();
    }
    EXPECT_EQ(n, 0) << coupled;
    EXPECT_EQ(out.slack_variables.size(), before) << coupled;
    EXPECT_TRUE(out.u.allFinite()) << coupled;
    mpic::MPIC twin(mpic_test::paper_impedance(), mpic_test::paper_limits(true), s);
    twin.update(in, fresh);
    EXPECT_LT((out.u - fresh.u).cwiseAbs().maxCoeff(), 1e-12) << coupled;
  }
}
