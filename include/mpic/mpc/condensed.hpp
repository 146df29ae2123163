// mpic: the condensed MPIC problem (paper eq. 15–25), built once at setup.
#pragma once

#include "mpic/mpc/impedance.hpp"
#include "mpic/mpc/limits.hpp"
#include "mpic/mpc/prediction.hpp"
#include "mpic/qp/qp_solver.hpp"
#include "mpic/detail/row_structure.hpp"

#include <memory>
#include <vector>

namespace mpic {
namespace detail {
struct CondensedCaches;
}

/// The settings of a CondensedProblem (MpicSettings carries the same values).
struct CondensedSettings {
  double dt = 0.002;                    ///< sampling period T_s [s]
  int horizon = 5;                      ///< H (eq. 15), 1..1000
  Eigen::MatrixXd weight;               ///< R (m×m SPD), empty = identity
  double soft_penalty_linear = 1e3;     ///< w₁ of the slacks
  double soft_penalty_quadratic = 1.0;  ///< w₂ of the slacks
  int lookahead_steps = 0;              ///< L look-ahead stages of the state rows (MpicSettings)
};

/// The scratch of the const members of CondensedProblem that need one (bounds(),
/// held_bounds(), unconstrained_point(), max_violation()): kept by the caller, one per thread,
/// from CondensedProblem::make_workspace() (the problem itself is never written by them, as
/// pinocchio's Model is not by its algorithms, which write their Data).
struct CondensedWorkspace {
  Eigen::VectorXd roll_x, roll_u;  // [x0; u_{−1}] and the rollout's state and input (4m, m)
  Eigen::VectorXd row_work;        // G z (rows)
  RowStructure::Workspace rows;    // of RowStructure::apply
};

/// The condensed problem of eq. 19–23 with the decision vector Δu = [Δu_0; …; Δu_{H−1}].
///
/// Prediction (eq. 13, 20), stacked for k = 0..H:
///   x_k = Sx_k x_0 + Su_k u_{−1} + Sdu_k Δu,     u_k = u_{−1} + T_k Δu  (k = 0..H−1)
/// Stage residual of the zero-value cost (eq. 15):
///   e_k = u_k + K(x_k − x^r_k) − u^r_k,   e = Γ Δu + c(θ),   J = eᵀ R̄ e,  R̄ = diag(R, …, R)
/// which gives eq. 22–23 with 𝓗 = Γᵀ R̄ Γ and 𝓕θ = Γᵀ R̄ c(θ),
///   θ = [x_0; u_{−1}; ρ],  ρ = [u^r_0; …; u^r_{H−1}; x^r_0; …; x^r_{H−1}]  (eq. 18).
/// Γ is block lower triangular with identity diagonal blocks, so 𝓗 ≻ 0 for any R ≻ 0.
///
/// The QP handed to the backend is  min ½ zᵀPz + qᵀz  with z = [Δu; s], P = blkdiag(𝓗, w₂ I),
/// q = [𝓕θ; w₁ 1]: half the cost of eq. 23 plus the exact-penalty terms of the soft slacks
/// σ ≥ 0 (one slack per soft family and axis, shared by the whole horizon and both sides).
/// The physical relaxation is σ·s₁, where s₁ = ∂y_1/∂Δu_0 is the stage-1 sensitivity of the
/// bounded quantity (dt for velocity, dt²/2 for position): σ is measured in the units of Δu.
class CondensedProblem {
 public:
  CondensedProblem(const Impedance& imp, const Limits& lim, const CondensedSettings& settings);
  ~CondensedProblem();
  CondensedProblem(CondensedProblem&&) noexcept;
  CondensedProblem& operator=(CondensedProblem&&) noexcept;

  int m() const { return m_; }
  int horizon() const { return H_; }
  int n_du() const { return m_ * H_; }                ///< number of Δu variables
  int n_slack() const { return ns_; }                 ///< number of slack variables
  int n_var() const { return m_ * H_ + ns_; }         ///< QP variables
  int n_rows() const { return static_cast<int>(rows_.size()); }  ///< general constraint rows
  int theta_dim() const { return 4 * m_ + 4 * m_ * H_; }
  bool has_constraints() const { return n_rows() > 0 || has_du_box_; }

  const DiscreteModel& model() const { return model_; }
  const Eigen::MatrixXd& K() const { return K_; }
  const Eigen::MatrixXd& R() const { return R_; }

