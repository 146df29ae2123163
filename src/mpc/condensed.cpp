#include "mpic/condensed.hpp"

#include <algorithm>
#include <cmath>

#include "condensed_caches.hpp"
#include "qp/dense_kernels.hpp"
#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// The prediction of eq. 13 extended by L look-ahead stages H+1..H+L with the last planned input
// held (Δu_k = 0 for k ≥ H), and the stages whose states are bounded.
struct ExtendedPrediction {
  MatrixXd Sx, Su, Sdu;          // 3m(H+L+1) × (3m, m, mH)
  std::vector<int> state_steps;  // 1..H, then every stride-th look-ahead stage
};

ExtendedPrediction extend_prediction(const DiscreteModel& model, const MatrixXd& Sx, const MatrixXd& Su,
                                     const MatrixXd& Sdu, const MatrixXd& T, int m, int H, int L) {
  const MatrixXd& A = model.A;
  const MatrixXd& B = model.B;
  const int n = 3 * m, nu = m * H, Hc = H + L;
  ExtendedPrediction e;
  e.Sx = MatrixXd::Zero(n * (Hc + 1), n);
  e.Su = MatrixXd::Zero(n * (Hc + 1), m);
  e.Sdu = MatrixXd::Zero(n * (Hc + 1), nu);
  e.Sx.topRows(n * (H + 1)) = Sx;
  e.Su.topRows(n * (H + 1)) = Su;
  e.Sdu.topRows(n * (H + 1)) = Sdu;
  for (int k = H; k < Hc; ++k) {
    e.Sx.middleRows((k + 1) * n, n) = A * e.Sx.middleRows(k * n, n);
    e.Su.middleRows((k + 1) * n, n) = A * e.Su.middleRows(k * n, n) + B;
    e.Sdu.middleRows((k + 1) * n, n) = A * e.Sdu.middleRows(k * n, n) + B * T.middleRows((H - 1) * m, m);
  }
  const int stride = std::max(1, (L + 7) / 8);  // at most ~8 look-ahead rows per bound
  for (int k = 1; k <= H; ++k) e.state_steps.push_back(k);
  for (int k = H + stride; k <= Hc; k += stride) e.state_steps.push_back(k);
  return e;
}

// One physical row y = a·Δu + ox·x0 + ou·u_{−1}, bounded by lo/hi.
struct PendingRow {
  ConstraintRow row;
  VectorXd a, ox, ou;
  double lo, hi;
};

// The rows of eq. 25 in their order: velocity and position bounds per axis (soft families: one
// slack each, numbered in ns), the input bounds, the direction-speed rows.
std::vector<PendingRow> collect_rows(const Limits& lim, const ExtendedPrediction& e, const MatrixXd& T, int m, int H,
                                     double dt, int& ns) {
  const int n = 3 * m;
  std::vector<PendingRow> pend;
  const VectorXd zero_n = VectorXd::Zero(n);
  // One physical row y = a·Δu + ox·x0 + ou·u_{−1}, bounded by lo/hi;
  // s1 = ∂y_1/∂Δu_0 of the family is the slack unit (see below).
  auto add = [&](RowKind kind, int axis, int step, int slack, const VectorXd& a, const VectorXd& ox,
                 const VectorXd& ou, double lo, double hi, double s1) {
    const double nrm = a.norm();
    if (!(nrm > 0.0)) return;  // does not depend on Δu (cannot happen for the families below)
    ConstraintRow cr{kind, axis, step, slack, 0, 1.0 / nrm, s1};
    auto push = [&](int side) {
      cr.side = side;
      pend.push_back({cr, a, ox, ou, lo, hi});
    };
    if (slack < 0) {
      push(0);
    } else {
      if (std::isfinite(lo)) push(+1);
      if (std::isfinite(hi)) push(-1);
    }
  };
  // box bounds on predicted velocity and position
  struct Fam {
    RowKind kind;
    const VectorXd* lo;
    const VectorXd* hi;
    bool soft;
    int offset;
    double s1;
  };
  const Fam fams[2] = {{RowKind::kVelocity, &lim.velocity_min, &lim.velocity_max, lim.soft_velocity, 0, dt},
                       {RowKind::kPosition, &lim.position_min, &lim.position_max, lim.soft_position, m, 0.5 * dt * dt}};
  for (const Fam& f : fams)
    for (int i = 0; i < m; ++i) {
      const double lo = (*f.lo)[i], hi = (*f.hi)[i];
      if (!std::isfinite(lo) && !std::isfinite(hi)) continue;
      const int slack = f.soft ? ns++ : -1;
      for (int k : e.state_steps) {
        const int r = k * n + f.offset + i;
        add(f.kind, i, k, slack, e.Sdu.row(r).transpose(), e.Sx.row(r).transpose(), e.Su.row(r).transpose(), lo, hi,
            f.s1);
      }
    }
  // box bounds on the input u_0..u_{H−1} (always hard)
  for (int i = 0; i < m; ++i) {
    const double lo = lim.acceleration_min[i], hi = lim.acceleration_max[i];
    if (!std::isfinite(lo) && !std::isfinite(hi)) continue;
    for (int k = 0; k < H; ++k)
      add(RowKind::kAcceleration, i, k, -1, T.row(k * m + i).transpose(), zero_n, VectorXd::Unit(m, i), lo, hi,
          0.0);
  }
  // speed along directions: dᵀ ṗ_k ≤ v_max (a general row of eq. 25; one slack for the family)
  const int nd = static_cast<int>(lim.velocity_directions.rows());
  if (nd > 0) {
    const int slack = lim.soft_velocity ? ns++ : -1;
    for (int j = 0; j < nd; ++j) {
      const VectorXd d = lim.velocity_directions.row(j).transpose();
      for (int k : e.state_steps) {
        const auto rows = Eigen::seqN(k * n, m);
        add(RowKind::kVelocityDirection, j, k, slack, e.Sdu(rows, Eigen::all).transpose() * d,
            e.Sx(rows, Eigen::all).transpose() * d, e.Su(rows, Eigen::all).transpose() * d, -kInf,
            lim.velocity_direction_max[j], dt * d.norm());
      }
    }
  }
  return pend;
}

}  // namespace

