// mpic (internal): the iterations of the dual active-set solver, a template on the
// factorization policy F (factorization_null_space.hpp, factorization_range_space.hpp). The
// public DualActiveSetSolver instantiates one of them at setup (dual_active_set.cpp), so that no
// iteration branches on the factorization.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "qp/das_state.hpp"

namespace mpic::detail {

// What DualActiveSetSolver forwards to: the state and one factorization.
class DasEngine : public DasState {
 public:
  virtual ~DasEngine() = default;
  virtual QpFactorization factorization() const noexcept = 0;
  virtual void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) = 0;
  virtual QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                         const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& x,
                         Eigen::VectorXd& y) = 0;
  virtual QpResult solve_from_unconstrained(const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                            const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                            const Eigen::VectorXd& ubA, Eigen::VectorXd& x, Eigen::VectorXd& y) = 0;
  virtual bool update_hessian(const Eigen::MatrixXd& P) noexcept = 0;
  // the kept active set (n_warm_ entries) re-added to fresh factors: the warm start
  virtual void reimpose_active_set() noexcept = 0;
};

template <class F>
class DualActiveSetT final : public DasEngine {
 public:
  QpFactorization factorization() const noexcept override { return F::kind; }

  void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) override {
    setup_problem(P, G, settings);
    f_.check_size(*this);
    f_.allocate(*this);
    setup_scales();
    f_.row_scales_setup(*this);
    setup_workspace();
  }

  // O(n³ + rows·n²), no allocation: refactors P, recomputes P⁻¹ and the selection scales, and
  // re-adds the last active set one constraint at a time
  bool update_hessian(const Eigen::MatrixXd& P) noexcept override {
    if (!refactor(P)) return false;
    f_.row_scales_update(*this);
    reimpose_active_set();  // the last active set, re-added under the new metric
    return true;
  }

  void reimpose_active_set() noexcept override {
    f_.reset_basis(*this);
    int qa = 0;
    for (int j = 0; j < n_warm_; ++j) {
      const int c = active_idx_[j];
      const signed char side = active_side_[j];
      f_.readd_direction(*this, c, side, qa);
      if (!add_constraint(qa)) continue;  // dependent under round-off: left out
      active_idx_[qa] = c;
      active_side_[qa] = side;
      ++qa;
    }
    n_warm_ = qa;
  }

  QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                 const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& x,
                 Eigen::VectorXd& y) override {
    // Unconstrained minimizer x = −P⁻¹ q, then the active-set iterations.
    if (q.size() != n_ || x.size() != n_ || !sizes_ok(lb, ub, lbA, ubA)) return QpResult{};  // kError, nothing touched
    x.noalias() = -Pinv_ * q;
    return iterate(lb, ub, lbA, ubA, x, y);
  }

  QpResult solve_from_unconstrained(const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                    const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                    const Eigen::VectorXd& ubA, Eigen::VectorXd& x, Eigen::VectorXd& y) override {
    if (z_unc.size() != n_ || x.size() != n_ || !sizes_ok(lb, ub, lbA, ubA)) return QpResult{};  // kError
    if (&x != &z_unc) x = z_unc;
    return iterate(lb, ub, lbA, ubA, x, y);
  }

 private:
  F f_;

  // The iterations follow docs/theory.md, section 8.8: a dual-feasible start (the warm start of
  // step 0, or the unconstrained minimizer), then step 1 (pick the most violated constraint) and
  // step 2 (step towards it until it is active, dropping the constraints that block the dual
  // step) until no constraint is violated, the iteration cap or the time budget is reached, or
  // step 2 finds the problem infeasible.
  QpResult iterate(const Eigen::VectorXd& lb, const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                   const Eigen::VectorXd& ubA, Eigen::VectorXd& x, Eigen::VectorXd& y) {
    const DasBounds b{lb, ub, lbA, ubA, n_};
    qa_ = 0;
    iter_ = 0;
    std::fill(is_active_.begin(), is_active_.end(), 0);
    budget_ = DasBudget{};
    budget_.timed = deadline_.active();
    budget_.every = deadline_.check_every > 0 ? deadline_.check_every : 1;
    f_.begin_solve(x);
    if (warm_start_ && n_warm_ > 0) {
      // the first clock read before the restore (O(n·q + rows)), which counts as iteration 0's
      if (time_up()) {
        qa_ = n_warm_;  // kept as it is for the next solve
        return finish(QpStatus::kTimeLimit, y);
      }
      if (!restore_active_set(b, x)) return finish(QpStatus::kTimeLimit, y);
    } else {
      f_.cold_start(*this);
    }
    if (nc_ > 0) g_times(x, gz_);
    for (;;) {
      int p = -1, side = 0;
      most_violated(b, x, p, side);
      if (p < 0) {
        f_.finish_optimal(*this, b, x);
        return finish(QpStatus::kOptimal, y);
      }
      if (iter_ >= settings_.max_iterations) return finish(QpStatus::kIterationLimit, y);
      if (time_up()) return finish(QpStatus::kTimeLimit, y);
      QpStatus stop = QpStatus::kOptimal;
      if (!add_violated(p, side, b, x, stop)) return finish(stop, y);
    }
  }

  // Step 0 (warm start). P and the constraint normals are fixed, so the factors of the previous
  // active set are still exact: only the point and the multipliers change with the new q and
  // bounds. x = minimizer on that face, u = its multipliers; constraints whose multipliers
  // turn negative are dropped until u ≥ 0, which is a dual-feasible start (G–I, sec. 4). False
  // when the time budget ran out meanwhile.
  bool restore_active_set(const DasBounds& b, Eigen::VectorXd& x) {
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
        f_.move_to_face(*this, x);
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
  // most one side of a constraint is violated: v = max(lo, hi) is its violation. p < 0: none.
  void most_violated(const DasBounds& b, const Eigen::VectorXd& x, int& p, int& side) const {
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

  // Step 2b: the partial (dual) step length t₁ with its blocking constraint k
  double dual_step_length(int& k) const {
    // t₁ = min { u_j / r_j : r_j > 0 }, the largest dual step that keeps u ≥ 0
    double t1 = kDasInf;
    k = -1;
    for (int j = 0; j < qa_; ++j) {
      if (r_[j] > settings_.zero_tol) {
        const double ratio = u_[j] / r_[j];
        if (ratio < t1) { t1 = ratio; k = j; }
      }
    }
    return t1;
  }

  // Step 2b: the full (primal) step length t₂ (infinity where there is none)
  double primal_step_length(int p, double sign, double bound, const Eigen::VectorXd& x) const {
    // t₂ = −s / (n⁺ᵀ step), the step that makes constraint p active
    // n⁺ᵀ step = ‖d₂‖² ≥ 0, against ‖d‖² = n⁺ᵀP⁻¹n⁺
    const double nz = f_.curvature(*this, p, sign);
    const double dd = f_.normal_norm2(*this, p);
    const double s = sign * ((p < n_ ? x[p] : gz_[p - n_]) - bound);  // < 0 while violated
    return (nz > settings_.zero_tol * (1.0 + dd)) ? -s / nz : kDasInf;
  }

  // Step 2: primal and dual steps until constraint p is active (true), or the solve stops with
  // `stop` (infeasible, iteration limit, time limit). The dual step t (u ← u − t r, u⁺ ← u⁺ + t)
  // goes along with the primal one (x ← x + t step) when there is a primal direction; a partial
  // step (t = t₁ < t₂) drops the blocking constraint k, a full step (t = t₂) adds p. No step at
  // all (t₁ = t₂ = ∞): the problem is infeasible.
  bool add_violated(int p, int side, const DasBounds& b, Eigen::VectorXd& x, QpStatus& stop) {
    const double sgn = static_cast<double>(side);
    const double bnd = b.of(p, side);
    double uplus = 0.0;
    bool d_ready = false;  // d = Jᵀ n⁺ is current (drops rotate it along with J)
    for (;;) {
      f_.directions(*this, p, sgn, d_ready);  // Step 2a
      d_ready = true;
      int k = -1;
      const double t1 = dual_step_length(k);
      const double t2 = primal_step_length(p, sgn, bnd, x);
      const double t = std::min(t1, t2);
      if (t == kDasInf) {
        stop = QpStatus::kInfeasible;
        return false;
      }
      ++iter_;
      if (t2 != kDasInf) {
        x.noalias() += t * step_;
        if (nc_ > 0) {
          g_times(step_, gstep_);
          gz_.noalias() += t * gstep_;
        }
      }
      for (int j = 0; j < qa_; ++j) u_[j] -= t * r_[j];
      uplus += t;
      if (t2 != kDasInf && t2 <= t1) {  // full step: p joins the active set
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

  bool add_constraint(int qa) {
    if (n_ - qa <= 0) return false;
    return f_.add_constraint(*this, qa);
  }

  void drop_constraint(int k, int qa, bool rotate_d = false) {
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
    f_.drop_rotations(*this, k, qa, rotate_d);
    R_.col(qa - 1).setZero();
    for (int col = k; col < qa - 1; ++col) rinv_[col] = 1.0 / R_(col, col);
  }

  // the solution's active set kept as the next warm start, and the multipliers y
  QpResult finish(QpStatus status, Eigen::VectorXd& y) {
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
};

}  // namespace mpic::detail
