// Goldfarb–Idnani dual active-set method (D. Goldfarb, A. Idnani, "A numerically stable dual
// method for solving strictly convex quadratic programs", Math. Programming 27:1–33, 1983).
// Written for mpic: dense, box + two-sided rows, no allocation after setup().
#include "mpic/dual_active_set.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "qp/dense_kernels.hpp"
#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {
constexpr double kInfD = std::numeric_limits<double>::infinity();
// the largest tables of the range-space form
constexpr double kRangeSpaceMaxBytes = 64.0 * 1024 * 1024;
// The range-space functions stay out of line, so that the null-space form's hot functions
// compile as they did before it existed.
#if defined(__GNUC__)
#define MPIC_OUT_OF_LINE __attribute__((noinline))
#else
#define MPIC_OUT_OF_LINE
#endif

inline void givens(double a, double b, double& c, double& s, double& h) {
  h = std::sqrt(a * a + b * b);  // the entries are O(1) here; hypot only when that over/underflows
  if (!(h > 1e-150 && h < 1e150)) h = std::hypot(a, b);
  c = a / h;
  s = b / h;
}
}  // namespace

void DualActiveSetSolver::setup(const MatrixXd& P, const MatrixXd& G, const QpSettings& settings) {
  n_ = static_cast<int>(P.rows());
  if (P.cols() != n_) detail::fail("qp: P must be square");
  if (G.rows() > 0 && G.cols() != n_) detail::fail("qp: G must have as many columns as P");
  nc_ = static_cast<int>(G.rows());
  settings_ = settings;
  G_ = G;
  Gr_ = G;

  Eigen::LLT<MatrixXd> llt(P);
  if (llt.info() != Eigen::Success) detail::fail("qp: P is not positive definite");
  // J0 = L⁻ᵀ so that J0ᵀ P J0 = I
  MatrixXd Linv = llt.matrixL().solve(MatrixXd::Identity(n_, n_));
  J0_ = Linv.transpose();
  Pinv_ = llt.solve(MatrixXd::Identity(n_, n_));
  Pinv_ = 0.5 * (Pinv_ + Pinv_.transpose()).eval();
  const double table_bytes = 2.0 * 8.0 * n_ * static_cast<double>(n_ + nc_);
  rs_ = settings_.factorization == QpFactorization::kRangeSpace;
  if (rs_ && table_bytes > kRangeSpaceMaxBytes)
    detail::fail("qp: factorization = range space needs " + std::to_string(table_bytes / (1024.0 * 1024.0)) +
                 " MB of tables (2 n (n + rows) doubles), more than the " +
                 std::to_string(kRangeSpaceMaxBytes / (1024.0 * 1024.0)) + " MB allowed: use the null space");
  if (rs_) {
    J_.resize(0, 0);
    W_.resize(n_, n_ + nc_);
    V_.resize(n_, n_ + nc_);
    wnorm2_.resize(n_ + nc_);
    a_.resize(n_);
    res_.resize(n_);
    xunc_.resize(n_);
  } else {
    J_ = J0_;
    W_.resize(0, 0);
    V_.resize(0, 0);
  }
  j_rotated_ = false;
  // Selection scale of each constraint: 1/‖n‖_{P⁻¹}. A violation v of constraint n then measures
  // the dual step, and the cost increase (½v²/‖n‖²_{P⁻¹}), that adding it alone would take.
  // Picking the largest of these instead of the largest Euclidean violation roughly halves
  // the active-set changes of a solve from a poor start (e.g. a push onset) in MPIC problems.
  sel_bound_.resize(n_);
  for (int i = 0; i < n_; ++i) sel_bound_[i] = 1.0 / std::sqrt(Pinv_(i, i));
  sel_row_.resize(nc_);
  row_tol_.resize(nc_);  // tol on the normalized row, in the row's own units: tol·‖g_j‖
  for (int j = 0; j < nc_; ++j) {
    const double nrm = G_.row(j).norm();
    row_tol_[j] = nrm > 0 ? settings_.feasibility_tol * nrm : kInfD;
  }
  if (nc_ > 0 && !rs_) {  // (the range-space tables give these below)
    const MatrixXd GJ = G_ * J0_;  // row j: (L⁻¹ g_j)ᵀ, ‖·‖² = g_jᵀ P⁻¹ g_j
    for (int j = 0; j < nc_; ++j) {
      const double nn = GJ.row(j).norm();
      sel_row_[j] = nn > 0 ? 1.0 / nn : 0.0;
    }
  }
  if (rs_) build_range_tables();
  R_ = MatrixXd::Zero(n_, n_);
  rinv_.setZero(n_);
  d_.resize(n_);
  step_.resize(n_);
  r_.resize(n_);
  u_.resize(n_);
  tmp_.resize(n_);
  hv_.resize(n_);
  hw_.resize(n_);
  gz_.resize(nc_);
  gstep_.resize(nc_);
  active_idx_.assign(n_, -1);
  active_side_.assign(n_, 0);
  is_active_.assign(n_ + nc_, 0);
  n_warm_ = 0;
  warm_solves_ = cold_phase_;
  has_rows_ = false;
  interval_avg_ = 0.0;
  U_.setZero(n_, n_);
}

