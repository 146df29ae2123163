// mpic: how MPIC solves its QP (internal header). MPIC (controller.cpp) is the safety shell:
// input checks, reference shaping and the fallback of invalid or stale data. Below it, one
// QpStrategy solves the QP of a valid step: CoupledQp the QP of eq. 23 as one problem,
// SplitQp the m per-axis QPs of a problem that separates (docs/theory.md 8.5), each a CoupledQp.
#pragma once

#include "mpic/mpc/condensed.hpp"
#include "mpic/control/controller.hpp"
#include "mpic/qp/qp_solver.hpp"
#include "mpic/detail/qp_solver_internals.hpp"
#include "safe_cut.hpp"

#include <memory>
#include <vector>

namespace mpic {
namespace detail {

/// Every |a_i| finite (short vectors: a plain loop, long ones: a vectorized sum).
bool all_finite(const double* a, Eigen::Index size);

/// The clamped IC fallback (docs/theory.md 8.6): the IC law (eq. 6) on x, u, xr, ur (the caller
/// fills them), clamped to the speed, acceleration and Δu bounds; with `brake` the damping term
/// alone. The command is then certified against the speed rows (velocity box and direction rows):
/// it is blended with the uniform braking of u_{−1} so that both the next speed and the speed at
/// which that braking stops lie inside them (8.6). Workspace sized at construction.
class ClampedIc {
 public:
  explicit ClampedIc(int m);
  Eigen::VectorXd x, u, xr, ur;  ///< state, u_{−1}, stage-0 reference
  /// x, u, xr, ur from the step's data as they are.
  void load(const Eigen::VectorXd& x0, const MpicInput& in);
  /// The command into out (u, du, x_pred; no slack), for the problem p.
  void command(const CondensedProblem& p, double dt, bool brake, MpicOutput& out);

 private:
  Eigen::VectorXd uic_;
  Eigen::VectorXd ub_, uc_, w_, lam_, stop_;  // braking, clamped target, trial, Λ per group, stop speed
  Eigen::VectorXi group_;                     // axes the direction rows couple share a group
  /// The largest excess [m/s] of the next speed and of the braking stop speed over the speed rows,
  /// for the command w from u_{−1} = u (the state x); +inf if w cannot be braked (a zero Δu side).
  double speed_excess(const Limits& L, double dt, const Eigen::VectorXd& w);
};

/// What the last solve used besides the QP's own solution.
struct StepReport {
  bool shifted = false;    ///< (part of) the command is the shifted previous plan (kFlagShiftedPlan)
  bool relaxed = false;    ///< the relaxed QP of infeasible hard rows (kFlagRelaxedHard)
  bool fell_back = false;  ///< split: some axis used the clamped IC fallback
  bool safe_cut = false;   ///< (part of) the command is the first-stage safety QP's (kFlagSafeCut)
  int cut_phase = 0;       ///< its largest phase (SafeCut::command): 2, 3 = first-stage rows not all met
  double cut_at = std::numeric_limits<double>::quiet_NaN();  ///< the clock read that cut the first solve (QpSolver::cut_read)
};

class SplitQp;
class CoupledQp;

/// One QP strategy for the full problem p, which MPIC owns (so that MPIC::problem() stays one
/// object) and passes to every call. Built (allocating) at setup; solve() and the online
/// changes allocate nothing.
class QpStrategy {
 public:
  virtual ~QpStrategy() = default;
  /// The QP of a checked, valid step (x0: the checked state): its solution, or the shifted
  /// plan, the relaxed QP or the clamped IC fallback, into out. Never throws.
  virtual Status solve(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in, MpicOutput& out,
                       StepReport& rep) noexcept = 0;
  /// New impedance values in place, p's too (same dimension); false when a Hessian was not SPD.
  virtual bool set_impedance(CondensedProblem& p, const Impedance& imp) noexcept = 0;
  /// New limit values with the same rows in place, p's too; false when the rows differ.
  virtual bool set_limit_values(CondensedProblem& p, const Limits& lim) noexcept = 0;
  /// Forgets the warm starts and plans.
  virtual void reset() = 0;
  virtual void set_deadline(const Deadline& d) = 0;
  virtual void set_max_iterations(int n) = 0;
  /// No plan to shift after this step (axes too: the per-axis plans as well).
  virtual void invalidate_plan(bool axes) noexcept = 0;
  /// The warm starts and plans of `from` (request swaps), where the sizes match.
  virtual void take_run_state(const QpStrategy& from) noexcept = 0;
  /// This strategy as a split one (nullptr when coupled), and as a coupled one.
  virtual const SplitQp* split() const noexcept { return nullptr; }
  virtual const CoupledQp* coupled() const noexcept { return nullptr; }
};

/// The QP of eq. 23 as one problem, with the hard-first solver for soft rows, the relaxed QP
/// for infeasible hard state rows, the shifted plan for a step cut by the time budget and the
/// clamped IC fallback.
class CoupledQp final : public QpStrategy {
 public:
  /// p: the problem (imp and limits built it); s: validated settings, s.max_iterations the
  /// cap (0: auto, resolved here). backend: the QP solver (not set up; nullptr: that of
  /// s.backend); its capabilities() decide the hard-first and relaxed-hard paths.
  CoupledQp(const CondensedProblem& p, const Impedance& imp, const Limits& limits, const MpicSettings& s,
            bool predict, std::unique_ptr<QpSolver> backend = nullptr);
  Status solve(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in, MpicOutput& out,
               StepReport& rep) noexcept override {
    return solve_from(p, x0, in, out, nullptr, rep);
  }
  /// solve() when zu (not null) already holds the unconstrained point (the split path's).
  Status solve_from(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in, MpicOutput& out,
                    const Eigen::VectorXd* zu, StepReport& rep) noexcept;
  bool set_impedance(CondensedProblem& p, const Impedance& imp) noexcept override;
  bool set_limit_values(CondensedProblem& p, const Limits& lim) noexcept override {
    return set_limit_values(p, lim, -1);
  }
  /// axis ≥ 0: entry `axis` of every bound of lim (a per-axis problem).
  bool set_limit_values(CondensedProblem& p, const Limits& lim, int axis) noexcept;
  void reset() override;
  void set_deadline(const Deadline& d) override;
  void set_max_iterations(int n) override;
  void invalidate_plan(bool) noexcept override { plan_ok_ = solution_ok_ = false; }
  void take_run_state(const QpStrategy& from) noexcept override;
  const CoupledQp* coupled() const noexcept override { return this; }
  int max_iterations() const { return max_iterations_; }
  /// The QP solver of the problem (a HardFirstSolver around the backend on the hard-first path).
  const QpSolver& solver() const { return *solver_; }
  /// The relaxed-hard path is built.
  bool has_relaxed_path() const { return relaxed_ != nullptr; }
  /// The solver takes the unconstrained point, or the problem has no constraints.
  bool takes_unconstrained_point() const { return solver_from_unconstrained_ != nullptr || !has_constraints_; }
  void set_cold_start_phase(int solves) { detail::set_cold_start_phase(*solver_, solves); }