CondensedProblem::CondensedProblem(const Impedance& imp, const Limits& lim, const CondensedSettings& settings)
    : m_(imp.dim()), H_(settings.horizon), model_(imp.dim(), settings.dt), lim_(lim),
      soft_linear_(settings.soft_penalty_linear), soft_quadratic_(settings.soft_penalty_quadratic),
      cache_(std::make_unique<detail::CondensedCaches>()) {
  const int horizon = settings.horizon, lookahead = settings.lookahead_steps;
  const MatrixXd& weight = settings.weight;
  if (horizon < 1) detail::fail("horizon: must be >= 1, got " + std::to_string(horizon));
  if (horizon > 1000) detail::fail("horizon: must be <= 1000, got " + std::to_string(horizon));
  lim.validate(m_);
  set_weight(weight);
  K_ = imp.gain();
  build_prediction();
  allocate_gain_terms();
  if (!build_gain_terms()) detail::fail("internal: condensed Hessian is not positive definite");
  build_rows(lim, std::max(0, lookahead));
  build_offsets();
  const int nu = n_du(), nv = n_var();
  P_ = MatrixXd::Zero(nv, nv);  // P = blkdiag(𝓗, w₂ I)
  P_.topLeftCorner(nu, nu) = Hc_;
  if (ns_ > 0) P_.bottomRightCorner(ns_, ns_) = soft_quadratic_ * MatrixXd::Identity(ns_, ns_);
}

void CondensedProblem::set_weight(const MatrixXd& weight) {
  const int m = m_;
  if (weight.size() == 0) {
    R_ = MatrixXd::Identity(m, m);
    return;
  }
  if (weight.rows() != m || weight.cols() != m)
    detail::fail("weight: wrong size, expected " + std::to_string(m) + "x" + std::to_string(m) + ", got " +
                 std::to_string(weight.rows()) + "x" + std::to_string(weight.cols()));
  detail::check_spd("weight", weight);
  R_ = 0.5 * (weight + weight.transpose());
}

void CondensedProblem::build_prediction() {
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
  const MatrixXd& A = model_.A;
  const MatrixXd& B = model_.B;
  const MatrixXd I = MatrixXd::Identity(m, m);
  // T: u_k = u_{−1} + Σ_{i≤k} Δu_i  (𝓣 of eq. 20 without its leading zero block row)
  T_ = MatrixXd::Zero(nu, nu);
  for (int k = 0; k < H; ++k)
    for (int i = 0; i <= k; ++i) T_.block(k * m, i * m, m, m) = I;
  // Prediction by recursion of eq. 13: x_{k+1} = A x_k + B u_k  (𝓐, 𝓒𝓘, 𝓒𝓣 of eq. 20–21)
  Sx_ = MatrixXd::Zero(n * (H + 1), n);
  Su_ = MatrixXd::Zero(n * (H + 1), m);
  Sdu_ = MatrixXd::Zero(n * (H + 1), nu);
  Sx_.topRows(n) = MatrixXd::Identity(n, n);
  for (int k = 0; k < H; ++k) {
    Sx_.middleRows((k + 1) * n, n) = A * Sx_.middleRows(k * n, n);
    Su_.middleRows((k + 1) * n, n) = A * Su_.middleRows(k * n, n) + B;
    Sdu_.middleRows((k + 1) * n, n) = A * Sdu_.middleRows(k * n, n) + B * T_.middleRows(k * m, m);
  }
}

void CondensedProblem::allocate_gain_terms() {
  // the stage residuals of eq. 15 and the cost of eq. 22–24 (filled by build_gain_terms)
  const int m = m_, H = H_, n = 3 * m, nu = m * H, nth = theta_dim();
  Gamma_.setZero(nu, nu);
  Ex_.setZero(nu, n);
  Eu_.setZero(nu, m);
  Rbar_ = MatrixXd::Zero(nu, nu);
  for (int k = 0; k < H; ++k) Rbar_.block(k * m, k * m, m, m) = R_;
  W_.setZero(nu, nu);
  Wt_.setZero(nu, nu);
  Hc_.setZero(nu, nu);
  Fc_.setZero(nu, nth);
  gain24_.setZero(m, nth);
  hc_l_.setZero(nu, nu);
  x24_.setZero(nu, m);
  cache_->rollout.kdiag.setZero(3 * m);
  K_old_ = K_;
}

