// update() must not allocate: checked twice, by Eigen's EIGEN_RUNTIME_NO_MALLOC assertion and by
// interposing malloc/calloc/realloc/free-family functions of the C library (which also catches
// operator new and anything a backend allocates).
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>

#include "closed_loop.hpp"
#include "common.hpp"

#include "alloc_tracker.hpp"

namespace {

/// Runs `steps` closed-loop updates on the discrete model with a push, odd inputs mixed in,
/// and returns the number of allocations seen inside update().
long allocations_in_loop(mpic::MPIC& ctrl, int steps, unsigned seed, bool adversarial) {
  const int m = ctrl.dim();
  mpic_test::ClosedLoop loop(ctrl, steps);
  mpic::MpicInput& in = loop.in;
  std::mt19937 rng(seed);
  std::normal_distribution<double> N(0.0, 1.0);
  const double bad[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                        -std::numeric_limits<double>::infinity(), 1e300, 4.9e-324};
  ctrl.update(in, loop.out);  // warm-up outside the tracked region
  long allocs = 0;
  for (int k = 0; k < steps; ++k) {
    loop.load(k);
    if (adversarial && k % 7 == 3) in.x0[k % (3 * m)] = bad[k % 5];
    if (adversarial && k % 11 == 5) in.x_ref(0, k % (3 * m)) = bad[(k / 11) % 5];
    {
      Tracker t;
      ctrl.update(in, loop.out);
      allocs += t.count();
    }
    EXPECT_TRUE(loop.out.u.allFinite());
    loop.advance();  // plant: p̈ = u − f/M (the push), discrete model as the simulator
  }
  return allocs;
}

}  // namespace

TEST(NoAlloc, UnconstrainedPaperImpedance) {
  mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic::Limits(6));
  EXPECT_EQ(allocations_in_loop(ctrl, 500, 1, true), 0);
}

TEST(NoAlloc, PaperConstraintsSoft) {
  mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(true));
  EXPECT_EQ(allocations_in_loop(ctrl, 1000, 2, true), 0);
}

TEST(NoAlloc, PaperConstraintsHardLongHorizon) {
  mpic::MpicSettings s;
  s.horizon = 20;
  mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(false), s);
  EXPECT_EQ(allocations_in_loop(ctrl, 500, 3, true), 0);
}

TEST(NoAlloc, CoupledImpedanceAndIterationCap) {
  std::mt19937 rng(4);
  const int m = 3;
  mpic::Impedance imp(mpic_test::random_spd(m, rng, 1, 5), mpic_test::random_spd(m, rng, 20, 80),
                      mpic_test::random_spd(m, rng, 100, 500));
  mpic::Limits L(m);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  L.velocity_max.setConstant(0.01);
  L.acceleration_min.setConstant(-0.2);
  mpic::MpicSettings s;
  s.horizon = 10;
  s.max_iterations = 1;
  mpic::MPIC ctrl(imp, L, s);
  EXPECT_EQ(allocations_in_loop(ctrl, 500, 5, true), 0);
}

TEST(NoAlloc, RangeSpaceSafetyRowsBudgetAndNewImpedance) {
  // the range-space form on the coupled path: speed directions, hard rows (and so the relaxed
  // second QP), a time budget that cuts some solves, and a new impedance in place
  std::mt19937 rng(9);
  mpic::Limits L = mpic_test::paper_limits(false);
  L.set_velocity_directions(mpic_test::planar_directions(8), Eigen::VectorXd::Constant(8, 0.05));
  mpic::MpicSettings s;
  s.horizon = 12;
  s.factorization = mpic::QpFactorization::kRangeSpace;
  s.max_solve_time = 20e-6;
  mpic::MPIC ctrl(mpic_test::random_impedance(6, rng), L, s);
  EXPECT_FALSE(ctrl.decoupled());
  EXPECT_EQ(allocations_in_loop(ctrl, 400, 6, true), 0);
  const mpic::Impedance imp2 = mpic_test::random_impedance(6, rng);
  {
    Tracker t;
    ctrl.set_impedance(imp2);
    EXPECT_EQ(t.count(), 0);
  }
  EXPECT_EQ(allocations_in_loop(ctrl, 400, 7, true), 0);
}

