#include "mpic/controller.hpp"

#include "mpic/dual_active_set.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <atomic>
#include <limits>
#include <mutex>
#include <string>

#include "dense_kernels.hpp"
#include "hard_first.hpp"
#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// ---------------------------------------------------------------- online impedance and limits
// The staged controller of request_impedance / request_limits. The requesting thread builds
// it (allocating) and publishes it in `pending`; update() takes it with one atomic exchange,
// swaps it in, and pushes the swapped-out parts onto the `retired` list (a lock-free push),
// which the next request (or the destructor) frees. update() thus never frees, never waits and
// never defers a staged controller; the requesters serialize on `mutex`, which update() never
// touches.
struct MPIC::Exchange {
  Exchange(const Impedance& imp, const Limits& lim, const MpicSettings& s, int m)
      : imp(imp), lim(lim), settings(s), m(m) {}
  ~Exchange() {
    delete pending.exchange(nullptr);
    free_retired();
  }
  void free_retired() {
    MPIC* r = retired.exchange(nullptr, std::memory_order_acq_rel);
    while (r) {
      MPIC* next = r->retired_next_;
      delete r;
      r = next;
    }
  }
  // update(): push without allocation (the list is intrusive)
  void retire(MPIC* r) noexcept {
    MPIC* head = retired.load(std::memory_order_relaxed);
    do {
      r->retired_next_ = head;
    } while (!retired.compare_exchange_weak(head, r, std::memory_order_release, std::memory_order_relaxed));
  }
  std::mutex mutex;
  Impedance imp;          // what the next request builds from (requesters only)
  Limits lim;
  MpicSettings settings;  // as given to the constructor
  const int m;            // task dimension
  std::atomic<Clock*> clock{nullptr};  // set_clock's, for the staged controllers
  std::atomic<MPIC*> pending{nullptr};
  std::atomic<MPIC*> retired{nullptr};  // a list through MPIC::retired_next_
  std::atomic<std::uint64_t> applied{0};
};

// ---------------------------------------------------------------- IC (eq. 6, 8, 14)
ImpedanceController::ImpedanceController(const Impedance& imp) : imp_(imp), m_(imp.dim()), K_(imp.gain()) {}

void ImpedanceController::set_impedance(const Impedance& imp) {
  if (imp.dim() != m_)
    detail::fail("impedance: dimension " + std::to_string(imp.dim()) + ", the controller has m = " + std::to_string(m_));
  imp_.assign(imp);
  K_ = imp_.gain();
}

void ImpedanceController::update(const Eigen::Ref<const VectorXd>& x0, const Eigen::Ref<const VectorXd>& x_ref,
                                 const Eigen::Ref<const VectorXd>& u_ref, Eigen::Ref<VectorXd> u) const {
  // u = u^r + K (x^r − x)   (eq. 8); with x^r = [ṗ_r; p_r; 0] this is eq. 6.
  u = u_ref;
  u.noalias() += K_ * x_ref;
  u.noalias() -= K_ * x0;
}

// ---------------------------------------------------------------- settings / io
void MpicSettings::validate() const {
  if (!(dt > 0.0) || !std::isfinite(dt)) detail::fail("dt: must be > 0 and finite, got " + detail::num(dt));
  if (horizon < 1) detail::fail("horizon: must be >= 1, got " + std::to_string(horizon));
  if (max_iterations < 0) detail::fail("max_iterations: must be >= 0 (0 = auto), got " + std::to_string(max_iterations));
  if (!(soft_penalty_linear >= 0.0) || !std::isfinite(soft_penalty_linear))
    detail::fail("soft_penalty_linear: must be >= 0 and finite, got " + detail::num(soft_penalty_linear));
  if (!(soft_penalty_quadratic > 0.0) || !std::isfinite(soft_penalty_quadratic))
    detail::fail("soft_penalty_quadratic: must be > 0 and finite, got " + detail::num(soft_penalty_quadratic));
  if (decouple < -1 || decouple > 1) detail::fail("decouple: must be -1 (auto), 0 (off) or 1 (required), got " + std::to_string(decouple));
  if (lookahead_steps < -1 || lookahead_steps > 10000)
    detail::fail("lookahead_steps: must be -1 (auto) or in 0..10000, got " + std::to_string(lookahead_steps));
  if (!(max_force_jump > 0.0)) detail::fail("max_force_jump: must be > 0 (or inf), got " + detail::num(max_force_jump));
  if (force_jump_hold < 0) detail::fail("force_jump_hold: must be >= 0, got " + std::to_string(force_jump_hold));
  if (!(max_time_gap >= 0.0)) detail::fail("max_time_gap: must be >= 0 (0 = auto), got " + detail::num(max_time_gap));
  if (!(max_abs_input > 0.0)) detail::fail("max_abs_input: must be > 0, got " + detail::num(max_abs_input));
  if (!(max_solve_time > 0.0))
    detail::fail("max_solve_time: must be > 0 [s] (inf = no budget), got " + detail::num(max_solve_time));
  if (time_check_interval < 1)
    detail::fail("time_check_interval: must be >= 1 iteration, got " + std::to_string(time_check_interval));
}

void MpicInput::set_constant_reference(const Eigen::Ref<const VectorXd>& x_ref_row,
                                       const Eigen::Ref<const VectorXd>& u_ref_row) {
  for (Eigen::Index k = 0; k < x_ref.rows(); ++k) {
    x_ref.row(k) = x_ref_row.transpose();
    u_ref.row(k) = u_ref_row.transpose();
  }
}



static int resolve_lookahead(const MpicSettings& s, const Limits& lim) {
  if (s.lookahead_steps >= 0) return s.lookahead_steps;
  if (!lim.has_delta_u() ||
      !(lim.has_position() || lim.has_velocity() || lim.has_velocity_directions()))
    return 0;
  return std::max(0, static_cast<int>(std::ceil(0.040 / s.dt)) - s.horizon);
}

