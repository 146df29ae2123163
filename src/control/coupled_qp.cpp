// mpic: CoupledQp, the QP of eq. 23 as one problem (hard-first, relaxed-hard, shifted plan, safe cut).
#include "qp_strategy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "hard_first.hpp"
#include "mpic/qp/dual_active_set.hpp"
#include "validate.hpp"

namespace mpic {
namespace detail {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// The same QP with the soft flags of the position/velocity families set to `soft` (the relaxed
// problem of CoupledQp).
std::unique_ptr<CondensedProblem> with_soft_flags(const Impedance& imp, const Limits& limits, const MpicSettings& s,
                                                  bool soft) {
  Limits l = limits;
  l.soft_position = l.soft_velocity = soft;
  return std::make_unique<CondensedProblem>(imp, l, condensed_settings(s, limits));
}


// The bounds of p at (x0, u_{−1}), computed when the solver asks (QpSolver::solve_from_unconstrained_lazy).
class ProblemBounds final : public detail::QpBoundsSource {
 public:
  ProblemBounds(const CondensedProblem& p, const VectorXd& x0, const VectorXd& u_prev, CondensedWorkspace& ws)
      : p_(p), x0_(x0), u_prev_(u_prev), ws_(ws) {}
  void bounds(VectorXd& lb, VectorXd& ub, VectorXd& lbA, VectorXd& ubA) const override {
    p_.bounds(x0_, u_prev_, lb, ub, lbA, ubA, ws_);
  }
  bool held_bounds(VectorXd& lb, VectorXd& ub, VectorXd& lbA, VectorXd& ubA) const override {
    return p_.held_bounds(x0_, u_prev_, lb, ub, lbA, ubA, ws_);
  }