 private:
  // the previous plan shifted by one stage, if it keeps every row at the current state
  bool shifted_plan(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in, MpicOutput& out);
  // infeasible hard position/velocity rows: the soft version of the same QP
  bool relaxed_solve(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in,
                     const Eigen::VectorXd& zu, MpicOutput& out);

  MpicSettings settings_;
  bool has_constraints_;
  int max_iterations_ = 0;
  bool predict_;                            // false for the per-axis problems (SplitQp predicts)
  std::unique_ptr<QpSolver> solver_;
  // the solver's internal side when it takes the unconstrained point (else nullptr), cached
  detail::QpSolverInternals* solver_from_unconstrained_ = nullptr;
  bool solver_active_ = false;              // the backend's last solution had active constraints
  bool box_ready_ = false;  // lb_, ub_ hold the Δu box of a problem without rows (split axes)
  // workspace (ws_: of the problem this strategy was built on)
  CondensedWorkspace ws_;
  Eigen::VectorXd c_, q_, lb_, ub_, lbA_, ubA_, z_, zu_, y_;
  // the last solved (or shifted) plan, for a step cut by the time budget
  Eigen::VectorXd plan_, gz_;
  bool plan_ok_ = false;  // plan_ is the solution of the last step (shifted once at most)
  // the first-stage safety QP of a cut step (docs/theory.md 8.10)
  std::unique_ptr<SafeCut> cut_;
  Eigen::VectorXd cut_du0_;
  // the last solution (solved or relaxed QP) and the steps since, the safety QP's tail
  Eigen::VectorXd solution_;
  int solution_age_ = 0;
  bool solution_ok_ = false;
  // the cut's command from SafeCut into out (false: none)
  bool safe_cut(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in, MpicOutput& out,
                StepReport& rep);
  Eigen::VectorXd cut_dv_, cut_du_;  // its output slack: dⱼᵀv₀ and dⱼᵀu₀ per direction row
  // Hard position/velocity/direction rows that turn infeasible: the same QP with those rows
  // soft (built at setup when there are such rows), solved before the clamped IC fallback.
  std::unique_ptr<CondensedProblem> relaxed_;
  std::unique_ptr<QpSolver> relaxed_solver_;
  CondensedWorkspace relaxed_ws_;
  Eigen::VectorXd rlb_, rub_, rlbA_, rubA_, rz_, rzu_;
  // the relaxed QP's speed slacks (velocity and direction families, MpicSettings::
  // soft_speed_first) weighed by w₁' as on the hard-first path (HardFirstSolver): per slack,
  // speed or not; P's slack diagonal w₂ and ‖P_Δu‖₁
  std::vector<char> relaxed_speed_;
  Eigen::VectorXd relaxed_w2_;
  double relaxed_p_norm1_ = 0.0;
  // lb_, ub_, lbA_, ubA_ hold this step's bounds (computed by shifted_plan, used by safe_cut)
  bool step_bounds_ = false;
  ClampedIc ic_;
};

/// With diagonal M_v, D_v, K_v, R, 𝓗 and 𝓕 have no cross-axis terms: the QP of eq. 23 separates
/// into independent QPs, one CoupledQp per group of axes that rows couple. Per-axis bounds couple
/// nothing (a group per axis, H variables each); the direction-speed rows (speed polytopes) couple
/// the axes they touch, which form one group with the family's one slack (e.g. x, y, z with 3H
/// variables, and rx, ry, rz alone).
class SplitQp final : public QpStrategy {
 public:
  /// groups: the axes of each group, ascending (group_axes()).
  SplitQp(const CondensedProblem& full, const Impedance& imp, const Limits& limits, const MpicSettings& s,
          std::vector<std::vector<int>> groups);
  Status solve(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in, MpicOutput& out,
               StepReport& rep) noexcept override;
  bool set_impedance(CondensedProblem& p, const Impedance& imp) noexcept override;
  bool set_limit_values(CondensedProblem& p, const Limits& lim) noexcept override;
  void reset() override;
  void set_deadline(const Deadline& d) override;
  void set_max_iterations(int n) override;
  void invalidate_plan(bool axes) noexcept override;
  void take_run_state(const QpStrategy& from) noexcept override;
  const SplitQp* split() const noexcept override { return this; }
  int max_iterations() const;
  const std::vector<std::vector<int>>& groups() const { return groups_; }

