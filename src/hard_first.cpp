#include "hard_first.hpp"

#include <cmath>
#include <limits>
#include <utility>

#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

HardFirstSolver::HardFirstSolver(std::unique_ptr<QpSolver> soft, std::unique_ptr<QpSolver> hard,
                                 const RowStructure& rows, double soft_linear)
    : soft_(std::move(soft)), hard_(std::move(hard)), rows_(rows), w1_(soft_linear) {}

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
  kkt_row_.clear();
  kkt_slack_.clear();
  kkt_coef_.clear();
  for (int r = 0; r < nh; ++r) {
    const int q = upper_[r] >= 0 ? upper_[r] : lower_[r];
    Gh.row(r) = G.row(q).head(nu_);
    const int s = soft_rows[q].slack;
    if (s >= 0) {
      kkt_row_.push_back(r);
      kkt_slack_.push_back(s);
      kkt_coef_.push_back(std::abs(G(q, nu_ + s)));
    }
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
  hard_->set_row_structure(held_);
  hq_.setZero(nu_);
  hlb_.setZero(nu_);
  hub_.setZero(nu_);
  hlbA_.setConstant(nh, -std::numeric_limits<double>::infinity());
  hubA_.setConstant(nh, std::numeric_limits<double>::infinity());
  hz_.setZero(nu_);
  hy_.setZero(nu_ + nh);  // the held QP's multipliers are used
  acc_.setZero(nv_ - nu_);
  soft_last_ = false;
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
  // λ_j = w₁ − Σ_r |y_r| s_r ≥ 0 for every slack j
  double* acc = acc_.data();
  const int ns = static_cast<int>(acc_.size()), nk = static_cast<int>(kkt_row_.size());
  for (int j = 0; j < ns; ++j) acc[j] = 0.0;
  const double* y = hy_.data() + nu_;  // the held rows' multipliers
  for (int k = 0; k < nk; ++k) acc[kkt_slack_[k]] += std::abs(y[kkt_row_[k]]) * kkt_coef_[k];
  bool ok = true;
  for (int j = 0; j < ns; ++j) ok = ok && acc[j] <= w1_;
  return ok;
}

void HardFirstSolver::soft_multipliers(VectorXd& y) const {
  if (y.size() != nv_ + nr_) return;
  y.setZero();
  y.head(nu_) = hy_.head(nu_);
  for (int j = 0; j < acc_.size(); ++j) y[nu_ + j] = w1_ - acc_[j];  // λ_j of σ_j ≥ 0
  const int nh = static_cast<int>(lower_.size());
  for (int r = 0; r < nh; ++r) {
    const double v = hy_[nu_ + r];
    if (v > 0.0 && lower_[r] >= 0) y[nv_ + lower_[r]] = v;
    if (v < 0.0 && upper_[r] >= 0) y[nv_ + upper_[r]] = v;
  }
}

QpResult HardFirstSolver::run(const VectorXd* q, const VectorXd* z_unc, const VectorXd& lb, const VectorXd& ub,
                              const VectorXd& lbA, const VectorXd& ubA, VectorXd& z, VectorXd& y) {
  const VectorXd& point = q ? *q : *z_unc;
  if (point.size() != nv_ || z.size() != nv_ || lb.size() != nv_ || ub.size() != nv_ || lbA.size() != nr_ ||
      ubA.size() != nr_)
    return QpResult{};  // kError, nothing touched
  const int ns = nv_ - nu_;
  QpResult r;
  bool hard_ok = false;
  int hard_iterations = 0;
  if (!soft_last_) {
    select_bounds(lb, ub, lbA, ubA);
    const VectorXd& hlbA = same_rows_ ? lbA : hlbA_;
    const VectorXd& hubA = same_rows_ ? ubA : hubA_;
    hq_ = point.head(nu_);  // the Δu part of q, or of the unconstrained point (P is block diagonal)
    const QpResult rh = q ? hard_->solve(hq_, hlb_, hub_, hlbA, hubA, hz_, hy_)
                          : hard_->solve_from_unconstrained(hq_, hlb_, hub_, hlbA, hubA, hz_, hy_);
    if (rh.status == QpStatus::kOptimal) hard_ok = keeps_kkt();
    if (hard_ok) {
      z.head(nu_) = hz_;
      z.tail(ns).setZero();
      r = rh;
      r.n_active += ns;  // the slack bounds σ ≥ 0
      soft_multipliers(y);
    }
    hard_iterations = rh.iterations;
    if (rh.status == QpStatus::kTimeLimit) r = rh;  // out of time: no soft solve after it
  }
  if (r.status == QpStatus::kTimeLimit) {
    soft_last_ = false;
  } else if (!hard_ok) {
    r = q ? soft_->solve(*q, lb, ub, lbA, ubA, z, y) : soft_->solve_from_unconstrained(*z_unc, lb, ub, lbA, ubA, z, y);
    r.iterations += hard_iterations;
    // while the bounds stay relaxed, the soft QP directly; hard first again after σ = 0
    bool any = false;
    for (int j = 0; j < ns; ++j) any |= z[nu_ + j] > 0.0;
    soft_last_ = r.status == QpStatus::kOptimal && any;
  } else {
    soft_last_ = false;
  }
  return r;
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
  const bool ok = soft_->update_hessian(P);
  Ph_ = P.topLeftCorner(nu_, nu_);
  return hard_->update_hessian(Ph_) && ok;
}

QpWarmStart HardFirstSolver::warm_start(int part) const noexcept {
  if (part == 1) return hard_->warm_start(0);
  if (part != 0) return {};
  QpWarmStart w = soft_->warm_start(0);
  w.relaxed = soft_last_;
  return w;
}

bool HardFirstSolver::copy_warm_start(const QpSolver& from, int part) noexcept {
  if (part != 0) return false;
  const bool ok = soft_->copy_warm_start(from, 0);
  hard_->copy_warm_start(from, 1);
  soft_last_ = from.warm_start(0).relaxed;
  return ok;
}

}  // namespace mpic