// The constraint rows of eq. 25 (with L look-ahead stages): G, the physical offsets and bounds,
// and the same rows as a trajectory recursion (row_structure.hpp).
void CondensedProblem::build_rows(const Limits& lim, int L) {
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
  const double dt = model_.dt;
  has_du_box_ = lim.has_delta_u();
  // Look-ahead stages H+1..H+L with the last planned input held (Δu_k = 0 for k ≥ H), on which
  // the state bounds are imposed too (every `stride`-th stage): they let a short horizon see
  // that, under a Δu (jerk) box, braking must start early, which keeps the closed loop stable
  // near position bounds instead of hitting them too fast and winding up the slack.
  const ExtendedPrediction e = extend_prediction(model_, Sx_, Su_, Sdu_, T_, m, H, L);
  const std::vector<PendingRow> pend = collect_rows(lim, e, T_, m, H, dt, ns_);
  const int nr = static_cast<int>(pend.size()), nv = nu + ns_;
  rows_.clear();
  Gc_ = MatrixXd::Zero(nr, nv);
  row_x0_.resize(nr, n);
  row_u_.resize(nr, m);
  row_lo_.resize(nr);
  row_hi_.resize(nr);
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& cr = pend[r].row;
    rows_.push_back(cr);
    Gc_.row(r).head(nu) = cr.scale * pend[r].a.transpose();
    if (cr.slack >= 0) {
      // Slack σ ≥ 0 in "stage-1 Δu units": the physical relaxation is σ·s₁ with s₁ = ∂y_1/∂Δu_0
      // (dt for velocity, dt²/2 for position). One unit of Δu_0 thus buys at most one unit of σ,
      // so the penalty w₁ bounds how far the optimizer departs from the impedance law to reduce
      // an unavoidable violation (no wind-up), while w₁ above the multiplier keeps it exact.
      const double coef = cr.scale * cr.slack_unit;
      Gc_(r, nu + cr.slack) = cr.side > 0 ? coef : -coef;  // y + σ s₁ ≥ lb,  y − σ s₁ ≤ ub
      rows_.back().slack_coef = Gc_(r, nu + cr.slack);
    }
    row_x0_.row(r) = pend[r].ox.transpose();
    row_u_.row(r) = pend[r].ou.transpose();
    row_lo_[r] = pend[r].lo;
    row_hi_[r] = pend[r].hi;
  }
  row_lo_s_.assign(nr, -kInf);
  row_hi_s_.assign(nr, kInf);
  row_sc_.assign(nr, 0.0);
  build_row_bounds();
  // the same rows, evaluated through the trajectory recursion (see row_structure.hpp)
  structure_ = RowStructure(m, H, L, dt, nu, rows_, lim.velocity_directions);
}

namespace {

// The free-response offsets of the rows src[0..] (row i of the result: row src[i] of row_x0,
// row_u, scaled by sc) in the forms fill_row_bounds() uses (condensed_caches.hpp).
void build_offset_cache(const MatrixXd& row_x0, const MatrixXd& row_u, const std::vector<double>& sc,
                        const std::vector<int>& src, int m, detail::OffsetCache& o) {
  const int n = 3 * m, nr = static_cast<int>(src.size());
  o.off_ptr.assign(1, 0);
  o.off_idx.clear();
  o.off_val.clear();
  for (const int r : src) {
    for (int j = 0; j < n; ++j)
      if (row_x0(r, j) != 0.0) o.off_idx.push_back(j), o.off_val.push_back(row_x0(r, j));
    for (int j = 0; j < m; ++j)
      if (row_u(r, j) != 0.0) o.off_idx.push_back(n + j), o.off_val.push_back(row_u(r, j));
    o.off_ptr.push_back(static_cast<int>(o.off_idx.size()));
  }
  o.off3 = true;
  for (int r = 0; r < nr; ++r) o.off3 = o.off3 && o.off_ptr[r + 1] - o.off_ptr[r] <= 3;
  o.off3_idx.assign(3 * nr, 0);
  o.off3_val.assign(3 * nr, 0.0);
  if (o.off3)
    for (int r = 0; r < nr; ++r)
      for (int e = o.off_ptr[r], j = 0; e < o.off_ptr[r + 1]; ++e, ++j) {
        o.off3_idx[3 * r + j] = o.off_idx[e];
        o.off3_val[3 * r + j] = o.off_val[e];
      }
  // one axis (the split path): the scaled offsets as a dense nr × 4 matrix over [v; p; f; u_{−1}],
  // so that the bounds are four vectorized passes over the rows instead of gathers
  if (m == 1) {
    o.off_one.resize(nr, 4);
    for (int i = 0; i < nr; ++i) {
      const int r = src[i];
      for (int j = 0; j < 3; ++j) o.off_one(i, j) = sc[r] * row_x0(r, j);
      o.off_one(i, 3) = sc[r] * row_u(r, 0);
    }
  }
}

// The bounds of nr rows at xu = [x0; u_{−1}]: the free response off = Ω[x0; u_{−1}] of each
// row (eq. 25) from its nonzeros, then lbA = scale·(lo − off) in the branch-free form
// scale·lo − scale·off (−inf − finite = −inf). No allocation.
void fill_row_bounds(const detail::OffsetCache& of, int m, int nr, const double* xu, const double* lo_s,
                     const double* hi_s, const double* sc, double* l, double* h) {
  if (m == 1) {
    const double* o = of.off_one.data();
    const double a0 = xu[0], a1 = xu[1], a2 = xu[2], a3 = xu[3];
    for (int r = 0; r < nr; ++r) {
      const double off = o[r] * a0 + o[nr + r] * a1 + o[2 * nr + r] * a2 + o[3 * nr + r] * a3;
      l[r] = lo_s[r] - off;
      h[r] = hi_s[r] - off;
    }
    return;
  }
  if (of.off3) {
    // every row has ≤ 3 nonzeros (no direction rows): fixed width
    for (int r = 0; r < nr; ++r) {
      const int* ix = &of.off3_idx[3 * r];
      const double* v = &of.off3_val[3 * r];
      const double off = v[0] * xu[ix[0]] + v[1] * xu[ix[1]] + v[2] * xu[ix[2]];
      l[r] = lo_s[r] - sc[r] * off;
      h[r] = hi_s[r] - sc[r] * off;
    }
    return;
  }
  for (int r = 0; r < nr; ++r) {
    double off = 0.0;
    for (int e = of.off_ptr[r]; e < of.off_ptr[r + 1]; ++e) off += of.off_val[e] * xu[of.off_idx[e]];
    l[r] = lo_s[r] - sc[r] * off;
    h[r] = hi_s[r] - sc[r] * off;
  }
}

}  // namespace