// The same QP with the soft flags of the position/velocity families set to `soft` (the relaxed
// problem of solve_core), and a built-in solver set up on it.
static std::unique_ptr<CondensedProblem> with_soft_flags(const Impedance& imp, const Limits& limits,
                                                         const MpicSettings& s, bool soft) {
  Limits l = limits;
  l.soft_position = l.soft_velocity = soft;
  return std::make_unique<CondensedProblem>(imp, l, s.dt, s.horizon, s.weight, s.soft_penalty_linear,
                                            s.soft_penalty_quadratic, resolve_lookahead(s, limits));
}

static std::unique_ptr<QpSolver> solver_for(const CondensedProblem& p, const QpSettings& qs) {
  auto solver = make_qp_solver(QpBackend::kDualActiveSet);
  solver->setup(p.P(), p.G(), qs);
  solver->set_row_structure(p.row_structure());
  return solver;
}

static MpicSettings validated(const MpicSettings& s) {
  s.validate();
  return s;
}

// ---------------------------------------------------------------- MPIC
MPIC::MPIC(const Impedance& imp, const Limits& limits, const MpicSettings& settings)
    : imp_(imp),
      settings_(validated(settings)),
      problem_(imp, limits, settings.dt, settings.horizon, settings.weight, settings.soft_penalty_linear,
               settings.soft_penalty_quadratic, resolve_lookahead(settings, limits)) {

  const int m = problem_.m(), n = 3 * m, nu = problem_.n_du(), nv = problem_.n_var(), nr = problem_.n_rows();
  const bool separable = m > 1 && imp.is_diagonal() && !limits.has_velocity_directions() &&
                         (problem_.R() - MatrixXd(problem_.R().diagonal().asDiagonal())).cwiseAbs().maxCoeff() == 0.0;
  if (settings_.decouple == 1 && !separable)
    detail::fail("decouple: the problem does not split per axis (needs diagonal M_v, D_v, K_v, R and no direction rows)");
  const bool user_cap = settings_.max_iterations > 0;
  if (separable && settings_.decouple != 0) {
    const int L = resolve_lookahead(settings, limits);
    for (int i = 0; i < m; ++i) {
      Eigen::VectorXd Mi(1), Di(1), Ki(1);
      Mi << imp.mass()(i, i);
      Di << imp.damping()(i, i);
      Ki << imp.stiffness()(i, i);
      Limits Li(1);
      Li.position_min[0] = limits.position_min[i];
      Li.position_max[0] = limits.position_max[i];
      Li.velocity_min[0] = limits.velocity_min[i];
      Li.velocity_max[0] = limits.velocity_max[i];
      Li.acceleration_min[0] = limits.acceleration_min[i];
      Li.acceleration_max[0] = limits.acceleration_max[i];
      Li.delta_u_min[0] = limits.delta_u_min[i];
      Li.delta_u_max[0] = limits.delta_u_max[i];
      Li.soft_position = limits.soft_position;
      Li.soft_velocity = limits.soft_velocity;
      MpicSettings si = settings_;
      si.weight = problem_.R().block(i, i, 1, 1);
      si.decouple = 0;
      si.lookahead_steps = L;
      si.max_force_jump = std::numeric_limits<double>::infinity();
      si.max_iterations = user_cap ? settings_.max_iterations : 0;
      axes_.push_back(std::make_unique<MPIC>(Impedance::diagonal(Mi, Di, Ki), Li, si));
      axes_.back()->predict_in_core_ = false;
      axes_.back()->exchange_.p.reset();  // requests go to the parent
      axis_in_.push_back(axes_.back()->make_input());
      axis_out_.push_back(axes_.back()->make_output());
      // map the axis' slacks onto the slack order of the full problem (same family and axis)
      std::vector<int> map;
      const auto& sub_rows = axes_.back()->problem().rows();
      for (int j = 0; j < axes_.back()->problem().n_slack(); ++j) {
        RowKind kind = RowKind::kVelocity;
        for (const auto& r : sub_rows)
          if (r.slack == j) kind = r.kind;
        int full = 0;
        for (const auto& r : problem_.rows())
          if (r.slack >= 0 && r.kind == kind && r.axis == i) full = r.slack;
        map.push_back(full);
      }
      slack_map_.push_back(map);
    }
    if (!user_cap) settings_.max_iterations = axes_[0]->settings().max_iterations;
    // spread the axes' periodic cold starts over different steps
    for (int i = 0; i < m; ++i)
      axes_[i]->solver_->set_cold_start_phase(i * DualActiveSetSolver::cold_start_period() / m);
    // the parent computes every axis' unconstrained point when all of them take one
    axes_take_zu_ = true;
    for (auto& a : axes_) axes_take_zu_ = axes_take_zu_ && (a->solver_from_unconstrained_ || !a->problem_.has_constraints());
    for (auto& a : axes_)  // the slack entries of the point do not change from step to step
      a->zu_.tail(a->problem_.n_slack()).setConstant(a->problem_.unconstrained_slack());
  } else {
    if (!user_cap) settings_.max_iterations = std::max(100, 3 * (nv + nr));
    solver_ = make_qp_solver(settings_.backend);
    if (problem_.n_slack() > 0 && settings_.backend == QpBackend::kDualActiveSet)
      // soft rows held hard first (docs/theory.md 8.1): the QP without slacks, solved first
      solver_ = std::make_unique<HardFirstSolver>(std::move(solver_), make_qp_solver(QpBackend::kDualActiveSet),
                                                  problem_.row_structure(), settings_.soft_penalty_linear);
    QpSettings qs;
    qs.max_iterations = settings_.max_iterations;
    solver_->setup(problem_.P(), problem_.G(), qs);
    solver_->set_row_structure(problem_.row_structure());
    solver_from_unconstrained_ = solver_->accepts_unconstrained_point();
  }
  // Hard state rows (position, velocity, direction) can turn infeasible (a push, a jump of the
  // state): then the same QP with those rows soft is solved, which keeps them as closely as the
  // Δu box and the acceleration bounds allow, before the clamped IC law (which knows no
  // position bound) is used.
  const bool hard_state_rows =
      (!limits.soft_position && limits.has_position()) ||
      (!limits.soft_velocity && (limits.has_velocity() || limits.has_velocity_directions()));
  if (axes_.empty() && hard_state_rows && problem_.n_rows() > 0 && settings_.backend == QpBackend::kDualActiveSet) {
    relaxed_ = with_soft_flags(imp, limits, settings, true);
    QpSettings qs;
    qs.max_iterations = std::max(settings_.max_iterations, std::max(100, 3 * (relaxed_->n_var() + relaxed_->n_rows())));
    relaxed_solver_ = solver_for(*relaxed_, qs);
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
  x_s_.setZero(n);
  u_s_.setZero(m);
  xr_s_.setZero(n);
  ur_s_.setZero(m);
  uic_.setZero(m);
  xw_.setZero(n);
  force_rejects_.setZero(m);
  clock_ = &SteadyClock::instance();
  plan_.setZero(nu);
  gz_.setZero(nr);
  if (settings_.max_time_gap == 0.0) settings_.max_time_gap = 5.0 * settings_.dt;
  last_x0_.setZero(n);
  last_u_.setZero(m);
  last_xr_.setZero(n);
  last_ur_.setZero(m);
  force_limit_ = limits.has_force();
  fs_.setZero(m);
  es_.setZero(m);
  // the force limit's buffers always (set_limits may turn it on)
  shaped_ = make_input();
  Kv_inv_ = imp.stiffness().inverse();
  Kv_llt_.setZero(m, m);
  exchange_.p = std::make_unique<Exchange>(imp, limits, settings, m);
}

MpicInput MPIC::make_input() const {
  const int m = problem_.m(), H = problem_.horizon();
  MpicInput in;
  in.x0 = VectorXd::Zero(3 * m);
  in.u_prev = VectorXd::Zero(m);
  in.x_ref = RowMatrixXd::Zero(H, 3 * m);
  in.u_ref = RowMatrixXd::Zero(H, m);
  return in;
}

MpicOutput MPIC::make_output() const {
  const int m = problem_.m(), H = problem_.horizon();
  MpicOutput out;
  out.u = VectorXd::Zero(m);
  out.du = VectorXd::Zero(m * H);
  out.x_pred = RowMatrixXd::Zero(H, 3 * m);
  out.slack_variables = VectorXd::Zero(problem_.n_slack());
  return out;
}

void MPIC::reset(const VectorXd& u_prev) {
  detail::check_size("u_prev", u_prev.size(), problem_.m());
  detail::check_finite("u_prev", u_prev);
  if (solver_) solver_->reset();
  if (relaxed_solver_) relaxed_solver_->reset();
  plan_ok_ = false;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    Eigen::VectorXd ui(1);
    ui << u_prev[static_cast<Eigen::Index>(i)];
    axes_[i]->reset(ui);
  }
  last_u_ = u_prev;
}

