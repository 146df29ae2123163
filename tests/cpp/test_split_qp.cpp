// SplitQp (src/control/split_qp.cpp) against oracles that do not split: with diagonal M_v, D_v,
// K_v, R and per-axis limits (and direction rows on some of the axes) the QP of eq. 23 separates
// into one QP per group of axes, so the split plan must be the minimizer of the full QP. Oracles:
// the full QP (P, q, G and bounds of the condensed problem) solved as one problem, by qpOASES
// when it is built and by a cold DualActiveSetSolver on the full matrices; and, on tiny sizes,
// the full QP by brute-force enumeration of its active sets.
#include "common.hpp"

#include "control/qp_strategy.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

struct FullQp {
  MatrixXd P, G;
  VectorXd q, lb, ub, lbA, ubA;
  double J(const VectorXd& z) const { return 0.5 * z.dot(P * z) + q.dot(z); }
  // largest violation of a bound or row by z
  double violation(const VectorXd& z) const {
    double v = std::max((z - ub).maxCoeff(), (lb - z).maxCoeff());
    if (G.rows() > 0) {
      const VectorXd g = G * z;
      v = std::max(v, std::max((g - ubA).maxCoeff(), (lbA - g).maxCoeff()));
    }
    return v;
  }
};

FullQp full_qp(const mpic::CondensedProblem& p, const mpic::MpicInput& in) {
  FullQp f;
  f.P = p.P();
  f.G = p.G();
  VectorXd c(p.n_du());
  f.q.resize(p.n_var());
  f.lb.resize(p.n_var());
  f.ub.resize(p.n_var());
  f.lbA.resize(p.n_rows());
  f.ubA.resize(p.n_rows());
  p.residual_offset(in.x0, in.u_prev, in.x_ref, in.u_ref, c);
  p.linear_term(c, f.q);
  p.bounds(in.x0, in.u_prev, f.lb, f.ub, f.lbA, f.ubA);
  return f;
}

// The minimizer of a tiny QP by enumeration: every set of at most n active bounds and rows, each
// on its lower or upper side, with the equality-constrained minimizer from its KKT system; the
// optimum is the primal-feasible one of least cost (a strictly convex QP's minimizer is the
// minimizer on the face of its active set).
struct Enumeration {
  const FullQp& f;
  int n, nc;
  std::vector<int> idx, side;
  double best_j = std::numeric_limits<double>::infinity();
  VectorXd best;

  double bound(int c, int sd) const {
    if (c < n) return sd < 0 ? f.lb[c] : f.ub[c];
    return sd < 0 ? f.lbA[c - n] : f.ubA[c - n];
  }
  void face() {
    const int k = static_cast<int>(idx.size());
    MatrixXd K = MatrixXd::Zero(n + k, n + k);
    VectorXd rhs = VectorXd::Zero(n + k);
    K.topLeftCorner(n, n) = f.P;
    rhs.head(n) = -f.q;
    for (int a = 0; a < k; ++a) {
      const int c = idx[a];
      VectorXd nrm = VectorXd::Zero(n);
      if (c < n)
        nrm[c] = 1.0;
      else
        nrm = f.G.row(c - n).transpose();
      K.block(n + a, 0, 1, n) = nrm.transpose();
      K.block(0, n + a, n, 1) = nrm;
      rhs[n + a] = bound(c, side[a]);
    }
    Eigen::FullPivLU<MatrixXd> lu(K);
    if (lu.rank() < n + k) return;
    const VectorXd z = lu.solve(rhs).head(n);
    if (f.violation(z) <= 1e-9 && f.J(z) < best_j) {
      best_j = f.J(z);
      best = z;
    }
  }
  void run(int from) {
    face();
    if (static_cast<int>(idx.size()) == n) return;
    for (int c = from; c < nc; ++c)
      for (int sd : {-1, 1}) {
        if (!std::isfinite(bound(c, sd))) continue;
        idx.push_back(c);
        side.push_back(sd);
        run(c + 1);
        idx.pop_back();
        side.pop_back();
      }
  }
};