// The free-response offsets of the rows, and of the rows held hard (held_bounds).
void CondensedProblem::build_offsets() {
  const int nr = n_rows();
  std::vector<int> all(nr);
  for (int r = 0; r < nr; ++r) all[r] = r;
  build_offset_cache(row_x0_, row_u_, row_sc_, all, m_, cache_->offsets);
  detail::HeldRows& h = cache_->held;
  h = detail::HeldRows{};
  if (ns_ == 0) return;
  structure_.held_hard(h.lo, h.hi);
  const int nh = static_cast<int>(h.lo.size());
  std::vector<int> src(nh);
  h.ok = true;
  for (int r = 0; r < nh; ++r) {
    const int lo = h.lo[r], hi = h.hi[r];
    src[r] = hi >= 0 ? hi : lo;
    // a merged pair bounds one quantity: the same offset and scale on both sides
    if (lo >= 0 && hi >= 0 && lo != hi)
      h.ok = h.ok && row_sc_[lo] == row_sc_[hi] && row_x0_.row(lo) == row_x0_.row(hi) &&
             row_u_.row(lo) == row_u_.row(hi);
  }
  if (!h.ok) return;  // held_bounds() declines; the held QP takes the soft QP's bounds then
  build_offset_cache(row_x0_, row_u_, row_sc_, src, m_, h.offsets);
  h.lo_s.assign(nh, -kInf);
  h.hi_s.assign(nh, kInf);
  h.sc.assign(nh, 0.0);
  for (int r = 0; r < nh; ++r) h.sc[r] = row_sc_[src[r]];
  build_held_bounds();
}

void CondensedProblem::build_held_bounds() noexcept {
  detail::HeldRows& h = cache_->held;
  if (!h.ok) return;
  for (std::size_t r = 0; r < h.lo.size(); ++r) {
    h.lo_s[r] = h.lo[r] >= 0 ? row_lo_s_[h.lo[r]] : -kInf;
    h.hi_s[r] = h.hi[r] >= 0 ? row_hi_s_[h.hi[r]] : kInf;
  }
}

CondensedProblem::~CondensedProblem() = default;
CondensedProblem::CondensedProblem(CondensedProblem&&) noexcept = default;
CondensedProblem& CondensedProblem::operator=(CondensedProblem&&) noexcept = default;

void CondensedProblem::build_rollout_caches() noexcept {
  const int m = m_;
  detail::RolloutCache& rc = cache_->rollout;
  // a diagonal gain K = [diag(k_v) diag(k_p) diag(k_f)] (diagonal M_v, D_v, K_v)
  rc.k_diag = m > 1;
  rc.kdiag.setZero();
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < 3 * m; ++j) {
      if (j % m == i) rc.kdiag[(j / m) * m + i] = K_(i, j);
      else if (K_(i, j) != 0.0) rc.k_diag = false;
    }
  if (m == 1) {
    const double dt = model_.dt;
    const double kv = K_(0, 0), kp = K_(0, 1), h2 = 0.5 * dt * dt;
    const double a11 = 1.0 - dt * kv, a12 = -dt * kp, a21 = dt - h2 * kv, a22 = 1.0 - h2 * kp;
    rc.acl[0] = a11;  // A_cl: (v, p) under u = c − k_v v − k_p p on eq. 13
    rc.acl[1] = a12;
    rc.acl[2] = a21;
    rc.acl[3] = a22;
    rc.b11 = a11 * a11 + a12 * a21;  // A_cl²
    rc.b12 = a11 * a12 + a12 * a22;
    rc.b21 = a21 * a11 + a22 * a21;
    rc.b22 = a21 * a12 + a22 * a22;
    rc.e1 = a11 * dt + a12 * h2;     // A_cl b
    rc.e2 = a21 * dt + a22 * h2;
  }
}

