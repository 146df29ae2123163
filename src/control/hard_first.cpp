#include "hard_first.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

HardFirstSolver::HardFirstSolver(std::unique_ptr<QpSolver> soft, std::unique_ptr<QpSolver> hard,
                                 const RowStructure& rows, double soft_linear, bool speed_first)
    : soft_(std::move(soft)), hard_(std::move(hard)), rows_(rows), w1_(soft_linear), speed_first_(speed_first) {
  soft_in_ = detail::internals(*soft_);
  hard_in_ = detail::internals(*hard_);
}

void HardFirstSolver::setup(const MatrixXd& P, const MatrixXd& G, const QpSettings& settings) {
  nv_ = static_cast<int>(P.rows());
  nu_ = rows_.n_du();
  nr_ = static_cast<int>(G.rows());
  if (rows_.rows() != nr_ || nu_ > nv_ || (nr_ > 0 && G.cols() != nv_))
    detail::fail("qp: hard first: the rows do not match G");
  soft_->setup(P, G, settings);
  // the held QP: P's Δu block, and per held row the Δu part of the soft row of one of its sides
  held_ = rows_.held_hard(lower_, upper_);
  const int nh = held_.rows();
  const auto& soft_rows = rows_.row_list();
  MatrixXd Gh(nh, nu_);
  std::vector<int> slack_of(nh, -1);
  std::vector<double> coef_of(nh, 0.0);
  for (int r = 0; r < nh; ++r) {
    const int q = upper_[r] >= 0 ? upper_[r] : lower_[r];
    Gh.row(r) = G.row(q).head(nu_);
    const int s = soft_rows[q].slack;
    if (s >= 0) {
      slack_of[r] = s;
      coef_of[r] = std::abs(G(q, nu_ + s));
    }
  }
  // the held rows of each soft family, in row order
  const int ns = nv_ - nu_;
  fam_ptr_.assign(1, 0);
  fam_row_.clear();
  fam_coef_.clear();
  for (int j = 0; j < ns; ++j) {
    for (int r = 0; r < nh; ++r)
      if (slack_of[r] == j) fam_row_.push_back(r), fam_coef_.push_back(coef_of[r]);
    fam_ptr_.push_back(static_cast<int>(fam_row_.size()));
  }
  // the bounds of the held rows: gathers from the sides that exist, ∓inf (set here) elsewhere
  lo_dst_.clear();
  lo_src_.clear();
  hi_dst_.clear();
  hi_src_.clear();
  for (int r = 0; r < nh; ++r) {
    if (lower_[r] >= 0) lo_dst_.push_back(r), lo_src_.push_back(lower_[r]);
    if (upper_[r] >= 0) hi_dst_.push_back(r), hi_src_.push_back(upper_[r]);
  }
  // no bound pair merged: held row r is soft row r, whose bounds at σ = 0 it takes as they are
  same_rows_ = nh == nr_;
  Ph_ = P.topLeftCorner(nu_, nu_);
  hard_->setup(Ph_, Gh, settings);
  detail::set_row_structure(*hard_, held_);
  hq_.setZero(nu_);
  hlb_.setZero(nu_);
  hub_.setZero(nu_);
  hlbA_.setConstant(nh, -std::numeric_limits<double>::infinity());
  hubA_.setConstant(nh, std::numeric_limits<double>::infinity());
  hz_.setZero(nu_);
  hy_.setZero(nu_ + nh);  // the held QP's multipliers are used
  acc_.setZero(nv_ - nu_);
  soft_last_ = false;
  // the speed families (lexicographic, see the header) and the data of their weight w₁'
  speed_.assign(ns, 0);
  for (const ConstraintRow& row : soft_rows)
    if (speed_first_ && row.slack >= 0 && (row.kind == RowKind::kVelocity || row.kind == RowKind::kVelocityDirection))
      speed_[row.slack] = 1;
  any_speed_ = false;
  for (const char c : speed_) any_speed_ = any_speed_ || c;
  w2_.setZero(ns);
  set_norms(P);
  qw_.setZero(nv_);
  zw_.setZero(nv_);
}