bool DualActiveSetSolver::update_hessian(const MatrixXd& P) noexcept {
  if (P.rows() != n_ || P.cols() != n_) return false;
  if (!detail::cholesky_upper(U_, P)) return false;  // P = UᵀU = L Lᵀ with L = Uᵀ
  // J0 = L⁻ᵀ = U⁻¹ (upper triangular), column c from U x = e_c by column sweeps (axpys over
  // the contiguous columns of U)
  J0_.setZero();
  for (int c = 0; c < n_; ++c) {
    auto x = J0_.col(c);
    x[c] = 1.0;
    for (int k = c; k >= 0; --k) {
      x[k] /= U_(k, k);
      if (k > 0) x.head(k) -= x[k] * U_.col(k).head(k);
    }
  }
  // P⁻¹ = J0 J0ᵀ: with J0ᵀ (lower triangular) in U_, P⁻¹(a, b) = Σ_{k ≥ b} J0ᵀ(k, a) J0ᵀ(k, b), a ≤ b
  U_ = J0_.transpose();
  for (int b = 0; b < n_; ++b)
    for (int a = 0; a <= b; ++a) Pinv_(a, b) = Pinv_(b, a) = U_.col(a).tail(n_ - b).dot(U_.col(b).tail(n_ - b));
  for (int i = 0; i < n_; ++i) sel_bound_[i] = 1.0 / std::sqrt(Pinv_(i, i));
  if (rs_) {
    build_range_tables();  // the selection scales too
    reimpose_active_set();
    return true;
  }
  for (int j = 0; j < nc_; ++j) {  // 1/‖L⁻¹ g_j‖ (see setup); (L⁻¹ g)_i = Σ_{k ≤ i} J0(k, i) g_k
    const auto g = Gr_.row(j);
    double nn = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double v = J0_.col(i).head(i + 1).dot(g.head(i + 1).transpose());
      nn += v * v;
    }
    nn = std::sqrt(nn);
    sel_row_[j] = nn > 0 ? 1.0 / nn : 0.0;
  }
  reimpose_active_set();  // the last active set, re-added under the new metric
  return true;
}

QpWarmStart DualActiveSetSolver::warm_start(int part) const noexcept {
  QpWarmStart w;
  if (part != 0) return w;
  w.n_var = n_;
  w.n_con = nc_;
  w.size = n_warm_;
  w.index = active_idx_.data();
  w.side = active_side_.data();
  w.solves = warm_solves_;
  return w;
}

bool DualActiveSetSolver::copy_warm_start(const QpSolver& from, int part) noexcept {
  const QpWarmStart w = from.warm_start(part);
  if (w.n_var != n_ || w.n_con != nc_ || w.size < 0 || w.size > n_) return false;
  for (int j = 0; j < w.size; ++j) {
    active_idx_[j] = w.index[j];
    active_side_[j] = w.side[j];
  }
  n_warm_ = w.size;
  warm_solves_ = w.solves;
  reimpose_active_set();
  return true;
}

MPIC_OUT_OF_LINE void DualActiveSetSolver::build_range_tables() noexcept {
  // bounds: L⁻¹e_i = row i of J0 = L⁻ᵀ, P⁻¹e_i = column i of P⁻¹
  for (int i = 0; i < n_; ++i) {
    W_.col(i) = J0_.row(i).transpose();
    V_.col(i) = Pinv_.col(i);
  }
  for (int j = 0; j < nc_; ++j) {  // rows: L⁻¹g_j = J0ᵀg_j, P⁻¹g_j
    W_.col(n_ + j).noalias() = J0_.transpose() * Gr_.row(j).transpose();
    V_.col(n_ + j).noalias() = Pinv_ * Gr_.row(j).transpose();
  }
  for (int c = 0; c < n_ + nc_; ++c) wnorm2_[c] = W_.col(c).squaredNorm();
  for (int j = 0; j < nc_; ++j) {
    const double nn = std::sqrt(wnorm2_[n_ + j]);
    sel_row_[j] = nn > 0 ? 1.0 / nn : 0.0;
  }
}