 private:
  // the group's limits taken from lim (in place: sizes fixed at setup)
  void group_limits(const Limits& lim, std::size_t g, Limits& out) const noexcept;
  std::vector<std::vector<int>> groups_;
  std::vector<int> group_size_;                // groups_[g].size()
  std::vector<char> has_dirs_;                 // the group holds the direction rows
  std::vector<Limits> group_lim_;              // set_limit_values' workspace per group
  std::vector<Eigen::MatrixXd> gM_, gD_, gK_;  // set_impedance's workspace per group
  // one problem and its strategy per group (the full problem does the joint rollout and prediction)
  std::vector<std::unique_ptr<CondensedProblem>> axis_problem_;
  std::vector<std::unique_ptr<CoupledQp>> axes_;
  std::vector<Impedance> axis_imp_;            // set_impedance's 1-D impedances
  std::vector<MpicInput> axis_in_;
  std::vector<MpicOutput> axis_out_;
  std::vector<Eigen::VectorXd> axis_zu_;       // the axes' unconstrained points
  std::vector<std::vector<int>> slack_map_;    // axis slack → slack of the full problem
  bool take_zu_ = false;  // every axis starts from the point computed here for all axes at once
  Eigen::VectorXd zu_;
  CondensedWorkspace full_ws_;  // of the full problem
};

/// The groups of axes the QP separates into (see SplitQp): one group of every axis a direction
/// row touches, every other axis alone. A single group when M_v, D_v, K_v or R is not diagonal.
std::vector<std::vector<int>> group_axes(const Impedance& imp, const Limits& limits, const Eigen::MatrixXd& R);

/// The lookahead L of MpicSettings::lookahead_steps (−1: auto) for these limits.
int resolve_lookahead(const MpicSettings& s, const Limits& lim);

/// The CondensedSettings of these settings and limits (the lookahead resolved).
CondensedSettings condensed_settings(const MpicSettings& s, const Limits& lim);

/// The full problem of these settings.
CondensedProblem make_problem(const Impedance& imp, const Limits& limits, const MpicSettings& s);

/// The strategy for the problem p of these settings (split when it separates and s.decouple
/// allows), with s.max_iterations set to the resolved cap. Throws std::invalid_argument for
/// decouple = 1 on a problem that does not separate.
std::unique_ptr<QpStrategy> make_qp_strategy(const CondensedProblem& p, const Impedance& imp, const Limits& limits,
                                             MpicSettings& s);

}  // namespace detail
}  // namespace mpic