void MPIC::set_clock(Clock* clock) {
  clock_ = clock ? clock : &SteadyClock::instance();
  if (exchange_) exchange_->clock.store(clock, std::memory_order_release);
  for (auto& a : axes_) a->set_clock(clock);
}

void MPIC::set_deadline(const Deadline& d) {
  if (solver_) solver_->set_deadline(d);
  if (relaxed_solver_) relaxed_solver_->set_deadline(d);
  for (auto& a : axes_) a->set_deadline(d);
}

void MPIC::set_max_iterations(int n) {
  if (n < 1) detail::fail("max_iterations: must be >= 1, got " + std::to_string(n));
  settings_.max_iterations = n;
  if (solver_) solver_->set_max_iterations(n);
  if (relaxed_solver_) relaxed_solver_->set_max_iterations(n);
  for (auto& a : axes_) a->set_max_iterations(n);
}

MPIC::ExchangeSlot::ExchangeSlot() = default;
MPIC::ExchangeSlot::ExchangeSlot(ExchangeSlot&& o) noexcept : p(std::move(o.p)) {}
MPIC::ExchangeSlot::~ExchangeSlot() = default;
MPIC::~MPIC() = default;
MPIC::MPIC(MPIC&&) noexcept = default;
MPIC& MPIC::operator=(MPIC&&) noexcept = default;

bool MPIC::rebuild_impedance() noexcept {
  bool ok = true;
  if (!axes_.empty()) {
    // the split path: every axis' own (1-D) problems and solvers; the full problem only keeps
    // K for the fallback and the joint rollout, its O((mH)³) terms are deferred to their next use
    for (std::size_t i = 0; i < axes_.size(); ++i) {
      const auto a = static_cast<Eigen::Index>(i);
      MPIC& ax = *axes_[i];
      ok = ax.imp_.assign(imp_.mass().block(a, a, 1, 1), imp_.damping().block(a, a, 1, 1),
                          imp_.stiffness().block(a, a, 1, 1)) && ok;
      ok = ax.rebuild_impedance() && ok;
    }
    ok = problem_.set_impedance(imp_, true) && ok;
  } else {
    QpSettings qs;
    qs.max_iterations = settings_.max_iterations;
    ok = problem_.set_impedance(imp_) && ok;
    if (solver_ && !solver_->update_hessian(problem_.P())) {
      // a backend that cannot refactor in place (qpOASES): set up again (allocates)
      solver_->setup(problem_.P(), problem_.G(), qs);
      solver_->set_row_structure(problem_.row_structure());
    }
    // the relaxed variant shares every impedance term (same Δu part, R, dt)
    if (relaxed_) ok = relaxed_->copy_impedance_terms(problem_) && relaxed_solver_->update_hessian(relaxed_->P()) && ok;
  }
  // K_v⁻¹ of the force limit, by Cholesky in place (K_v is SPD)
  if (!detail::cholesky_upper(Kv_llt_, imp_.stiffness())) return false;
  const int m = problem_.m();
  Kv_inv_.setIdentity();
  for (int c = 0; c < m; ++c) detail::cholesky_solve_upper(Kv_llt_, Kv_inv_.col(c));  // K_v X = I
  return ok;
}