MPIC_OUT_OF_LINE void DualActiveSetSolver::rs_directions(int p, double sgn, bool a_ready, bool want_step) {
  const int qa = qa_;
  const auto wp = W_.col(p);
  if (!a_ready)
    for (int j = 0; j < qa; ++j) a_[j] = (sgn * active_side_[j]) * W_.col(active_idx_[j]).dot(wp);
  for (int j = 0; j < qa; ++j) d_[j] = a_[j];
  rt_solve(qa, d_);  // d₁ = R⁻ᵀa (= J₁ᵀn⁺ of the null-space form)
  for (int j = 0; j < qa; ++j) r_[j] = d_[j];
  r_solve(qa, r_);  // r = R⁻¹d₁
  res_ = sgn * wp;
  for (int j = 0; j < qa; ++j) res_.noalias() -= (r_[j] * active_side_[j]) * W_.col(active_idx_[j]);
  dn2_ = res_.squaredNorm();
  if (qa > 0 && dn2_ < 1e-2 * wnorm2_[p]) {
    // the projection cancelled more than a digit: project the residual once more (classical
    // Gram–Schmidt twice, which is as accurate as an orthogonal factorization)
    for (int j = 0; j < qa; ++j) tmp_[j] = active_side_[j] * W_.col(active_idx_[j]).dot(res_);
    rt_solve(qa, tmp_);
    for (int j = 0; j < qa; ++j) d_[j] += tmp_[j];
    r_solve(qa, tmp_);
    for (int j = 0; j < qa; ++j) {
      r_[j] += tmp_[j];
      res_.noalias() -= (tmp_[j] * active_side_[j]) * W_.col(active_idx_[j]);
    }
    dn2_ = res_.squaredNorm();
  }
  if (!want_step) return;
  step_ = sgn * V_.col(p);  // P⁻¹n⁺ − Vₐr = J₂J₂ᵀn⁺
  for (int j = 0; j < qa; ++j) step_.noalias() -= (r_[j] * active_side_[j]) * V_.col(active_idx_[j]);
}

MPIC_OUT_OF_LINE void DualActiveSetSolver::polish(const Bounds& b, VectorXd& x) {
  // x = x_unc + Vₐu with RᵀR u = b − Nₐᵀx_unc, then one correction from the new residual (the
  // corrected seminormal equations: as accurate as the orthogonal form, O(n·q))
  const int qa = qa_;
  x = xunc_;
  for (int j = 0; j < qa; ++j) u_[j] = 0.0;
  for (int round = 0; round < 2; ++round) {
    for (int j = 0; j < qa; ++j) {
      const int c = active_idx_[j];
      tmp_[j] = active_side_[j] * (b.of(c, active_side_[j]) - dot_normal(c, x));
    }
    rt_solve(qa, tmp_);
    r_solve(qa, tmp_);
    for (int j = 0; j < qa; ++j) {
      u_[j] += tmp_[j];
      x.noalias() += (tmp_[j] * active_side_[j]) * V_.col(active_idx_[j]);
    }
  }
}

void DualActiveSetSolver::reimpose_active_set() noexcept {
  if (!rs_) J_ = J0_;
  j_rotated_ = false;
  int qa = 0;
  for (int j = 0; j < n_warm_; ++j) {
    const int c = active_idx_[j];
    const signed char side = active_side_[j];
    if (rs_) {
      qa_ = qa;
      rs_directions(c, side, false, false);
    } else {
      jt_times_normal(c, side, d_);
    }
    if (!add_constraint(qa)) continue;  // dependent under round-off: left out
    active_idx_[qa] = c;
    active_side_[qa] = side;
    ++qa;
  }
  n_warm_ = qa;
}

// Small problems (n ≤ kSmall, e.g. H = 5 per axis) use plain loops for the products of the
// iterations: there the call overhead of the library kernels is comparable to the arithmetic;
// larger ones use Eigen's vectorized kernels (dot products do not vectorize as plain loops).
namespace {
constexpr int kSmall = 16;
}

void DualActiveSetSolver::set_cold_start_phase(int solves) {
  if (solves < 0) detail::fail("qp: cold start phase must be >= 0, got " + std::to_string(solves));
  warm_solves_ = cold_phase_ = solves % kColdEvery;
}

void DualActiveSetSolver::set_row_structure(const RowStructure& s) {
  if (s.rows() != nc_) detail::fail("qp: row structure has " + std::to_string(s.rows()) + " rows, G has " + std::to_string(nc_));
  rows_ = s;
  rows_ws_ = rows_.make_workspace();
  has_rows_ = true;
}

