// mpic: dense dual active-set QP solver (Goldfarb & Idnani, Math. Programming 27, 1983).
#pragma once

#include <limits>
#include <memory>

#include "mpic/detail/qp_solver_internals.hpp"
#include "mpic/qp/qp_solver.hpp"

namespace mpic {

namespace detail {
class DasEngine;  // the iterations on one factorization (src/qp/dual_active_set_iterations.hpp)
}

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
/// per iteration with q active constraints. setup() picks the form once; the iterations do not
/// branch on it. No allocation after setup(). With a Deadline (set_deadline) it reads the clock
/// before its first iteration and then every Deadline::check_every iterations, and starts no
/// iteration after a read at or past the deadline, or after a read from which the interval
/// between two reads, as estimated from this and earlier solves (1.5 × a running average of
/// the measured ones), would end past it (QpStatus::kTimeLimit; the active set reached so far is
/// kept as the next warm start, since it is dual feasible).
class DualActiveSetSolver final : public QpSolver, public detail::QpSolverInternals {
 public:
  DualActiveSetSolver();
  ~DualActiveSetSolver() override;
  DualActiveSetSolver(DualActiveSetSolver&&) noexcept;
  DualActiveSetSolver& operator=(DualActiveSetSolver&&) noexcept;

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
  void reset() override;
  /// Start each solve from the previous solution's active set (default on).
  void set_warm_start(bool on);
  double cut_read() const noexcept override;
  /// Solves to skip before the first periodic cold start (which bounds round-off drift every
  /// 100,000 warm solves, 100 s at 1 kHz); solvers that run side by side get different phases
  /// so that their cold starts fall on different control steps.
  void set_cold_start_phase(int solves) override;
  static constexpr int cold_start_period() { return kColdStartPeriod; }
  /// The factorization of the last setup() (QpSettings::factorization).
  QpFactorization factorization() const;
  const char* name() const override { return "dual_active_set"; }
  void set_max_iterations(int n) override;
  void set_row_structure(const RowStructure& s) override;
  void set_deadline(const Deadline& d) override;
  /// O(n³ + rows·n²), no allocation: refactors P, recomputes P⁻¹ and the selection scales, and
  /// re-adds the last active set one constraint at a time (its multipliers are recomputed by the
  /// next solve's warm start).
  bool update_hessian(const Eigen::MatrixXd& P) noexcept override;
  detail::QpWarmStart warm_start(int part = 0) const noexcept override;
  bool copy_warm_start(const QpSolver& from, int part = 0) noexcept override;

  /// Warm solves between two periodic cold starts.
  static constexpr int kColdStartPeriod = 100000;

 private:
  std::unique_ptr<detail::DasEngine> engine_;  // the iterations on the factorization of setup()
};

}  // namespace mpic