void MPIC::set_impedance(const Impedance& imp) {
  if (imp.dim() != problem_.m())
    detail::fail("impedance: dimension " + std::to_string(imp.dim()) + ", the controller has m = " +
                 std::to_string(problem_.m()));
  if (!axes_.empty() && !imp.is_diagonal()) {
    if (settings_.decouple == 1)
      detail::fail("impedance: the controller was built with decouple = 1 (per axis), which a coupled impedance "
                   "does not allow");
    rebuild_with(imp, problem_.limits());  // per axis -> one coupled QP: a new problem (allocates)
    remember(&imp_, nullptr);
    return;
  }
  imp_.assign(imp);
  if (!rebuild_impedance()) detail::fail("impedance: internal: the new QP Hessian is not positive definite");
  remember(&imp_, nullptr);
}

// Why lim cannot be set in place on this controller ("" when it can).
static std::string limits_change_reason(const Limits& now, const Limits& lim) {
  if (lim.soft_position != now.soft_position) return "soft_position changes";
  if (lim.soft_velocity != now.soft_velocity) return "soft_velocity changes";
  const Eigen::VectorXd* a[8] = {&now.position_min, &now.position_max, &now.velocity_min, &now.velocity_max,
                                 &now.acceleration_min, &now.acceleration_max, &now.delta_u_min, &now.delta_u_max};
  const Eigen::VectorXd* b[8] = {&lim.position_min, &lim.position_max, &lim.velocity_min, &lim.velocity_max,
                                 &lim.acceleration_min, &lim.acceleration_max, &lim.delta_u_min, &lim.delta_u_max};
  const char* names[8] = {"position_min", "position_max", "velocity_min", "velocity_max",
                          "acceleration_min", "acceleration_max", "delta_u_min", "delta_u_max"};
  for (int f = 0; f < 8; ++f)
    for (Eigen::Index i = 0; i < a[f]->size(); ++i)
      if (std::isfinite((*a[f])[i]) != std::isfinite((*b[f])[i]))
        return std::string(names[f]) + "[" + std::to_string(i) + "] turns " +
               (std::isfinite((*b[f])[i]) ? "finite" : "infinite") + " (a row is added or removed)";
  if (lim.velocity_directions.rows() != now.velocity_directions.rows() ||
      (lim.velocity_directions.rows() > 0 && lim.velocity_directions != now.velocity_directions))
    return "velocity_directions change (the rows of G)";
  for (Eigen::Index j = 0; j < lim.velocity_direction_max.size(); ++j)
    if (std::isfinite(lim.velocity_direction_max[j]) != std::isfinite(now.velocity_direction_max[j]))
      return "velocity_direction_max[" + std::to_string(j) + "] turns finite or infinite";
  return "";
}

void MPIC::set_limits(const Limits& lim) {
  lim.validate(problem_.m());
  if (!limits_change_reason(problem_.limits(), lim).empty()) {
    rebuild_with(imp_, lim);  // rows added or removed: a new problem (allocates)
    remember(nullptr, &lim);
    return;
  }
  bool ok = problem_.set_limit_values(lim);
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    MPIC& ax = *axes_[i];
    const int a = static_cast<int>(i);
    ok = ax.problem_.set_limit_values(lim, a) && ok;
    if (ax.relaxed_) ok = ax.relaxed_->set_limit_values(lim, a) && ok;
  }
  if (relaxed_) ok = relaxed_->set_limit_values(lim) && ok;
  force_limit_ = lim.has_force();
  if (!ok) detail::fail("limits: internal: the rows of a sub-problem differ");
  remember(nullptr, &lim);
}

void MPIC::stage(std::unique_ptr<MPIC> next) {
  next->exchange_.p.reset();  // a staged controller never stages itself
  next->set_clock(exchange_->clock.load(std::memory_order_acquire));
  MPIC* old = exchange_->pending.exchange(next.release(), std::memory_order_acq_rel);
  delete old;  // staged but never taken (update() takes with an exchange, so it is ours)
}

void MPIC::request_impedance(const Impedance& imp) {
  if (!exchange_) detail::fail("request_impedance: not available on a per-axis controller");
  std::lock_guard<std::mutex> lock(exchange_->mutex);
  exchange_->free_retired();
  // (only the exchange is read here: update() may be swapping the rest meanwhile)
  if (imp.dim() != exchange_->m)
    detail::fail("impedance: dimension " + std::to_string(imp.dim()) + ", the controller has m = " +
                 std::to_string(exchange_->m));
  auto next = std::make_unique<MPIC>(imp, exchange_->lim, exchange_->settings);  // throws: nothing staged
  exchange_->imp.assign(imp);
  stage(std::move(next));
}

void MPIC::request_limits(const Limits& lim) {
  if (!exchange_) detail::fail("request_limits: not available on a per-axis controller");
  std::lock_guard<std::mutex> lock(exchange_->mutex);
  exchange_->free_retired();
  auto next = std::make_unique<MPIC>(exchange_->imp, lim, exchange_->settings);  // validates
  exchange_->lim = lim;
  stage(std::move(next));
}

bool MPIC::request_pending() const noexcept {
  return exchange_ && exchange_->pending.load(std::memory_order_acquire) != nullptr;
}

std::uint64_t MPIC::requests_applied() const noexcept {
  return exchange_ ? exchange_->applied.load(std::memory_order_acquire) : 0;
}