void DualActiveSetSolver::g_times(const VectorXd& v, VectorXd& out) {
  if (has_rows_ && n_ > kSmall) {
    rows_.apply(v, out, rows_ws_);  // O(rows): the recursion's fixed cost only pays off for larger n
  } else if (n_ <= kSmall) {
    // column by column (G_ is column-major): n vectorizable axpys of length nc
    for (int r = 0; r < nc_; ++r) out[r] = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double a = v[i];
      if (a == 0.0) continue;
      const double* g = G_.data() + static_cast<std::ptrdiff_t>(i) * nc_;
      for (int r = 0; r < nc_; ++r) out[r] += a * g[r];
    }
  } else {
    out.noalias() = G_ * v;
  }
}

double DualActiveSetSolver::dot_normal(int c, const VectorXd& v) const {
  if (c < n_) return v[c];
  if (n_ > kSmall) return Gr_.row(c - n_).dot(v);
  const double* g = Gr_.data() + static_cast<std::ptrdiff_t>(c - n_) * n_;
  double s = 0.0;
  for (int i = 0; i < n_; ++i) s += g[i] * v[i];
  return s;
}

void DualActiveSetSolver::jt_times_normal(int c, double sign, VectorXd& d) const {
  if (c < n_) {
    for (int j = 0; j < n_; ++j) d[j] = sign * J_(c, j);
  } else if (n_ > kSmall) {
    d.noalias() = J_.transpose() * Gr_.row(c - n_).transpose();
    d *= sign;
  } else {
    const double* g = Gr_.data() + static_cast<std::ptrdiff_t>(c - n_) * n_;
    for (int j = 0; j < n_; ++j) {
      const double* col = J_.data() + static_cast<std::ptrdiff_t>(j) * n_;
      double s = 0.0;
      for (int i = 0; i < n_; ++i) s += col[i] * g[i];
      d[j] = sign * s;
    }
  }
}

void DualActiveSetSolver::j_times(int first, int count, const VectorXd& w, int w0, VectorXd& out) const {
  // out = J[:, first:first+count] w[w0:w0+count]
  if (n_ > kSmall) {
    out.noalias() = J_.middleCols(first, count) * w.segment(w0, count);
    return;
  }
  for (int i = 0; i < n_; ++i) out[i] = 0.0;
  for (int j = 0; j < count; ++j) {
    const double a = w[w0 + j];
    if (a == 0.0) continue;
    const double* col = J_.data() + static_cast<std::ptrdiff_t>(first + j) * n_;
    for (int i = 0; i < n_; ++i) out[i] += a * col[i];
  }
}

void DualActiveSetSolver::r_solve(int qa, VectorXd& v) const {
  // v ← R⁻¹ v (R upper triangular, qa × qa)
  if (qa > kSmall) {
    R_.topLeftCorner(qa, qa).triangularView<Eigen::Upper>().solveInPlace(v.head(qa));
    return;
  }
  // the newest unknown, v[i+1], enters the sum last: the older terms are summed while it is
  // computed, so the critical path is one multiply-add and one multiply per row
  for (int i = qa - 1; i >= 0; --i) {
    double s = v[i];
    for (int j = qa - 1; j > i; --j) s -= R_(i, j) * v[j];
    v[i] = s * rinv_[i];
  }
}

void DualActiveSetSolver::rt_solve(int qa, VectorXd& v) const {
  // v ← R⁻ᵀ v (column j of R is contiguous: the dot products run down the columns)
  if (qa > kSmall) {
    R_.topLeftCorner(qa, qa).triangularView<Eigen::Upper>().transpose().solveInPlace(v.head(qa));
    return;
  }
  for (int i = 0; i < qa; ++i) {
    const double* col = R_.data() + static_cast<std::ptrdiff_t>(i) * n_;
    double s = v[i];
    for (int j = 0; j < i; ++j) s -= col[j] * v[j];
    v[i] = s * rinv_[i];
  }
}

MPIC_OUT_OF_LINE bool DualActiveSetSolver::rs_add_constraint(int qa) {
  // R's new column [d₁; ‖d₂‖] (rs_directions): RᵀR gains the row and column of n⁺
  const double rd = std::sqrt(dn2_);
  if (!(rd > settings_.zero_tol)) return false;  // linearly dependent
  R_.col(qa).head(qa) = d_.head(qa);
  R_(qa, qa) = rd;
  rinv_[qa] = 1.0 / rd;
  return true;
}

