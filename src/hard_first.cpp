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
  slack_of_.assign(nh, -1);
  coef_.assign(nh, 0.0);
  for (int r = 0; r < nh; ++r) {
    const int q = upper_[r] >= 0 ? upper_[r] : lower_[r];
    Gh.row(r) = G.row(q).head(nu_);
    const int s = soft_rows[q].slack;
    if (s >= 0) {
      slack_of_[r] = s;
      coef_[r] = std::abs(G(q, nu_ + s));
    }
  }
  Ph_ = P.topLeftCorner(nu_, nu_);
  hard_->setup(Ph_, Gh, settings);
  hard_->set_row_structure(held_);
  hq_.setZero(nu_);
  hlb_.setZero(nu_);
  hub_.setZero(nu_);
  hlbA_.setZero(nh);
  hubA_.setZero(nh);
  hz_.setZero(nu_);
  hy_.setZero(nu_ + nh);  // the held QP's multipliers are used
  acc_.setZero(nv_ - nu_);
  soft_last_ = false;
}

void HardFirstSolver::select_bounds(const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA, const VectorXd& ubA) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  hlb_ = lb.head(nu_);
  hub_ = ub.head(nu_);
  const int nh = static_cast<int>(hlbA_.size());
  for (int r = 0; r < nh; ++r) {
    hlbA_[r] = lower_[r] >= 0 ? lbA[lower_[r]] : -inf;
    hubA_[r] = upper_[r] >= 0 ? ubA[upper_[r]] : inf;
  }
}

bool HardFirstSolver::keeps_kkt() {
  // λ_j = w₁ − Σ_r |y_r| s_r ≥ 0 for every slack j
  acc_.setZero();
  const int nh = static_cast<int>(slack_of_.size());
  for (int r = 0; r < nh; ++r)
    if (slack_of_[r] >= 0) acc_[slack_of_[r]] += std::abs(hy_[nu_ + r]) * coef_[r];
  bool ok = true;
  for (int j = 0; j < acc_.size(); ++j) ok = ok && acc_[j] <= w1_;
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
    hq_ = point.head(nu_);  // the Δu part of q, or of the unconstrained point (P is block diagonal)
    const QpResult rh = q ? hard_->solve(hq_, hlb_, hub_, hlbA_, hubA_, hz_, hy_)
                          : hard_->solve_from_unconstrained(hq_, hlb_, hub_, hlbA_, hubA_, hz_, hy_);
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