// At the start of update(): swap in a staged controller. The run-time state moves into it
// first (same sizes, no allocation), then the two objects swap wholesale (moves of the
// members: pointer swaps), and the exchange stays with this controller.
void MPIC::adopt_pending() noexcept {
  Exchange& ex = *exchange_.p;
  if (ex.pending.load(std::memory_order_acquire) == nullptr) return;
  MPIC* next = ex.pending.exchange(nullptr, std::memory_order_acq_rel);
  if (!next) return;
  swap_in(*next);
  ex.retire(next);
  ex.applied.fetch_add(1, std::memory_order_acq_rel);
}

void MPIC::swap_in(MPIC& n) noexcept {
  const bool same = n.problem_.n_du() == problem_.n_du();
  n.last_t_ = last_t_;
  n.have_force_ = have_force_;
  n.force_rejects_ = force_rejects_;
  n.last_x0_ = last_x0_;
  n.last_u_ = last_u_;
  n.last_xr_ = last_xr_;
  n.last_ur_ = last_ur_;
  n.fs_ = fs_;
  n.counts_ = counts_;
  n.clock_ = clock_;
  if (same) {
    n.plan_ = plan_;
    n.plan_ok_ = plan_ok_;  // shifted_plan() checks the hard rows at the new state anyway
  }
  // the warm start: the last active sets, re-imposed under the new problems where the rows match
  auto warm = [](QpSolver* to, const QpSolver* from) {
    if (to && from) to->copy_warm_start(*from);
  };
  warm(n.solver_.get(), solver_.get());
  warm(n.relaxed_solver_.get(), relaxed_solver_.get());
  if (n.axes_.size() == axes_.size())
    for (std::size_t i = 0; i < axes_.size(); ++i) {
      MPIC& a = *axes_[i];
      MPIC& b = *n.axes_[i];
      warm(b.solver_.get(), a.solver_.get());
      warm(b.relaxed_solver_.get(), a.relaxed_solver_.get());
      b.last_u_ = a.last_u_;
      b.last_x0_ = a.last_x0_;
      b.last_xr_ = a.last_xr_;
      b.last_ur_ = a.last_ur_;
      if (b.plan_.size() == a.plan_.size()) {
        b.plan_ = a.plan_;
        b.plan_ok_ = a.plan_ok_;
      }
    }
  // swap by moves (pointer swaps); the move assignments leave both request channels alone
  MPIC tmp(std::move(n));
  n = std::move(*this);
  *this = std::move(tmp);
}

void MPIC::rebuild_with(const Impedance& imp, const Limits& lim) {
  auto next = std::make_unique<MPIC>(imp, lim, exchange_ ? exchange_->settings : settings_);  // throws: no change
  next->exchange_.p.reset();
  next->set_clock(clock_);
  swap_in(*next);
}  // the swapped-out parts are freed here

void MPIC::remember(const Impedance* imp, const Limits* lim) {
  if (!exchange_) return;
  std::lock_guard<std::mutex> lock(exchange_->mutex);  // uncontended unless a request is being built
  if (imp) exchange_->imp.assign(*imp);
  if (lim) exchange_->lim = *lim;
}

// Vectorized checks of the control loop (Eigen's packet reductions; plain loops of comparisons
// do not vectorize): every |a_i| ≤ big (false for NaN), and every a_i finite (a·0 sums to 0).
static bool all_within(const double* a, Eigen::Index size, double big) {
  return size == 0 ||
         Eigen::Map<const Eigen::ArrayXd>(a, size).abs().maxCoeff<Eigen::PropagateNaN>() <= big;
}
static bool all_finite(const double* a, Eigen::Index size) {
  if (size <= 16) {  // short vectors (an axis' plan): a plain loop beats the packet setup
    bool ok = true;
    for (Eigen::Index i = 0; i < size; ++i) ok &= std::abs(a[i]) <= std::numeric_limits<double>::max();
    return ok;
  }
  return (Eigen::Map<const Eigen::ArrayXd>(a, size) * 0.0).sum() == 0.0;
}

bool MPIC::input_valid(const MpicInput& in, unsigned& flags) const {
  const double big = settings_.max_abs_input;
  bool valid = true;
  auto check = [&](const double* a, Eigen::Index size) {
    if (all_within(a, size, big)) return;  // classify the entries only when needed
    for (Eigen::Index i = 0; i < size; ++i) {
      const double v = a[i];
      if (!std::isfinite(v)) {
        flags |= kFlagNonFinite;
        valid = false;
      } else if (!(std::abs(v) <= big)) {
        flags |= kFlagOutOfRange;
        valid = false;
      }
    }
  };
  check(xw_.data(), xw_.size());
  check(in.u_prev.data(), in.u_prev.size());
  check(in.x_ref.data(), in.x_ref.size());
  check(in.u_ref.data(), in.u_ref.size());
  return valid;
}

void MPIC::fallback(const MpicInput& in, bool sanitize, bool brake, MpicOutput& out) {
  // Closest admissible command: the IC law (eq. 6) on the (last valid) data, clamped to the
  // acceleration bounds, then moved from u_{−1} as far as the Δu box allows. With `brake`
  // (stale data) the target is the damping term alone, u = −M_v⁻¹ D_v ṗ, which stops the tool.
  const int m = problem_.m(), n = 3 * m;
  const double big = settings_.max_abs_input;
  auto pick = [big](double v, double last) { return std::abs(v) <= big ? v : last; };
  for (int i = 0; i < n; ++i) {
    x_s_[i] = sanitize ? pick(xw_[i], last_x0_[i]) : xw_[i];
    xr_s_[i] = sanitize ? pick(in.x_ref(0, i), last_xr_[i]) : in.x_ref(0, i);
  }
  for (int i = 0; i < m; ++i) {
    u_s_[i] = sanitize ? pick(in.u_prev[i], last_u_[i]) : in.u_prev[i];
    ur_s_[i] = sanitize ? pick(in.u_ref(0, i), last_ur_[i]) : in.u_ref(0, i);
  }
  if (brake) {
    uic_.noalias() = -problem_.K().leftCols(m) * x_s_.head(m);
  } else {
    uic_ = ur_s_;
    uic_.noalias() += problem_.K() * xr_s_;
    uic_.noalias() -= problem_.K() * x_s_;
  }
  const Limits& L = problem_.limits();
  speed_clamp(x_s_, uic_);
  out.du.setZero();
  for (int i = 0; i < m; ++i) {
    double target = std::min(std::max(uic_[i], L.acceleration_min[i]), L.acceleration_max[i]);
    if (!std::isfinite(target)) target = u_s_[i];
    const double d = std::min(std::max(target - u_s_[i], L.delta_u_min[i]), L.delta_u_max[i]);
    out.du[i] = std::isfinite(d) ? d : 0.0;
    out.u[i] = u_s_[i] + out.du[i];
  }
  problem_.predict(x_s_, u_s_, out.du, out.x_pred);
  out.slack = 0.0;
  out.slack_variables.setZero();
  plan_ok_ = false;  // the fallback moves one step only: no plan to shift after it
  for (auto& a : axes_) a->plan_ok_ = false;
}