bool brute_force(const FullQp& f, VectorXd& best) {
  Enumeration e{f, static_cast<int>(f.P.rows()), static_cast<int>(f.P.rows() + f.G.rows()), {}, {}};
  e.run(0);
  best = e.best;
  return std::isfinite(e.best_j);
}

mpic::Impedance random_diagonal_impedance(int m, std::mt19937& rng) {
  std::uniform_real_distribution<double> Mv(1.0, 6.0), Dv(20.0, 90.0), Kv(50.0, 600.0);
  VectorXd M(m), D(m), K(m);
  for (int i = 0; i < m; ++i) {
    M[i] = Mv(rng);
    D[i] = Dv(rng);
    K[i] = Kv(rng);
  }
  return mpic::Impedance::diagonal(M, D, K);
}

// Random hard per-axis limits (Δu box, velocity, position, acceleration; some infinite) and,
// with dirs, a hard speed polytope on the first three axes.
mpic::Limits random_limits(int m, bool dirs, std::mt19937& rng) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  mpic::Limits L(m);
  for (int i = 0; i < m; ++i) {
    L.delta_u_min[i] = -(0.05 + 0.3 * U(rng));
    L.delta_u_max[i] = 0.05 + 0.3 * U(rng);
    if (U(rng) < 0.7) L.velocity_max[i] = 0.02 + 0.1 * U(rng);
    if (U(rng) < 0.5) L.velocity_min[i] = -(0.02 + 0.1 * U(rng));
    if (U(rng) < 0.5) L.position_min[i] = -(0.002 + 0.02 * U(rng));
    if (U(rng) < 0.4) L.acceleration_min[i] = -(0.5 + 2.0 * U(rng));
  }
  L.soft_position = false;
  L.soft_velocity = false;
  if (dirs) {
    const int nd = 6;
    MatrixXd d = MatrixXd::Zero(nd, m);
    for (int j = 0; j < nd; ++j) {
      const double a = 2.0 * M_PI * j / nd, e = 0.4 * (U(rng) - 0.5);
      d(j, 0) = std::cos(a) * std::cos(e);
      d(j, 1) = std::sin(a) * std::cos(e);
      d(j, 2) = std::sin(e);
    }
    L.set_velocity_directions(d, VectorXd::Constant(nd, 0.05 + 0.05 * U(rng)));
  }
  return L;
}

// A state inside the limits and a reference that pulls against them.
void random_step(int m, int H, double dt, std::mt19937& rng, mpic::MpicInput& in) {
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int i = 0; i < m; ++i) {
    in.x0[i] = 0.01 * U(rng);
    in.x0[m + i] = 0.002 * U(rng);
    in.x0[2 * m + i] = 10.0 * U(rng);
    in.u_prev[i] = 0.05 * U(rng);
  }
  const double w = 4.0 + 4.0 * (U(rng) + 1.0), ph = 3.0 * U(rng), amp = 0.05 * (1.5 + U(rng));
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < m; ++i) {
      const double tj = ph + w * j * dt + 1.3 * i;
      in.x_ref(j, i) = amp * w * std::cos(tj);
      in.x_ref(j, m + i) = amp * std::sin(tj);
      in.u_ref(j, i) = -amp * w * w * std::sin(tj);
    }
}

struct Setup {
  mpic::Impedance imp;
  mpic::Limits lim;
  mpic::MpicSettings s;
};