void HardFirstSolver::set_norms(const MatrixXd& P) noexcept {
  const int ns = nv_ - nu_;
  for (int j = 0; j < ns; ++j) w2_[j] = P(nu_ + j, nu_ + j);
  p_norm1_ = 0.0;
  for (int c = 0; c < nu_; ++c) {
    double s = 0.0;
    for (int r = 0; r < nu_; ++r) s += std::abs(P(r, c));
    p_norm1_ = std::max(p_norm1_, s);
  }
}

double HardFirstSolver::speed_weight(const VectorXd* q, const VectorXd* z_unc, const VectorXd& lb,
                                     const VectorXd& ub) const {
  if (!any_speed_) return w1_;
  // ‖∇J(Δu)‖₁ = ‖P Δu + q‖₁ ≤ ‖q‖₁ + ‖P‖₁ ‖Δu‖₁ on the box; from the unconstrained point, q = −P z_unc
  double qn = 0.0, bn = 0.0;
  if (q) {
    for (int i = 0; i < nu_; ++i) qn += std::abs((*q)[i]);
  } else {
    for (int i = 0; i < nu_; ++i) qn += std::abs((*z_unc)[i]);
    qn *= p_norm1_;
  }
  for (int i = 0; i < nu_; ++i) bn += std::max(std::abs(lb[i]), std::abs(ub[i]));
  if (!std::isfinite(bn)) bn = q ? 0.0 : qn / std::max(p_norm1_, 1e-300);  // no box: |Δu| of the order of z_unc
  const double w = 10.0 * (qn + p_norm1_ * bn);
  return std::isfinite(w) ? std::max(w1_, w) : w1_;
}

void HardFirstSolver::select_bounds(const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA, const VectorXd& ubA) {
  const double* l = lb.data();
  const double* u = ub.data();
  double* hl = hlb_.data();
  double* hu = hub_.data();
  for (int i = 0; i < nu_; ++i) {
    hl[i] = l[i];
    hu[i] = u[i];
  }
  if (same_rows_) return;  // the rows' bounds are passed as they are
  const double* la = lbA.data();
  const double* ua = ubA.data();
  double* hla = hlbA_.data();
  double* hua = hubA_.data();
  const int nlo = static_cast<int>(lo_dst_.size()), nhi = static_cast<int>(hi_dst_.size());
  for (int k = 0; k < nlo; ++k) hla[lo_dst_[k]] = la[lo_src_[k]];
  for (int k = 0; k < nhi; ++k) hua[hi_dst_[k]] = ua[hi_src_[k]];
}

bool HardFirstSolver::keeps_kkt() {
  // λ_j = w₁ − Σ_r |y_r| s_r ≥ 0 for every slack j, each sum over its family's held rows in row order
  const double* y = hy_.data() + nu_;  // the held rows' multipliers
  const int ns = static_cast<int>(fam_ptr_.size()) - 1;
  bool ok = true;
  for (int j = 0; j < ns; ++j) {
    double acc = 0.0;
    for (int k = fam_ptr_[j]; k < fam_ptr_[j + 1]; ++k) acc += std::abs(y[fam_row_[k]]) * fam_coef_[k];
    acc_[j] = acc;
    ok = ok && (acc <= w1_ || speed_[j]);  // speed rows: kept whenever the held QP keeps them
  }
  return ok;
}

void HardFirstSolver::soft_multipliers(VectorXd& y) const {
  if (y.size() != nv_ + nr_) return;
  y.setZero();
  y.head(nu_) = hy_.head(nu_);
  for (int j = 0; j < acc_.size(); ++j) y[nu_ + j] = std::max(0.0, w1_ - acc_[j]);  // λ_j of σ_j ≥ 0
  const int nh = static_cast<int>(lower_.size());
  for (int r = 0; r < nh; ++r) {
    const double v = hy_[nu_ + r];
    if (v > 0.0 && lower_[r] >= 0) y[nv_ + lower_[r]] = v;
    if (v < 0.0 && upper_[r] >= 0) y[nv_ + upper_[r]] = v;
  }
}