// The command of a step cut by the time budget: the last plan (Δu_0..Δu_{H−1}) shifted by one
// stage, Δu'_k = Δu_{k+1}, Δu'_{H−1} = 0, so that from u_{−1} = u_0 it applies the same inputs
// u_1..u_{H−1} and then holds the last one. It is used only if it keeps, at the current state
// and u_{−1}, the Δu box and every hard row (acceleration, hard position/velocity/direction
// rows) to 1e-9 in the rows' normalized units; soft rows may be violated (reported in
// out.slack), as the QP would allow with slack.
bool MPIC::shifted_plan(const MpicInput& in, MpicOutput& out) {
  if (!plan_ok_) return false;
  const int m = problem_.m(), nu = problem_.n_du(), ns = problem_.n_slack();
  problem_.bounds(xw_, in.u_prev, lb_, ub_, lbA_, ubA_);
  z_.head(nu - m) = plan_.tail(nu - m);
  z_.segment(nu - m, m).setZero();
  z_.tail(ns).setZero();
  constexpr double tol = 1e-9;
  for (int j = 0; j < nu; ++j)
    if (!(z_[j] >= lb_[j] - tol && z_[j] <= ub_[j] + tol)) return false;
  const int nr = problem_.n_rows();
  if (nr > 0) {
    problem_.row_structure().apply(z_, gz_, false);
    const auto& rows = problem_.rows();
    for (int r = 0; r < nr; ++r)
      if (rows[r].slack < 0 && !(gz_[r] >= lbA_[r] - tol * (1.0 + std::abs(lbA_[r])) &&
                                 gz_[r] <= ubA_[r] + tol * (1.0 + std::abs(ubA_[r]))))
        return false;
  }
  out.du = z_.head(nu);
  out.u = in.u_prev + out.du.head(m);
  if (predict_in_core_) problem_.predict(xw_, in.u_prev, out.du, out.x_pred);
  out.slack_variables.setZero();
  out.slack = ns > 0 ? std::max(0.0, problem_.max_violation(xw_, in.u_prev, z_, true)) : 0.0;
  plan_ = out.du;
  return true;
}

// Force limit (Limits::force_max): the spring force of stage k's reference on the measured
// position, f = K_v (p^r_k − p) (the K_v term of eq. 5), is clamped per axis to ±force_max, and
// the reference moved to p + K_v⁻¹ f; on a clamped axis the reference velocity and acceleration
// are zeroed, so that in steady contact the robot pushes with at most force_max (eq. 5 at rest:
// f_ext = K_v (p^r − p)), and in free space it approaches a far reference at the speed
// force_max / D_v. Returns true when some stage was changed (then shaped_ is the input to use).
bool MPIC::shape_reference(const MpicInput& in) {
  const int m = problem_.m(), H = problem_.horizon();
  const Limits& L = problem_.limits();
  const MatrixXd& Kv = imp_.stiffness();
  bool any = false;
  shaped_.u_prev = in.u_prev;
  shaped_.t = in.t;
  shaped_.x_ref = in.x_ref;
  shaped_.u_ref = in.u_ref;
  for (int k = 0; k < H; ++k) {
    es_ = in.x_ref.row(k).segment(m, m).transpose() - xw_.segment(m, m);
    fs_.noalias() = Kv * es_;
    bool clamped = false;
    for (int i = 0; i < m; ++i) {
      const double F = L.force_max[i];
      if (std::abs(fs_[i]) > F) {
        fs_[i] = fs_[i] > 0 ? F : -F;
        clamped = true;
        shaped_.x_ref(k, i) = 0.0;   // ṗ^r
        shaped_.u_ref(k, i) = 0.0;   // p̈^r
      }
    }
    if (!clamped) continue;
    any = true;
    es_.noalias() = Kv_inv_ * fs_;
    for (int i = 0; i < m; ++i) shaped_.x_ref(k, m + i) = xw_[m + i] + es_[i];
  }
  return any;
}

// Largest acceleration a applied now such that the speed margin `room` [m/s] is not used up when
// the acceleration can afterwards only be lowered by `step` [m/s²] per period dt (the Δu box).
// The speed gained is dt·Σₖ (a − k·step)⁺ ≤ dt·(a²/(2·step) + a/2 + step/8) = dt·(a + step/2)²/(2·step),
// so a = √(2·step·room/dt) − step/2 keeps it. Without a Δu box (step = inf) this is the one-step
// bound a ≤ room/dt; a negative room gives the one-step acceleration back to the bound.
static double braking_accel(double room, double step, double dt) {
  const double c = room / dt;
  if (c <= 0.0 || !std::isfinite(step)) return c;
  return std::sqrt(2.0 * step * c) - 0.5 * step;
}