// One seeded case: the split strategy's plan against the oracles on `steps` random steps.
void check_case(int m, int H, bool dirs, unsigned seed, bool tiny) {
  std::mt19937 rng(seed);
  Setup c{random_diagonal_impedance(m, rng), random_limits(m, dirs, rng), mpic::MpicSettings{}};
  c.s.dt = 0.002;
  c.s.horizon = H;
  c.s.decouple = 1;
  if (tiny) c.s.lookahead_steps = 0;
  const mpic::CondensedProblem p = mpic::detail::make_problem(c.imp, c.lim, c.s);
  ASSERT_EQ(p.n_slack(), 0);
  mpic::MpicSettings s = c.s;
  std::unique_ptr<mpic::detail::QpStrategy> split = mpic::detail::make_qp_strategy(p, c.imp, c.lim, s);
  ASSERT_NE(split->split(), nullptr);
  const auto& groups = split->split()->groups();
  EXPECT_EQ(static_cast<int>(groups.size()), dirs ? m - 2 : m);  // x, y, z together with the polytope
  mpic::MPIC sizes(c.imp, c.lim, c.s);
  mpic::MpicInput in = sizes.make_input();
  mpic::MpicOutput out = sizes.make_output();

  std::unique_ptr<mpic::QpSolver> das = mpic::make_qp_solver(mpic::QpBackend::kDualActiveSet);
  mpic::QpSettings qs;
  qs.max_iterations = 10000;
  das->setup(p.P(), p.G(), qs);
#ifdef MPIC_WITH_QPOASES
  std::unique_ptr<mpic::QpSolver> qpo = mpic::make_qp_solver(mpic::QpBackend::kQpOases);
  qpo->setup(p.P(), p.G(), qs);
#endif
  int compared = 0, active = 0;
  for (int step = 0; step < (tiny ? 25 : 40); ++step) {
    random_step(m, H, c.s.dt, rng, in);
    mpic::detail::StepReport rep;
    const mpic::Status st = split->solve(p, in.x0, in, out, rep);
    const FullQp f = full_qp(p, in);
    VectorXd z(p.n_var()), y(p.n_var() + p.n_rows());
    das->reset();
    const mpic::QpResult r = das->solve(f.q, f.lb, f.ub, f.lbA, f.ubA, z, y);
    if (r.status == mpic::QpStatus::kInfeasible) {
      EXPECT_NE(st, mpic::Status::kOptimal) << "step " << step << ": the full QP is infeasible";
      continue;
    }
    ASSERT_EQ(r.status, mpic::QpStatus::kOptimal) << "step " << step;
    ASSERT_EQ(st, mpic::Status::kOptimal) << "step " << step << ": the full QP solves, the split one did not";
    EXPECT_FALSE(rep.fell_back || rep.shifted || rep.relaxed) << "step " << step;
    const double scale = 1.0 + z.cwiseAbs().maxCoeff();
    EXPECT_LE((out.du - z.head(p.n_du())).cwiseAbs().maxCoeff(), 1e-8 * scale) << "step " << step;
    EXPECT_LE(f.violation(out.du), 1e-8) << "step " << step;
    EXPECT_LE(f.J(out.du), f.J(z) + 1e-9 * (1.0 + std::abs(f.J(z)))) << "step " << step;
    for (int i = 0; i < m; ++i) EXPECT_DOUBLE_EQ(out.u[i], in.u_prev[i] + out.du[i]);
#ifdef MPIC_WITH_QPOASES
    VectorXd zq(p.n_var()), yq(p.n_var() + p.n_rows());
    qpo->reset();
    if (qpo->solve(f.q, f.lb, f.ub, f.lbA, f.ubA, zq, yq).status == mpic::QpStatus::kOptimal)
      EXPECT_LE((out.du - zq.head(p.n_du())).cwiseAbs().maxCoeff(), 1e-6 * scale) << "step " << step << " (qpOASES)";
#endif
    if (tiny) {
      VectorXd zb;
      ASSERT_TRUE(brute_force(f, zb)) << "step " << step;
      EXPECT_LE((out.du - zb).cwiseAbs().maxCoeff(), 1e-8 * scale) << "step " << step << " (enumeration)";
    }
    active += r.n_active > 0;
    ++compared;
  }
  EXPECT_GE(compared, tiny ? 15 : 25) << "too few feasible steps";
  EXPECT_GE(active, compared / 4) << "too few steps with active constraints: the limits went untested";
}

}  // namespace

TEST(SplitQp, EqualsTheFullQpOnPerAxisLimits) {
  for (unsigned seed = 1; seed <= 4; ++seed) check_case(6, 8, false, seed, false);
}

TEST(SplitQp, EqualsTheFullQpWithASpeedPolytopeGroup) {
  for (unsigned seed = 11; seed <= 14; ++seed) check_case(6, 8, true, seed, false);
}

TEST(SplitQp, EqualsTheEnumeratedQpOnTinySizes) {
  for (unsigned seed = 21; seed <= 26; ++seed) check_case(2, 2, false, seed, true);
}
