// mpic: QP backend interface.
//
//   minimize    ½ zᵀ P z + qᵀ z
//   subject to  lb  ≤ z   ≤ ub
//               lbA ≤ G z ≤ ubA          (±infinity = no bound)
//
// P (SPD) and G are fixed at setup(); q and all bounds change at every solve().
// Allocation: setup() is the only function that allocates. solve() of the built-in
// DualActiveSetSolver allocates nothing; the qpOASES backend's hotstart is outside our
// control and may allocate internally (see qpoases_backend.cpp), so it is a cross-checking
// backend, not the real-time default.
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <string>

#include "mpic/qp/clock.hpp"
#include "mpic/detail/row_structure.hpp"

namespace mpic {

using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

enum class QpBackend : int {
  kDualActiveSet = 0,  ///< built-in Goldfarb–Idnani dual active-set method (default, allocation free)
  kQpOases = 1,        ///< qpOASES 3.2 QProblem with hot start (the paper's solver)
};

enum class QpStatus : int { kOptimal = 0, kInfeasible, kIterationLimit, kError, kTimeLimit };

/// How the built-in dual active-set solver represents its active set (docs/theory.md, 8.8).
/// Both take the same iterations (the same constraint added or dropped at every step) and
/// differ in round-off only; which one is faster depends on the active set's size q.
enum class QpFactorization : int {
  /// J = L⁻ᵀQ (n × n) updated by a Householder reflection per add and Givens rotations per
  /// drop (Goldfarb–Idnani's form): O(n²) per iteration, less when q is close to n. The default.
  kNullSpace = 0,
  /// the tables L⁻¹N and P⁻¹N of every constraint normal N, computed at setup (2n(n + rows)
  /// doubles, at most 64 MB) and R alone (q × q, RᵀR = NₐᵀP⁻¹Nₐ): O(n·q + rows) per
  /// iteration, and the solution recomputed on the final active set (2 passes of O(n·q))
  kRangeSpace = 1,
};

/// Settings of a QP backend. The built-in solver uses every field; qpOASES only max_iterations
/// (its tolerances are those of its MPC options).
struct QpSettings {
  /// Iteration limit: active-set changes (adds and drops) per solve; the solve then stops with
  /// QpStatus::kIterationLimit. A count, no unit.
  int max_iterations = 200;
  /// Primal tolerance: a bound lb ≤ z ≤ ub counts as violated when it is exceeded by more than
  /// this, in the units of z; a row lbA ≤ G z ≤ ubA when it is exceeded by more than
  /// feasibility_tol·‖g_j‖, i.e. by feasibility_tol on the row normalized to ‖g_j‖ = 1.
  double feasibility_tol = 1e-10;
  /// Dual tolerance: on a warm start, a constraint of the previous active set stays active
  /// while its multiplier at the new data is ≥ −dual_tol (multiplier units: cost per unit of
  /// the constraint); below that it is dropped, most negative first.
  double dual_tol = 1e-12;
  /// Zero tolerance (dimensionless, on quantities of order one in the P metric): entries of
  /// the dual direction R⁻¹J₁ᵀn⁺ at or below it do not block a step; a primal curvature
  /// n⁺ᵀ(J₂J₂ᵀn⁺) at or below zero_tol·(1 + ‖Jᵀn⁺‖²) means no primal step; a new diagonal entry
  /// of R at or below it means that the constraint is linearly dependent on the active ones.
  double zero_tol = 1e-14;
  /// The factorization of the built-in solver (no effect on qpOASES).
  QpFactorization factorization = QpFactorization::kNullSpace;
};

struct QpResult {
  QpStatus status = QpStatus::kError;
  int iterations = 0;
  int n_active = -1;  ///< size of the final active set (−1 if the backend does not tell)
};

/// The warm start a solver keeps from one solve to the next, as copy_warm_start() reads it:
/// the last active set of a QP with n_var variables and n_con rows. Valid until the solver's
/// next call; n_var = −1 when the solver (or the part asked for) keeps none.
struct QpWarmStart {
  int n_var = -1, n_con = -1;
  int size = 0;                       ///< constraints in the active set
  const int* index = nullptr;         ///< their indices: bounds 0..n_var−1, then rows
  const signed char* side = nullptr;  ///< +1 lower bound active, −1 upper
  int solves = 0;                     ///< warm solves since the last periodic cold start
  bool relaxed = false;               ///< hard-first solvers: the last solution relaxed a soft row
};

/// The bounds of a QP, computed when a solver asks for them (QpSolver::solve_from_unconstrained_lazy):
/// a solver that first solves a smaller QP (HardFirstSolver) needs the full bounds only when
/// that one fails.
class QpBoundsSource {
 public:
  virtual ~QpBoundsSource() = default;
  /// The QP's bounds: lb, ub (one per variable), lbA, ubA (one per row of G).
  virtual void bounds(Eigen::VectorXd& lb, Eigen::VectorXd& ub, Eigen::VectorXd& lbA,
                      Eigen::VectorXd& ubA) const = 0;
  /// Optional: the bounds of the same QP with its soft rows held hard (RowStructure::held_hard:
  /// Δu variables only, one row per held row). False, with nothing written, when not available.
  virtual bool held_bounds(Eigen::VectorXd& lb, Eigen::VectorXd& ub, Eigen::VectorXd& lbA,
                           Eigen::VectorXd& ubA) const {
    (void)lb, (void)ub, (void)lbA, (void)ubA;
    return false;
  }
};

/// What a backend lets the controller build around it (QpSolver::capabilities()). The
/// controller asks for these instead of testing which backend it has, so that a new backend
/// keeps the paths below unless it opts out; a backend that opts out degrades as stated.
struct QpCapabilities {
  /// The soft QP of soft position/velocity rows is first solved with those rows held hard
  /// (HardFirstSolver, docs/theory.md 8.1: the held QP by the built-in solver, this backend on
  /// the soft QP when the held solution does not solve it). Without: this backend solves every
  /// soft QP itself (the same solution, more iterations).
  bool hard_first = true;
  /// Hard position/velocity/direction rows that turn infeasible: the same QP with those rows
  /// soft is solved (by the built-in solver) before the clamped IC fallback (kFlagRelaxedHard).
  /// Without: an infeasible QP gives Status::kInfeasible with the clamped IC command
  /// (kFlagFallback), which knows no position bound.
  bool relaxed_hard = true;
  /// solve() allocates nothing (a real-time backend).
  bool allocation_free = false;
};

class QpSolver {
 public:
  virtual ~QpSolver() = default;
  /// What the controller may build around this backend (see QpCapabilities).
  virtual QpCapabilities capabilities() const noexcept { return {}; }
  /// Allocates and factorizes. Throws std::invalid_argument if P is not SPD or sizes mismatch.
  virtual void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) = 0;
  /// Solves with new linear term and bounds; z holds the solution (or the last iterate).
  /// Wrongly sized arguments give QpStatus::kError (built-in solver), never an exception.
  /// y (size nV + nC, may be empty) receives multipliers with P z + q = y_b + Gᵀ y_c,
  /// y ≥ 0 on active lower bounds and y ≤ 0 on active upper bounds.
  virtual QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                         const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                         Eigen::VectorXd& y) = 0;
  /// Optional: the same solve when the caller already has the unconstrained minimizer
  /// z_unc = −P⁻¹ q (for MPIC it is the impedance-law rollout, eq. 24, O(H m²) instead of the
  /// O((mH)²) products 𝓕θ and P⁻¹q). Backends that need q return QpStatus::kError.
  virtual QpResult solve_from_unconstrained(const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                            const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                            const Eigen::VectorXd& ubA, Eigen::VectorXd& z, Eigen::VectorXd& y) {
    (void)z_unc, (void)lb, (void)ub, (void)lbA, (void)ubA, (void)z, (void)y;
    return QpResult{};
  }
  /// solve_from_unconstrained() with the bounds asked from `source` when needed, into lb, ub,
  /// lbA, ubA (the caller's storage, sized as for solve(); on return they hold the bounds the
  /// solve used, or are unchanged if it used only the held ones). This default asks for all of
  /// them first.
  virtual QpResult solve_from_unconstrained_lazy(const Eigen::VectorXd& z_unc, const QpBoundsSource& source,
                                                 Eigen::VectorXd& lb, Eigen::VectorXd& ub, Eigen::VectorXd& lbA,
                                                 Eigen::VectorXd& ubA, Eigen::VectorXd& z, Eigen::VectorXd& y) {
    source.bounds(lb, ub, lbA, ubA);
    return solve_from_unconstrained(z_unc, lb, ub, lbA, ubA, z, y);
  }
  /// True when solve_from_unconstrained() is implemented.
  virtual bool accepts_unconstrained_point() const { return false; }
  /// Forgets warm-start information.
  virtual void reset() = 0;
  virtual const char* name() const = 0;
  /// Changes the iteration cap without reallocating.
  virtual void set_max_iterations(int n) = 0;
  /// Optional: stop at `d` (see Deadline) from the next solve on, with QpStatus::kTimeLimit.
  /// Backends that cannot keep a deadline ignore it (the built-in solver keeps it).
  virtual void set_deadline(const Deadline& d) { (void)d; }
  /// Optional: the deadline clock's reading that ended the last solve (kTimeLimit), so that the
  /// caller can time what follows the cut without reading the clock again; NaN: unknown.
  virtual double cut_read() const noexcept { return std::numeric_limits<double>::quiet_NaN(); }
  /// Optional: a new Hessian P of the same size (G stays), in place and without allocation
  /// (online impedance, MPIC::set_impedance). The built-in solver refactors P and re-imposes
  /// its last active set under the new P as the next warm start. Returns false when the backend
  /// cannot (then call setup() again) or P is not positive definite (then nothing changed).
  virtual bool update_hessian(const Eigen::MatrixXd& P) noexcept {
    (void)P;
    return false;
  }
  /// Optional: the warm start this solver keeps (part > 0: that of a nested solver, for
  /// solvers built from several; see copy_warm_start).
  virtual QpWarmStart warm_start(int part = 0) const noexcept {
    (void)part;
    return {};
  }
  /// Optional: take from.warm_start(part) (same sizes and rows) as the next warm start,
  /// re-imposed under this solver's P, without allocation. False when not supported or the
  /// sizes differ.
  virtual bool copy_warm_start(const QpSolver& from, int part = 0) noexcept {
    (void)from, (void)part;
    return false;
  }
  /// Optional: solves to skip before the first periodic cold start, so that solvers running
  /// side by side cold-start on different steps (see DualActiveSetSolver). Others ignore it.
  virtual void set_cold_start_phase(int solves) { (void)solves; }
  /// Optional: the rows of G have the structure s (s.apply(z) = G z), which a backend may use for
  /// the products G z (setup time; allocates). Ignored by backends that cannot use it.
  virtual void set_row_structure(const RowStructure& s) { (void)s; }
};

/// Creates a backend. Throws std::invalid_argument if it was not compiled in.
std::unique_ptr<QpSolver> make_qp_solver(QpBackend backend);
const char* to_string(QpBackend b) noexcept;

}  // namespace mpic