bool CondensedProblem::build_gain_terms() noexcept {
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
  build_rollout_caches();
  // Stage residuals of eq. 15: e_k = u_k + K x_k − (u^r_k + K x^r_k) = Γ_k Δu + c_k
  // (lazy products: coefficient-wise kernels, which allocate no blocking workspace)
  for (int k = 0; k < H; ++k) {
    Gamma_.middleRows(k * m, m) = T_.middleRows(k * m, m);
    Gamma_.middleRows(k * m, m).noalias() += K_.lazyProduct(Sdu_.middleRows(k * n, n));
    Ex_.middleRows(k * m, m).noalias() = K_.lazyProduct(Sx_.middleRows(k * n, n));
    Eu_.middleRows(k * m, m).setIdentity();
    Eu_.middleRows(k * m, m).noalias() += K_.lazyProduct(Su_.middleRows(k * n, n));
  }
  // Γᵀ R̄ and 𝓗 = Γᵀ R̄ Γ from the structure: R̄ is block diagonal, and Γ is block lower
  // triangular (x_k depends on Δu_0..Δu_{k−1}, u_k on Δu_0..Δu_k), so that
  //   (R̄Γ) block row k = R Γ_k,   𝓗(a, b) = Σ_{r ≥ first row of b's block} (R̄Γ)(r, a) Γ(r, b)
  // for a ≤ b (𝓗 is symmetric): contiguous column dot products, (mH)³/6 flops, no workspace.
  for (int k = 0; k < H; ++k) Wt_.middleRows(k * m, m).noalias() = R_.lazyProduct(Gamma_.middleRows(k * m, m));
  W_ = Wt_.transpose();
  w_upper_ = true;
  for (int j = 0; j < nu && w_upper_; ++j)
    for (int i = j + 1; i < nu; ++i)
      if (W_(i, j) != 0.0) {
        w_upper_ = false;
        break;
      }
  for (int b = 0; b < nu; ++b) {
    const int r0 = (b / m) * m, len = nu - r0;
    for (int a = 0; a <= b; ++a) Hc_(a, b) = Hc_(b, a) = Wt_.col(a).segment(r0, len).dot(Gamma_.col(b).segment(r0, len));
  }
  // 𝓕 (eq. 22): 𝓕θ = Γᵀ R̄ c(θ) with c = [Ex  Eu  −I  −blkdiag(K)] θ
  Fc_.leftCols(n).noalias() = W_.lazyProduct(Ex_);
  Fc_.middleCols(n, m).noalias() = W_.lazyProduct(Eu_);
  Fc_.middleCols(n + m, nu) = -W_;
  for (int k = 0; k < H; ++k)
    Fc_.middleCols(n + m + nu + k * n, n).noalias() = -(W_.middleCols(k * m, m).lazyProduct(K_));
  // eq. 24: Δu = −𝓗⁻¹𝓕θ; the first move only: gain = −([I_m 0] 𝓗⁻¹) 𝓕 = −X ᵀ𝓕, 𝓗 X = [I_m; 0]
  if (!detail::cholesky_upper(hc_l_, Hc_)) return false;  // 𝓗 = Uᵀ U
  x24_.setZero();
  for (int c = 0; c < m; ++c) {
    x24_(c, c) = 1.0;
    detail::cholesky_solve_upper(hc_l_, x24_.col(c));
  }
  gain24_.noalias() = -(x24_.transpose().lazyProduct(Fc_));
  if (P_.rows() == nu + ns_) P_.topLeftCorner(nu, nu) = Hc_;
  return true;
}

void CondensedProblem::refresh() noexcept {
  if (!stale_) return;
  stale_ = false;
  build_gain_terms();
}

bool CondensedProblem::set_impedance(const Impedance& imp, bool defer) noexcept {
  if (imp.dim() != m_) return false;
  K_old_ = K_;
  K_ = imp.gain();
  if (defer) {
    build_rollout_caches();
    stale_ = true;
    return true;
  }
  stale_ = false;
  if (build_gain_terms()) return true;
  K_ = K_old_;  // cannot happen for an SPD impedance (Γ is invertible, R ≻ 0): restore
  build_gain_terms();
  return false;
}

bool CondensedProblem::copy_impedance_terms(const CondensedProblem& from) noexcept {
  if (from.m_ != m_ || from.H_ != H_ || from.R_ != R_ || from.model_.dt != model_.dt) return false;
  K_ = from.K_;
  cache_->rollout = from.cache_->rollout;  // the same sizes: no allocation
  if (from.stale_) {  // its terms are pending: the same terms built here from the same K, R, dt
    stale_ = false;
    return build_gain_terms();
  }
  Gamma_ = from.Gamma_;
  Ex_ = from.Ex_;
  Eu_ = from.Eu_;
  W_ = from.W_;
  Wt_ = from.Wt_;
  w_upper_ = from.w_upper_;
  Hc_ = from.Hc_;
  Fc_ = from.Fc_;
  gain24_ = from.gain24_;
  stale_ = false;
  P_.topLeftCorner(n_du(), n_du()) = Hc_;
  return true;
}

