// mpic: the command of a step whose QP the time budget cut (internal header; docs/theory.md 8.10).
#pragma once

#include "mpic/mpc/condensed.hpp"
#include "mpic/control/controller.hpp"
#include "mpic/qp/dual_active_set.hpp"

#include <vector>

namespace mpic {
namespace detail {

/// The first-stage safety QP of a cut step. Its variable is Δu₀ alone (m entries, and slacks);
/// the plan it stands for continues with a given tail Δu_k, k ≥ 1 (the last solution's, where
/// there is one: the cut carries on with its braking; zero otherwise: u₀ held). Its rows are
///   * the first-stage rows of the full QP of eq. 23, i.e. the rows that Δu₀ alone decides: the
///     Δu box on Δu₀ and the acceleration bounds on u₀ (as variable bounds), the velocity,
///     position and direction-speed rows of x₁ (eq. 13: v₁ = v₀ + T_s u₀, p₁ = p₀ + T_s v₀ +
///     ½T_s² u₀), hard and soft alike;
///   * the same state bounds on that trajectory at stages 2, 4, 8, … and H + L (the full
///     problem's last predicted stage), soft with one slack: the braking the full horizon
///     sees, which a first-stage-only command would not; one slack per bound (face, or axis and
///     side) over those stages, with the full QP's penalty (w₁' for the speed bounds and the
///     hard rows, as the full QP's speed rows); a bound's rows there are parallel with the same
///     slack, so the QP carries one row per bound, the tightest over the stages.
/// Its cost is ‖Δu₀ − t‖²_R, t the tail's own first move (continuing the last solution) or,
/// without a tail, the MPIC cost with H = 1 (eq. 15 at k = 0): t = u_IC − u₋₁ with u_IC the IC
/// law (eq. 6) on the step's data; plus the slack penalty of the full QP on the later stages.
///
/// Phases (each an exact solve of a strictly convex QP with m + 2 variables, or m + one slack
/// per bound, by the dual active-set method, which terminates finitely and certifies
/// infeasibility; each with an iteration cap that bounds the cut's cost, phase 1 at its cap
/// taking the least violation's command, which keeps the same first-stage rows). The least largest violation of the first-stage rows is solved first (the
/// small QP), which tells which of these applies; then phase 1, with the first-stage rows as
/// they are (1.) or widened by that least violation (2., 3.: the same violations, and the
/// later stages seen):
///   1. every first-stage row hard: if feasible, the command keeps every first-stage row, a
///      superset of those the full QP keeps;
///   2. otherwise (no Δu₀ in the box keeps them all, so the full QP cannot either) the largest
///      violation of a soft first-stage row, in the full QP's slack units (Δu units: the
///      violation over ∂row/∂Δu₀), is minimized with the hard ones held; no Δu₀ of the box
///      that keeps the hard rows, the full QP's included, violates less (to
///      excess_bound());
///   3. the hard first-stage rows infeasible as well: the largest violation of the hard rows
///      and that of the soft rows, both minimized (the full QP then relaxes its hard rows).
/// Setup allocates; command() does not.
class SafeCut {
 public:
  SafeCut(const CondensedProblem& p, const MpicSettings& s);
  /// Δu₀ of the cut step into du0 (size m); returns the phase (1, 2, 3), or 0 when there is no
  /// command (the box and the acceleration bounds on u₀ leave no Δu₀, or a solver failed).
  int command(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in,
              Eigen::VectorXd& du0) noexcept {
    return command(p, x0, in, nullptr, 0, du0);
  }
  /// With the last solution `plan` (Δu₀..Δu_{H−1} of a step `age` ≥ 1 steps ago; nullptr: none):
  /// the target Δu_age and the tail Δu_{age+k} (zero past the plan's end).
  int command(const CondensedProblem& p, const Eigen::VectorXd& x0, const MpicInput& in,
              const Eigen::VectorXd* plan, int age, Eigen::VectorXd& du0) noexcept;
  /// Active-set iterations of the last command() (all phases).
  int iterations() const { return iterations_; }
  /// The bound on phase 2's (and 3's) excess over the minimal largest violation [Δu units]:
  /// λ_max(R)·D²/(2W), D the diameter of the Δu box (1 when it is unbounded).
  double excess_bound() const { return excess_bound_; }
  int rows() const { return static_cast<int>(rows_.size()); }
  /// The rows of phase 1's QP (the first-stage rows and one per bound of the later stages).
  int qp_rows() const { return n1_ + nf_; }
  /// The most active-set iterations of one command() (all phases, each QP at its cap).
  int max_iterations() const { return max_iterations_; }

 private:
  enum Kind : int { kVel = 0, kPos = 1, kDir = 2 };
  struct Row {
    Kind kind;
    int index;      // axis (kVel, kPos) or direction row (kDir)
    int stage;      // k of the held-input trajectory (1 = the first stage)
    int side;       // +1 lower bound, −1 upper bound
    bool hard;      // the family is hard in the full QP
    double dnorm;   // ‖d_j‖ (kDir), else 1
    int si;         // index of its stage in stages_
    int member = -1;  // later stages: the slack of its bound (phase 1)
  };
  int nf_ = 0;      // phase 1's slacks
  // per slack: a speed bound (velocity or direction row, MpicSettings::soft_speed_first) or a
  // hard row of the full QP, weighed by w₁' as the full QP's speed rows (HardFirstSolver)
  std::vector<char> speed_;
  double r_norm1_ = 0.0;  // ‖R‖₁
  std::vector<int> stages_;  // 1, 2, 4, …, H + L
  // the tail's sums at each stage k of stages_ (row s): Σ_{j<k} T_j and Σ_{j<k} (k − j − ½) T_j,
  // T_j = Σ_{1≤i≤j} Δu_i^tail (the tail's shift of u_j)
  Eigen::MatrixXd st1_, st2_;
  Eigen::VectorXd tj_, a1_, a2_;
  int horizon_ = 1;
  // the row's bound on its Δu-unit value (a_r·Δu₀, ‖a_r‖ = 1) at this step
  double rhs(const Row& r, int stage_index, const Limits& L, const Eigen::VectorXd& x0,
             const Eigen::VectorXd& u_prev, double dt) const noexcept;

  int m_ = 0;
  double dt_ = 0.0;
  std::vector<Row> rows_;  // the first-stage rows first (n1_ of them), then the held stages
  int n1_ = 0;
  double w1_ = 0.0, big_ = 0.0, excess_bound_ = 0.0;
  Eigen::MatrixXd dirs_;   // the direction rows (r × m)
  DualActiveSetSolver keep_;   // phase 1: [Δu₀; σ_L], first-stage rows hard, held stages soft
  DualActiveSetSolver least_;  // phases 2, 3: [Δu₀; σ_s; σ_h], first-stage rows only
  Eigen::MatrixXd R_;
  Eigen::VectorXd target_, qa_, qb_, lba_, uba_, lbb_, ubb_, rla_, rua_, rlb_, rub_, za_, zb_, y_;
  int iterations_ = 0;
  int max_iterations_ = 0;
};

}  // namespace detail
}  // namespace mpic
