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

/// A QP backend: what its users need (setup, solve, settings, the result, its name and its
/// capabilities). A backend implements these alone; the library's own solvers also have fast
/// paths the controller uses internally (include/mpic/detail/qp_solver_internals.hpp), which a
/// backend without them does not miss in correctness.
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
  /// Forgets warm-start information.
  virtual void reset() = 0;
  virtual const char* name() const = 0;
  /// Changes the iteration cap without reallocating.
  virtual void set_max_iterations(int n) = 0;
  /// Optional: stop at `d` (see Deadline) from the next solve on, with QpStatus::kTimeLimit.
  /// Backends that cannot keep a deadline ignore it (the built-in solver keeps it).
  virtual void set_deadline(const Deadline& d) { (void)d; }
};

/// Creates a backend. Throws std::invalid_argument if it was not compiled in.
std::unique_ptr<QpSolver> make_qp_solver(QpBackend backend);
const char* to_string(QpBackend b) noexcept;

}  // namespace mpic