 private:
  const CondensedProblem& p_;
  CondensedWorkspace& ws_;  // the caller's (the solve's scratch, not this source's state)
  const VectorXd& x0_;
  const VectorXd& u_prev_;
};

// ‖P_Δu‖₁ of p (the largest column sum of P's Δu block; no allocation)
double delta_u_norm1(const CondensedProblem& p) noexcept {
  const MatrixXd& P = p.P();
  const int nu = p.n_du();
  double n1 = 0.0;
  for (int c = 0; c < nu; ++c) {
    double s = 0.0;
    for (int r = 0; r < nu; ++r) s += std::abs(P(r, c));
    n1 = std::max(n1, s);
  }
  return n1;
}

// a built-in solver set up on p
std::unique_ptr<QpSolver> solver_for(const CondensedProblem& p, const QpSettings& qs) {
  auto solver = make_qp_solver(QpBackend::kDualActiveSet);
  solver->setup(p.P(), p.G(), qs);
  detail::set_row_structure(*solver, p.row_structure());
  return solver;
}

}  // namespace

// ---------------------------------------------------------------- CoupledQp
CoupledQp::CoupledQp(const CondensedProblem& p, const Impedance& imp, const Limits& limits, const MpicSettings& s,
                     bool predict, std::unique_ptr<QpSolver> backend)
    : settings_(s), has_constraints_(p.has_constraints()), predict_(predict), ws_(p.make_workspace()), ic_(p.m()) {
  const int nu = p.n_du(), nv = p.n_var(), nr = p.n_rows();
  cut_dv_.setZero(p.limits().velocity_directions.rows());
  cut_du_.setZero(p.limits().velocity_directions.rows());
  max_iterations_ = s.max_iterations > 0 ? s.max_iterations : std::max(100, 3 * (nv + nr));
  solver_ = backend ? std::move(backend) : make_qp_solver(s.backend);
  const QpCapabilities caps = solver_->capabilities();
  if (p.n_slack() > 0 && caps.hard_first)
    // soft rows held hard first (docs/theory.md 8.1): the QP without slacks, solved first
    solver_ = std::make_unique<HardFirstSolver>(std::move(solver_), make_qp_solver(QpBackend::kDualActiveSet),
                                                p.row_structure(), s.soft_penalty_linear, s.soft_speed_first);
  QpSettings qs;
  qs.max_iterations = max_iterations_;
  qs.factorization = s.factorization;
  solver_->setup(p.P(), p.G(), qs);
  detail::set_row_structure(*solver_, p.row_structure());
  if (detail::accepts_unconstrained_point(*solver_)) solver_from_unconstrained_ = detail::internals(*solver_);
  // Hard state rows (position, velocity, direction) can turn infeasible (a push, a jump of the
  // state): then the same QP with those rows soft is solved, which keeps them as closely as the
  // Δu box and the acceleration bounds allow, before the clamped IC law (which knows no
  // position bound) is used.
  const bool hard_state_rows =
      (!limits.soft_position && limits.has_position()) ||
      (!limits.soft_velocity && (limits.has_velocity() || limits.has_velocity_directions()));
  if (hard_state_rows && nr > 0 && caps.relaxed_hard) {
    relaxed_ = with_soft_flags(imp, limits, s, true);
    relaxed_ws_ = relaxed_->make_workspace();
    QpSettings rqs;
    rqs.factorization = s.factorization;
    rqs.max_iterations = std::max(max_iterations_, std::max(100, 3 * (relaxed_->n_var() + relaxed_->n_rows())));
    relaxed_solver_ = solver_for(*relaxed_, rqs);
    const int rn = relaxed_->n_var(), rr = relaxed_->n_rows();
    rlb_.setZero(rn);
    rub_.setZero(rn);
    rlbA_.setZero(rr);
    rubA_.setZero(rr);
    rz_.setZero(rn);
    rzu_.setZero(rn);
    const int rs = relaxed_->n_slack(), rnu = relaxed_->n_du();
    relaxed_speed_.assign(rs, 0);
    if (s.soft_speed_first)
      for (const ConstraintRow& row : relaxed_->rows())
        if (row.slack >= 0 && (row.kind == RowKind::kVelocity || row.kind == RowKind::kVelocityDirection))
          relaxed_speed_[row.slack] = 1;
    relaxed_w2_.setZero(rs);
    for (int j = 0; j < rs; ++j) relaxed_w2_[j] = relaxed_->P()(rnu + j, rnu + j);
    relaxed_p_norm1_ = delta_u_norm1(*relaxed_);
  }
  c_.setZero(nu);
  q_.setZero(nv);
  lb_.setZero(nv);
  ub_.setZero(nv);
  lbA_.setZero(nr);
  ubA_.setZero(nr);
  z_.setZero(nv);
  zu_.setZero(nv);
  y_.resize(0);  // multipliers are not used by the controller: the backends skip them
  plan_.setZero(nu);
  gz_.setZero(nr);
  if (has_constraints_) {
    cut_ = std::make_unique<SafeCut>(p, s);
    cut_du0_.setZero(p.m());
    solution_.setZero(nu);
  }
}

bool CoupledQp::set_impedance(CondensedProblem& p, const Impedance& imp) noexcept {
  bool ok = p.set_impedance(imp);
  if (!detail::update_hessian(*solver_, p.P())) {
    // a backend that cannot refactor in place (qpOASES): set up again (allocates)
    QpSettings qs;
    qs.max_iterations = max_iterations_;
    qs.factorization = settings_.factorization;
    solver_->setup(p.P(), p.G(), qs);
    detail::set_row_structure(*solver_, p.row_structure());
  }
  // the relaxed variant shares every impedance term (same Δu part, R, dt)
  if (relaxed_) ok = relaxed_->copy_impedance_terms(p) && detail::update_hessian(*relaxed_solver_, relaxed_->P()) && ok;
  if (relaxed_) relaxed_p_norm1_ = delta_u_norm1(*relaxed_);
  return ok;
}

bool CoupledQp::set_limit_values(CondensedProblem& p, const Limits& lim, int axis) noexcept {
  bool ok = p.set_limit_values(lim, axis);
  box_ready_ = false;
  if (relaxed_) ok = relaxed_->set_limit_values(lim, axis) && ok;
  return ok;
}

void CoupledQp::reset() {
  solver_->reset();
  if (relaxed_solver_) relaxed_solver_->reset();
  plan_ok_ = solution_ok_ = false;
}

void CoupledQp::set_deadline(const Deadline& d) {
  solver_->set_deadline(d);
  if (relaxed_solver_) relaxed_solver_->set_deadline(d);
}

void CoupledQp::set_max_iterations(int n) {
  max_iterations_ = n;
  solver_->set_max_iterations(n);
  if (relaxed_solver_) relaxed_solver_->set_max_iterations(n);
}

void CoupledQp::take_run_state(const QpStrategy& from) noexcept {
  const CoupledQp* o = from.coupled();
  if (!o) return;
  // the warm start: the last active sets, re-imposed under the new problems where the rows match
  detail::copy_warm_start(*solver_, *o->solver_);
  if (relaxed_solver_ && o->relaxed_solver_) detail::copy_warm_start(*relaxed_solver_, *o->relaxed_solver_);
  if (plan_.size() == o->plan_.size()) {
    plan_ = o->plan_;
    plan_ok_ = o->plan_ok_;  // shifted_plan() checks the hard rows at the new state anyway
  }
  if (solution_.size() == o->solution_.size()) {
    solution_ = o->solution_;
    solution_age_ = o->solution_age_;
    solution_ok_ = o->solution_ok_;
  }
}

// The QP of a checked, valid input: eq. 23 solved, or eq. 24 without constraints; the shifted
// plan, the relaxed QP or the clamped IC fallback when the solver does not deliver.
Status CoupledQp::solve_from(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, MpicOutput& out,
                             const VectorXd* zu_ready, StepReport& rep) noexcept {
  const int m = p.m(), nu = p.n_du(), ns = p.n_slack();
  Status st = Status::kOptimal;
  out.iterations = 0;
  out.active_constraints = 0;
  rep.shifted = rep.relaxed = rep.safe_cut = false;
  rep.cut_phase = 0;
  rep.cut_at = std::numeric_limits<double>::quiet_NaN();
  step_bounds_ = false;
  ++solution_age_;
  const VectorXd& zu = zu_ready ? *zu_ready : zu_;
  if (!p.has_constraints()) {
    // eq. 24: Δu = −𝓗⁻¹ 𝓕 θ, evaluated as the rollout −Γ⁻¹c (see unconstrained_point)
    if (zu_ready)
      z_ = zu;
    else
      p.unconstrained_point(x0, in.u_prev, in.x_ref, in.u_ref, z_, ws_);
  } else {
    QpResult r;
    bool inside = false, have_bounds = false;
    if (zu_ready && p.n_rows() == 0) {
      // bounds only (an axis with just the Δu box): an unconstrained point inside them is the
      // solution, with no active set. The box does not depend on the state: computed once, and
      // again after set_limit_values (every other write of lb_, ub_ writes the same box)
      if (!box_ready_) p.bounds(x0, in.u_prev, lb_, ub_, lbA_, ubA_, ws_);
      box_ready_ = have_bounds = inside = true;
      for (int j = 0; j < zu.size(); ++j) inside &= zu[j] >= lb_[j] && zu[j] <= ub_[j];
    }
    if (inside) {
      z_ = zu;
      r.status = QpStatus::kOptimal;
      r.n_active = 0;
      if (solver_active_) solver_->reset();  // its warm start would be this (empty) active set
      solver_active_ = false;
    } else if (solver_from_unconstrained_) {
      // the backend starts from −P⁻¹q, which is known in closed form: no 𝓕θ, no P⁻¹q product
      if (!zu_ready) p.unconstrained_point(x0, in.u_prev, in.x_ref, in.u_ref, zu_, ws_);
      if (have_bounds) {
        r = solver_from_unconstrained_->solve_from_unconstrained(zu, lb_, ub_, lbA_, ubA_, z_, y_);
      } else {
        // the bounds as the solver asks for them (hard first: the held QP's, the soft QP's if needed)
        const ProblemBounds source(p, x0, in.u_prev, ws_);
        r = solver_from_unconstrained_->solve_from_unconstrained_lazy(zu, source, lb_, ub_, lbA_, ubA_, z_, y_);
      }
    } else {
      if (!have_bounds) p.bounds(x0, in.u_prev, lb_, ub_, lbA_, ubA_, ws_);
      p.residual_offset(x0, in.u_prev, in.x_ref, in.u_ref, c_);
      p.linear_term(c_, q_);
      r = solver_->solve(q_, lb_, ub_, lbA_, ubA_, z_, y_);
    }
    out.iterations = r.iterations;
    out.active_constraints = r.n_active;
    if (!inside) solver_active_ = r.n_active != 0;
    switch (r.status) {
      case QpStatus::kOptimal: st = Status::kOptimal; break;
      case QpStatus::kInfeasible: st = Status::kInfeasible; break;
      case QpStatus::kIterationLimit: st = Status::kIterationLimit; break;
      case QpStatus::kTimeLimit: st = Status::kTimeLimit; break;
      default: st = Status::kSolverError; break;
    }
  }
  if (is_solved(st) && all_finite(z_.data(), z_.size())) {
    out.du = z_.head(nu);
    {
      // the command's Δu₀ in the Δu box exactly (the solver keeps it to its feasibility
      // tolerance, ~1e-12); the later stages are the plan's, checked again if it is shifted
      const Limits& L = p.limits();
      if (L.delta_u_min.size() == m && L.delta_u_max.size() == m)
        for (int i = 0; i < m; ++i) out.du[i] = std::min(std::max(out.du[i], L.delta_u_min[i]), L.delta_u_max[i]);
    }
    out.u = in.u_prev + out.du.head(m);  // u_0 = u_{−1} + Δu_0
    if (predict_) p.predict(x0, in.u_prev, out.du, out.x_pred);
    if (ns > 0) {
      // an output made before a change of the soft families keeps its size (no allocation)
      if (out.slack_variables.size() == ns) out.slack_variables = z_.tail(ns);
      bool relaxed = false;
      for (int j = 0; j < ns; ++j) relaxed |= z_[nu + j] > 1e-9;
      if (relaxed) {
        st = Status::kSoftConstraintsRelaxed;
        out.slack = std::max(0.0, p.max_violation(x0, in.u_prev, z_, true, ws_));
      } else {
        out.slack = 0.0;
      }
    } else {
      out.slack = 0.0;
    }
    plan_ = out.du;
    plan_ok_ = true;
    if (solution_.size() == out.du.size()) {
      solution_ = out.du;
      solution_age_ = 0;
      solution_ok_ = true;
    }
  } else {
    if (is_solved(st)) st = Status::kSolverError;
    if (st == Status::kTimeLimit) rep.cut_at = detail::cut_read(*solver_);  // (MPIC times the cut path from it)
    if (st == Status::kTimeLimit && shifted_plan(p, x0, in, out)) {
      rep.shifted = true;
    } else if (st == Status::kTimeLimit && safe_cut(p, x0, in, out, rep)) {
      rep.safe_cut = true;
    } else if (st == Status::kInfeasible && relaxed_solve(p, x0, in, zu, out)) {
      rep.relaxed = true;
    } else {
      ic_.load(x0, in);
      ic_.command(p, settings_.dt, false, out);
      plan_ok_ = solution_ok_ = false;  // the fallback moves one step only: no plan after it
    }
  }
  return st;
}


// The command of a step cut by the time budget, first choice: the last step's solution
// (Δu_0..Δu_{H−1}) shifted by one stage, Δu'_k = Δu_{k+1}, Δu'_{H−1} = 0, so that from
// u_{−1} = u_0 it applies the same inputs u_1..u_{H−1} and then holds the last one. It is used
// only if it keeps, at the current state and u_{−1}, the Δu box and every row of the QP, hard
// and soft (with zero slack), to 1e-9 in the rows' normalized units: then it keeps every row
// the full QP keeps, at every stage. A plan is shifted once at most (a chain of shifts would
// end in a held input that no longer answers the state); the next cut goes to safe_cut().
bool CoupledQp::shifted_plan(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, MpicOutput& out) {
  if (!plan_ok_) return false;
  plan_ok_ = false;
  const int m = p.m(), nu = p.n_du(), ns = p.n_slack();
  p.bounds(x0, in.u_prev, lb_, ub_, lbA_, ubA_, ws_);
  step_bounds_ = true;
  z_.head(nu - m) = plan_.tail(nu - m);
  z_.segment(nu - m, m).setZero();
  z_.tail(ns).setZero();
  constexpr double tol = 1e-9;
  for (int j = 0; j < nu; ++j)
    if (!(z_[j] >= lb_[j] - tol && z_[j] <= ub_[j] + tol)) return false;
  const int nr = p.n_rows();
  if (nr > 0) {
    p.row_structure().apply(z_, gz_, ws_.rows, false);
    for (int r = 0; r < nr; ++r)  // with σ = 0 a soft row's bounds are its physical bounds
      if (!(gz_[r] >= lbA_[r] - tol * (1.0 + std::abs(lbA_[r])) &&
            gz_[r] <= ubA_[r] + tol * (1.0 + std::abs(ubA_[r]))))
        return false;
  }
  out.du = z_.head(nu);
  out.u = in.u_prev + out.du.head(m);
  if (predict_) p.predict(x0, in.u_prev, out.du, out.x_pred);
  out.slack_variables.setZero();
  out.slack = 0.0;
  plan_ = out.du;
  return true;
}

// The command of a step cut by the time budget when the shifted plan does not keep every row:
// the first-stage safety QP (SafeCut, docs/theory.md 8.10), Δu₀ with u₀ held after it.
bool CoupledQp::safe_cut(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, MpicOutput& out,
                         StepReport& rep) {
  if (!cut_) return false;
  // the last solution's tail, while it lasts (its age: the steps since it was solved)
  const int phase = cut_->command(p, x0, in, solution_ok_ ? &solution_ : nullptr, solution_age_, cut_du0_);
  out.iterations += cut_->iterations();
  if (phase == 0) return false;
  const int m = p.m(), nu = p.n_du(), ns = p.n_slack();
  out.du.setZero();
  out.du.head(m) = cut_du0_;
  out.u = in.u_prev + cut_du0_;
  if (predict_) p.predict(x0, in.u_prev, out.du, out.x_pred);
  out.slack_variables.setZero();
  out.slack = 0.0;
  if (ns > 0) {
    // the largest violation of a soft row (physical units) by the plan [Δu₀; 0; …] with σ = 0,
    // in closed form: u₀ = u₋₁ + Δu₀ is held at every stage (and past the horizon), so by eq. 13
    // v_k = v₀ + k T_s u₀, p_k = p₀ + k T_s v₀ + ½ (k T_s)² u₀, u_k = u₀. One O(1) (O(m) for a
    // direction row) evaluation per soft row: no bounds of all rows, no G z.
    const Limits& L = p.limits();
    const double dt = settings_.dt;
    const std::vector<ConstraintRow>& rows = p.rows();
    // the direction rows' projections once (a face's rows at all stages share them)
    const int nd = static_cast<int>(L.velocity_directions.rows());
    const bool proj = nd == cut_dv_.size();
    if (proj)
      for (int j = 0; j < nd; ++j) {
        double dv = 0.0, du = 0.0;
        for (int a = 0; a < m; ++a) {
          dv += L.velocity_directions(j, a) * x0[a];
          du += L.velocity_directions(j, a) * out.u[a];
        }
        cut_dv_[j] = dv, cut_du_[j] = du;
      }
    double worst = 0.0;
    bool known = true;
    for (int r = 0; r < p.n_rows(); ++r) {
      const ConstraintRow& row = rows[r];
      if (row.slack < 0) continue;
      const int i = row.axis;
      const double tk = row.step * dt;
      double val = 0.0, lo = -kInf, hi = kInf;
      switch (row.kind) {
        case RowKind::kVelocity:
          val = x0[i] + tk * out.u[i];
          lo = L.velocity_min[i], hi = L.velocity_max[i];
          break;
        case RowKind::kPosition:
          val = x0[m + i] + tk * x0[i] + 0.5 * tk * tk * out.u[i];
          lo = L.position_min[i], hi = L.position_max[i];
          break;
        case RowKind::kAcceleration:
          val = out.u[i];
          lo = L.acceleration_min[i], hi = L.acceleration_max[i];
          break;
        case RowKind::kVelocityDirection:
          if (proj)
            val = cut_dv_[i] + tk * cut_du_[i];
          else
            for (int a = 0; a < m; ++a) val += L.velocity_directions(i, a) * (x0[a] + tk * out.u[a]);
          hi = L.velocity_direction_max[i];
          break;
        default:
          known = false;  // a family this closed form does not know: the generic pass below
          break;
      }
      const double v = row.side > 0 ? lo - val : (row.side < 0 ? val - hi : std::max(lo - val, val - hi));
      if (v > worst) worst = v;
    }
    if (!known) {
      // the generic pass, O(rows · n): the QP's own bounds at this step and G z of the plan, so
      // a soft row family added later is never counted as met without a case above
      z_.head(nu) = out.du;
      z_.tail(ns).setZero();
      if (!step_bounds_) p.bounds(x0, in.u_prev, lb_, ub_, lbA_, ubA_, ws_);
      step_bounds_ = true;
      p.row_structure().apply(z_, gz_, ws_.rows, false);
      worst = 0.0;
      for (int r = 0; r < p.n_rows(); ++r)
        if (rows[r].slack >= 0)
          worst = std::max(worst, std::max(lbA_[r] - gz_[r], gz_[r] - ubA_[r]) / rows[r].scale);
    }
    out.slack = worst;
  }
  rep.cut_phase = std::max(rep.cut_phase, phase);
  plan_ok_ = false;  // the held input is no plan to shift
  return true;
}

// The QP of an infeasible step with its hard position/velocity/direction rows made soft
// (exact-penalty slacks, as for soft bounds): the Δu box and the acceleration rows stay hard.
bool CoupledQp::relaxed_solve(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, const VectorXd& zu,
                              MpicOutput& out) {
  if (!relaxed_) return false;
  const int m = p.m(), nu = p.n_du(), ns = relaxed_->n_slack();
  relaxed_->bounds(x0, in.u_prev, rlb_, rub_, rlbA_, rubA_, relaxed_ws_);
  // the unconstrained point's Δu part is the problem's (zu: solve_from's or, on the split path,
  // SplitQp's, whose axes get stage 0 of the reference only); its slacks are −w₁/w₂
  rzu_.head(nu) = zu.head(nu);
  rzu_.tail(ns).setConstant(relaxed_->unconstrained_slack());
  bool any_speed = false;
  for (const char c : relaxed_speed_) any_speed = any_speed || c;
  if (any_speed) {
    // the speed slacks weighed by w₁' = max(w₁, κ (‖q_Δu‖₁ + ‖P_Δu‖₁ ‖b‖₁)), κ = 10, as on the
    // hard-first path (HardFirstSolver::speed_weight; docs/theory.md 8.1): ‖q_Δu‖₁ ≤ ‖P_Δu‖₁ ‖z_unc‖₁
    double zn = 0.0, bn = 0.0;
    for (int i = 0; i < nu; ++i) {
      zn += std::abs(zu[i]);
      bn += std::max(std::abs(rlb_[i]), std::abs(rub_[i]));
    }
    if (!std::isfinite(bn)) bn = zn;  // no box: |Δu| of the order of z_unc
    double w = 10.0 * relaxed_p_norm1_ * (zn + bn);
    w = std::isfinite(w) ? std::max(settings_.soft_penalty_linear, w) : settings_.soft_penalty_linear;
    for (int j = 0; j < ns; ++j)
      if (relaxed_speed_[j] && relaxed_w2_[j] > 0.0) rzu_[nu + j] = -w / relaxed_w2_[j];
  }
  Eigen::VectorXd& y = y_;  // empty: multipliers not needed
  const QpResult r = detail::solve_from_unconstrained(*relaxed_solver_, rzu_, rlb_, rub_, rlbA_, rubA_, rz_, y);
  if (r.status != QpStatus::kOptimal || !all_finite(rz_.data(), rz_.size())) return false;
  // the variable bounds (Δu box, acceleration on u₀, σ ≥ 0) exactly: with w₁' the solver's
  // steps cancel a large unconstrained slack, which leaves round-off past an active bound
  if (any_speed)
    for (int i = 0; i < rz_.size(); ++i) rz_[i] = std::min(std::max(rz_[i], rlb_[i]), rub_[i]);
  out.du = rz_.head(nu);
  out.u = in.u_prev + out.du.head(m);
  if (predict_) p.predict(x0, in.u_prev, out.du, out.x_pred);
  out.slack_variables.setZero();
  out.slack = ns > 0 ? std::max(0.0, relaxed_->max_violation(x0, in.u_prev, rz_, true, relaxed_ws_)) : 0.0;
  out.iterations += r.iterations;
  plan_ = out.du;
  plan_ok_ = true;
  if (solution_.size() == out.du.size()) {
    solution_ = out.du;
    solution_age_ = 0;
    solution_ok_ = true;
  }
  return true;
}

}  // namespace detail
}  // namespace mpic
