// mpic: structured product of the constraint rows of eq. 25 with a plan z = [Δu; σ].
//
// Every state row is a linear function of the predicted trajectory of the double integrator
// (eq. 13, exact ZOH): with w_k = Σ_{j≤min(k,H−1)} Δu_j the input increment of stage k (held
// after the horizon on look-ahead stages), v_{k+1} = v_k + dt w_k and
// p_{k+1} = p_k + dt v_k + ½dt² w_k (Δu parts only; x0 and u_{−1} enter the bounds). So G z costs
// O((H + L) m + rows) instead of the dense O(rows · H m). The dense G of CondensedProblem
// stays the definition: a test checks that apply() equals G z.
#pragma once

#include <Eigen/Dense>
#include <vector>

namespace mpic {

/// What a constraint row bounds.
enum class RowKind : int { kVelocity = 0, kPosition = 1, kAcceleration = 2, kVelocityDirection = 3 };

/// One general constraint row of the QP (eq. 25), in physical units before normalization.
struct ConstraintRow {
  RowKind kind;
  int axis;        ///< task axis 0..m-1 (direction index for kVelocityDirection)
  int step;        ///< predicted x_step (1..H+L) for velocity/position, u_step (0..H-1) for acceleration
  int slack;       ///< slack variable index (0..ns-1), or −1 for a hard row
  int side;        ///< soft rows: +1 lower only, −1 upper only; hard rows: 0 (two-sided)
  double scale;    ///< 1/‖Γ row‖: the QP row is scale × (physical row)
  double slack_unit;  ///< s₁: physical relaxation per unit of slack
  double slack_coef = 0.0;  ///< coefficient of σ in the QP row (±scale·s₁; 0 for a hard row)
};

class RowStructure {
 public:
  RowStructure() = default;
  RowStructure(int m, int horizon, int lookahead, double dt, int n_du, std::vector<ConstraintRow> rows,
               Eigen::MatrixXd directions);
  int rows() const { return static_cast<int>(rows_.size()); }
  int n_du() const { return nu_; }  ///< Δu variables (the slack variables follow them)
  const std::vector<ConstraintRow>& row_list() const { return rows_; }
  /// The same rows with the slack variables taken out (σ = 0, no slack columns): the two
  /// one-sided rows of a soft bound (adjacent, same kind, axis and step) are one two-sided row
  /// again. lower[r] / upper[r] receive the row of this structure that carries the lower /
  /// upper bound of row r of the result (−1: that side is unbounded). Setup time; allocates.
  RowStructure held_hard(std::vector<int>& lower, std::vector<int>& upper) const;
  /// The scratch of apply(), kept by its caller (one per thread): the stage increments w_k,
  /// velocities and positions of the Δu part of the trajectory.
  struct Workspace {
    Eigen::MatrixXd w, v, p;  // (H + L) × m, (H + L + 1) × m, (H + L + 1) × m
  };
  /// A workspace sized for apply() (allocates; setup time).
  Workspace make_workspace() const;
  /// gz = G z, without allocation (ws from make_workspace()); with_slack = false leaves out the
  /// slack terms (the rows' Δu part only).
  void apply(const Eigen::VectorXd& z, Eigen::VectorXd& gz, Workspace& ws, bool with_slack = true) const;
  /// apply() with a workspace of its own (allocates: for tests and inspection).
  void apply(const Eigen::VectorXd& z, Eigen::VectorXd& gz, bool with_slack = true) const;

 private:
  int m_ = 0, H_ = 0, Hc_ = 0, nu_ = 0;
  double dt_ = 0.0;
  std::vector<ConstraintRow> rows_;
  Eigen::MatrixXd D_;
};

}  // namespace mpic
