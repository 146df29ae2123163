// Goldfarb–Idnani dual active-set method (D. Goldfarb, A. Idnani, "A numerically stable dual
// method for solving strictly convex quadratic programs", Math. Programming 27:1–33, 1983).
// Written for mpic: dense, box + two-sided rows, no allocation after setup().
//
// The QP, for z ∈ ℝⁿ with P = Pᵀ ≻ 0 (the condensed MPIC problem, paper eq. 23, with its box and
// row constraints):
//
//     min_z  ½ zᵀP z + qᵀz    subject to   lb ≤ z ≤ ub,   lbA ≤ G z ≤ ubA.
//
// Constraint c is bound c (c < n) or row c − n of G, with side +1 (lower) or −1 (upper); its
// signed normal n⁺ = side · e_c or side · g_{c−n}. The dual method keeps a dual-feasible active
// set (multipliers u ≥ 0) and the minimizer on its face, and adds the most violated constraint
// until the iterate is primal feasible (docs/theory.md, 8.8).
//
// The files:
//   src/qp/das_state.hpp                  the state both factorizations share, its small kernels
//   src/qp/dual_active_set_iterations.hpp the iterations (steps 0–2), a template on the factorization
//   src/qp/factorization_null_space.hpp   J and R (Householder adds, Givens drops), the default
//   src/qp/factorization_range_space.hpp  R alone with the tables L⁻¹N, P⁻¹N
//   src/qp/dual_active_set.cpp            (this file) setup, the time budget, DualActiveSetSolver
// DualActiveSetSolver picks the factorization once at setup() by instantiating the iterations
// on it; the iterations never branch on it.
#include "mpic/qp/dual_active_set.hpp"

#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "qp/dense_kernels.hpp"
#include "qp/dual_active_set_iterations.hpp"
#include "qp/factorization_null_space.hpp"
#include "qp/factorization_range_space.hpp"
#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace detail {

static_assert(DasState::kColdEvery == DualActiveSetSolver::kColdStartPeriod, "one period of cold starts");

template class DualActiveSetT<NullSpaceFactorization>;
template class DualActiveSetT<RangeSpaceFactorization>;

void DasState::setup_problem(const MatrixXd& P, const MatrixXd& G, const QpSettings& settings) {
  n_ = static_cast<int>(P.rows());
  if (P.cols() != n_) fail("qp: P must be square");
  if (G.rows() > 0 && G.cols() != n_) fail("qp: G must have as many columns as P");
  nc_ = static_cast<int>(G.rows());
  settings_ = settings;
  G_ = G;
  Gr_ = G;

  Eigen::LLT<MatrixXd> llt(P);
  if (llt.info() != Eigen::Success) fail("qp: P is not positive definite");
  // J0 = L⁻ᵀ so that J0ᵀ P J0 = I
  MatrixXd Linv = llt.matrixL().solve(MatrixXd::Identity(n_, n_));
  J0_ = Linv.transpose();
  Pinv_ = llt.solve(MatrixXd::Identity(n_, n_));
  Pinv_ = 0.5 * (Pinv_ + Pinv_.transpose()).eval();
}

void DasState::setup_scales() {
  // Selection scale of each constraint: 1/‖n‖_{P⁻¹}. A violation v of constraint n then measures
  // the dual step, and the cost increase (½v²/‖n‖²_{P⁻¹}), that adding it alone would take.
  // Picking the largest of these instead of the largest Euclidean violation roughly halves
  // the active-set changes of a solve from a poor start (e.g. a push onset) in MPIC problems.
  // (The rows' scales come from the factorization: NullSpaceFactorization::row_scales_setup.)
  sel_bound_.resize(n_);
  for (int i = 0; i < n_; ++i) sel_bound_[i] = 1.0 / std::sqrt(Pinv_(i, i));
  sel_row_.resize(nc_);
  row_tol_.resize(nc_);  // tol on the normalized row, in the row's own units: tol·‖g_j‖
  for (int j = 0; j < nc_; ++j) {
    const double nrm = G_.row(j).norm();
    row_tol_[j] = nrm > 0 ? settings_.feasibility_tol * nrm : kDasInf;
  }
}