bool DualActiveSetSolver::add_constraint(int qa) {
  // An orthogonal Q with Qᵀ d₂ = ‖d₂‖ e₁ (d = Jᵀ n⁺, d₂ = d[qa:]), applied to the columns of
  // J₂ = J[:, qa:]: J₂ ← J₂ Q keeps J Jᵀ = P⁻¹ and makes d[qa+1:] = 0 (G–I, sec. 3). Q is one
  // Householder reflection, I − τ v vᵀ: a product and a rank-one update, 4n(n−qa) flops.
  const int m2 = n_ - qa;
  if (m2 <= 0) return false;
  if (rs_) return rs_add_constraint(qa);
  const double alpha = d_[qa];
  const double sigma = m2 > 1 ? d_.tail(m2 - 1).squaredNorm() : 0.0;
  if (sigma > 0.0) {
    const double nrm = std::sqrt(alpha * alpha + sigma);
    const double beta = alpha >= 0.0 ? -nrm : nrm;  // v₀ = α − β has no cancellation
    hv_.head(m2) = d_.tail(m2);
    hv_[0] = alpha - beta;
    const double tau = 2.0 / (hv_[0] * hv_[0] + sigma);
    j_times(qa, m2, hv_, 0, hw_);
    for (int i = 0; i < n_; ++i) hw_[i] *= tau;
    if (n_ > kSmall)
      J_.rightCols(m2).noalias() -= hw_ * hv_.head(m2).transpose();
    else
    for (int j = 0; j < m2; ++j) {
      const double a = hv_[j];
      if (a == 0.0) continue;
      double* col = J_.data() + static_cast<std::ptrdiff_t>(qa + j) * n_;
      for (int i = 0; i < n_; ++i) col[i] -= a * hw_[i];
    }
    d_.tail(m2).setZero();
    d_[qa] = beta;
    j_rotated_ = true;
  }
  if (d_[qa] < 0.0) {  // R's diagonal stays positive
    d_[qa] = -d_[qa];
    J_.col(qa) *= -1.0;
    j_rotated_ = true;
  }
  if (std::abs(d_[qa]) <= settings_.zero_tol) return false;  // linearly dependent (cannot happen after a full step)
  R_.col(qa).head(qa + 1) = d_.head(qa + 1);
  rinv_[qa] = 1.0 / d_[qa];
  return true;
}

// Rows col, col+1 of R (columns col..qa−2) rotated so that R(col+1, col) = 0; false when it
// already is (no rotation).
inline bool DualActiveSetSolver::rotate_r_rows(int col, int qa, double& c, double& s) {
  const double a = R_(col, col), b = R_(col + 1, col);
  if (b == 0.0) return false;
  double h;
  givens(a, b, c, s, h);
  for (int cc = col; cc < qa - 1; ++cc) {
    const double r1 = R_(col, cc), r2 = R_(col + 1, cc);
    R_(col, cc) = c * r1 + s * r2;
    R_(col + 1, cc) = -s * r1 + c * r2;
  }
  R_(col + 1, col) = 0.0;
  return true;
}

MPIC_OUT_OF_LINE void DualActiveSetSolver::rs_drop_rotations(int k, int qa) {
  for (int col = k; col < qa - 1; ++col) a_[col] = a_[col + 1];
  double c, s;
  for (int col = k; col < qa - 1; ++col) rotate_r_rows(col, qa, c, s);
}

void DualActiveSetSolver::drop_constraint(int k, int qa, bool rotate_d) {
  is_active_[active_idx_[k]] = 0;
  for (int col = k; col < qa - 1; ++col) {
    // column col+1 of the triangle has entries in rows 0..col+1 only
    double* dst = R_.data() + static_cast<std::ptrdiff_t>(col) * n_;
    const double* src = dst + n_;
    for (int i = 0; i <= col + 1; ++i) dst[i] = src[i];
    u_[col] = u_[col + 1];
    active_idx_[col] = active_idx_[col + 1];
    active_side_[col] = active_side_[col + 1];
  }
  // R is now upper Hessenberg from column k: restore the triangle by row rotations.
  if (rs_) {  // the range-space form keeps R alone; a = NₐᵀP⁻¹n⁺ loses entry k
    rs_drop_rotations(k, qa);
  } else {
    for (int col = k; col < qa - 1; ++col) {
      double c, s;
      if (!rotate_r_rows(col, qa, c, s)) continue;
      j_rotated_ = true;
      // columns (col, col+1) of J: x₁ ← c x₁ + s x₂, x₂ ← −s x₁ + c x₂ (vectorized by Eigen)
      J_.applyOnTheRight(col, col + 1, Eigen::JacobiRotation<double>(c, -s));
      if (rotate_d) {  // d = Jᵀ n⁺ follows J: the same rotation of its entries (col, col+1)
        const double d1 = d_[col], d2 = d_[col + 1];
        d_[col] = c * d1 + s * d2;
        d_[col + 1] = -s * d1 + c * d2;
      }
    }
  }
  R_.col(qa - 1).setZero();
  for (int col = k; col < qa - 1; ++col) rinv_[col] = 1.0 / R_(col, col);
}

