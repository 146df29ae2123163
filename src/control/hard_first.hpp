// mpic: the hard-first decorator of a soft QP (docs/theory.md, section 8.1). Internal header.
#pragma once

#include "mpic/qp/qp_solver.hpp"
#include "mpic/detail/qp_solver_internals.hpp"
#include "mpic/detail/row_structure.hpp"

#include <memory>
#include <vector>

namespace mpic {

/// A QpSolver for a soft QP, z = [Δu; σ] with slack variables σ ≥ 0 (linear cost w₁) that
/// relax the soft rows of `rows`, which first solves the same QP with the soft rows held hard:
/// no slack variables, and the two one-sided rows of a soft bound as one two-sided row
/// (RowStructure::held_hard). Its plan Δu with σ = 0 is the soft QP's solution when the soft
/// QP's KKT conditions hold, i.e. when every slack's bound multiplier
///   λ_j = w₁ − Σ_{rows r of family j} |y_r| s_r      (stationarity in σ_j at σ_j = 0)
/// is ≥ 0 (y_r: the multipliers of the held rows, s_r: σ_j's coefficient in row r); the soft QP
/// is strictly convex, so that solution is unique. Otherwise (or when the held QP is
/// infeasible or hits its iteration cap) the soft QP is solved by `soft`, and while its
/// solutions relax a bound, the next solves go to it directly, back to hard first after a soft
/// solution with σ = 0. The held QP's P, G and bounds are the Δu parts of the soft QP's (the
/// rows have the same normalization), selected at setup and at each solve without allocation.
///
/// Speed families (velocity and direction-speed rows) are lexicographic (docs/theory.md 8.1,
/// "Speed rows first"): a held plan that keeps them is taken whatever λ_j (they are kept whenever
/// the held QP can keep them), and a soft solve weighs their slacks with
///   w₁' = max(w₁, κ (‖q_Δu‖₁ + ‖P_Δu‖₁ ‖b‖₁)),  κ = 10,  b_i = max(|lb_i|, |ub_i|) of the Δu box,
/// a bound on the 1-norm of the cost's gradient anywhere in the box, so that the relaxation is the
/// least the rows allow rather than one the impedance cost buys at the price w₁.
class HardFirstSolver final : public QpSolver, public detail::QpSolverInternals {
 public:
  /// soft: the soft QP's solver; rows: the soft QP's rows (its G has rows.rows() rows and
  /// rows.n_du() Δu columns before the slack columns); soft_linear: w₁.
  HardFirstSolver(std::unique_ptr<QpSolver> soft, std::unique_ptr<QpSolver> hard, const RowStructure& rows,
                  double soft_linear, bool speed_first = true);
  void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) override;
  QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                 const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                 Eigen::VectorXd& y) override;
  QpResult solve_from_unconstrained(const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                    const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                    const Eigen::VectorXd& ubA, Eigen::VectorXd& z, Eigen::VectorXd& y) override;
  /// From the held QP's bounds of `source` when it has them; the soft QP's only if that is solved.
  QpResult solve_from_unconstrained_lazy(const Eigen::VectorXd& z_unc, const detail::QpBoundsSource& source,
                                         Eigen::VectorXd& lb, Eigen::VectorXd& ub, Eigen::VectorXd& lbA,
                                         Eigen::VectorXd& ubA, Eigen::VectorXd& z, Eigen::VectorXd& y) override;
  bool accepts_unconstrained_point() const override {
    return detail::accepts_unconstrained_point(*soft_) && detail::accepts_unconstrained_point(*hard_);
  }
  void reset() override;
  const char* name() const override { return soft_->name(); }
  void set_max_iterations(int n) override;
  void set_deadline(const Deadline& d) override;
  bool update_hessian(const Eigen::MatrixXd& P) noexcept override;
  /// part 0: the soft solver's (with `relaxed`), part 1: the held QP's solver's.
  detail::QpWarmStart warm_start(int part = 0) const noexcept override;
  bool copy_warm_start(const QpSolver& from, int part = 0) noexcept override;
  /// The soft solver's phase (the held QP's solver keeps its own).
  void set_cold_start_phase(int solves) override { detail::set_cold_start_phase(*soft_, solves); }
  void set_row_structure(const RowStructure& s) override { detail::set_row_structure(*soft_, s); }
  /// The clock read that cut the last solve: the held QP's or the soft QP's, whichever ran last.
  double cut_read() const noexcept override { return last_soft_ ? detail::cut_read(*soft_) : detail::cut_read(*hard_); }

 private:
  // the held QP's bounds from the soft QP's (no allocation)
  void select_bounds(const Eigen::VectorXd& lb, const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                     const Eigen::VectorXd& ubA);
  // the held QP's solution solves the soft QP (λ_j ≥ 0 for every slack j)
  bool keeps_kkt();
  // the multipliers of the soft QP from the held QP's (y of size n_var + rows)
  void soft_multipliers(Eigen::VectorXd& y) const;
  // whether the arguments have the QP's sizes
  bool sized(const Eigen::VectorXd& point, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
             const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, const Eigen::VectorXd& z) const;
  // one solve from the soft QP's bounds; q == nullptr: from the unconstrained point z_unc
  QpResult run(const Eigen::VectorXd* q, const Eigen::VectorXd* z_unc, const Eigen::VectorXd& lb,
               const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA,
               Eigen::VectorXd& z, Eigen::VectorXd& y);
  // the held QP on hlb_, hub_ and the row bounds hlbA, hubA; its solution is taken into z, y
  // when it keeps the soft QP's KKT conditions (held_ok)
  QpResult held_solve(const Eigen::VectorXd* q, const Eigen::VectorXd* z_unc, const Eigen::VectorXd& hlbA,
                      const Eigen::VectorXd& hubA, Eigen::VectorXd& z, Eigen::VectorXd& y, bool& held_ok);
  // the soft QP, after a held solve of `held_iterations` that did not solve it
  QpResult soft_solve(const Eigen::VectorXd* q, const Eigen::VectorXd* z_unc, const Eigen::VectorXd& lb,
                      const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA,
                      Eigen::VectorXd& z, Eigen::VectorXd& y, int held_iterations);

  std::unique_ptr<QpSolver> soft_, hard_;
  detail::QpSolverInternals *soft_in_, *hard_in_;  // their internal sides (nullptr: none), cached
  RowStructure rows_, held_;
  std::vector<int> lower_, upper_;  // per held row: the soft row of its lower / upper bound (−1: none)
  std::vector<int> lo_dst_, lo_src_, hi_dst_, hi_src_;  // held row ← soft row of each existing side
  // per slack j: its family's held rows fam_row_[fam_ptr_[j] .. fam_ptr_[j+1]) and the slack's
  // |coefficient| in their soft rows
  std::vector<int> fam_ptr_, fam_row_;
  std::vector<double> fam_coef_;
  double w1_;
  // per slack: a speed family (velocity or direction rows), and P's slack diagonal w₂
  std::vector<char> speed_;
  bool any_speed_ = false;
  bool speed_first_ = true;  // MpicSettings::soft_speed_first
  Eigen::VectorXd w2_;
  double p_norm1_ = 0.0;       // ‖P_Δu‖₁ (largest column sum)
  Eigen::VectorXd qw_, zw_;    // q or z_unc with the speed slacks' weight w₁'
  void set_norms(const Eigen::MatrixXd& P) noexcept;  // w2_, p_norm1_ from P
  // w₁' of the speed families for this solve (w₁ when there are none)
  double speed_weight(const Eigen::VectorXd* q, const Eigen::VectorXd* z_unc, const Eigen::VectorXd& lb,
                      const Eigen::VectorXd& ub) const;
  int nu_ = 0, nv_ = 0, nr_ = 0;
  Eigen::MatrixXd Ph_;                                    // P's Δu block (update_hessian)
  Eigen::VectorXd hq_, hlb_, hub_, hlbA_, hubA_, hz_, hy_;  // the held QP's data and solution
  Eigen::VectorXd acc_;  // Σ |y_r| s_r per slack
  bool last_soft_ = false;  // the last solve ended in the soft QP (cut_read())
  bool soft_last_ = false;  // the last soft solution relaxed a bound: solve the soft QP directly
  bool same_rows_ = false;  // no bound pair merged: the held rows are the soft rows
};

}  // namespace mpic