  // Prediction matrices (eq. 20) for x_0..x_H, and u_0..u_{H−1} = u_{−1} + T Δu.
  const Eigen::MatrixXd& Sx() const { return Sx_; }    ///< 3m(H+1) × 3m   (𝓐, extended to x_H)
  const Eigen::MatrixXd& Su() const { return Su_; }    ///< 3m(H+1) × m    (𝓒𝓘)
  const Eigen::MatrixXd& Sdu() const { return Sdu_; }  ///< 3m(H+1) × mH   (𝓒𝓣)
  const Eigen::MatrixXd& T() const { return T_; }      ///< mH × mH
  // The impedance-dependent terms below (and residual_offset()) are those of the impedance
  // before the last set_impedance(imp, true) while stale(); refresh() brings them up to date.
  const Eigen::MatrixXd& Gamma() const { return Gamma_; }   ///< mH × mH
  const Eigen::MatrixXd& Hess() const { return Hc_; }       ///< 𝓗 (eq. 22)
  const Eigen::MatrixXd& F() const { return Fc_; }          ///< 𝓕 (eq. 22), mH × theta_dim
  /// First-move gain of the unconstrained solution (eq. 24): Δu_0 = gain · θ.
  const Eigen::MatrixXd& unconstrained_gain() const { return gain24_; }

  // QP data (fixed between impedance changes).
  const Eigen::MatrixXd& P() const { return P_; }
  const Eigen::MatrixXd& G() const { return Gc_; }
  /// The rows of G as a trajectory recursion: row_structure().apply(z) = G z in O(rows).
  const RowStructure& row_structure() const { return structure_; }
  const std::vector<ConstraintRow>& rows() const { return rows_; }
  /// A workspace for the members that take one (allocates; setup time).
  CondensedWorkspace make_workspace() const;

  /// c(θ) of the residual, without allocation. x_ref is H × 3m, u_ref H × m (row k = stage k).
  void residual_offset(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const RowMatrixXd& x_ref,
                       const RowMatrixXd& u_ref, Eigen::VectorXd& c) const;
  /// The unconstrained minimizer of the QP, z = [−𝓗⁻¹𝓕θ; −w₁/w₂ 1] (eq. 24), in O(H m²) without
  /// allocation: since 𝓗 = ΓᵀR̄Γ, 𝓕θ = ΓᵀR̄c and Γ is invertible, −𝓗⁻¹𝓕θ = −Γ⁻¹c, the plan whose
  /// stage residuals (eq. 15) all vanish, i.e. the impedance law (eq. 14) rolled out on eq. 13.
  void unconstrained_point(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const RowMatrixXd& x_ref,
                           const RowMatrixXd& u_ref, Eigen::VectorXd& z, CondensedWorkspace& ws) const;
  /// The slack entries of unconstrained_point(): −w₁/w₂, the minimizer of ½ w₂ σ² + w₁ σ
  /// without its bound σ ≥ 0 (the same for every slack and every step).
  double unconstrained_slack() const { return -soft_linear_ / soft_quadratic_; }
  /// q = [𝓕θ; w₁ 1] from c(θ), without allocation.
  void linear_term(const Eigen::VectorXd& c, Eigen::VectorXd& q) const;
  /// QP bounds for the current x0, u_{−1}, without allocation.
  void bounds(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, Eigen::VectorXd& lb,
              Eigen::VectorXd& ub, Eigen::VectorXd& lbA, Eigen::VectorXd& ubA, CondensedWorkspace& ws) const;
  /// The bounds of the same QP with its soft rows held hard (no slack variables; the rows of
  /// row_structure().held_hard(), whose merged pairs take the lower side's lower bound and the
  /// upper side's upper bound): lb, ub of size n_du(), lbA, ubA one entry per held row; the same
  /// values as bounds() gives those sides. Without allocation. False, with nothing written,
  /// when there are no soft rows, the sizes do not match, or a merged pair's two sides do not
  /// share one offset (not the case for the rows this class builds; checked at setup).
  bool held_bounds(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, Eigen::VectorXd& lb,
                   Eigen::VectorXd& ub, Eigen::VectorXd& lbA, Eigen::VectorXd& ubA, CondensedWorkspace& ws) const;
  /// Largest violation of the physical soft/hard state rows by a plan z, in physical units.
  double max_violation(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const Eigen::VectorXd& z,
                       bool soft_only, CondensedWorkspace& ws) const;
  // The same four with a workspace of their own (allocate: for tests and inspection).
  void unconstrained_point(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const RowMatrixXd& x_ref,
                           const RowMatrixXd& u_ref, Eigen::VectorXd& z) const;
  void bounds(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, Eigen::VectorXd& lb,
              Eigen::VectorXd& ub, Eigen::VectorXd& lbA, Eigen::VectorXd& ubA) const;
  bool held_bounds(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, Eigen::VectorXd& lb,
                   Eigen::VectorXd& ub, Eigen::VectorXd& lbA, Eigen::VectorXd& ubA) const;
  double max_violation(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const Eigen::VectorXd& z,
                       bool soft_only) const;
  /// Predicted x_1..x_H (H × 3m) for a Δu plan, without allocation.
  void predict(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const Eigen::VectorXd& du,
               RowMatrixXd& x_pred) const;
  /// θ stacked as in eq. 18 (allocates; for tests and inspection).
  Eigen::VectorXd theta(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const RowMatrixXd& x_ref,
                        const RowMatrixXd& u_ref) const;