bool DualActiveSetSolver::sizes_ok(const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA,
                                   const VectorXd& ubA) const {
  return lb.size() == n_ && ub.size() == n_ && lbA.size() == nc_ && ubA.size() == nc_;
}

QpResult DualActiveSetSolver::solve(const VectorXd& q, const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA,
                                    const VectorXd& ubA, VectorXd& x, VectorXd& y) {
  // Unconstrained minimizer x = −P⁻¹ q, then the active-set iterations.
  if (q.size() != n_ || x.size() != n_ || !sizes_ok(lb, ub, lbA, ubA)) return QpResult{};  // kError, nothing touched
  x.noalias() = -Pinv_ * q;
  return iterate(lb, ub, lbA, ubA, x, y);
}

QpResult DualActiveSetSolver::solve_from_unconstrained(const VectorXd& z_unc, const VectorXd& lb, const VectorXd& ub,
                                                       const VectorXd& lbA, const VectorXd& ubA, VectorXd& x,
                                                       VectorXd& y) {
  if (z_unc.size() != n_ || x.size() != n_ || !sizes_ok(lb, ub, lbA, ubA)) return QpResult{};  // kError
  if (&x != &z_unc) x = z_unc;
  return iterate(lb, ub, lbA, ubA, x, y);
}

// The iterations follow docs/theory.md, section 8.8: a dual-feasible start (the warm start of
// step 0, or the unconstrained minimizer), then step 1 (pick the most violated constraint) and
// step 2 (step towards it until it is active, dropping the constraints that block the dual
// step) until no constraint is violated, the iteration cap or the time budget is reached, or
// step 2 finds the problem infeasible.
QpResult DualActiveSetSolver::iterate(const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA, const VectorXd& ubA,
                                      VectorXd& x, VectorXd& y) {
  const Bounds b{lb, ub, lbA, ubA, n_};
  qa_ = 0;
  iter_ = 0;
  std::fill(is_active_.begin(), is_active_.end(), 0);
  budget_ = Budget{};
  budget_.timed = deadline_.active();
  budget_.every = deadline_.check_every > 0 ? deadline_.check_every : 1;
  if (rs_) xunc_ = x;
  if (warm_start_ && n_warm_ > 0) {
    // the first clock read before the restore (O(n·q + rows)), which counts as iteration 0's
    if (time_up()) {
      qa_ = n_warm_;  // kept as it is for the next solve
      return finish(QpStatus::kTimeLimit, y);
    }
    if (!restore_active_set(b, x)) return finish(QpStatus::kTimeLimit, y);
  } else if (j_rotated_) {
    // cold start: back to J0 = L⁻ᵀ (any J with J Jᵀ = P⁻¹ would do for an empty active set,
    // but the reset bounds the round-off drift of the rotations); skipped when J is untouched
    J_ = J0_;
    j_rotated_ = false;
  }
  if (nc_ > 0) g_times(x, gz_);
  for (;;) {
    int p = -1, side = 0;
    most_violated(b, x, p, side);
    if (p < 0) {
      if (rs_ && qa_ > 0) polish(b, x);
      return finish(QpStatus::kOptimal, y);
    }
    if (iter_ >= settings_.max_iterations) return finish(QpStatus::kIterationLimit, y);
    if (time_up()) return finish(QpStatus::kTimeLimit, y);
    QpStatus stop = QpStatus::kOptimal;
    if (!add_violated(p, side, b, x, stop)) return finish(stop, y);
  }
}

// Time budget: the clock is read before the first iteration (before the warm start's restore)
// and then every check_every iterations; no iteration starts after a read at or past the
// deadline, nor when the interval between two reads, as estimated, would end past it. An
// iteration costs O(n²), about 300 µs at n = 600 on a 2-core x86_64, so waiting for the
// deadline itself would overrun it by that. The estimate is kIntervalMargin × a running average
// of the measured intervals (gain kIntervalGain), kept across solves so that the first read of
// a solve knows it too; a single stall moves the average by a tenth of its length. An
// iteration dearer than the whole budget is then not started: the step takes the shifted plan
// or the fallback within the budget (and, once in some 200 steps, tries one iteration again).
bool DualActiveSetSolver::time_up() noexcept {
  Budget& t = budget_;
  if (!t.timed) return false;
  if (t.expired) return true;
  if (iter_ < t.next_check) return false;
  t.next_check = iter_ + t.every;
  const double now = deadline_.clock->now();
  if (t.have_read) {
    const double measured = now - t.last_read;
    interval_avg_ = interval_avg_ > 0.0 ? interval_avg_ + kIntervalGain * (measured - interval_avg_) : measured;
  } else {
    // a solve's first read: a solve cut there measures nothing, so the average decays here
    // (an interval that stays dearer than the budget is tried again after some 200 solves)
    interval_avg_ *= kIntervalDecay;
  }
  t.last_read = now;
  t.have_read = true;
  t.expired = now >= deadline_.at || now + kIntervalMargin * interval_avg_ > deadline_.at;
  return t.expired;
}

