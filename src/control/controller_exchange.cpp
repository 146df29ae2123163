// mpic: the MPIC's online impedance and limits: set_impedance / set_limits, and the request/swap
// channel (request_impedance, request_limits, adopted by update() at the tick boundary).
#include <algorithm>
#include <memory>
#include <string>
#include <utility>

#include "controller_exchange.hpp"
#include "qp/dense_kernels.hpp"
#include "cut_reserve.hpp"
#include "mpc/rows/row_family.hpp"
#include "qp_strategy.hpp"
#include "validate.hpp"

namespace mpic {

using detail::kCutReserveCap;
using Eigen::MatrixXd;
using Eigen::VectorXd;

MPIC::ExchangeSlot::ExchangeSlot() = default;
MPIC::ExchangeSlot::ExchangeSlot(ExchangeSlot&& o) noexcept : p(std::move(o.p)) {}
MPIC::ExchangeSlot::~ExchangeSlot() = default;
MPIC::~MPIC() = default;
MPIC::MPIC(MPIC&&) noexcept = default;
MPIC& MPIC::operator=(MPIC&&) noexcept = default;

bool MPIC::rebuild_impedance() noexcept {
  const bool ok = strategy_->set_impedance(problem_, imp_);
  // K_v⁻¹ of the force limit, by Cholesky in place (K_v is SPD)
  if (!detail::cholesky_upper(Kv_llt_, imp_.stiffness())) return false;
  const int m = dim();
  Kv_inv_.setIdentity();
  for (int c = 0; c < m; ++c) detail::cholesky_solve_upper(Kv_llt_, Kv_inv_.col(c));  // K_v X = I
  // M_v⁻¹ of the force feedthrough, likewise (M_v is SPD)
  if (!detail::cholesky_upper(Kv_llt_, imp_.mass())) return false;
  Mv_inv_.setIdentity();
  for (int c = 0; c < m; ++c) detail::cholesky_solve_upper(Kv_llt_, Mv_inv_.col(c));  // M_v X = I
  return ok;
}

void MPIC::set_impedance(const Impedance& imp) {
  if (imp.dim() != dim())
    detail::fail("impedance: dimension " + std::to_string(imp.dim()) + ", the controller has m = " +
                 std::to_string(dim()));
  if (decoupled() && !imp.is_diagonal()) {
    if (settings_.decouple == 1)
      detail::fail("impedance: the controller was built with decouple = 1 (per axis), which a coupled impedance "
                   "does not allow");
    rebuild_with(imp, limits());  // per axis -> one coupled QP: a new problem (allocates)
    remember(&imp_, nullptr);
    return;
  }
  imp_.assign(imp);
  if (!rebuild_impedance()) detail::fail("impedance: internal: the new QP Hessian is not positive definite");
  remember(&imp_, nullptr);
}

// Why lim cannot be set in place on this controller ("" when it can).
static std::string limits_change_reason(const Limits& now, const Limits& lim) {
  return detail::limits_change_reason(now, lim);  // asks every constraint family (src/mpc/rows/)
}

void MPIC::set_limits(const Limits& lim) {
  lim.validate(dim());
  if (!limits_change_reason(limits(), lim).empty()) {
    rebuild_with(imp_, lim);  // rows added or removed: a new problem (allocates)
    remember(nullptr, &lim);
    return;
  }
  const bool ok = strategy_->set_limit_values(problem_, lim);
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
  n.last_t_ = last_t_;
  n.have_force_ = have_force_;
  n.force_rejects_ = force_rejects_;
  n.last_x0_ = last_x0_;
  n.last_u_ = last_u_;
  n.last_xr_ = last_xr_;
  n.last_ur_ = last_ur_;
  n.have_fed_force_ = have_fed_force_;
  n.fs_ = fs_;
  n.counts_ = counts_;
  n.clock_ = clock_;
  n.cut_reserve_ = std::max(cut_reserve_, std::min(kCutReserveCap * n.settings_.max_solve_time, n.cut_floor_));
  // the warm starts and plans, where the sizes match
  n.strategy_->take_run_state(*strategy_);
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

}  // namespace mpic