void CondensedProblem::build_row_bounds() noexcept {
  const int nr = n_rows();
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& cr = rows_[r];
    const int i = cr.axis;
    switch (cr.kind) {
      case RowKind::kVelocity: row_lo_[r] = lim_.velocity_min[i], row_hi_[r] = lim_.velocity_max[i]; break;
      case RowKind::kPosition: row_lo_[r] = lim_.position_min[i], row_hi_[r] = lim_.position_max[i]; break;
      case RowKind::kAcceleration: row_lo_[r] = lim_.acceleration_min[i], row_hi_[r] = lim_.acceleration_max[i]; break;
      case RowKind::kVelocityDirection: row_lo_[r] = -kInf, row_hi_[r] = lim_.velocity_direction_max[i]; break;
    }
    // scaled QP bounds of the rows, −inf / +inf where a side is absent (soft rows carry one side)
    row_sc_[r] = cr.scale;
    row_lo_s_[r] = (cr.side >= 0 && std::isfinite(row_lo_[r])) ? cr.scale * row_lo_[r] : -kInf;
    row_hi_s_[r] = (cr.side <= 0 && std::isfinite(row_hi_[r])) ? cr.scale * row_hi_[r] : kInf;
  }
  build_held_bounds();
}

bool CondensedProblem::same_rows(const Limits& lim, int axis) const noexcept {
  const int want = axis < 0 ? m_ : 1;
  if (axis >= 0 && (m_ != 1 || axis >= lim.dim())) return false;
  if (axis < 0 && lim.dim() != m_) return false;
  const Eigen::VectorXd* mine[8] = {&lim_.position_min, &lim_.position_max, &lim_.velocity_min,
                                    &lim_.velocity_max, &lim_.acceleration_min, &lim_.acceleration_max,
                                    &lim_.delta_u_min, &lim_.delta_u_max};
  const Eigen::VectorXd* theirs[8] = {&lim.position_min, &lim.position_max, &lim.velocity_min,
                                      &lim.velocity_max, &lim.acceleration_min, &lim.acceleration_max,
                                      &lim.delta_u_min, &lim.delta_u_max};
  for (int f = 0; f < 8; ++f)
    for (int i = 0; i < want; ++i) {
      const double a = (*mine[f])[i], b = (*theirs[f])[axis < 0 ? i : axis];
      if (std::isnan(b) || std::isfinite(a) != std::isfinite(b)) return false;
    }
  if (axis >= 0) return lim.velocity_directions.rows() == 0 && lim_.velocity_directions.rows() == 0;
  if (lim.velocity_directions.rows() != lim_.velocity_directions.rows() ||
      lim.velocity_directions.cols() != lim_.velocity_directions.cols())
    return false;
  if (lim.velocity_directions.rows() > 0 && lim.velocity_directions != lim_.velocity_directions) return false;
  for (Eigen::Index j = 0; j < lim.velocity_direction_max.size(); ++j)
    if (std::isnan(lim.velocity_direction_max[j]) ||
        std::isfinite(lim.velocity_direction_max[j]) != std::isfinite(lim_.velocity_direction_max[j]))
      return false;
  return true;
}

bool CondensedProblem::set_limit_values(const Limits& lim, int axis) noexcept {
  if (!same_rows(lim, axis)) return false;
  if (axis < 0) {
    lim_.position_min = lim.position_min, lim_.position_max = lim.position_max;
    lim_.velocity_min = lim.velocity_min, lim_.velocity_max = lim.velocity_max;
    lim_.acceleration_min = lim.acceleration_min, lim_.acceleration_max = lim.acceleration_max;
    lim_.delta_u_min = lim.delta_u_min, lim_.delta_u_max = lim.delta_u_max;
    lim_.velocity_direction_max = lim.velocity_direction_max;
    if (lim.force_max.size() == lim_.force_max.size()) lim_.force_max = lim.force_max;
  } else {
    lim_.position_min[0] = lim.position_min[axis], lim_.position_max[0] = lim.position_max[axis];
    lim_.velocity_min[0] = lim.velocity_min[axis], lim_.velocity_max[0] = lim.velocity_max[axis];
    lim_.acceleration_min[0] = lim.acceleration_min[axis], lim_.acceleration_max[0] = lim.acceleration_max[axis];
    lim_.delta_u_min[0] = lim.delta_u_min[axis], lim_.delta_u_max[0] = lim.delta_u_max[axis];
  }
  build_row_bounds();
  return true;
}

void CondensedProblem::residual_offset(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                       const RowMatrixXd& u_ref, VectorXd& c) const {
  // c_k = K A^k x0 + (I + K Su_k) u_{−1} − u^r_k − K x^r_k   (eq. 15 with Δu = 0)
  c.noalias() = Ex_ * x0;
  c.noalias() += Eu_ * u_prev;
  for (int k = 0; k < H_; ++k) {
    c.segment(k * m_, m_) -= u_ref.row(k).transpose();
    c.segment(k * m_, m_).noalias() -= K_ * x_ref.row(k).transpose();
  }
}