bool HardFirstSolver::sized(const VectorXd& point, const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA,
                            const VectorXd& ubA, const VectorXd& z) const {
  return point.size() == nv_ && z.size() == nv_ && lb.size() == nv_ && ub.size() == nv_ && lbA.size() == nr_ &&
         ubA.size() == nr_;
}

QpResult HardFirstSolver::held_solve(const VectorXd* q, const VectorXd* z_unc, const VectorXd& hlbA,
                                     const VectorXd& hubA, VectorXd& z, VectorXd& y, bool& held_ok) {
  last_soft_ = false;
  hq_ = (q ? *q : *z_unc).head(nu_);  // the Δu part of q, or of the unconstrained point (P is block diagonal)
  const QpResult rh = q ? hard_->solve(hq_, hlb_, hub_, hlbA, hubA, hz_, hy_)
                        : (hard_in_ ? hard_in_->solve_from_unconstrained(hq_, hlb_, hub_, hlbA, hubA, hz_, hy_) : QpResult{});
  held_ok = rh.status == QpStatus::kOptimal && keeps_kkt();
  if (!held_ok) return rh;
  const int ns = nv_ - nu_;
  z.head(nu_) = hz_;
  z.tail(ns).setZero();
  soft_multipliers(y);
  QpResult r = rh;
  r.n_active += ns;  // the slack bounds σ ≥ 0
  return r;
}

QpResult HardFirstSolver::soft_solve(const VectorXd* q, const VectorXd* z_unc, const VectorXd& lb,
                                     const VectorXd& ub, const VectorXd& lbA, const VectorXd& ubA, VectorXd& z,
                                     VectorXd& y, int held_iterations) {
  last_soft_ = true;
  const VectorXd* qs = q;
  const VectorXd* zs = z_unc;
  if (any_speed_) {
    // the speed slacks weighed by w₁' (the least relaxation of the speed rows first)
    const double w = speed_weight(q, z_unc, lb, ub);
    const int ns = nv_ - nu_;
    if (q) {
      qw_ = *q;
      for (int j = 0; j < ns; ++j)
        if (speed_[j]) qw_[nu_ + j] = w;
      qs = &qw_;
    } else {
      zw_ = *z_unc;
      for (int j = 0; j < ns; ++j)
        if (speed_[j] && w2_[j] > 0.0) zw_[nu_ + j] = -w / w2_[j];
      zs = &zw_;
    }
  }
  QpResult r = qs ? soft_->solve(*qs, lb, ub, lbA, ubA, z, y) : (soft_in_ ? soft_in_->solve_from_unconstrained(*zs, lb, ub, lbA, ubA, z, y) : QpResult{});
  r.iterations += held_iterations;
  if (any_speed_ && z.size() == nv_) {
    // With w₁' the unconstrained slack is −w₁'/w₂ (~10⁷ on the coupled loops), and the solver's
    // steps back to σ ≥ 0 cancel that magnitude: the Δu entries on an active bound come out up
    // to ~10⁻¹⁰ past it (within the solver's feasibility_tol, past the box the command
    // promises). The variable bounds (Δu box, acceleration on u₀, σ ≥ 0) are put back exactly;
    // a row moves by at most ‖g‖ times that.
    for (int i = 0; i < nv_; ++i) z[i] = std::min(std::max(z[i], lb[i]), ub[i]);
  }
  // while the bounds stay relaxed, the soft QP directly; hard first again after σ = 0
  bool any = false;
  // (a relaxed speed family alone: hard first again, so that its rows are kept as soon as they can be)
  for (int j = nu_; j < nv_; ++j) any |= z[j] > 0.0 && !speed_[j - nu_];
  soft_last_ = r.status == QpStatus::kOptimal && any;
  return r;
}

