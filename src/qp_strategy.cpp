#include "qp_strategy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "hard_first.hpp"
#include "mpic/dual_active_set.hpp"
#include "validate.hpp"

namespace mpic {
namespace detail {

using Eigen::MatrixXd;
using Eigen::VectorXd;

bool all_finite(const double* a, Eigen::Index size) {
  if (size <= 16) {  // short vectors (an axis' plan): a plain loop beats the packet setup
    bool ok = true;
    for (Eigen::Index i = 0; i < size; ++i) ok &= std::abs(a[i]) <= std::numeric_limits<double>::max();
    return ok;
  }
  return (Eigen::Map<const Eigen::ArrayXd>(a, size) * 0.0).sum() == 0.0;  // a·0 sums to 0
}

int resolve_lookahead(const MpicSettings& s, const Limits& lim) {
  if (s.lookahead_steps >= 0) return s.lookahead_steps;
  if (!lim.has_delta_u() ||
      !(lim.has_position() || lim.has_velocity() || lim.has_velocity_directions()))
    return 0;
  return std::max(0, static_cast<int>(std::ceil(0.040 / s.dt)) - s.horizon);
}

CondensedSettings condensed_settings(const MpicSettings& s, const Limits& lim) {
  CondensedSettings c;
  c.dt = s.dt;
  c.horizon = s.horizon;
  c.weight = s.weight;
  c.soft_penalty_linear = s.soft_penalty_linear;
  c.soft_penalty_quadratic = s.soft_penalty_quadratic;
  c.lookahead_steps = resolve_lookahead(s, lim);
  return c;
}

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
class ProblemBounds final : public QpBoundsSource {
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

// a built-in solver set up on p
std::unique_ptr<QpSolver> solver_for(const CondensedProblem& p, const QpSettings& qs) {
  auto solver = make_qp_solver(QpBackend::kDualActiveSet);
  solver->setup(p.P(), p.G(), qs);
  solver->set_row_structure(p.row_structure());
  return solver;
}

// Largest acceleration a applied now such that the speed margin `room` [m/s] is not used up when
// the acceleration can afterwards only be lowered by `step` [m/s²] per period dt (the Δu box).
// The speed gained is dt·Σₖ (a − k·step)⁺ ≤ dt·(a²/(2·step) + a/2 + step/8) = dt·(a + step/2)²/(2·step),
// so a = √(2·step·room/dt) − step/2 keeps it. Without a Δu box (step = inf) this is the one-step
// bound a ≤ room/dt; a negative room gives the one-step acceleration back to the bound.
double braking_accel(double room, double step, double dt) {
  const double c = room / dt;
  if (c <= 0.0 || !std::isfinite(step)) return c;
  return std::sqrt(2.0 * step * c) - 0.5 * step;
}

void speed_clamp(const Limits& L, double dt, const VectorXd& x, VectorXd& u) {
  // The fallback keeps the speed limits as far as it can: per axis for the velocity box, and
  // along each direction row (projection onto the half-space, in turn) for velocity_directions.
  const int m = static_cast<int>(x.size()) / 3;
  // how far u_i can be lowered (or raised) per period: the narrower side of the Δu box
  auto du_step = [&L](int i) { return std::min(std::abs(L.delta_u_min[i]), std::abs(L.delta_u_max[i])); };
  for (int i = 0; i < m; ++i) {
    const double v = x[i];
    const double up = du_step(i);
    if (std::isfinite(L.velocity_max[i])) u[i] = std::min(u[i], braking_accel(L.velocity_max[i] - v, up, dt));
    if (std::isfinite(L.velocity_min[i])) u[i] = std::max(u[i], -braking_accel(v - L.velocity_min[i], up, dt));
  }
  // Direction rows: along each unit direction the speed is dv/|d|, the bound max/|d| and the
  // acceleration du/|d| ≤ amax_j (braking_accel). Projecting onto the faces one after the other
  // is wrong when several bind (the projections undo each other, and beyond the polytope they
  // can even accelerate outwards), so:
  //  - if some face needs braking (amax_j < 0: the speed is beyond its braking curve), u is the
  //    braking acceleration −κ ṗ along the velocity itself, κ the smallest that meets every such
  //    face: scaling ṗ towards 0 keeps every face that holds (the polytope contains 0);
  //  - otherwise u is scaled by the largest s ∈ [0, 1] with s·du_j/|d_j| ≤ amax_j (≥ 0) for all j.
  const int nd = static_cast<int>(L.velocity_directions.rows());
  double kappa = 0.0, s = 1.0;
  bool brake = false;
  for (int j = 0; j < nd; ++j) {
    double dd = 0.0, dv = 0.0, du = 0.0, step = kInf;
    for (int i = 0; i < m; ++i) {
      const double d = L.velocity_directions(j, i);
      dd += d * d;
      dv += d * x[i];
      du += d * u[i];
      if (d != 0.0) step = std::min(step, du_step(i));
    }
    if (!(dd > 0.0)) continue;
    const double nrm = std::sqrt(dd);
    const double amax = braking_accel((L.velocity_direction_max[j] - dv) / nrm, step, dt);
    if (amax < 0.0 && dv > 0.0) {
      brake = true;
      kappa = std::max(kappa, -amax * nrm / dv);  // −κ d·ṗ/|d| ≤ amax
    } else if (du / nrm > amax) {
      s = std::min(s, std::max(0.0, amax * nrm / du));
    }
  }
  if (brake) {
    for (int i = 0; i < m; ++i) {
      bool in_span = false;  // the axes the direction rows act on
      for (int j = 0; j < nd; ++j) in_span |= L.velocity_directions(j, i) != 0.0;
      if (in_span) u[i] = -kappa * x[i];
    }
  } else if (s < 1.0) {
    for (int i = 0; i < m; ++i) {
      bool in_span = false;
      for (int j = 0; j < nd; ++j) in_span |= L.velocity_directions(j, i) != 0.0;
      if (in_span) u[i] *= s;
    }
  }
  for (int i = 0; i < m; ++i)
    if (!std::isfinite(u[i])) u[i] = 0.0;
}

// Severity order used to merge the per-axis statuses of the decoupled path.
int severity(Status s) {
  switch (s) {
    case Status::kOptimal: return 0;
    case Status::kSoftConstraintsRelaxed: return 1;
    case Status::kInfeasible: return 2;
    case Status::kIterationLimit: return 3;
    case Status::kTimeLimit: return 3;
    case Status::kSolverError: return 4;
    default: return 5;
  }
}

}  // namespace

// ---------------------------------------------------------------- the clamped IC fallback
ClampedIc::ClampedIc(int m) {
  x.setZero(3 * m);
  u.setZero(m);
  xr.setZero(3 * m);
  ur.setZero(m);
  uic_.setZero(m);
}

void ClampedIc::load(const VectorXd& x0, const MpicInput& in) {
  const int m = static_cast<int>(u.size()), n = 3 * m;
  for (int i = 0; i < n; ++i) {
    x[i] = x0[i];
    xr[i] = in.x_ref(0, i);
  }
  for (int i = 0; i < m; ++i) {
    u[i] = in.u_prev[i];
    ur[i] = in.u_ref(0, i);
  }
}

void ClampedIc::command(const CondensedProblem& p, double dt, bool brake, MpicOutput& out) {
  // Closest admissible command: the IC law (eq. 6) on the data, clamped to the acceleration
  // bounds, then moved from u_{−1} as far as the Δu box allows. With `brake` (stale data) the
  // target is the damping term alone, u = −M_v⁻¹ D_v ṗ, which stops the tool.
  const int m = p.m();
  if (brake) {
    uic_.noalias() = -p.K().leftCols(m) * x.head(m);
  } else {
    uic_ = ur;
    uic_.noalias() += p.K() * xr;
    uic_.noalias() -= p.K() * x;
  }
  const Limits& L = p.limits();
  speed_clamp(L, dt, x, uic_);
  out.du.setZero();
  for (int i = 0; i < m; ++i) {
    double target = std::min(std::max(uic_[i], L.acceleration_min[i]), L.acceleration_max[i]);
    if (!std::isfinite(target)) target = u[i];
    const double d = std::min(std::max(target - u[i], L.delta_u_min[i]), L.delta_u_max[i]);
    out.du[i] = std::isfinite(d) ? d : 0.0;
    out.u[i] = u[i] + out.du[i];
  }
  p.predict(x, u, out.du, out.x_pred);
  out.slack = 0.0;
  out.slack_variables.setZero();
}

// ---------------------------------------------------------------- CoupledQp
CoupledQp::CoupledQp(const CondensedProblem& p, const Impedance& imp, const Limits& limits, const MpicSettings& s,
                     bool predict, std::unique_ptr<QpSolver> backend)
    : settings_(s), has_constraints_(p.has_constraints()), predict_(predict), ws_(p.make_workspace()), ic_(p.m()) {
  const int nu = p.n_du(), nv = p.n_var(), nr = p.n_rows();
  max_iterations_ = s.max_iterations > 0 ? s.max_iterations : std::max(100, 3 * (nv + nr));
  solver_ = backend ? std::move(backend) : make_qp_solver(s.backend);
  const QpCapabilities caps = solver_->capabilities();
  if (p.n_slack() > 0 && caps.hard_first)
    // soft rows held hard first (docs/theory.md 8.1): the QP without slacks, solved first
    solver_ = std::make_unique<HardFirstSolver>(std::move(solver_), make_qp_solver(QpBackend::kDualActiveSet),
                                                p.row_structure(), s.soft_penalty_linear);
  QpSettings qs;
  qs.max_iterations = max_iterations_;
  qs.factorization = s.factorization;
  solver_->setup(p.P(), p.G(), qs);
  solver_->set_row_structure(p.row_structure());
  solver_from_unconstrained_ = solver_->accepts_unconstrained_point();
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
  if (!solver_->update_hessian(p.P())) {
    // a backend that cannot refactor in place (qpOASES): set up again (allocates)
    QpSettings qs;
    qs.max_iterations = max_iterations_;
    qs.factorization = settings_.factorization;
    solver_->setup(p.P(), p.G(), qs);
    solver_->set_row_structure(p.row_structure());
  }
  // the relaxed variant shares every impedance term (same Δu part, R, dt)
  if (relaxed_) ok = relaxed_->copy_impedance_terms(p) && relaxed_solver_->update_hessian(relaxed_->P()) && ok;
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
  solver_->copy_warm_start(*o->solver_);
  if (relaxed_solver_ && o->relaxed_solver_) relaxed_solver_->copy_warm_start(*o->relaxed_solver_);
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
        r = solver_->solve_from_unconstrained(zu, lb_, ub_, lbA_, ubA_, z_, y_);
      } else {
        // the bounds as the solver asks for them (hard first: the held QP's, the soft QP's if needed)
        const ProblemBounds source(p, x0, in.u_prev, ws_);
        r = solver_->solve_from_unconstrained_lazy(zu, source, lb_, ub_, lbA_, ubA_, z_, y_);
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
    if (st == Status::kTimeLimit) rep.cut_at = solver_->cut_read();  // (MPIC times the cut path from it)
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
    // the largest violation of a soft row (physical units) by the plan [Δu₀; 0; …] with σ = 0:
    // max_violation()'s value from the QP's own bounds (their offsets computed in one pass)
    z_.head(nu) = out.du;
    z_.tail(ns).setZero();
    p.bounds(x0, in.u_prev, lb_, ub_, lbA_, ubA_, ws_);
    p.row_structure().apply(z_, gz_, ws_.rows, false);
    const std::vector<ConstraintRow>& rows = p.rows();
    for (int r = 0; r < p.n_rows(); ++r)
      if (rows[r].slack >= 0)
        out.slack = std::max(out.slack, std::max(lbA_[r] - gz_[r], gz_[r] - ubA_[r]) / rows[r].scale);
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
  Eigen::VectorXd& y = y_;  // empty: multipliers not needed
  const QpResult r = relaxed_solver_->solve_from_unconstrained(rzu_, rlb_, rub_, rlbA_, rubA_, rz_, y);
  if (r.status != QpStatus::kOptimal || !all_finite(rz_.data(), rz_.size())) return false;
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

// ---------------------------------------------------------------- SplitQp
std::vector<std::vector<int>> group_axes(const Impedance& imp, const Limits& limits, const MatrixXd& R) {
  const int m = imp.dim();
  const bool diagonal = imp.is_diagonal() && (R - MatrixXd(R.diagonal().asDiagonal())).cwiseAbs().maxCoeff() == 0.0;
  std::vector<std::vector<int>> groups;
  if (!diagonal) {
    groups.emplace_back();
    for (int i = 0; i < m; ++i) groups.back().push_back(i);
    return groups;
  }
  // the axes a direction row touches: one group (the family has one slack); the others alone
  std::vector<char> touched(m, 0);
  const Eigen::MatrixXd& d = limits.velocity_directions;
  for (Eigen::Index j = 0; j < d.rows(); ++j)
    for (int i = 0; i < m && i < d.cols(); ++i)
      if (d(j, i) != 0.0) touched[i] = 1;
  std::vector<int> dir;
  for (int i = 0; i < m; ++i) {
    if (touched[i]) {
      if (dir.empty()) groups.emplace_back();
      dir.push_back(i);
    } else {
      groups.push_back({i});
    }
  }
  if (!dir.empty())
    for (auto& g : groups)
      if (g.empty()) g = dir;
  return groups;
}

void SplitQp::group_limits(const Limits& lim, std::size_t g, Limits& out) const noexcept {
  const std::vector<int>& A = groups_[g];
  for (std::size_t a = 0; a < A.size(); ++a) {
    const int i = A[a];
    out.position_min[a] = lim.position_min[i];
    out.position_max[a] = lim.position_max[i];
    out.velocity_min[a] = lim.velocity_min[i];
    out.velocity_max[a] = lim.velocity_max[i];
    out.acceleration_min[a] = lim.acceleration_min[i];
    out.acceleration_max[a] = lim.acceleration_max[i];
    out.delta_u_min[a] = lim.delta_u_min[i];
    out.delta_u_max[a] = lim.delta_u_max[i];
  }
  out.soft_position = lim.soft_position;
  out.soft_velocity = lim.soft_velocity;
  if (has_dirs_[g]) {  // (the same number of rows: checked by the callers)
    for (Eigen::Index j = 0; j < lim.velocity_directions.rows(); ++j)
      for (std::size_t a = 0; a < A.size(); ++a) out.velocity_directions(j, static_cast<Eigen::Index>(a)) =
          lim.velocity_directions(j, A[a]);
    out.velocity_direction_max = lim.velocity_direction_max;
  }
}

SplitQp::SplitQp(const CondensedProblem& full, const Impedance& imp, const Limits& limits, const MpicSettings& s,
                 std::vector<std::vector<int>> groups)
    : groups_(std::move(groups)) {
  const int L = resolve_lookahead(s, limits);
  for (const auto& A : groups_) group_size_.push_back(static_cast<int>(A.size()));
  for (std::size_t g = 0; g < groups_.size(); ++g) {
    const std::vector<int>& A = groups_[g];
    const int mg = static_cast<int>(A.size());
    bool dirs = false;
    for (Eigen::Index j = 0; j < limits.velocity_directions.rows(); ++j)
      for (int i : A) dirs = dirs || limits.velocity_directions(j, i) != 0.0;
    has_dirs_.push_back(dirs);
    Eigen::VectorXd Mi(mg), Di(mg), Ki(mg);
    MatrixXd W(mg, mg);
    for (int a = 0; a < mg; ++a) {
      Mi[a] = imp.mass()(A[a], A[a]);
      Di[a] = imp.damping()(A[a], A[a]);
      Ki[a] = imp.stiffness()(A[a], A[a]);
      for (int b = 0; b < mg; ++b) W(a, b) = full.R()(A[a], A[b]);
    }
    Limits Li(mg);
    if (dirs) {
      Li.velocity_directions = MatrixXd::Zero(limits.velocity_directions.rows(), mg);
      Li.velocity_direction_max = limits.velocity_direction_max;
    }
    group_limits(limits, g, Li);
    group_lim_.push_back(Li);
    gM_.push_back(MatrixXd::Zero(mg, mg));
    gD_.push_back(MatrixXd::Zero(mg, mg));
    gK_.push_back(MatrixXd::Zero(mg, mg));
    MpicSettings si = s;
    si.weight = W;
    si.decouple = 0;
    si.lookahead_steps = L;
    si.max_force_jump = std::numeric_limits<double>::infinity();
    const Impedance imp_i = Impedance::diagonal(Mi, Di, Ki);
    axis_problem_.push_back(std::make_unique<CondensedProblem>(make_problem(imp_i, Li, si)));
    const CondensedProblem& sub = *axis_problem_.back();
    axes_.push_back(std::make_unique<CoupledQp>(sub, imp_i, Li, si, false));
    axis_imp_.push_back(imp_i);
    MpicInput ai;
    ai.x0 = VectorXd::Zero(3 * mg);
    ai.u_prev = VectorXd::Zero(mg);
    ai.x_ref = RowMatrixXd::Zero(sub.horizon(), 3 * mg);
    ai.u_ref = RowMatrixXd::Zero(sub.horizon(), mg);
    axis_in_.push_back(ai);
    MpicOutput ao;
    ao.u = VectorXd::Zero(mg);
    ao.du = VectorXd::Zero(sub.n_du());
    ao.x_pred = RowMatrixXd::Zero(sub.horizon(), 3 * mg);
    ao.slack_variables = VectorXd::Zero(sub.n_slack());
    axis_out_.push_back(ao);
    // the slack entries of the point do not change from step to step
    axis_zu_.push_back(VectorXd::Zero(sub.n_var()));
    axis_zu_.back().tail(sub.n_slack()).setConstant(sub.unconstrained_slack());
    // map the group's slacks onto the slack order of the full problem (same family; same axis,
    // or the direction family's one slack)
    std::vector<int> map;
    for (int j = 0; j < sub.n_slack(); ++j) {
      RowKind kind = RowKind::kVelocity;
      int axis = 0;
      for (const auto& r : sub.rows())
        if (r.slack == j) kind = r.kind, axis = r.axis;
      int slack = 0;
      for (const auto& r : full.rows())
        if (r.slack >= 0 && r.kind == kind && (kind == RowKind::kVelocityDirection || r.axis == A[axis]))
          slack = r.slack;
      map.push_back(slack);
    }
    slack_map_.push_back(map);
  }
  // spread the groups' periodic cold starts over different steps
  const int ng = static_cast<int>(axes_.size());
  for (int g = 0; g < ng; ++g) axes_[g]->set_cold_start_phase(g * DualActiveSetSolver::cold_start_period() / ng);
  // the full problem computes every group's unconstrained point when all of them take one
  take_zu_ = true;
  for (auto& a : axes_) take_zu_ = take_zu_ && a->takes_unconstrained_point();
  zu_.setZero(full.n_var());
  full_ws_ = full.make_workspace();
}

int SplitQp::max_iterations() const {
  int n = 0;
  for (const auto& a : axes_) n = std::max(n, a->max_iterations());
  return n;
}

bool SplitQp::set_impedance(CondensedProblem& p, const Impedance& imp) noexcept {
  // every group's own problems and solvers; the full problem only keeps K for the fallback
  // and the joint rollout, its O((mH)³) terms are deferred to their next use
  bool ok = true;
  for (std::size_t g = 0; g < axes_.size(); ++g) {
    const std::vector<int>& A = groups_[g];
    for (std::size_t a = 0; a < A.size(); ++a)
      for (std::size_t b = 0; b < A.size(); ++b) {
        gM_[g](a, b) = imp.mass()(A[a], A[b]);
        gD_[g](a, b) = imp.damping()(A[a], A[b]);
        gK_[g](a, b) = imp.stiffness()(A[a], A[b]);
      }
    ok = axis_imp_[g].assign(gM_[g], gD_[g], gK_[g]) && ok;
    ok = axes_[g]->set_impedance(*axis_problem_[g], axis_imp_[g]) && ok;
  }
  return p.set_impedance(imp, true) && ok;
}

bool SplitQp::set_limit_values(CondensedProblem& p, const Limits& lim) noexcept {
  bool ok = p.set_limit_values(lim);
  for (std::size_t g = 0; g < axes_.size(); ++g) {
    if (has_dirs_[g] && lim.velocity_directions.rows() != group_lim_[g].velocity_directions.rows()) {
      ok = false;  // other direction rows: not an in-place change
      continue;
    }
    group_limits(lim, g, group_lim_[g]);
    ok = axes_[g]->set_limit_values(*axis_problem_[g], group_lim_[g], -1) && ok;
  }
  return ok;
}

void SplitQp::reset() {
  for (auto& a : axes_) a->reset();
}

void SplitQp::set_deadline(const Deadline& d) {
  for (auto& a : axes_) a->set_deadline(d);
}

void SplitQp::set_max_iterations(int n) {
  for (auto& a : axes_) a->set_max_iterations(n);
}

void SplitQp::invalidate_plan(bool axes) noexcept {
  if (axes)
    for (auto& a : axes_) a->invalidate_plan(true);
}

void SplitQp::take_run_state(const QpStrategy& from) noexcept {
  const SplitQp* o = from.split();
  if (!o || o->axes_.size() != axes_.size()) return;
  for (std::size_t i = 0; i < axes_.size(); ++i) axes_[i]->take_run_state(*o->axes_[i]);
}

Status SplitQp::solve(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, MpicOutput& out,
                      StepReport& rep) noexcept {
  const int m = p.m(), H = p.horizon();
  Status st = Status::kOptimal;
  out.iterations = 0;
  out.active_constraints = 0;
  out.slack = 0.0;
  const int n = 3 * m;
  const double* xr = in.x_ref.data();  // row-major H × 3m
  const double* ur = in.u_ref.data();  // row-major H × m
  // The unconstrained points of all groups in one pass (their recursions side by side); the
  // groups then need only stage 0 of the reference (for their fallback).
  if (take_zu_) p.unconstrained_point(x0, in.u_prev, in.x_ref, in.u_ref, zu_, full_ws_);
  const int Hr = take_zu_ ? 1 : H;
  const std::size_t ng = axes_.size();
  for (std::size_t g = 0; g < ng; ++g) {
    const int mg = group_size_[g];
    const int* A = groups_[g].data();
    CoupledQp& a = *axes_[g];
    MpicInput& ai = axis_in_[g];
    MpicOutput& ao = axis_out_[g];
    // the group's data (its x0 is the checked state): x = [ṗ; p; f] of its axes
    double* ax0 = ai.x0.data();
    double* axr = ai.x_ref.data();
    double* aur = ai.u_ref.data();
    if (mg == 1) {                     // one axis (the common case: its own short loop)
      const int i = A[0];
      ax0[0] = x0[i];
      ax0[1] = x0[m + i];
      ax0[2] = x0[2 * m + i];
      ai.u_prev[0] = in.u_prev[i];
      for (int k = 0; k < Hr; ++k) {
        const double* row = xr + static_cast<std::ptrdiff_t>(k) * n;
        axr[3 * k] = row[i];
        axr[3 * k + 1] = row[m + i];
        axr[3 * k + 2] = row[2 * m + i];
        aur[k] = ur[static_cast<std::ptrdiff_t>(k) * m + i];
      }
      if (take_zu_) {
        double* azu = axis_zu_[g].data();  // its slack entries are set at setup
        for (int k = 0; k < H; ++k) azu[k] = zu_[k * m + i];
      }
    } else {
      double* azu = axis_zu_[g].data();
      for (int j = 0; j < mg; ++j) {
        const int i = A[j];
        ax0[j] = x0[i];
        ax0[mg + j] = x0[m + i];
        ax0[2 * mg + j] = x0[2 * m + i];
        ai.u_prev[j] = in.u_prev[i];
        for (int k = 0; k < Hr; ++k) {
          const double* row = xr + static_cast<std::ptrdiff_t>(k) * n;
          axr[3 * mg * k + j] = row[i];
          axr[3 * mg * k + mg + j] = row[m + i];
          axr[3 * mg * k + 2 * mg + j] = row[2 * m + i];
          aur[k * mg + j] = ur[static_cast<std::ptrdiff_t>(k) * m + i];
        }
        if (take_zu_)
          for (int k = 0; k < H; ++k) azu[k * mg + j] = zu_[k * m + i];
      }
    }
    StepReport ar;
    const Status si = a.solve_from(*axis_problem_[g], ai.x0, ai, ao, take_zu_ ? &axis_zu_[g] : nullptr, ar);
    if (severity(si) > severity(st) || (si == Status::kTimeLimit && st == Status::kIterationLimit)) st = si;
    rep.shifted = rep.shifted || ar.shifted;
    rep.relaxed = rep.relaxed || ar.relaxed;
    rep.safe_cut = rep.safe_cut || ar.safe_cut;
    rep.cut_phase = std::max(rep.cut_phase, ar.cut_phase);
    if (!(rep.cut_at <= ar.cut_at)) rep.cut_at = std::isnan(ar.cut_at) ? rep.cut_at : ar.cut_at;  // the first cut
    rep.fell_back = rep.fell_back || (!is_solved(si) && !ar.shifted && !ar.relaxed && !ar.safe_cut);
    out.iterations += ao.iterations;
    out.active_constraints = (out.active_constraints < 0 || ao.active_constraints < 0)
                                 ? -1 : out.active_constraints + ao.active_constraints;
    if (ao.slack > out.slack) out.slack = ao.slack;
    const double* adu = ao.du.data();
    double* du = out.du.data();
    if (mg == 1) {
      const int i = A[0];
      out.u[i] = ao.u[0];
      for (int k = 0; k < H; ++k) du[k * m + i] = adu[k];
    } else {
      for (int j = 0; j < mg; ++j) {
        const int i = A[j];
        out.u[i] = ao.u[j];
        for (int k = 0; k < H; ++k) du[k * m + i] = adu[k * mg + j];
      }
    }
    const std::vector<int>& map = slack_map_[g];
    const int nsv = static_cast<int>(out.slack_variables.size());  // an older output may be shorter
    for (size_t j = 0; j < map.size(); ++j)
      if (map[j] < nsv) out.slack_variables[map[j]] = ao.slack_variables[j];
  }
  // x_pred once for all groups (the groups skip theirs): the per-axis rollouts of predict() are
  // independent, so this is the groups' own prediction, also where a group fell back
  p.predict(x0, in.u_prev, out.du, out.x_pred);
  return st;
}


// ---------------------------------------------------------------- the strategy for a problem
CondensedProblem make_problem(const Impedance& imp, const Limits& limits, const MpicSettings& s) {
  return CondensedProblem(imp, limits, condensed_settings(s, limits));
}

std::unique_ptr<QpStrategy> make_qp_strategy(const CondensedProblem& p, const Impedance& imp, const Limits& limits,
                                             MpicSettings& s) {
  std::vector<std::vector<int>> groups = group_axes(imp, limits, p.R());
  const bool separable = groups.size() > 1;
  if (s.decouple == 1 && !separable)
    fail("decouple: the problem does not split (needs diagonal M_v, D_v, K_v, R, and direction rows on "
         "fewer than all axes)");
  if (separable && s.decouple != 0) {
    auto split = std::make_unique<SplitQp>(p, imp, limits, s, std::move(groups));
    if (s.max_iterations <= 0) s.max_iterations = split->max_iterations();
    return split;
  }
  auto coupled = std::make_unique<CoupledQp>(p, imp, limits, s, true);
  s.max_iterations = coupled->max_iterations();
  return coupled;
}

}  // namespace detail
}  // namespace mpic