  const Limits& limits() const { return lim_; }

  /// Online impedance (MPIC::set_impedance): recomputes every term that depends on the
  /// impedance, K (eq. 11), Γ, 𝓗 and 𝓕 (eq. 22), the gain of eq. 24 and P, in place and without
  /// allocation; O((mH)² (mH + 4m)) flops. The rows of eq. 25 bound the prediction of eq. 13,
  /// which does not depend on the impedance, so they stay. Returns false and keeps the old
  /// impedance when imp.dim() != m.
  /// With defer = true only K and the rollout caches of unconstrained_point() are updated now,
  /// and the O((mH)³) terms on their next use (the full problem of a split MPIC, whose QPs are
  /// the per-axis ones): stale() until refresh().
  bool set_impedance(const Impedance& imp, bool defer = false) noexcept;
  /// The O((mH)³) terms of a deferred set_impedance are pending.
  bool stale() const noexcept { return stale_; }
  /// Builds the pending terms of set_impedance(imp, true) (no allocation; nothing when not stale()).
  void refresh() noexcept;
  /// Online limits with the same rows: new bound values in place, without allocation. `axis`
  /// = −1 takes lim as it is (dimension m); axis = i takes entry i of every bound of lim (the
  /// per-axis problems of the split path, m = 1). This problem's soft flags stay. Returns false
  /// (unchanged) when lim would add or remove a row or change G: another pattern of finite
  /// bounds, other direction rows.
  bool set_limit_values(const Limits& lim, int axis = -1) noexcept;
  /// The impedance-dependent terms of another problem with the same m, H, R and dt (the same
  /// rows need not match: the relaxed variant of the controller), copied in place (built here
  /// from its K when `from` is stale()).
  bool copy_impedance_terms(const CondensedProblem& from) noexcept;
  /// Whether set_limit_values(lim, axis) would succeed.
  bool same_rows(const Limits& lim, int axis = -1) const noexcept;

 private:
  // the steps of the constructor
  void set_weight(const Eigen::MatrixXd& weight);  // R (eq. 15), validated
  void build_prediction();                         // T, Sx, Su, Sdu (eq. 20–21)
  void allocate_gain_terms();                      // sizes of the eq. 22–24 terms
  void build_rows(const Limits& lim, int lookahead);  // the rows of eq. 25: G, offsets, bounds
  void build_offsets();                            // the offset forms of bounds() and held_bounds()
  void build_held_bounds() noexcept;               // the held rows' scaled bounds (no allocation)
  // the Δu box into lb, ub (first n_du() entries) and [x0; u_{−1}] into the workspace
  void box_and_point(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, Eigen::VectorXd& lb,
                     Eigen::VectorXd& ub, CondensedWorkspace& ws) const;
  // the impedance-dependent terms from K_ (constructor and set_impedance; no allocation)
  bool build_gain_terms() noexcept;
  void build_rollout_caches() noexcept;  // the rollout cache from K_ (O(m²))
  bool stale_ = false;  // set_impedance(imp, true) deferred the terms of build_gain_terms()
  // the rows' physical and scaled bounds from lim_ (constructor and set_limit_values)
  void build_row_bounds() noexcept;

  int m_, H_, ns_ = 0;
  bool has_du_box_ = false;
  DiscreteModel model_;
  Limits lim_;
  Eigen::MatrixXd K_, R_, Rbar_;
  Eigen::MatrixXd Sx_, Su_, Sdu_, T_, Gamma_, Hc_, Fc_, gain24_;
  Eigen::MatrixXd Ex_, Eu_;    // c = Ex x0 + Eu u_{−1} − u^r − K x^r (per stage)
  Eigen::MatrixXd W_, Wt_;     // Γᵀ R̄ and its transpose R̄ Γ (mH × mH)
  Eigen::MatrixXd hc_l_, x24_, K_old_;  // workspace of build_gain_terms: U of 𝓗 = UᵀU, 𝓗⁻¹[I_m; 0], last K
  Eigen::MatrixXd P_, Gc_;
  Eigen::MatrixXd row_x0_, row_u_;   // physical row offsets: value = phys_row·Δu + row_x0 x0 + row_u u_{−1}
  std::vector<ConstraintRow> rows_;
  Eigen::VectorXd row_lo_, row_hi_;  // physical bounds of each row
  std::vector<double> row_lo_s_, row_hi_s_, row_sc_;  // scale·lo (−inf if none), scale·hi (+inf), scale
  RowStructure structure_;            // G z by recursion (row_structure.hpp)
  double soft_linear_, soft_quadratic_;
  // the speed caches of the rollout and the bounds, and workspace (src/mpc/condensed_caches.hpp)
  std::unique_ptr<detail::CondensedCaches> cache_;
  bool w_upper_ = false;  // Γᵀ R̄ is upper triangular (diagonal R)
};

}  // namespace mpic