TEST(NoAlloc, SafetyRowsTimestampsAndForceJumps) {
  mpic::Limits L = mpic_test::paper_limits(true);
  L.set_velocity_directions(mpic_test::planar_directions(8), Eigen::VectorXd::Constant(8, 0.05));
  L.force_max.setConstant(20.0);
  mpic::MpicSettings s;
  s.max_force_jump = 50.0;
  s.force_feedthrough = true;
  mpic::MPIC ctrl(mpic_test::paper_impedance(), L, s);
  EXPECT_TRUE(ctrl.decoupled());  // the grouped split: {x, y} with the directions, the others alone
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  ctrl.update(in, out);
  long allocs = 0, shaped = 0, fed = 0, withheld = 0;
  {  // a new diagonal impedance in place, on the grouped path
    Eigen::VectorXd M(6), D(6), K(6);
    M << 6, 6, 5, 2, 2, 2;
    D << 80, 80, 31.6, 63.2, 63.2, 63.2;
    K << 320, 320, 50, 500, 500, 500;
    const mpic::Impedance imp2 = mpic::Impedance::diagonal(M, D, K);
    Tracker t;
    ctrl.set_impedance(imp2);
    allocs += t.count();
    EXPECT_TRUE(ctrl.decoupled());
  }
  for (int k = 0; k < 500; ++k) {
    in.t = (k % 37 == 5) ? (k - 3) * 0.002 : k * 0.002;  // now and then a stale stamp
    in.x0[12] = (k % 13 == 0) ? 500.0 : 2.0;             // force spikes
    in.x_ref(0, 6) = (k % 7 == 3) ? 0.5 : 0.01 * std::sin(0.01 * k);  // now and then beyond force_max
    Tracker t;
    ctrl.update(in, out);
    allocs += t.count();
    if (out.flags & mpic::kFlagForceLimit) ++shaped;
    if (out.flags & mpic::kFlagForceFeedthrough) ++fed;
    in.u_prev = out.u;
  }
  EXPECT_EQ(allocs, 0);
  EXPECT_GT(shaped, 0);
  EXPECT_GT(fed, 0);  // the force feedthrough's path (its input copy) ran inside the tracked region
  // its second solve (the paper's box) when the shift breaks a hard row: hard velocity bounds
  // at their limit and force steps of 400 N
  mpic::Limits H(6);
  H.delta_u_min.setConstant(-0.1);
  H.delta_u_max.setConstant(0.1);
  H.velocity_max.setConstant(0.02);
  H.velocity_min.setConstant(-0.02);
  H.soft_velocity = false;
  mpic::MpicSettings hs;  // no force-jump rejection
  hs.force_feedthrough = true;
  mpic::MPIC hard(mpic_test::paper_impedance(), H, hs);
  mpic::MpicInput hi = hard.make_input();
  mpic::MpicOutput ho = hard.make_output();
  hi.x0.head(6).setConstant(0.0199);
  hard.update(hi, ho);
  for (int k = 0; k < 200; ++k) {
    hi.t = k * 0.002;
    hi.x0.segment(12, 6).setConstant(k % 2 ? -400.0 : 0.0);
    hi.u_prev = ho.u;
    Tracker t;
    hard.update(hi, ho);
    allocs += t.count();
    if (ho.flags & mpic::kFlagFeedthroughWithheld) ++withheld;
  }
  EXPECT_EQ(allocs, 0);
  EXPECT_GT(withheld, 0);
  EXPECT_GT(ctrl.status_counts()[static_cast<int>(mpic::Status::kStaleInput)], 0u);
}

TEST(NoAlloc, TrackerSeesAllocations) {
  // The tracker must be able to fail: an allocation inside the tracked region is counted.
  g_allocs = 0;
  g_tracking = true;
  void* p = std::malloc(64);
  g_tracking = false;
  std::free(p);
  EXPECT_EQ(g_allocs.load(), 1);
}

#ifdef MPIC_WITH_QPOASES
TEST(NoAlloc, QpOasesBackendReport) {
  // qpOASES's hotstart is third-party code: report (not assert) what it allocates, which is
  // why it is a cross-checking backend and not the real-time default.
  mpic::MpicSettings s;
  s.backend = mpic::QpBackend::kQpOases;
  mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(true), s);
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  ctrl.update(in, out);
  g_allocs = 0;
  g_tracking = true;
  for (int k = 0; k < 100; ++k) {
    in.x0[2 * 6] = 5.0 * std::sin(0.1 * k);
    ctrl.update(in, out);
  }
  g_tracking = false;
  std::printf("[ info ] qpOASES backend: %ld allocations in 100 updates\n", g_allocs.load());
  SUCCEED();
}
#endif