// Warm start. P and the constraint normals are fixed, so the factors J, R of the previous
// active set are still exact: only the point and the multipliers change with the new q and
// bounds. x = minimizer on that face, u = its multipliers; constraints whose multipliers
// turn negative are dropped until u ≥ 0, which is a dual-feasible start (G–I, sec. 4).
bool DualActiveSetSolver::restore_active_set(const Bounds& b, VectorXd& x) {
  int& qa = qa_;
  qa = n_warm_;
  for (int j = 0; j < qa; ++j) is_active_[active_idx_[j]] = active_side_[j];
  for (int j = qa - 1; j >= 0; --j)
    if (!std::isfinite(b.of(active_idx_[j], active_side_[j]))) {
      drop_constraint(j, qa);
      --qa;
    }
  // the active rows at x_unc: all rows by the O(rows) structure when there are many active,
  // else one dot product per active row
  int active_rows = 0;
  for (int j = 0; j < qa; ++j) active_rows += active_idx_[j] >= n_;
  const bool all_rows = nc_ > 0 && has_rows_ && active_rows * n_ > 4 * (nc_ + n_);
  if (all_rows) g_times(x, gz_);
  while (qa > 0) {
    // w = R⁻ᵀ (b − Nᵀ x_unc), u = R⁻¹ w  (x_unc is still in x)
    for (int j = 0; j < qa; ++j) {
      const int c = active_idx_[j];
      const double sg = active_side_[j];
      const double val = c < n_ ? x[c] : (all_rows ? gz_[c - n_] : dot_normal(c, x));
      tmp_[j] = sg * (b.of(c, active_side_[j]) - val);
    }
    rt_solve(qa, tmp_);
    for (int j = 0; j < qa; ++j) r_[j] = tmp_[j];
    r_solve(qa, r_);
    int worst = -1;
    double wv = -settings_.dual_tol;
    for (int j = 0; j < qa; ++j)
      if (r_[j] < wv) { wv = r_[j]; worst = j; }
    if (worst < 0) {  // u ≥ 0: x moves onto the face
      for (int j = 0; j < qa; ++j) u_[j] = r_[j];
      if (rs_) {  // J₁w = P⁻¹Nₐ R⁻¹w = Vₐu
        for (int j = 0; j < qa; ++j) x.noalias() += (u_[j] * active_side_[j]) * V_.col(active_idx_[j]);
        return true;
      }
      j_times(0, qa, tmp_, 0, step_);
      for (int i = 0; i < n_; ++i) x[i] += step_[i];
      return true;
    }
    if (time_up()) return false;
    drop_constraint(worst, qa);
    --qa;
    ++iter_;
  }
  return true;
}

// Step 1: among the constraints violated by more than the tolerance (bounds as they are, rows
// normalized), the one with the largest violation in the P⁻¹ metric (sel_*). lb ≤ ub, so at
// most one side of a constraint is violated: v = max(lo, hi) is its violation.
void DualActiveSetSolver::most_violated(const Bounds& b, const VectorXd& x, int& p, int& side) const {
  const double tol = settings_.feasibility_tol;
  p = -1;
  side = 0;
  double worst = 0.0;
  for (int i = 0; i < n_; ++i) {
    const double lo = b.lb[i] - x[i], hi = x[i] - b.ub[i];
    const double v = lo > hi ? lo : hi;
    if (v > tol && !is_active_[i] && v * sel_bound_[i] > worst) {
      worst = v * sel_bound_[i];
      p = i;
      side = lo > hi ? +1 : -1;
    }
  }
  for (int j = 0; j < nc_; ++j) {
    const double lo = b.lbA[j] - gz_[j], hi = gz_[j] - b.ubA[j];
    const double v = lo > hi ? lo : hi;
    if (v > row_tol_[j] && !is_active_[n_ + j] && v * sel_row_[j] > worst) {
      worst = v * sel_row_[j];
      p = n_ + j;
      side = lo > hi ? +1 : -1;
    }
  }
}