QpResult HardFirstSolver::run(const VectorXd* q, const VectorXd* z_unc, const VectorXd& lb, const VectorXd& ub,
                              const VectorXd& lbA, const VectorXd& ubA, VectorXd& z, VectorXd& y) {
  if (!sized(q ? *q : *z_unc, lb, ub, lbA, ubA, z)) return QpResult{};  // kError, nothing touched
  int held_iterations = 0;
  if (!soft_last_) {
    select_bounds(lb, ub, lbA, ubA);
    bool held_ok = false;
    const QpResult rh = held_solve(q, z_unc, same_rows_ ? lbA : hlbA_, same_rows_ ? ubA : hubA_, z, y, held_ok);
    // solved, or out of time: no soft solve after it
    if (held_ok || rh.status == QpStatus::kTimeLimit) return rh;
    held_iterations = rh.iterations;
  }
  return soft_solve(q, z_unc, lb, ub, lbA, ubA, z, y, held_iterations);
}

QpResult HardFirstSolver::solve(const VectorXd& q, const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA,
                                const VectorXd& ubA, VectorXd& z, VectorXd& y) {
  return run(&q, nullptr, lb, ub, lbA, ubA, z, y);
}

QpResult HardFirstSolver::solve_from_unconstrained(const VectorXd& z_unc, const VectorXd& lb, const VectorXd& ub,
                                                   const VectorXd& lbA, const VectorXd& ubA, VectorXd& z,
                                                   VectorXd& y) {
  return run(nullptr, &z_unc, lb, ub, lbA, ubA, z, y);
}

QpResult HardFirstSolver::solve_from_unconstrained_lazy(const VectorXd& z_unc, const detail::QpBoundsSource& source,
                                                        VectorXd& lb, VectorXd& ub, VectorXd& lbA, VectorXd& ubA,
                                                        VectorXd& z, VectorXd& y) {
  if (!sized(z_unc, lb, ub, lbA, ubA, z)) return QpResult{};
  // the held QP's bounds straight from the source: the soft QP's are computed only if it is solved
  if (soft_last_ || !source.held_bounds(hlb_, hub_, hlbA_, hubA_)) {
    source.bounds(lb, ub, lbA, ubA);
    return run(nullptr, &z_unc, lb, ub, lbA, ubA, z, y);
  }
  bool held_ok = false;
  const QpResult rh = held_solve(nullptr, &z_unc, hlbA_, hubA_, z, y, held_ok);
  if (held_ok || rh.status == QpStatus::kTimeLimit) return rh;
  source.bounds(lb, ub, lbA, ubA);
  return soft_solve(nullptr, &z_unc, lb, ub, lbA, ubA, z, y, rh.iterations);
}

void HardFirstSolver::reset() {
  soft_->reset();
  hard_->reset();
  soft_last_ = false;
}

void HardFirstSolver::set_max_iterations(int n) {
  soft_->set_max_iterations(n);
  hard_->set_max_iterations(n);
}

void HardFirstSolver::set_deadline(const Deadline& d) {
  soft_->set_deadline(d);
  hard_->set_deadline(d);
}

bool HardFirstSolver::update_hessian(const MatrixXd& P) noexcept {
  if (P.rows() != nv_ || P.cols() != nv_) return false;
  const bool ok = detail::update_hessian(*soft_, P);
  Ph_ = P.topLeftCorner(nu_, nu_);
  set_norms(P);
  return detail::update_hessian(*hard_, Ph_) && ok;
}

detail::QpWarmStart HardFirstSolver::warm_start(int part) const noexcept {
  if (part == 1) return detail::warm_start(*hard_, 0);
  if (part != 0) return {};
  detail::QpWarmStart w = detail::warm_start(*soft_, 0);
  w.relaxed = soft_last_;
  return w;
}

bool HardFirstSolver::copy_warm_start(const QpSolver& from, int part) noexcept {
  if (part != 0) return false;
  const bool ok = detail::copy_warm_start(*soft_, from, 0);
  detail::copy_warm_start(*hard_, from, 1);
  soft_last_ = detail::warm_start(from, 0).relaxed;
  return ok;
}

}  // namespace mpic