TEST(NoAlloc, TimeBudgetCutAndShiftedPlan) {
  // The cut path (kTimeLimit: shifted plan or fallback) allocates nothing either; a StepClock
  // makes every solve run out of time after a few clock reads.
  mpic::Limits L = mpic_test::paper_limits(false);
  L.set_velocity_directions(mpic_test::planar_directions(8), Eigen::VectorXd::Constant(8, 0.05));
  for (int decouple : {0, -1}) {
    mpic::MpicSettings s;
    s.horizon = 20;
    s.max_solve_time = 3e-6;
    s.time_check_interval = 1;
    s.decouple = decouple;
    mpic::Limits Ld = L;
    if (decouple == -1) Ld = mpic_test::paper_limits(false);  // the split path
    mpic::MPIC ctrl(mpic_test::paper_impedance(), Ld, s);
    mpic::StepClock clock(1e-6);
    ctrl.set_clock(&clock);
    EXPECT_EQ(allocations_in_loop(ctrl, 500, 7, true), 0);
    EXPECT_GT(ctrl.status_counts()[static_cast<int>(mpic::Status::kTimeLimit)], 0u) << "decouple " << decouple;
  }
}

TEST(NoAlloc, InfeasibleHardRowsRelaxedQp) {
  // Hard position/velocity rows made infeasible by state jumps (moving out through p_x ≥ −6 mm):
  // the relaxed (soft) QP solved instead allocates nothing either.
  for (int decouple : {-1, 0}) {
    mpic::MpicSettings s;
    s.horizon = 10;
    s.decouple = decouple;
    mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(false), s);
    mpic::MpicInput in = ctrl.make_input();
    mpic::MpicOutput out = ctrl.make_output();
    const auto& A = ctrl.problem().model().A;
    const auto& B = ctrl.problem().model().B;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(18), xn(18), u = Eigen::VectorXd::Zero(6);
    in.x_ref.setZero();
    for (int k = 0; k < in.x_ref.rows(); ++k) in.x_ref(k, 6) = -0.03;
    ctrl.update(in, out);
    long allocs = 0, relaxed = 0;
    for (int k = 0; k < 900; ++k) {
      if (k % 300 == 100) {
        x[0] = -0.05;
        x[6] = -0.0058;
        u.setZero();
      }
      in.x0 = x;
      in.u_prev = u;
      {
        Tracker t;
        ctrl.update(in, out);
        allocs += t.count();
      }
      if (out.flags & mpic::kFlagRelaxedHard) ++relaxed;
      u = out.u;
      xn = A * x + B * u;
      x = xn;
    }
    EXPECT_EQ(allocs, 0) << "decouple " << decouple;
    EXPECT_GT(relaxed, 10) << "decouple " << decouple;
  }
}

