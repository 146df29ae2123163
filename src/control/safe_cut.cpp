// mpic: the first-stage safety QP of a step cut by the time budget (docs/theory.md 8.10).
#include "safe_cut.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mpic {
namespace detail {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {
constexpr double kInfD = std::numeric_limits<double>::infinity();
// phases 2, 3: the bound on the excess of the minimized largest violation [Δu units]
constexpr double kExcessTarget = 1e-7;
// the iteration cap of each safety QP: this times its variables plus its rows
constexpr int kCapFactor = 2;
}  // namespace

SafeCut::SafeCut(const CondensedProblem& p, const MpicSettings& s) {
  const Limits& L = p.limits();
  m_ = p.m();
  dt_ = s.dt;
  w1_ = s.soft_penalty_linear;
  R_ = p.R();
  dirs_ = L.velocity_directions;
  // the full problem's last predicted stage H + L (the look-ahead of eq. 25's rows)
  int last = p.horizon();
  for (const auto& r : p.rows())
    if (r.kind != RowKind::kAcceleration) last = std::max(last, r.step);
  horizon_ = p.horizon();
  stages_ = {1};
  for (int k = 2; k < last; k *= 2) stages_.push_back(k);
  if (last >= 2) stages_.push_back(last);
  const bool soft_v = L.soft_velocity, soft_p = L.soft_position;
  for (int si = 0; si < static_cast<int>(stages_.size()); ++si) {
    const int k = stages_[si];
    for (int i = 0; i < m_; ++i) {
      if (std::isfinite(L.velocity_min[i])) rows_.push_back({kVel, i, k, +1, !soft_v, 1.0, si});
      if (std::isfinite(L.velocity_max[i])) rows_.push_back({kVel, i, k, -1, !soft_v, 1.0, si});
    }
    for (int i = 0; i < m_; ++i) {
      if (std::isfinite(L.position_min[i])) rows_.push_back({kPos, i, k, +1, !soft_p, 1.0, si});
      if (std::isfinite(L.position_max[i])) rows_.push_back({kPos, i, k, -1, !soft_p, 1.0, si});
    }
    for (Eigen::Index j = 0; j < dirs_.rows(); ++j) {
      const double nrm = dirs_.row(j).norm();
      if (nrm > 0.0 && std::isfinite(L.velocity_direction_max[j]))
        rows_.push_back({kDir, static_cast<int>(j), k, -1, !soft_v, nrm, si});
    }
    if (k == 1) n1_ = static_cast<int>(rows_.size());
  }
  st1_.setZero(stages_.size(), m_);
  st2_.setZero(stages_.size(), m_);
  tj_.setZero(m_);
  a1_.setZero(m_);
  a2_.setZero(m_);
  const int nr = static_cast<int>(rows_.size()), m = m_;
  // each row's Δu₀ part has unit norm: e_i, or d_j/‖d_j‖
  auto coef = [&](const Row& r, MatrixXd& G, int row) {
    if (r.kind == kDir)
      G.row(row).head(m) = dirs_.row(r.index) / r.dnorm;
    else
      G(row, r.index) = 1.0;
  };
  // phase 1: [Δu₀; σ_1..σ_F]: one slack per bound (face j, or axis, kind and side) relaxes that
  // bound on the later stages (lower rows + σ, upper rows − σ), so that a bound the tail cannot
  // keep does not free the others (one slack for all of them would)
  nf_ = 0;
  for (int r = n1_; r < nr; ++r) {
    Row& row = rows_[r];
    row.member = -1;
    for (int q = n1_; q < r; ++q)
      if (rows_[q].kind == row.kind && rows_[q].index == row.index && rows_[q].side == row.side)
        row.member = rows_[q].member;
    if (row.member < 0) row.member = nf_++;
  }
  // A bound's rows at the later stages have the same Δu₀ part (unit norm) and the same slack:
  // only the tightest one at the step can be active, so phase 1 carries one row per bound (row
  // n1_ + f for slack f), whose bound is the tightest over the stages (command()). The QP is the
  // same; its rows are n1_ + nf_ instead of n1_ + nf_ · (stages − 1).
  const int nq = n1_ + nf_;
  MatrixXd Ga = MatrixXd::Zero(nq, m + std::max(nf_, 1));
  for (int r = 0; r < nr; ++r) {
    const int q = r < n1_ ? r : n1_ + rows_[r].member;
    coef(rows_[r], Ga, q);
    if (r >= n1_) Ga(q, m + rows_[r].member) = rows_[r].side > 0 ? 1.0 : -1.0;
  }
  const int na = m + std::max(nf_, 1);
  speed_.assign(std::max(nf_, 1), 0);
  for (int r = n1_; r < nr; ++r)
    if (rows_[r].hard || (s.soft_speed_first && rows_[r].kind != kPos)) speed_[rows_[r].member] = 1;
  r_norm1_ = 0.0;
  for (int c = 0; c < m; ++c) r_norm1_ = std::max(r_norm1_, R_.col(c).cwiseAbs().sum());
  // phases 2, 3: [Δu₀; σ_s; σ_h] on the first-stage rows
  MatrixXd Gb = MatrixXd::Zero(n1_, m + 2);
  for (int r = 0; r < n1_; ++r) {
    coef(rows_[r], Gb, r);
    Gb(r, rows_[r].hard ? m + 1 : m) = rows_[r].side > 0 ? 1.0 : -1.0;
  }
  // W: the penalty on the largest violation of phases 2, 3, large enough that the cost's pull
  // to the target moves it by at most kExcessTarget (excess_bound())
  double D2 = 0.0;
  for (int i = 0; i < m; ++i) {
    const double w = L.delta_u_max[i] - L.delta_u_min[i];
    D2 += w * w;
  }
  const double lmax = Eigen::SelfAdjointEigenSolver<MatrixXd>(R_).eigenvalues().maxCoeff();
  const bool bounded = std::isfinite(D2);
  big_ = bounded ? std::min(1e10, std::max(1e3, lmax * D2 / (2.0 * kExcessTarget))) : 1e8;
  excess_bound_ = bounded ? lmax * D2 / (2.0 * big_) : kInfD;
  MatrixXd Pa = MatrixXd::Zero(na, na), Pb = MatrixXd::Zero(m + 2, m + 2);
  Pa.topLeftCorner(m, m) = R_;
  for (int f = m; f < na; ++f) Pa(f, f) = s.soft_penalty_quadratic;
  Pb.topLeftCorner(m, m) = R_;
  Pb(m, m) = Pb(m + 1, m + 1) = big_;
  // Iteration caps, which bound the cut's cost (each iteration adds or drops one row; the
  // dual active-set method's iterations stay below a few times the variables plus the rows on
  // these problems). Phase 1 stopped by its cap takes the least violation's command, which
  // keeps the same first-stage rows (without the later stages' look-ahead).
  QpSettings qa, qb;
  qa.max_iterations = kCapFactor * (na + nq);
  qb.max_iterations = std::max(2 * kCapFactor * (m + 2 + n1_), 20);
  keep_.setup(Pa, Ga, qa);
  least_.setup(Pb, Gb, qb);
  max_iterations_ = 2 * qb.max_iterations + 2 * qa.max_iterations;
  target_.setZero(m);
  qa_.setZero(na);
  lba_.setZero(na);
  uba_.setZero(na);
  za_.setZero(na);
  qb_.setZero(m + 2);
  lbb_.setZero(m + 2);
  ubb_.setZero(m + 2);
  zb_.setZero(m + 2);
  rla_.setZero(nq);
  rua_.setZero(nq);
  rlb_.setZero(n1_);
  rub_.setZero(n1_);
  y_.resize(0);
}

// The trajectory from x₀ = [v₀; p₀; f] with u_j = u₀ + T_j, u₀ = u₋₁ + Δu₀ (eq. 13, exact ZOH of
// the double integrator): v_k = v₀ + k T_s u₀ + T_s Σ_{j<k} T_j and
// p_k = p₀ + k T_s v₀ + ½ (k T_s)² u₀ + T_s² Σ_{j<k} (k − j − ½) T_j. A row's bound b on v_k, p_k or
// d_jᵀ v_k, divided by its sensitivity to Δu₀, is a bound on the row's Δu-unit value.
double SafeCut::rhs(const Row& r, int s, const Limits& L, const VectorXd& x0, const VectorXd& u_prev,
                    double dt) const noexcept {
  const int m = m_, i = r.index;
  const double tk = r.stage * dt;
  switch (r.kind) {
    case kVel: {
      const double b = r.side > 0 ? L.velocity_min[i] : L.velocity_max[i];
      return (b - x0[i] - dt * st1_(s, i)) / tk - u_prev[i];
    }
    case kPos: {
      const double b = r.side > 0 ? L.position_min[i] : L.position_max[i];
      return (b - x0[m + i] - tk * x0[i] - dt * dt * st2_(s, i)) / (0.5 * tk * tk) - u_prev[i];
    }
    default: {
      double dv = 0.0, du = 0.0;
      for (int a = 0; a < m; ++a) {
        dv += dirs_(i, a) * (x0[a] + dt * st1_(s, a));
        du += dirs_(i, a) * u_prev[a];
      }
      return (L.velocity_direction_max[i] - dv) / (tk * r.dnorm) - du / r.dnorm;
    }
  }
}

int SafeCut::command(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, const VectorXd* plan,
                     int age, VectorXd& du0) noexcept {
  const int m = m_, nr = static_cast<int>(rows_.size());
  const int H = horizon_;
  if (plan && (plan->size() != m * H || age < 1 || age >= H || !plan->allFinite())) plan = nullptr;
  const Limits& L = p.limits();
  iterations_ = 0;
  // the Δu box on Δu₀ and the acceleration bounds on u₀ = u₋₁ + Δu₀: the variable bounds
  for (int i = 0; i < m; ++i) {
    const double lo = std::max(L.delta_u_min[i], L.acceleration_min[i] - in.u_prev[i]);
    const double hi = std::min(L.delta_u_max[i], L.acceleration_max[i] - in.u_prev[i]);
    if (!(lo <= hi)) return 0;  // no Δu₀ at all: the full QP has none either
    lba_[i] = lbb_[i] = lo;
    uba_[i] = ubb_[i] = hi;
  }
  // the tail's sums at the stages of the rows: T_j = Σ_{1≤i≤j} Δu_{age+i} of the plan (zero past
  // its end), A1 = Σ_{j<k} T_j, A2 = Σ_{j<k} (j + ½) T_j, so Σ_{j<k} (k − j − ½) T_j = k A1 − A2
  tj_.setZero();
  a1_.setZero();
  a2_.setZero();
  for (int s = 0, j = 0; s < static_cast<int>(stages_.size()); ++s) {
    const int k = stages_[s];
    for (; j < k; ++j) {
      if (plan && j >= 1 && age + j < H) tj_ += plan->segment((age + j) * m, m);
      a1_ += tj_;
      a2_ += (j + 0.5) * tj_;
    }
    st1_.row(s) = a1_.transpose();
    st2_.row(s) = (k * a1_ - a2_).transpose();
  }
  if (plan) {  // the target: the plan's own move at this step, Δu_age
    for (int i = 0; i < m; ++i) target_[i] = (*plan)[age * m + i];
  } else {     // the IC law (eq. 6) on the step's data, u_IC = u^r₀ + K (x^r₀ − x₀), as Δu₀
    const MatrixXd& K = p.K();
    const int n = 3 * m;
    for (int i = 0; i < m; ++i) {
      double t = in.u_ref(0, i);
      for (int j = 0; j < n; ++j) t += K(i, j) * (in.x_ref(0, j) - x0[j]);
      target_[i] = t - in.u_prev[i];
    }
  }
  for (int i = 0; i < m; ++i) {
    double g = 0.0;
    for (int j = 0; j < m; ++j) g -= R_(i, j) * target_[j];
    qa_[i] = g;
  }
  // the speed bounds' slacks (and those of the full QP's hard rows) weighed by w₁' = max(w₁, κ (‖q‖₁ + ‖R‖₁ ‖b‖₁)), κ = 10 (b: the
  // box's largest |Δu₀|), above the cost's gradient anywhere in the box, as in the full QP
  // (docs/theory.md 8.1): the later stages' speed rows are relaxed only where they cannot hold
  double w1s = w1_;
  {
    double qn = 0.0, bn = 0.0;
    for (int i = 0; i < m; ++i) {
      qn += std::abs(qa_[i]);
      bn += std::max(std::abs(lba_[i]), std::abs(uba_[i]));
    }
    const double w = 10.0 * (qn + r_norm1_ * bn);
    if (std::isfinite(w)) w1s = std::max(w1_, w);
  }
  for (int f = m; f < qa_.size(); ++f) {
    qa_[f] = speed_[f - m] ? w1s : w1_;
    lba_[f] = 0.0;
    uba_[f] = kInfD;
  }
  for (int r = 0; r < n1_; ++r) {
    const double b = rhs(rows_[r], rows_[r].si, L, x0, in.u_prev, dt_);
    rla_[r] = rows_[r].side > 0 ? b : -kInfD;
    rua_[r] = rows_[r].side > 0 ? kInfD : b;
  }
  for (int f = 0; f < nf_; ++f) {
    rla_[n1_ + f] = -kInfD;
    rua_[n1_ + f] = kInfD;
  }
  for (int r = n1_; r < nr; ++r) {  // each bound's tightest later stage
    const double b = rhs(rows_[r], rows_[r].si, L, x0, in.u_prev, dt_);
    const int q = n1_ + rows_[r].member;
    if (rows_[r].side > 0)
      rla_[q] = std::max(rla_[q], b);
    else
      rua_[q] = std::min(rua_[q], b);
  }
  auto take = [&](const VectorXd& z) {
    bool ok = true;
    for (int i = 0; i < m; ++i) {
      du0[i] = std::min(std::max(z[i], lba_[i]), uba_[i]);  // exactly in the box
      ok &= std::isfinite(du0[i]);
    }
    return ok;
  };
  // First the least largest violation of the first-stage rows (the small QP: those rows only),
  // the soft ones with the hard ones held (σ_h = 0; phase 2); the pull of the cost is to the
  // target clamped to the box (which bounds the excess, excess_bound()). It tells whether every
  // first-stage row can hold, without phase 1 having to find out by failing.
  for (int i = 0; i < m; ++i) {
    const double t = std::min(std::max(target_[i], lbb_[i]), ubb_[i]);
    zb_[i] = t;  // (scratch)
  }
  for (int i = 0; i < m; ++i) {
    double g = 0.0;
    for (int j = 0; j < m; ++j) g -= R_(i, j) * zb_[j];
    qb_[i] = g;
  }
  qb_[m] = qb_[m + 1] = big_;
  lbb_[m] = lbb_[m + 1] = 0.0;
  ubb_[m] = kInfD;
  ubb_[m + 1] = 0.0;
  for (int r = 0; r < n1_; ++r) {
    rlb_[r] = rla_[r];
    rub_[r] = rua_[r];
  }
  QpResult res = least_.solve(qb_, lbb_, ubb_, rlb_, rub_, zb_, y_);
  iterations_ += res.iterations;
  int phase = 2;
  if (res.status == QpStatus::kInfeasible) {
    // phase 3: the hard first-stage rows cannot hold either: both largest violations minimized
    ubb_[m + 1] = kInfD;
    res = least_.solve(qb_, lbb_, ubb_, rlb_, rub_, zb_, y_);
    iterations_ += res.iterations;
    phase = 3;
  }
  if (res.status != QpStatus::kOptimal || !take(zb_)) return 0;  // du0: the least violation
  const double ss = std::max(0.0, zb_[m]), sh = std::max(0.0, zb_[m + 1]);
  if (phase == 2 && ss <= excess_bound_) {
    // phase 1: every first-stage row can hold (to the excess bound): all of them hard
    res = keep_.solve(qa_, lba_, uba_, rla_, rua_, za_, y_);
    iterations_ += res.iterations;
    if (res.status == QpStatus::kOptimal && take(za_)) return 1;
    take(zb_);
    // stopped by its cap: the least violation's command keeps the first-stage rows as well
    if (res.status == QpStatus::kIterationLimit) return 1;
  }
  // Phase 1 with the first-stage rows widened by the violations reached (σ_s on the soft rows,
  // σ_h on the hard ones, plus round-off): the same largest violations, and among those
  // commands the one that sees the braking of the later stages (the least violation alone lets
  // the state slide along a violated face). Its command is taken when it solves.
  for (int r = 0; r < n1_; ++r) {
    const double w = rows_[r].hard ? sh : ss;
    const double e = w + 1e-9 * (1.0 + w);
    if (rows_[r].side > 0)
      rla_[r] -= e;
    else
      rua_[r] += e;
  }
  res = keep_.solve(qa_, lba_, uba_, rla_, rua_, za_, y_);
  iterations_ += res.iterations;
  if (res.status == QpStatus::kOptimal) {
    bool ok = true;
    for (int i = 0; i < m; ++i) ok &= std::isfinite(za_[i]);
    if (ok) take(za_);
  }
  return phase;
}

}  // namespace detail
}  // namespace mpic