void CondensedProblem::unconstrained_point(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                           const RowMatrixXd& u_ref, VectorXd& z, CondensedWorkspace& ws) const {
  // Δu = −Γ⁻¹c(θ): stage by stage, u_k = u^r_k + K(x^r_k − x_k) (eq. 14) with x_k predicted by the
  // ZOH double integrator of eq. 13 (as in predict()), and Δu_k = u_k − u_{k−1} (eq. 16).
  const int m = m_, n = 3 * m;
  const double dt = model_.dt, h2 = 0.5 * dt * dt;
  if (m == 1) {
    // One axis (the split path): with c_k = u^r_k + K x^r_k − k_f f, u_k = c_k − k_v v_k − k_p p_k and
    // the closed loop (v, p)_{k+1} = A_cl (v, p)_k + b c_k; only this 2-state recursion is
    // sequential, and it advances two stages per step, (v, p)_{k+2} = A_cl² (v, p)_k +
    // A_cl b c_k + b c_{k+1} (A_cl², A_cl b from setup), which halves its dependency chain.
    const double kv = K_(0, 0), kp = K_(0, 1), kf = K_(0, 2), f = x0[2];
    const detail::RolloutCache& rc = cache_->rollout;
    const double a11 = rc.acl[0], a12 = rc.acl[1], a21 = rc.acl[2], a22 = rc.acl[3];
    const double b11 = rc.b11, b12 = rc.b12, b21 = rc.b21, b22 = rc.b22, e1 = rc.e1, e2 = rc.e2;
    double* du = z.data();
    for (int k = 0; k < H_; ++k)  // c_k, kept in du for now
      du[k] = u_ref(k, 0) + kv * x_ref(k, 0) + kp * x_ref(k, 1) + kf * (x_ref(k, 2) - f);
    double v = x0[0], p = x0[1], u_last = u_prev[0];
    int k = 0;
    for (; k + 1 < H_; k += 2) {
      const double c0 = du[k], c1 = du[k + 1];
      const double u0 = c0 - kv * v - kp * p;
      // stage k+1 from stage k (one step) for u_{k+1}; stage k+2 from stage k (two steps)
      const double v1 = (a11 * v + a12 * p) + dt * c0, p1 = (a21 * v + a22 * p) + h2 * c0;
      const double u1 = c1 - kv * v1 - kp * p1;
      const double v2 = (b11 * v + b12 * p) + (e1 * c0 + dt * c1);  // the input terms off the chain
      const double p2 = (b21 * v + b22 * p) + (e2 * c0 + h2 * c1);
      du[k] = u0 - u_last;
      du[k + 1] = u1 - u0;
      u_last = u1;
      v = v2;
      p = p2;
    }
    if (k < H_) {
      const double u0 = du[k] - kv * v - kp * p;
      du[k] = u0 - u_last;
    }
  } else if (cache_->rollout.k_diag) {
    // diagonal gain (per-axis impedance): the axes' recursions side by side, so that the
    // independent chains overlap (and the inner loop runs over contiguous per-axis arrays)
    double* v = ws.roll_x.data();
    double* p = v + m;
    double* ul = ws.roll_u.data();
    const double* kv = cache_->rollout.kdiag.data();
    const double* kp = kv + m;
    const double* kf = kv + 2 * m;
    const double* f = x0.data() + 2 * m;
    for (int i = 0; i < m; ++i) {
      v[i] = x0[i];
      p[i] = x0[m + i];
      ul[i] = u_prev[i];
    }
    for (int k = 0; k < H_; ++k) {
      const double* xr = x_ref.data() + static_cast<std::ptrdiff_t>(k) * n;
      const double* ur = u_ref.data() + static_cast<std::ptrdiff_t>(k) * m;
      double* zk = z.data() + static_cast<std::ptrdiff_t>(k) * m;
      for (int i = 0; i < m; ++i) {
        const double u = ur[i] + kv[i] * (xr[i] - v[i]) + kp[i] * (xr[m + i] - p[i]) + kf[i] * (xr[2 * m + i] - f[i]);
        zk[i] = u - ul[i];
        ul[i] = u;
        p[i] += dt * v[i] + h2 * u;
        v[i] += dt * u;
      }
    }
  } else {
    Eigen::VectorXd& rx = ws.roll_x;
    Eigen::VectorXd& ru = ws.roll_u;
    for (int j = 0; j < n; ++j) rx[j] = x0[j];
    for (int i = 0; i < m; ++i) ru[i] = u_prev[i];
    for (int k = 0; k < H_; ++k) {
      for (int i = 0; i < m; ++i) {
        double u = u_ref(k, i);
        for (int j = 0; j < n; ++j) u += K_(i, j) * (x_ref(k, j) - rx[j]);
        z[k * m + i] = u - ru[i];
        ru[i] = u;
      }
      for (int i = 0; i < m; ++i) {
        rx[m + i] += dt * rx[i] + h2 * ru[i];
        rx[i] += dt * ru[i];
      }
    }
  }
  for (int j = 0; j < ns_; ++j) z[n_du() + j] = unconstrained_slack();
}

void CondensedProblem::linear_term(const VectorXd& c, VectorXd& q) const {
  // 𝓕θ = Γᵀ R̄ c(θ)   (eq. 22–23); Γ is lower triangular with unit diagonal blocks, so with a
  // diagonal R, Γᵀ R̄ is upper triangular and half of the product can be skipped
  if (w_upper_)
    q.head(n_du()).noalias() = W_.triangularView<Eigen::Upper>() * c;
  else
    q.head(n_du()).noalias() = W_ * c;
  if (ns_ > 0) q.tail(ns_).setConstant(soft_linear_);
}