TEST(NoAlloc, WrongSizesGiveInvalidInputWithoutAllocation) {
  // MPIC::update validates the sizes of its input and output: a wrong one gives kInvalidInput
  // with kFlagBadSize and (with a rightly sized output) the finite braking command on the last
  // valid state, without allocating and without reading past a vector's end.
  for (int decouple : {0, -1}) {
    mpic::MpicSettings s;
    s.horizon = 8;
    s.decouple = decouple;
    mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(false), s);
    const int m = ctrl.dim(), H = ctrl.horizon();
    mpic::MpicInput good = ctrl.make_input();
    mpic::MpicOutput out = ctrl.make_output();
    good.x0[0] = 0.01;  // moving: the braking command is not zero
    ASSERT_TRUE(mpic::is_solved(ctrl.update(good, out)));
    std::vector<mpic::MpicInput> bad(5, good);
    bad[0].x0 = Eigen::VectorXd::Zero(3 * m + 1);
    bad[1].u_prev = Eigen::VectorXd::Zero(m - 1);
    bad[2].x_ref = mpic::RowMatrixXd::Zero(H + 1, 3 * m);
    bad[3].u_ref = mpic::RowMatrixXd::Zero(H, m + 2);
    bad[4].x0.resize(0);
    for (size_t b = 0; b < bad.size(); ++b) {
      long allocs;
      mpic::Status st;
      {
        Tracker t;
        st = ctrl.update(bad[b], out);
        allocs = t.count();
      }
      EXPECT_EQ(allocs, 0) << "case " << b;
      EXPECT_EQ(st, mpic::Status::kInvalidInput) << "case " << b;
      EXPECT_TRUE(out.flags & mpic::kFlagBadSize) << "case " << b;
      EXPECT_TRUE(out.u.allFinite());
      EXPECT_EQ(out.u.size(), m);
      // braking on the last valid state: the command opposes the speed (x-axis)
      EXPECT_LT(out.u[0], 0.0) << "case " << b;
    }
    // a wrongly sized output: status and flags only, nothing resized
    mpic::MpicOutput small = ctrl.make_output();
    small.du.resize(m);
    {
      Tracker t;
      EXPECT_EQ(ctrl.update(good, small), mpic::Status::kInvalidInput);
      EXPECT_EQ(t.count(), 0);
    }
    EXPECT_TRUE(small.flags & mpic::kFlagBadSize);
    EXPECT_EQ(small.du.size(), m);
    // and the next valid update is solved again
    EXPECT_TRUE(mpic::is_solved(ctrl.update(good, out)));
    EXPECT_EQ(ctrl.status_counts()[static_cast<int>(mpic::Status::kInvalidInput)], 6u);
  }
}

TEST(NoAlloc, EveryWrongSizeOfUpdateIsCaught) {
  // Every vector and matrix argument of MPIC::update, each one entry too short and too long in
  // each of its dimensions: kInvalidInput with kFlagBadSize, no allocation, a finite command (or,
  // for a wrongly sized output, nothing resized).
  std::mt19937 rng(33);
  std::uniform_int_distribution<int> Hs(1, 12);
  for (int trial = 0; trial < 4; ++trial) {
    mpic::MpicSettings s;
    s.horizon = Hs(rng);
    s.decouple = trial % 2 ? -1 : 0;
    mpic::MPIC ctrl(mpic_test::paper_impedance(), mpic_test::paper_limits(trial >= 2), s);
    const int m = ctrl.dim(), H = ctrl.horizon();
    const mpic::MpicInput good = ctrl.make_input();
    const mpic::MpicOutput good_out = ctrl.make_output();
    std::vector<mpic::MpicInput> ins;
    std::vector<mpic::MpicOutput> outs;
    for (int d : {-1, 1}) {
      mpic::MpicInput b = good;
      b.x0 = Eigen::VectorXd::Zero(3 * m + d);
      ins.push_back(b);
      b = good;
      b.u_prev = Eigen::VectorXd::Zero(m + d);
      ins.push_back(b);
      b = good;
      b.x_ref = mpic::RowMatrixXd::Zero(H, 3 * m + d);
      ins.push_back(b);
      if (H + d >= 0) {
        b = good;
        b.x_ref = mpic::RowMatrixXd::Zero(H + d, 3 * m);
        ins.push_back(b);
        b = good;
        b.u_ref = mpic::RowMatrixXd::Zero(H + d, m);
        ins.push_back(b);
      }
      b = good;
      b.u_ref = mpic::RowMatrixXd::Zero(H, m + d);
      ins.push_back(b);
      mpic::MpicOutput o = good_out;
      o.u = Eigen::VectorXd::Zero(m + d);
      outs.push_back(o);
      o = good_out;
      o.du = Eigen::VectorXd::Zero(m * H + d);
      outs.push_back(o);
      o = good_out;
      o.x_pred = mpic::RowMatrixXd::Zero(H, 3 * m + d);
      outs.push_back(o);
      if (H + d >= 0) {
        o = good_out;
        o.x_pred = mpic::RowMatrixXd::Zero(H + d, 3 * m);
        outs.push_back(o);
      }
    }
    mpic::MpicOutput out = ctrl.make_output();
    for (size_t b = 0; b < ins.size(); ++b) {
      long allocs;
      mpic::Status st;
      {
        Tracker t;
        st = ctrl.update(ins[b], out);
        allocs = t.count();
      }
      EXPECT_EQ(allocs, 0) << "input case " << b;
      EXPECT_EQ(st, mpic::Status::kInvalidInput) << "input case " << b;
      EXPECT_TRUE(out.flags & mpic::kFlagBadSize) << "input case " << b;
      EXPECT_EQ(out.u.size(), m);
      EXPECT_TRUE(out.u.allFinite() && out.x_pred.allFinite());
    }
    for (size_t b = 0; b < outs.size(); ++b) {
      mpic::MpicOutput o = outs[b];
      const auto nu = o.u.size(), ndu = o.du.size(), r = o.x_pred.rows(), c = o.x_pred.cols();
      long allocs;
      mpic::Status st;
      {
        Tracker t;
        st = ctrl.update(good, o);
        allocs = t.count();
      }
      EXPECT_EQ(allocs, 0) << "output case " << b;
      EXPECT_EQ(st, mpic::Status::kInvalidInput) << "output case " << b;
      EXPECT_TRUE(o.flags & mpic::kFlagBadSize) << "output case " << b;
      EXPECT_EQ(o.u.size(), nu);
      EXPECT_EQ(o.du.size(), ndu);
      EXPECT_EQ(o.x_pred.rows(), r);
      EXPECT_EQ(o.x_pred.cols(), c);
    }
    EXPECT_TRUE(mpic::is_solved(ctrl.update(good, out)));
  }
}

