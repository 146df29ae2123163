// mpic: dense dual active-set QP solver (Goldfarb & Idnani, Math. Programming 27, 1983).
#pragma once

#include "mpic/qp_solver.hpp"

#include <vector>

namespace mpic {

/// Goldfarb–Idnani dual active-set method for strictly convex QPs with box and two-sided
/// linear constraints. P = L Lᵀ is factorized once in setup(); every solve starts from the
/// unconstrained minimizer −P⁻¹q and adds the most violated constraint (row-normalized)
/// until the iterate is primal feasible, keeping dual feasibility throughout. With warm start
/// (default) it first re-imposes the previous active set and drops the constraints whose
/// multipliers turn negative, which starts from the previous face when it is still right. Two
/// representations of the active set (QpSettings::factorization): the null-space form keeps J
/// (columns orthonormal in the P metric) and an upper-triangular R, updated by a Householder
/// reflection (add) and Givens rotations (drop), O(n²) per iteration; the range-space form
/// keeps R alone (RᵀR = NₐᵀP⁻¹Nₐ) and reads the tables L⁻¹N, P⁻¹N of setup(), O(n·q + rows)
/// per iteration with q active constraints. No allocation after setup(). With a Deadline (set_deadline) it reads the clock
/// before its first iteration and then every Deadline::check_every iterations, and starts no
/// iteration after a read at or past the deadline, or after a read from which the interval
/// between two reads, as estimated from this and earlier solves (1.5 × a running average of
/// the measured ones), would end past it (QpStatus::kTimeLimit; the active set reached so far is
/// kept as the next warm start, since it is dual feasible).
class DualActiveSetSolver final : public QpSolver {
 public:
  void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) override;
  QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                 const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                 Eigen::VectorXd& y) override;
  QpResult solve_from_unconstrained(const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                    const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                    const Eigen::VectorXd& ubA, Eigen::VectorXd& z, Eigen::VectorXd& y) override;
  bool accepts_unconstrained_point() const override { return true; }
  QpCapabilities capabilities() const noexcept override {
    QpCapabilities c;
    c.allocation_free = true;
    return c;
  }
  void reset() override {
    n_warm_ = 0;
    warm_solves_ = cold_phase_;
  }
  /// Start each solve from the previous solution's active set (default on).
  void set_warm_start(bool on) { warm_start_ = on; }
  double cut_read() const noexcept override {
    return budget_.expired && budget_.have_read ? budget_.last_read : std::numeric_limits<double>::quiet_NaN();
  }
  /// Solves to skip before the first periodic cold start (which bounds round-off drift every
  /// 100,000 warm solves, 100 s at 1 kHz); solvers that run side by side get different phases
  /// so that their cold starts fall on different control steps.
  void set_cold_start_phase(int solves) override;
  static constexpr int cold_start_period() { return kColdEvery; }
  /// The factorization of the last setup() (QpSettings::factorization).
  QpFactorization factorization() const { return rs_ ? QpFactorization::kRangeSpace : QpFactorization::kNullSpace; }
  const char* name() const override { return "dual_active_set"; }
  void set_max_iterations(int n) override { settings_.max_iterations = n; }
  void set_row_structure(const RowStructure& s) override;
  void set_deadline(const Deadline& d) override { deadline_ = d; }
  /// O(n³ + rows·n²), no allocation: refactors P, recomputes P⁻¹ and the selection scales, and
  /// re-adds the last active set one constraint at a time (its multipliers are recomputed by the
  /// next solve's warm start).
  bool update_hessian(const Eigen::MatrixXd& P) noexcept override;
  QpWarmStart warm_start(int part = 0) const noexcept override;
  bool copy_warm_start(const QpSolver& from, int part = 0) noexcept override;

 private:
  // constraint normal of constraint c (bounds first, then rows), times side sign
  double dot_normal(int c, const Eigen::VectorXd& v) const;
  void jt_times_normal(int c, double sign, Eigen::VectorXd& d) const;
  void j_times(int first, int count, const Eigen::VectorXd& w, int w0, Eigen::VectorXd& out) const;
  void r_solve(int qa, Eigen::VectorXd& v) const;
  void rt_solve(int qa, Eigen::VectorXd& v) const;
  bool add_constraint(int qa);
  bool sizes_ok(const Eigen::VectorXd& lb, const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                const Eigen::VectorXd& ubA) const;
  // The bounds of one solve, constraint c = bounds first, then rows; side +1 lower, −1 upper.
  struct Bounds {
    const Eigen::VectorXd &lb, &ub, &lbA, &ubA;
    int n;
    double of(int c, int side) const {
      if (c < n) return side > 0 ? lb[c] : ub[c];
      return side > 0 ? lbA[c - n] : ubA[c - n];
    }
  };
  // The clock of a solve with a Deadline: read before the first iteration and then every
  // check_every iterations (see iterate()).
  struct Budget {
    bool timed = false, expired = false, have_read = false;
    int every = 1, next_check = 0;
    double last_read = 0.0;
  };
  // the active-set iterations from the unconstrained minimizer held in x (docs/theory.md, 8.8)
  QpResult iterate(const Eigen::VectorXd& lb, const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                   const Eigen::VectorXd& ubA, Eigen::VectorXd& x, Eigen::VectorXd& y);
  // Step 0 (warm start): the kept active set at the new data, with the constraints whose
  // multipliers are negative dropped; false when the time budget ran out meanwhile
  bool restore_active_set(const Bounds& b, Eigen::VectorXd& x);
  // Step 1: the violated inactive constraint that adding alone would cost the most (p < 0: none)
  void most_violated(const Bounds& b, const Eigen::VectorXd& x, int& p, int& side) const;
  // Step 2: primal and dual steps until constraint p is active (true), or the solve stops with
  // `stop` (infeasible, iteration limit, time limit)
  bool add_violated(int p, int side, const Bounds& b, Eigen::VectorXd& x, QpStatus& stop);
  // Step 2a: the primal direction step_ = J₂J₂ᵀn⁺ and the dual direction r_ = R⁻¹J₁ᵀn⁺ (d_ = Jᵀn⁺)
  void directions(int p, double sign, bool d_ready);
  // Step 2b: the partial (dual) step length t₁ with its blocking constraint k, and the full
  // (primal) step length t₂ (infinity where there is none)
  double dual_step_length(int& k) const;
  double primal_step_length(int p, double sign, double bound, const Eigen::VectorXd& x) const;
  // the solution's active set kept as the next warm start, and the multipliers y
  QpResult finish(QpStatus status, Eigen::VectorXd& y);
  bool time_up() noexcept;
  void drop_constraint(int k, int qa, bool rotate_d = false);
  // J = J0, then the kept active set (active_idx_/side_[0..n_warm_)) re-added: the warm start
  void reimpose_active_set() noexcept;
  // Range space. The tables W = L⁻¹N and V = P⁻¹N of every normal (bounds, then rows) from
  // J0_ = L⁻ᵀ and Pinv_, with wnorm2_ = ‖W_c‖² and the selection scales
  void build_range_tables() noexcept;
  // Step 2a in range space, for the normal n⁺ = sgn·N_p against the qa_ active ones (signed
  // columns Nₐ): a = NₐᵀP⁻¹n⁺ (in a_ already when a_ready), d₁ = R⁻ᵀa (d_[0..qa)), r = R⁻¹d₁
  // (r_), res = L⁻¹n⁺ − Wₐr with dn2_ = ‖res‖² = ‖d₂‖² (re-projected once when the
  // projection cancelled more than a digit), and, with want_step, step = P⁻¹n⁺ − Vₐr
  void rs_directions(int p, double sgn, bool a_ready, bool want_step);
  bool rs_add_constraint(int qa);            // add_constraint in range space
  void rs_drop_rotations(int k, int qa);     // drop_constraint's rotations in range space
  bool rotate_r_rows(int col, int qa, double& c, double& s);
  // the solution recomputed on the final active set from x_unc (no drift of the iterations)
  void polish(const Bounds& b, Eigen::VectorXd& x);

  bool rs_ = false;            // range-space form (QpSettings::factorization)
  Eigen::MatrixXd W_, V_;      // n × (n + nc): L⁻¹N_c and P⁻¹N_c, column c = constraint c
  Eigen::VectorXd wnorm2_;     // ‖W_c‖² = N_cᵀP⁻¹N_c
  Eigen::VectorXd a_, res_;    // range-space directions (rs_directions)
  Eigen::VectorXd xunc_;       // the solve's unconstrained minimizer (polish)
  double dn2_ = 0.0;

  int n_ = 0, nc_ = 0;
  QpSettings settings_;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> Gr_;  // G_, row-major
  Eigen::MatrixXd G_;          // nc × n (rows are normalized in ‖·‖ = 1 units via row_scale_)
  RowStructure rows_;          // G z in O(rows) when set (has_rows_)
  RowStructure::Workspace rows_ws_;  // its workspace
  bool has_rows_ = false;
  void g_times(const Eigen::VectorXd& v, Eigen::VectorXd& out);
  Eigen::VectorXd sel_bound_, sel_row_, row_tol_;  // 1/‖n‖_{P⁻¹} of each bound and row (selection scale)
  Eigen::MatrixXd Pinv_;       // P⁻¹ (dense: one GEMV per solve for the unconstrained point)
  Eigen::MatrixXd J0_;         // L⁻ᵀ
  Eigen::MatrixXd U_;          // workspace of update_hessian: P = UᵀU
  Eigen::MatrixXd J_, R_;
  Eigen::VectorXd rinv_;       // 1 / diag(R) (the small triangular solves multiply)
  Eigen::VectorXd d_, step_, r_, u_, gz_, gstep_, tmp_, hv_, hw_;
  std::vector<int> active_idx_;   // constraint index of active k
  std::vector<signed char> active_side_;  // +1 lower, −1 upper
  std::vector<signed char> is_active_;    // per constraint: 0 / ±1
  int n_warm_ = 0;          // size of the kept active set (0 = cold start)
  int warm_solves_ = 0;     // solves since the last cold start
  int cold_phase_ = 0;      // warm_solves_ after setup() and reset()
  bool j_rotated_ = false;  // J_ differs from J0_ (rotations since the last reset to J0_)
  // The drift is small: 200,000 closed-loop warm solves (51,000 active-set changes) at H = 20
  // differ from cold solves by 4e-12 (tests/cpp/test_solver.cpp checks 30,000 to 1e-9).
  static constexpr int kColdEvery = 100000;
  bool warm_start_ = true;
  Deadline deadline_;
  // the state of the solve in progress (iterate())
  int qa_ = 0;      // size of the active set
  int iter_ = 0;    // active-set changes so far
  Budget budget_;
  // the running average of the time between two clock reads of timed solves [clock units]
  // (time_up(): the next interval is taken as kIntervalMargin × it)
  double interval_avg_ = 0.0;
  static constexpr double kIntervalGain = 0.1, kIntervalMargin = 1.5, kIntervalDecay = 0.995;
};

}  // namespace mpic
