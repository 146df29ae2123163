// mpic, internal: the fast paths a QP backend may offer the controller beyond the public
// QpSolver (include/mpic/qp/qp_solver.hpp). The library's own solvers (DualActiveSetSolver, the
// hard-first decorator) implement QpSolverInternals next to QpSolver; the MPIC's strategies
// (src/control/) reach it through the free functions below, which fall back on what the public
// interface gives when a backend does not implement it. A backend written against the public
// header alone works unchanged: it is solved through QpSolver::solve and set up again where a
// fast path would have refactored in place.
//
// Not part of the public API: names and signatures here may change between releases.
#pragma once

#include <Eigen/Dense>
#include <limits>

#include "mpic/detail/row_structure.hpp"
#include "mpic/qp/qp_solver.hpp"

namespace mpic {
namespace detail {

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

/// The bounds of a QP, computed when a solver asks for them (solve_from_unconstrained_lazy):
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

/// The internal side of a QP solver. A class implements it next to QpSolver (class S : public
/// QpSolver, public detail::QpSolverInternals); every member has the behaviour of a backend
/// without that fast path as its default.
class QpSolverInternals {
 public:
  virtual ~QpSolverInternals() = default;
  /// The same solve as QpSolver::solve when the caller already has the unconstrained minimizer
  /// z_unc = −P⁻¹ q (for MPIC it is the impedance-law rollout, eq. 24, O(H m²) instead of the
  /// O((mH)²) products 𝓕θ and P⁻¹q). Without it: QpStatus::kError.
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
  /// The deadline clock's reading that ended the last solve (kTimeLimit), so that the caller
  /// can time what follows the cut without reading the clock again; NaN: unknown.
  virtual double cut_read() const noexcept { return std::numeric_limits<double>::quiet_NaN(); }
  /// A new Hessian P of the same size (G stays), in place and without allocation (online
  /// impedance, MPIC::set_impedance). The built-in solver refactors P and re-imposes its last
  /// active set under the new P as the next warm start. False when the solver cannot (then call
  /// setup() again) or P is not positive definite (then nothing changed).
  virtual bool update_hessian(const Eigen::MatrixXd& P) noexcept {
    (void)P;
    return false;
  }
  /// The warm start this solver keeps (part > 0: that of a nested solver, for solvers built
  /// from several; see copy_warm_start).
  virtual QpWarmStart warm_start(int part = 0) const noexcept {
    (void)part;
    return {};
  }
  /// Take warm_start(from, part) (same sizes and rows) as the next warm start, re-imposed under
  /// this solver's P, without allocation. False when not supported or the sizes differ.
  virtual bool copy_warm_start(const QpSolver& from, int part = 0) noexcept {
    (void)from, (void)part;
    return false;
  }
  /// Solves to skip before the first periodic cold start, so that solvers running side by side
  /// cold-start on different steps (see DualActiveSetSolver).
  virtual void set_cold_start_phase(int solves) { (void)solves; }
  /// The rows of G have the structure s (s.apply(z) = G z), which the solver may use for the
  /// products G z (setup time; allocates).
  virtual void set_row_structure(const RowStructure& s) { (void)s; }
};

/// The internal side of s, nullptr when s implements only the public QpSolver.
inline QpSolverInternals* internals(QpSolver& s) noexcept { return dynamic_cast<QpSolverInternals*>(&s); }
inline const QpSolverInternals* internals(const QpSolver& s) noexcept {
  return dynamic_cast<const QpSolverInternals*>(&s);
}

// The fast paths of any QpSolver: the solver's own when it implements QpSolverInternals, the
// defaults above otherwise. None allocates (dynamic_cast of a pointer does not).

inline bool accepts_unconstrained_point(const QpSolver& s) {
  const QpSolverInternals* i = internals(s);
  return i && i->accepts_unconstrained_point();
}
inline QpResult solve_from_unconstrained(QpSolver& s, const Eigen::VectorXd& z_unc, const Eigen::VectorXd& lb,
                                         const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                                         const Eigen::VectorXd& ubA, Eigen::VectorXd& z, Eigen::VectorXd& y) {
  QpSolverInternals* i = internals(s);
  return i ? i->solve_from_unconstrained(z_unc, lb, ub, lbA, ubA, z, y) : QpResult{};
}
inline QpResult solve_from_unconstrained_lazy(QpSolver& s, const Eigen::VectorXd& z_unc,
                                              const QpBoundsSource& source, Eigen::VectorXd& lb,
                                              Eigen::VectorXd& ub, Eigen::VectorXd& lbA, Eigen::VectorXd& ubA,
                                              Eigen::VectorXd& z, Eigen::VectorXd& y) {
  if (QpSolverInternals* i = internals(s)) return i->solve_from_unconstrained_lazy(z_unc, source, lb, ub, lbA, ubA, z, y);
  source.bounds(lb, ub, lbA, ubA);
  return QpResult{};
}
inline double cut_read(const QpSolver& s) noexcept {
  const QpSolverInternals* i = internals(s);
  return i ? i->cut_read() : std::numeric_limits<double>::quiet_NaN();
}
inline bool update_hessian(QpSolver& s, const Eigen::MatrixXd& P) noexcept {
  QpSolverInternals* i = internals(s);
  return i && i->update_hessian(P);
}
inline QpWarmStart warm_start(const QpSolver& s, int part = 0) noexcept {
  const QpSolverInternals* i = internals(s);
  return i ? i->warm_start(part) : QpWarmStart{};
}
inline bool copy_warm_start(QpSolver& to, const QpSolver& from, int part = 0) noexcept {
  QpSolverInternals* i = internals(to);
  return i && i->copy_warm_start(from, part);
}
inline void set_cold_start_phase(QpSolver& s, int solves) {
  if (QpSolverInternals* i = internals(s)) i->set_cold_start_phase(solves);
}
inline void set_row_structure(QpSolver& s, const RowStructure& rs) {
  if (QpSolverInternals* i = internals(s)) i->set_row_structure(rs);
}

}  // namespace detail
}  // namespace mpic