void CondensedProblem::box_and_point(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub,
                                     CondensedWorkspace& ws) const {
  // the Δu box of every stage, and [x0; u_{−1}] contiguous in roll_x (4m entries)
  for (int k = 0; k < H_; ++k)
    for (int i = 0; i < m_; ++i) {
      lb[k * m_ + i] = lim_.delta_u_min[i];
      ub[k * m_ + i] = lim_.delta_u_max[i];
    }
  const int n = 3 * m_;
  double* xu = ws.roll_x.data();
  for (int j = 0; j < n; ++j) xu[j] = x0[j];
  for (int i = 0; i < m_; ++i) xu[n + i] = u_prev[i];
}

void CondensedProblem::bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb,
                              VectorXd& ub, VectorXd& lbA, VectorXd& ubA, CondensedWorkspace& ws) const {
  box_and_point(x0, u_prev, lb, ub, ws);
  const int nu = n_du();
  for (int j = 0; j < ns_; ++j) {
    lb[nu + j] = 0.0;
    ub[nu + j] = kInf;
  }
  fill_row_bounds(cache_->offsets, m_, n_rows(), ws.roll_x.data(), row_lo_s_.data(), row_hi_s_.data(),
                  row_sc_.data(), lbA.data(), ubA.data());
}

bool CondensedProblem::held_bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub,
                                   VectorXd& lbA, VectorXd& ubA, CondensedWorkspace& ws) const {
  const detail::HeldRows& h = cache_->held;
  const auto nh = static_cast<Eigen::Index>(h.lo_s.size());
  if (!h.ok || lb.size() != n_du() || ub.size() != n_du() || lbA.size() != nh || ubA.size() != nh) return false;
  box_and_point(x0, u_prev, lb, ub, ws);
  fill_row_bounds(h.offsets, m_, static_cast<int>(nh), ws.roll_x.data(), h.lo_s.data(), h.hi_s.data(),
                  h.sc.data(), lbA.data(), ubA.data());
  return true;
}

double CondensedProblem::max_violation(const VectorXd& x0, const VectorXd& u_prev,
                                       const VectorXd& z, bool soft_only, CondensedWorkspace& ws) const {
  // all rows at once (the Δu part of G z by the trajectory recursion), then the offsets
  structure_.apply(z, ws.row_work, ws.rows, false);
  double worst = 0.0;
  for (int r = 0; r < n_rows(); ++r) {
    const ConstraintRow& cr = rows_[r];
    if (soft_only && cr.slack < 0) continue;
    double v = ws.row_work[r] / cr.scale + row_x0_.row(r).dot(x0) + row_u_.row(r).dot(u_prev);
    worst = std::max(worst, std::max(row_lo_[r] - v, v - row_hi_[r]));
  }
  return worst;
}

void CondensedProblem::predict(const VectorXd& x0, const VectorXd& u_prev, const VectorXd& du,
                               RowMatrixXd& x_pred) const {
  // Rollout of eq. 13 with the exact ZOH of the double integrator (A = I + A_c dt,
  // B = [dt; dt²/2; 0]): O(H m) instead of the dense O(H² m²) product with Sdu.
  const int m = m_;
  const double dt = model_.dt, h2 = 0.5 * dt * dt;
  for (int i = 0; i < m; ++i) {
    double v = x0[i], p = x0[m + i], u = u_prev[i];
    const double f = x0[2 * m + i];
    for (int k = 0; k < H_; ++k) {
      u += du[k * m + i];
      p += dt * v + h2 * u;
      v += dt * u;
      x_pred(k, i) = v;
      x_pred(k, m + i) = p;
      x_pred(k, 2 * m + i) = f;
    }
  }
}

VectorXd CondensedProblem::theta(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                 const RowMatrixXd& u_ref) const {
  const int n = 3 * m_, nu = n_du();
  VectorXd th(theta_dim());
  th.head(n) = x0;
  th.segment(n, m_) = u_prev;
  for (int k = 0; k < H_; ++k) {
    th.segment(n + m_ + k * m_, m_) = u_ref.row(k).transpose();
    th.segment(n + m_ + nu + k * n, n) = x_ref.row(k).transpose();
  }
  return th;
}

}  // namespace mpic

namespace mpic {

CondensedWorkspace CondensedProblem::make_workspace() const {
  CondensedWorkspace ws;
  ws.roll_x.setZero(4 * m_);
  ws.roll_u.setZero(m_);
  ws.row_work.setZero(n_rows());
  ws.rows = structure_.make_workspace();
  return ws;
}

// the allocating forms (tests and inspection)
void CondensedProblem::unconstrained_point(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                           const RowMatrixXd& u_ref, VectorXd& z) const {
  CondensedWorkspace ws = make_workspace();
  unconstrained_point(x0, u_prev, x_ref, u_ref, z, ws);
}

void CondensedProblem::bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub, VectorXd& lbA,
                              VectorXd& ubA) const {
  CondensedWorkspace ws = make_workspace();
  bounds(x0, u_prev, lb, ub, lbA, ubA, ws);
}

bool CondensedProblem::held_bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub,
                                   VectorXd& lbA, VectorXd& ubA) const {
  CondensedWorkspace ws = make_workspace();
  return held_bounds(x0, u_prev, lb, ub, lbA, ubA, ws);
}

double CondensedProblem::max_violation(const VectorXd& x0, const VectorXd& u_prev, const VectorXd& z,
                                       bool soft_only) const {
  CondensedWorkspace ws = make_workspace();
  return max_violation(x0, u_prev, z, soft_only, ws);
}

}  // namespace mpic