void MPIC::speed_clamp(const VectorXd& x, VectorXd& u) const {
  // The fallback keeps the speed limits as far as it can: per axis for the velocity box, and
  // along each direction row (projection onto the half-space, in turn) for velocity_directions.
  const int m = problem_.m();
  const Limits& L = problem_.limits();
  const double dt = settings_.dt;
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
static int severity(Status s) {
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

// The QP of an infeasible step with its hard position/velocity/direction rows made soft
// (exact-penalty slacks, as for soft bounds): the Δu box and the acceleration rows stay hard.
bool MPIC::relaxed_solve(const MpicInput& in, MpicOutput& out) {
  if (!relaxed_) return false;
  const int m = problem_.m(), nu = problem_.n_du(), ns = relaxed_->n_slack();
  relaxed_->bounds(xw_, in.u_prev, rlb_, rub_, rlbA_, rubA_);
  // the unconstrained point's Δu part is the problem's (zu_, set by solve_core or, on the split
  // path, by the parent, whose axes get stage 0 of the reference only); its slacks are −w₁/w₂
  rzu_.head(nu) = zu_.head(nu);
  rzu_.tail(ns).setConstant(relaxed_->unconstrained_slack());
  Eigen::VectorXd& y = y_;  // empty: multipliers not needed
  const QpResult r = relaxed_solver_->solve_from_unconstrained(rzu_, rlb_, rub_, rlbA_, rubA_, rz_, y);
  if (r.status != QpStatus::kOptimal || !all_finite(rz_.data(), rz_.size())) return false;
  out.du = rz_.head(nu);
  out.u = in.u_prev + out.du.head(m);
  if (predict_in_core_) problem_.predict(xw_, in.u_prev, out.du, out.x_pred);
  out.slack_variables.setZero();
  out.slack = ns > 0 ? std::max(0.0, relaxed_->max_violation(xw_, in.u_prev, rz_, true)) : 0.0;
  out.iterations += r.iterations;
  plan_ = out.du;
  plan_ok_ = true;
  return true;
}

Status MPIC::update_decoupled(const MpicInput& in, MpicOutput& out) noexcept {
  // With diagonal M_v, D_v, K_v, R and per-axis bounds, 𝓗 and 𝓕 have no cross-axis terms:
  // the QP of eq. 23 is m independent QPs of H variables (one per task axis).
  const int m = problem_.m(), H = problem_.horizon();
  Status st = Status::kOptimal;
  out.iterations = 0;
  out.active_constraints = 0;
  out.slack = 0.0;
  const int n = 3 * m;
  const double* xr = in.x_ref.data();  // row-major H × 3m
  const double* ur = in.u_ref.data();  // row-major H × m
  // The unconstrained points of all axes in one pass (their recursions side by side); the
  // axes then need only stage 0 of the reference (for their fallback).
  if (axes_take_zu_) problem_.unconstrained_point(xw_, in.u_prev, in.x_ref, in.u_ref, zu_);
  const int Hr = axes_take_zu_ ? 1 : H;
  for (int i = 0; i < m; ++i) {
    MPIC& a = *axes_[i];
    MpicInput& ai = axis_in_[i];
    MpicOutput& ao = axis_out_[i];
    // the axis' data: x0 straight into its checked-state buffer (solve_core reads xw_)
    double* x0 = a.xw_.data();
    x0[0] = xw_[i];
    x0[1] = xw_[m + i];
    x0[2] = xw_[2 * m + i];
    ai.u_prev[0] = in.u_prev[i];
    double* axr = ai.x_ref.data();
    double* aur = ai.u_ref.data();
    for (int k = 0; k < Hr; ++k) {
      const double* row = xr + static_cast<std::ptrdiff_t>(k) * n;
      axr[3 * k] = row[i];
      axr[3 * k + 1] = row[m + i];
      axr[3 * k + 2] = row[2 * m + i];
      aur[k] = ur[static_cast<std::ptrdiff_t>(k) * m + i];
    }
    if (axes_take_zu_) {
      double* azu = a.zu_.data();  // its slack entries are set at setup
      for (int k = 0; k < H; ++k) azu[k] = zu_[k * m + i];
    }
    const Status si = a.solve_core(ai, ao, axes_take_zu_);
    if (severity(si) > severity(st) || (si == Status::kTimeLimit && st == Status::kIterationLimit)) st = si;
    shifted_ = shifted_ || a.shifted_;
    relaxed_used_ = relaxed_used_ || a.relaxed_used_;
    fell_back_ = fell_back_ || (!is_solved(si) && !a.shifted_ && !a.relaxed_used_);
    out.iterations += ao.iterations;
    out.active_constraints = (out.active_constraints < 0 || ao.active_constraints < 0)
                                 ? -1 : out.active_constraints + ao.active_constraints;
    if (ao.slack > out.slack) out.slack = ao.slack;
    out.u[i] = ao.u[0];
    const double* adu = ao.du.data();
    double* du = out.du.data();
    for (int k = 0; k < H; ++k) du[k * m + i] = adu[k];
    const std::vector<int>& map = slack_map_[i];
    for (size_t j = 0; j < map.size(); ++j) out.slack_variables[map[j]] = ao.slack_variables[j];
  }
  // x_pred once for all axes (the axes skip theirs): the per-axis rollouts of predict() are
  // independent, so this is the axes' own prediction, also where an axis fell back
  problem_.predict(xw_, in.u_prev, out.du, out.x_pred);
  return st;
}

// The QP of a checked, valid input (xw_ holds x0): eq. 23 solved, or eq. 24 without
// constraints; the clamped IC fallback when the solver does not deliver.
Status MPIC::solve_core(const MpicInput& in, MpicOutput& out, bool zu_ready) noexcept {
  const int m = problem_.m(), nu = problem_.n_du(), ns = problem_.n_slack();
  Status st = Status::kOptimal;
  out.iterations = 0;
  out.active_constraints = 0;
  shifted_ = relaxed_used_ = false;
  if (!problem_.has_constraints()) {
    // eq. 24: Δu = −𝓗⁻¹ 𝓕 θ, evaluated as the rollout −Γ⁻¹c (see unconstrained_point)
    if (zu_ready)
      z_ = zu_;
    else
      problem_.unconstrained_point(xw_, in.u_prev, in.x_ref, in.u_ref, z_);
  } else {
    problem_.bounds(xw_, in.u_prev, lb_, ub_, lbA_, ubA_);
    QpResult r;
    bool inside = false;
    if (zu_ready && problem_.n_rows() == 0) {
      // bounds only (an axis with just the Δu box): an unconstrained point inside them is the
      // solution, with no active set
      inside = true;
      for (int j = 0; j < zu_.size(); ++j) inside &= zu_[j] >= lb_[j] && zu_[j] <= ub_[j];
    }
    if (inside) {
      z_ = zu_;
      r.status = QpStatus::kOptimal;
      r.n_active = 0;
      if (solver_active_) solver_->reset();  // its warm start would be this (empty) active set
      solver_active_ = false;
    } else if (solver_from_unconstrained_) {
      // the backend starts from −P⁻¹q, which is known in closed form: no 𝓕θ, no P⁻¹q product
      if (!zu_ready) problem_.unconstrained_point(xw_, in.u_prev, in.x_ref, in.u_ref, zu_);
      r = solver_->solve_from_unconstrained(zu_, lb_, ub_, lbA_, ubA_, z_, y_);
    } else {
      problem_.residual_offset(xw_, in.u_prev, in.x_ref, in.u_ref, c_);
      problem_.linear_term(c_, q_);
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
    if (predict_in_core_) problem_.predict(xw_, in.u_prev, out.du, out.x_pred);
    if (ns > 0) {
      out.slack_variables = z_.tail(ns);
      bool relaxed = false;
      for (int j = 0; j < ns; ++j) relaxed |= out.slack_variables[j] > 1e-9;
      if (relaxed) {
        st = Status::kSoftConstraintsRelaxed;
        out.slack = std::max(0.0, problem_.max_violation(xw_, in.u_prev, z_, true));
      } else {
        out.slack = 0.0;
      }
    } else {
      out.slack = 0.0;
    }
    plan_ = out.du;
    plan_ok_ = true;
  } else {
    if (is_solved(st)) st = Status::kSolverError;
    if (st == Status::kTimeLimit && shifted_plan(in, out)) {
      shifted_ = true;
    } else if (st == Status::kInfeasible && relaxed_solve(in, out)) {
      relaxed_used_ = true;
    } else {
      fallback(in, false, false, out);
    }
  }
  return st;
}

Status MPIC::update(const MpicInput& in, MpicOutput& out) noexcept {
  if (exchange_) adopt_pending();  // a requested impedance or limits, at the tick boundary
  const double t0 = clock_->now();
  const int m = problem_.m();
  Status st = Status::kOptimal;
  unsigned flags = 0;
  out.iterations = 0;
  out.active_constraints = 0;
  shifted_ = fell_back_ = relaxed_used_ = false;
  if (std::isfinite(settings_.max_solve_time) && predict_in_core_) {  // the parent sets the axes'
    Deadline d;
    d.clock = clock_;
    d.at = t0 + settings_.max_solve_time;
    d.check_every = settings_.time_check_interval;
    set_deadline(d);
  }
  xw_ = in.x0;
  // timestamps: stale (not after the previous one) or a gap in the stream
  bool stale = false;
  if (std::isfinite(in.t)) {
    if (std::isfinite(last_t_) && !(in.t > last_t_)) {
      flags |= kFlagTimeBackwards;
      stale = true;
    } else {
      if (std::isfinite(last_t_) && in.t - last_t_ > settings_.max_time_gap) {
        flags |= kFlagTimeGap;
        stale = true;
      }
      last_t_ = in.t;
    }
  }
  // force plausibility: reject single-sample jumps of f_ext (held for at most force_jump_hold)
  if (std::isfinite(settings_.max_force_jump)) {
    for (int i = 0; i < m; ++i) {
      double& f = xw_[2 * m + i];
      if (!std::isfinite(f)) continue;
      if (have_force_ && std::abs(f - last_x0_[2 * m + i]) > settings_.max_force_jump &&
          force_rejects_[i] < settings_.force_jump_hold) {
        f = last_x0_[2 * m + i];
        force_rejects_[i]++;
        flags |= kFlagForceJump;
      } else {
        force_rejects_[i] = 0;
      }
    }
  }
  const bool valid = input_valid(in, flags);
  if (stale) {
    st = Status::kStaleInput;
    fallback(in, true, true, out);
  } else if (!valid) {
    st = Status::kInvalidInput;
    fallback(in, true, false, out);
  } else {
    const bool shaped = force_limit_ && shape_reference(in);
    if (shaped) flags |= kFlagForceLimit;
    const MpicInput& use = shaped ? shaped_ : in;
    last_x0_ = xw_;
    have_force_ = true;
    last_xr_ = use.x_ref.row(0).transpose();
    last_ur_ = use.u_ref.row(0).transpose();
    if (!axes_.empty()) {
      st = update_decoupled(use, out);
    } else {
      st = solve_core(use, out);
    }
  }
  if (!all_finite(out.u.data(), out.u.size()) || !all_finite(out.x_pred.data(), out.x_pred.size())) {  // last line of defence
    st = Status::kInvalidInput;
    out.du.setZero();
    for (int i = 0; i < m; ++i) out.u[i] = std::isfinite(last_u_[i]) ? last_u_[i] : 0.0;
    out.x_pred.setZero();
    shifted_ = relaxed_used_ = false;
    plan_ok_ = false;
  }
  last_u_ = out.u;
  if (shifted_) flags |= kFlagShiftedPlan;
  if (relaxed_used_) flags |= kFlagRelaxedHard;
  if (!is_solved(st) && (!(shifted_ || relaxed_used_) || fell_back_)) flags |= kFlagFallback;
  out.flags = flags;
  out.status = st;
  counts_[static_cast<int>(st)]++;
  out.solve_time = clock_->now() - t0;
  return st;
}

}  // namespace mpic