void DasState::setup_workspace() {
  R_ = MatrixXd::Zero(n_, n_);
  rinv_.setZero(n_);
  d_.resize(n_);
  step_.resize(n_);
  r_.resize(n_);
  u_.resize(n_);
  tmp_.resize(n_);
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

bool DasState::refactor(const MatrixXd& P) noexcept {
  if (P.rows() != n_ || P.cols() != n_) return false;
  if (!cholesky_upper(U_, P)) return false;  // P = UᵀU = L Lᵀ with L = Uᵀ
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
  return true;
}

detail::QpWarmStart DasState::warm_start() const noexcept {
  detail::QpWarmStart w;
  w.n_var = n_;
  w.n_con = nc_;
  w.size = n_warm_;
  w.index = active_idx_.data();
  w.side = active_side_.data();
  w.solves = warm_solves_;
  return w;
}

bool DasState::take_warm_start(const detail::QpWarmStart& w) noexcept {
  if (w.n_var != n_ || w.n_con != nc_ || w.size < 0 || w.size > n_) return false;
  for (int j = 0; j < w.size; ++j) {
    active_idx_[j] = w.index[j];
    active_side_[j] = w.side[j];
  }
  n_warm_ = w.size;
  warm_solves_ = w.solves;
  return true;
}

void DasState::set_cold_start_phase(int solves) {
  if (solves < 0) fail("qp: cold start phase must be >= 0, got " + std::to_string(solves));
  warm_solves_ = cold_phase_ = solves % kColdEvery;
}

void DasState::set_row_structure(const RowStructure& s) {
  if (s.rows() != nc_) fail("qp: row structure has " + std::to_string(s.rows()) + " rows, G has " + std::to_string(nc_));
  rows_ = s;
  rows_ws_ = rows_.make_workspace();
  has_rows_ = true;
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
bool DasState::time_up() noexcept {
  DasBudget& t = budget_;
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

namespace {
std::unique_ptr<DasEngine> make_engine(QpFactorization f) {
  if (f == QpFactorization::kRangeSpace) return std::make_unique<DualActiveSetT<RangeSpaceFactorization>>();
  return std::make_unique<DualActiveSetT<NullSpaceFactorization>>();
}
}  // namespace

}  // namespace detail

// --- DualActiveSetSolver: the engine of the last setup()'s factorization

DualActiveSetSolver::DualActiveSetSolver() : engine_(detail::make_engine(QpFactorization::kNullSpace)) {}
DualActiveSetSolver::~DualActiveSetSolver() = default;
DualActiveSetSolver::DualActiveSetSolver(DualActiveSetSolver&&) noexcept = default;
DualActiveSetSolver& DualActiveSetSolver::operator=(DualActiveSetSolver&&) noexcept = default;

void DualActiveSetSolver::setup(const MatrixXd& P, const MatrixXd& G, const QpSettings& settings) {
  if (engine_->factorization() != settings.factorization) {
    // the other factorization: a new engine, with what outlives setup() (the settings made by
    // set_warm_start, set_cold_start_phase and set_deadline)
    std::unique_ptr<detail::DasEngine> e = detail::make_engine(settings.factorization);
    e->warm_start_ = engine_->warm_start_;
    e->cold_phase_ = engine_->cold_phase_;
    e->warm_solves_ = engine_->warm_solves_;
    e->deadline_ = engine_->deadline_;
    engine_ = std::move(e);
  }
  engine_->setup(P, G, settings);
}

QpResult DualActiveSetSolver::solve(const VectorXd& q, const VectorXd& lb, const VectorXd& ub, const VectorXd& lbA,
                                    const VectorXd& ubA, VectorXd& z, VectorXd& y) {
  return engine_->solve(q, lb, ub, lbA, ubA, z, y);
}

QpResult DualActiveSetSolver::solve_from_unconstrained(const VectorXd& z_unc, const VectorXd& lb, const VectorXd& ub,
                                                       const VectorXd& lbA, const VectorXd& ubA, VectorXd& z,
                                                       VectorXd& y) {
  return engine_->solve_from_unconstrained(z_unc, lb, ub, lbA, ubA, z, y);
}

void DualActiveSetSolver::reset() { engine_->reset(); }
void DualActiveSetSolver::set_warm_start(bool on) { engine_->warm_start_ = on; }
double DualActiveSetSolver::cut_read() const noexcept { return engine_->cut_read(); }
void DualActiveSetSolver::set_cold_start_phase(int solves) { engine_->set_cold_start_phase(solves); }
QpFactorization DualActiveSetSolver::factorization() const { return engine_->factorization(); }
void DualActiveSetSolver::set_max_iterations(int n) { engine_->settings_.max_iterations = n; }
void DualActiveSetSolver::set_row_structure(const RowStructure& s) { engine_->set_row_structure(s); }
void DualActiveSetSolver::set_deadline(const Deadline& d) { engine_->deadline_ = d; }
bool DualActiveSetSolver::update_hessian(const MatrixXd& P) noexcept { return engine_->update_hessian(P); }

detail::QpWarmStart DualActiveSetSolver::warm_start(int part) const noexcept {
  if (part != 0) return detail::QpWarmStart{};
  return engine_->warm_start();
}

bool DualActiveSetSolver::copy_warm_start(const QpSolver& from, int part) noexcept {
  if (!engine_->take_warm_start(detail::warm_start(from, part))) return false;
  engine_->reimpose_active_set();
  return true;
}

}  // namespace mpic