TEST(NoAlloc, ImpedanceControllerChecksSizes) {
  // ImpedanceController::update: the impedance law of eq. 6 written out per axis (diagonal
  // M_v, D_v, K_v) is the oracle for valid input; wrong sizes and non-finite results give
  // kInvalidInput with u = 0, without allocation.
  const mpic::Impedance imp = mpic_test::paper_impedance();
  mpic::ImpedanceController ic(imp);
  const int m = ic.dim();
  std::mt19937 rng(7);
  std::normal_distribution<double> N(0.0, 1.0);
  Eigen::VectorXd x(3 * m), xr(3 * m), ur(m), u(m);
  for (int i = 0; i < 3 * m; ++i) x[i] = N(rng), xr[i] = N(rng);
  for (int i = 0; i < m; ++i) ur[i] = N(rng);
  for (int i = 2 * m; i < 3 * m; ++i) xr[i] = 0.0;
  {
    Tracker t;
    EXPECT_EQ(ic.update(x, xr, ur, u), mpic::Status::kOptimal);
    EXPECT_EQ(t.count(), 0);
  }
  for (int i = 0; i < m; ++i) {
    const double M = imp.mass()(i, i), D = imp.damping()(i, i), K = imp.stiffness()(i, i);
    const double law = ur[i] + (D * (xr[i] - x[i]) + K * (xr[m + i] - x[m + i]) - x[2 * m + i]) / M;
    EXPECT_NEAR(u[i], law, 1e-12 * (1.0 + std::abs(law))) << "axis " << i;
  }
  Eigen::VectorXd x_long = Eigen::VectorXd::Zero(3 * m + 1), ur_short = Eigen::VectorXd::Zero(m - 1);
  Eigen::VectorXd u_long = Eigen::VectorXd::Constant(m + 1, 7.0);
  {
    Tracker t;
    u.setConstant(7.0);
    EXPECT_EQ(ic.update(x_long, xr, ur, u), mpic::Status::kInvalidInput);
    EXPECT_TRUE(u.isZero(0.0));
    u.setConstant(7.0);
    EXPECT_EQ(ic.update(x, x_long, ur, u), mpic::Status::kInvalidInput);
    EXPECT_TRUE(u.isZero(0.0));
    u.setConstant(7.0);
    EXPECT_EQ(ic.update(x, xr, ur_short, u), mpic::Status::kInvalidInput);
    EXPECT_TRUE(u.isZero(0.0));
    EXPECT_EQ(ic.update(x, xr, ur, u_long), mpic::Status::kInvalidInput);
    EXPECT_TRUE((u_long.array() == 7.0).all());  // not written
    x[1] = std::numeric_limits<double>::quiet_NaN();
    EXPECT_EQ(ic.update(x, xr, ur, u), mpic::Status::kInvalidInput);
    EXPECT_TRUE(u.isZero(0.0));
    EXPECT_EQ(t.count(), 0);
  }
}
