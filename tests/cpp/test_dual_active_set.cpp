// The dual active-set solver against the KKT conditions and against qpOASES on random QPs, its
// warm start, wrong sizes, deadline and the two factorizations.
#include <gtest/gtest.h>

#include <random>

#include "common.hpp"
#include "control/hard_first.hpp"
#include "random_qp.hpp"

using namespace mpic_test;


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