void DualActiveSetSolver::directions(int p, double sign, bool d_ready) {
  if (rs_) {
    rs_directions(p, sign, d_ready, true);
    return;
  }
  const int qa = qa_;
  if (!d_ready) jt_times_normal(p, sign, d_);
  j_times(qa, n_ - qa, d_, qa, step_);
  if (qa > 0) {
    for (int j = 0; j < qa; ++j) r_[j] = d_[j];
    r_solve(qa, r_);
  }
}

double DualActiveSetSolver::dual_step_length(int& k) const {
  // t₁ = min { u_j / r_j : r_j > 0 }, the largest dual step that keeps u ≥ 0
  double t1 = kInfD;
  k = -1;
  for (int j = 0; j < qa_; ++j) {
    if (r_[j] > settings_.zero_tol) {
      const double ratio = u_[j] / r_[j];
      if (ratio < t1) { t1 = ratio; k = j; }
    }
  }
  return t1;
}

double DualActiveSetSolver::primal_step_length(int p, double sign, double bound, const VectorXd& x) const {
  // t₂ = −s / (n⁺ᵀ step), the step that makes constraint p active
  // n⁺ᵀ step = ‖d₂‖² ≥ 0, against ‖d‖² = n⁺ᵀP⁻¹n⁺
  const double nz = rs_ ? dn2_ : sign * dot_normal(p, step_);
  const double dd = rs_ ? wnorm2_[p] : d_.squaredNorm();
  const double s = sign * ((p < n_ ? x[p] : gz_[p - n_]) - bound);           // < 0 while violated
  return (nz > settings_.zero_tol * (1.0 + dd)) ? -s / nz : kInfD;
}

// Step 2: the dual step t (u ← u − t r, u⁺ ← u⁺ + t) along with the primal one (x ← x + t step)
// when there is a primal direction; a partial step (t = t₁ < t₂) drops the blocking constraint
// k, a full step (t = t₂) adds p. No step at all (t₁ = t₂ = ∞): the problem is infeasible.
bool DualActiveSetSolver::add_violated(int p, int side, const Bounds& b, VectorXd& x, QpStatus& stop) {
  const double sgn = static_cast<double>(side);
  const double bnd = b.of(p, side);
  double uplus = 0.0;
  bool d_ready = false;  // d = Jᵀ n⁺ is current (drops rotate it along with J)
  for (;;) {
    directions(p, sgn, d_ready);
    d_ready = true;
    int k = -1;
    const double t1 = dual_step_length(k);
    const double t2 = primal_step_length(p, sgn, bnd, x);
    const double t = std::min(t1, t2);
    if (t == kInfD) {
      stop = QpStatus::kInfeasible;
      return false;
    }
    ++iter_;
    if (t2 != kInfD) {
      x.noalias() += t * step_;
      if (nc_ > 0) {
        g_times(step_, gstep_);
        gz_.noalias() += t * gstep_;
      }
    }
    for (int j = 0; j < qa_; ++j) u_[j] -= t * r_[j];
    uplus += t;
    if (t2 != kInfD && t2 <= t1) {  // full step: p joins the active set
      if (!add_constraint(qa_)) {
        stop = QpStatus::kInfeasible;
        return false;
      }
      active_idx_[qa_] = p;
      active_side_[qa_] = static_cast<signed char>(side);
      u_[qa_] = uplus;
      is_active_[p] = static_cast<signed char>(side);
      ++qa_;
      return true;
    }
    drop_constraint(k, qa_, true);  // partial step: the blocking constraint leaves
    --qa_;
    if (iter_ >= settings_.max_iterations) {
      stop = QpStatus::kIterationLimit;
      return false;
    }
    if (time_up()) {
      stop = QpStatus::kTimeLimit;
      return false;
    }
  }
}

QpResult DualActiveSetSolver::finish(QpStatus status, VectorXd& y) {
  QpResult res;
  res.status = status;
  res.iterations = iter_;
  res.n_active = qa_;
  // keep the factors for the next warm start; a periodic cold start bounds round-off drift in J
  // (a solve cut by the deadline keeps its active set too: it is dual feasible, and the next
  // solve, which starts from it, would otherwise redo the iterations that this one managed)
  n_warm_ = ((status == QpStatus::kOptimal || status == QpStatus::kTimeLimit) && ++warm_solves_ < kColdEvery)
                ? qa_ : 0;
  if (n_warm_ == 0) warm_solves_ = 0;
  if (y.size() == n_ + nc_) {
    y.setZero();
    for (int j = 0; j < qa_; ++j) y[active_idx_[j]] = active_side_[j] * u_[j];
  }
  return res;
}

}  // namespace mpic
