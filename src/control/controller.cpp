#include "mpic/control/controller.hpp"

#include "mpic/qp/dual_active_set.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <atomic>
#include <cstdint>
#include <limits>
#include <mutex>
#include <string>

#include "qp/dense_kernels.hpp"
#include "mpc/rows/row_family.hpp"
#include "controller_exchange.hpp"
#include "cut_reserve.hpp"
#include "qp_strategy.hpp"
#include "validate.hpp"

namespace mpic {

using detail::kCutHold;
using detail::kCutReserveCap;

using Eigen::MatrixXd;
using Eigen::VectorXd;

// ---------------------------------------------------------------- settings / io
void MpicSettings::validate() const {
  if (!(dt > 0.0) || !std::isfinite(dt)) detail::fail("dt: must be > 0 and finite, got " + detail::num(dt));
  if (horizon < 1) detail::fail("horizon: must be >= 1, got " + std::to_string(horizon));
  if (max_iterations < 0) detail::fail("max_iterations: must be >= 0 (0 = auto), got " + std::to_string(max_iterations));
  if (!(soft_penalty_linear >= 0.0) || !std::isfinite(soft_penalty_linear))
    detail::fail("soft_penalty_linear: must be >= 0 and finite, got " + detail::num(soft_penalty_linear));
  if (!(soft_penalty_quadratic > 0.0) || !std::isfinite(soft_penalty_quadratic))
    detail::fail("soft_penalty_quadratic: must be > 0 and finite, got " + detail::num(soft_penalty_quadratic));
  if (static_cast<int>(factorization) < 0 || static_cast<int>(factorization) > 1)
    detail::fail("factorization: must be QpFactorization kNullSpace (0) or kRangeSpace (1), got " +
                 std::to_string(static_cast<int>(factorization)));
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



static MpicSettings validated(const MpicSettings& s) {
  s.validate();
  return s;
}

// ---------------------------------------------------------------- MPIC
MPIC::MPIC(const Impedance& imp, const Limits& limits, const MpicSettings& settings)
    : imp_(imp), settings_(validated(settings)), problem_(detail::make_problem(imp, limits, settings_)) {
  strategy_ = detail::make_qp_strategy(problem_, imp, limits, settings_);  // resolves settings_.max_iterations
  const int m = problem_.m(), n = 3 * m;
  ic_ = std::make_unique<detail::ClampedIc>(m);
  xw_.setZero(n);
  force_rejects_.setZero(m);
  clock_ = &SteadyClock::instance();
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
  Mv_inv_ = imp.mass().inverse();
  df_.setZero(m);
  fed_ = make_input();
  exchange_.p = std::make_unique<Exchange>(imp, limits, settings, m);
  if (std::isfinite(settings_.max_solve_time) && problem_.has_constraints()) calibrate_cut(problem_.limits());
}

// The cut path's cost on this problem, measured at setup (docs/theory.md 8.10): the strategy's
// solve with a deadline already past (the solver stops at its first clock read; no plan to
// shift, so the first-stage safety QP runs) on the zero state and on seeded random states
// around the limits (speeds up to 1.5 times their bounds, positions past theirs, pushes,
// u₋₁ anywhere in the acceleration bounds), which drive the safety QP through its phases and
// iterations. Each state's least time of a few runs (a run the machine interrupts counts
// less), the largest over the states, with a margin of 25 % + 2 µs: the reserve's floor, on
// the default clock (set_clock with another clock starts its reserve at zero). The strategy
// is reset afterwards.
void MPIC::calibrate_cut(const Limits& lim) {
  const int m = problem_.m(), H = problem_.horizon();
  MpicInput in = make_input();
  MpicOutput out = make_output();
  VectorXd x0 = VectorXd::Zero(3 * m);
  SteadyClock& clock = SteadyClock::instance();
  Deadline d;
  d.clock = &clock;
  d.at = -std::numeric_limits<double>::infinity();
  d.check_every = 1;
  strategy_->set_deadline(d);
  std::uint64_t seed = 0x9E3779B97F4A7C15ull;
  auto uniform = [&seed](double lo, double hi) {  // a splitmix64 draw in [lo, hi]
    seed += 0x9E3779B97F4A7C15ull;
    std::uint64_t z = seed;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return lo + (hi - lo) * (static_cast<double>(z >> 11) * (1.0 / 9007199254740992.0));
  };
  auto around = [&](double lo, double hi, double spread, double fallback) {
    if (std::isfinite(lo) && std::isfinite(hi)) {
      const double c = 0.5 * (lo + hi), h = 0.5 * (hi - lo) * spread;
      return uniform(c - h, c + h);
    }
    return uniform(-fallback, fallback);
  };
  constexpr int kStates = 24, kRuns = 3;
  double worst = 0.0;
  for (int k = 0; k < kStates; ++k) {
    if (k > 0) {
      auto at = [](const VectorXd& v, int i) {  // (a bound vector of another size: none)
        return i < v.size() ? v[i] : std::numeric_limits<double>::quiet_NaN();
      };
      for (int i = 0; i < m; ++i) {
        x0[i] = around(at(lim.velocity_min, i), at(lim.velocity_max, i), 1.5, 1.0);
        x0[m + i] = around(at(lim.position_min, i), at(lim.position_max, i), 1.2, 1.0);
        x0[2 * m + i] = uniform(-50.0, 50.0);
        in.u_prev[i] = around(at(lim.acceleration_min, i), at(lim.acceleration_max, i), 1.0, 10.0);
      }
      for (int j = 0; j < H; ++j)
        for (int i = 0; i < 3 * m; ++i) in.x_ref(j, i) = i < m ? 0.5 * x0[i] : (i < 2 * m ? x0[i] : 0.0);
    }
    in.x0 = x0;
    double least = std::numeric_limits<double>::infinity();
    for (int r = 0; r < kRuns; ++r) {
      detail::StepReport rep;
      strategy_->solve(problem_, x0, in, out, rep);
      const double t1 = clock.now();
      if (std::isfinite(rep.cut_at)) least = std::min(least, t1 - rep.cut_at);
    }
    if (std::isfinite(least)) worst = std::max(worst, least);
  }
  strategy_->reset();
  strategy_->set_deadline(Deadline{});
  cut_floor_ = worst > 0.0 ? 1.25 * worst + 2e-6 : 0.0;  // (0: no cut measured, e.g. a backend without cut_read)
  cut_reserve_ = std::min(kCutReserveCap * settings_.max_solve_time, cut_floor_);
}

bool MPIC::decoupled() const { return strategy_->split() != nullptr; }

MpicInput MPIC::make_input() const {
  const int m = dim(), H = horizon();
  MpicInput in;
  in.x0 = VectorXd::Zero(3 * m);
  in.u_prev = VectorXd::Zero(m);
  in.x_ref = RowMatrixXd::Zero(H, 3 * m);
  in.u_ref = RowMatrixXd::Zero(H, m);
  return in;
}

MpicOutput MPIC::make_output() const {
  const int m = dim(), H = horizon();
  MpicOutput out;
  out.u = VectorXd::Zero(m);
  out.du = VectorXd::Zero(m * H);
  out.x_pred = RowMatrixXd::Zero(H, 3 * m);
  out.slack_variables = VectorXd::Zero(problem().n_slack());
  return out;
}

void MPIC::reset(const VectorXd& u_prev) {
  detail::check_size("u_prev", u_prev.size(), dim());
  detail::check_finite("u_prev", u_prev);
  strategy_->reset();
  last_u_ = u_prev;
  have_fed_force_ = false;
}

void MPIC::set_clock(Clock* clock) {
  clock_ = clock ? clock : &SteadyClock::instance();
  // the setup's measure of the cut path is in the default clock's seconds
  const double floor = clock_ == &SteadyClock::instance() ? cut_floor_ : 0.0;
  cut_reserve_ = std::min(kCutReserveCap * settings_.max_solve_time, floor);
  if (exchange_) exchange_->clock.store(clock, std::memory_order_release);
}

void MPIC::set_max_iterations(int n) {
  if (n < 1) detail::fail("max_iterations: must be >= 1, got " + std::to_string(n));
  settings_.max_iterations = n;
  strategy_->set_max_iterations(n);
}

static bool all_within(const double* a, Eigen::Index size, double big) {
  return size == 0 ||
         Eigen::Map<const Eigen::ArrayXd>(a, size).abs().maxCoeff<Eigen::PropagateNaN>() <= big;
}
using detail::all_finite;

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

void MPIC::fallback(const MpicInput& in, bool brake, MpicOutput& out) {
  // The clamped IC law (detail::ClampedIc) on the last valid data: every entry beyond
  // max_abs_input (or not finite) is replaced by its last valid value.
  const int m = dim(), n = 3 * m;
  const double big = settings_.max_abs_input;
  auto pick = [big](double v, double last) { return std::abs(v) <= big ? v : last; };
  detail::ClampedIc& ic = *ic_;
  for (int i = 0; i < n; ++i) {
    ic.x[i] = pick(xw_[i], last_x0_[i]);
    ic.xr[i] = pick(in.x_ref(0, i), last_xr_[i]);
  }
  for (int i = 0; i < m; ++i) {
    ic.u[i] = pick(in.u_prev[i], last_u_[i]);
    ic.ur[i] = pick(in.u_ref(0, i), last_ur_[i]);
  }
  ic.command(problem_, settings_.dt, brake, out);
  strategy_->invalidate_plan(true);  // the fallback moves one step only: no plan to shift after it
}

// Force feedthrough (MpicSettings::force_feedthrough): the impedance law's answer to the
// change of the measured force since the last valid update, −M_v⁻¹ (f₀ − f₋₁) (eq. 6), passes
// the Δu box: the QP gets u₋₁ − M_v⁻¹ Δf as its last input, so that the box of eq. 25 bounds
// Δu₀ + M_v⁻¹ Δf. fed_ is `use` with that u₋₁; false (fed_ unused) when Δf = 0.
// The shift stops where the box would no longer meet the acceleration bounds on u₀
// (a_min − Δu_max ≤ u₋₁ ≤ a_max − Δu_min): the answer passes up to those hard bounds, and a u₋₁
// already outside that range is not moved further out.
bool MPIC::feed_force(const MpicInput& use) {
  const int m = dim();
  df_ = xw_.segment(2 * m, m) - last_x0_.segment(2 * m, m);
  if (!(df_.cwiseAbs().maxCoeff() > 0.0)) return false;
  fed_.x_ref = use.x_ref;  // same sizes: copies without allocation
  fed_.u_ref = use.u_ref;
  fed_.t = use.t;
  fed_.u_prev = use.u_prev;
  fed_.u_prev.noalias() -= Mv_inv_ * df_;
  const Limits& L = limits();
  for (int i = 0; i < m; ++i) {
    double& u = fed_.u_prev[i];
    const double u0 = use.u_prev[i];
    // finite or ±inf, never NaN; lo ≤ hi since a_min ≤ a_max and Δu_min ≤ Δu_max
    const double lo = std::min(L.acceleration_min[i] - L.delta_u_max[i], u0);
    const double hi = std::max(L.acceleration_max[i] - L.delta_u_min[i], u0);
    if (u < lo) u = lo;
    if (u > hi) u = hi;
  }
  return true;
}

// Force limit (Limits::force_max): the spring force of stage k's reference on the measured
// position, f = K_v (p^r_k − p) (the K_v term of eq. 5), is clamped per axis to ±force_max, and
// the reference moved to p + K_v⁻¹ f; on a clamped axis the reference velocity and acceleration
// are zeroed, so that in steady contact the robot pushes with at most force_max (eq. 5 at rest:
// f_ext = K_v (p^r − p)), and in free space it approaches a far reference at the speed
// force_max / D_v. Returns true when some stage was changed (then shaped_ is the input to use).
bool MPIC::shape_reference(const MpicInput& in) {
  const int m = dim(), H = horizon();
  const Limits& L = limits();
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

// Wrong sizes (a caller's bug, e.g. an input made for another controller): status
// kInvalidInput with kFlagBadSize. With a rightly sized output the command is the braking one on
// the last valid state and u_{−1} (the input cannot be read); otherwise only status, flags and
// solve_time are written. No vector is resized, so nothing allocates.
Status MPIC::bad_size(const MpicInput& in, MpicOutput& out, double t0) noexcept {
  (void)in;
  const int m = dim(), H = horizon();
  const bool out_ok = out.u.size() == m && out.du.size() == m * H && out.x_pred.rows() == H &&
                      out.x_pred.cols() == 3 * m;
  if (out_ok) {
    detail::ClampedIc& ic = *ic_;
    ic.x = last_x0_;
    ic.u = last_u_;
    ic.xr = last_xr_;
    ic.ur = last_ur_;
    ic.command(problem_, settings_.dt, true, out);  // (zeroes the slacks, whatever their size)
    strategy_->invalidate_plan(true);
    last_u_ = out.u;
  }
  out.iterations = 0;
  out.active_constraints = 0;
  out.flags = kFlagBadSize | kFlagFallback;
  out.status = Status::kInvalidInput;
  counts_[static_cast<int>(Status::kInvalidInput)]++;
  out.solve_time = clock_->now() - t0;
  return Status::kInvalidInput;
}

Status MPIC::update(const MpicInput& in, MpicOutput& out) noexcept {
  if (exchange_) adopt_pending();  // a requested impedance or limits, at the tick boundary
  const double t0 = clock_->now();
  const int m = dim();
  {
    const int H = horizon();
    if (in.x0.size() != 3 * m || in.u_prev.size() != m || in.x_ref.rows() != H || in.x_ref.cols() != 3 * m ||
        in.u_ref.rows() != H || in.u_ref.cols() != m || out.u.size() != m || out.du.size() != m * H ||
        out.x_pred.rows() != H || out.x_pred.cols() != 3 * m)
      return bad_size(in, out, t0);
  }
  Status st = Status::kOptimal;
  unsigned flags = 0;
  out.iterations = 0;
  out.active_constraints = 0;
  detail::StepReport rep;
  if (std::isfinite(settings_.max_solve_time)) {
    Deadline d;
    d.clock = clock_;
    d.at = t0 + settings_.max_solve_time - cut_reserve_;  // the cut's slice kept back
    d.check_every = settings_.time_check_interval;
    strategy_->set_deadline(d);
  }
  xw_ = in.x0;
  // timestamps: stale (not after the previous one) or a gap in the stream
  const detail::TimeOrder order = detail::time_order(in.t, last_t_, settings_.max_time_gap);
  const bool stale = order != detail::TimeOrder::kInOrder;
  if (order == detail::TimeOrder::kBackwards) flags |= kFlagTimeBackwards;
  if (order == detail::TimeOrder::kGap) flags |= kFlagTimeGap;
  if (order != detail::TimeOrder::kBackwards && std::isfinite(in.t)) last_t_ = in.t;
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
    fallback(in, true, out);
  } else if (!valid) {
    st = Status::kInvalidInput;
    fallback(in, false, out);
  } else {
    const bool shaped = force_limit_ && shape_reference(in);
    if (shaped) flags |= kFlagForceLimit;
    const MpicInput* base = shaped ? &shaped_ : &in;
    const bool fed = settings_.force_feedthrough && have_fed_force_ && feed_force(*base);
    last_x0_ = xw_;
    have_force_ = true;
    have_fed_force_ = true;
    last_xr_ = base->x_ref.row(0).transpose();
    last_ur_ = base->u_ref.row(0).transpose();
    st = strategy_->solve(problem_, xw_, fed ? fed_ : *base, out, rep);
    if (fed) {
      flags |= kFlagForceFeedthrough;
      if (st == Status::kInfeasible || rep.relaxed) {
        // the force's answer would break a hard row: the paper's box on Δu₀ alone, so that the
        // hard rows keep priority over the compliance
        rep = detail::StepReport{};
        st = strategy_->solve(problem_, xw_, *base, out, rep);
        flags |= kFlagFeedthroughWithheld;
      }
    }
  }
  if (!all_finite(out.u.data(), out.u.size()) || !all_finite(out.x_pred.data(), out.x_pred.size())) {  // last line of defence
    st = Status::kInvalidInput;
    out.du.setZero();
    for (int i = 0; i < m; ++i) out.u[i] = std::isfinite(last_u_[i]) ? last_u_[i] : 0.0;
    out.x_pred.setZero();
    rep.shifted = rep.relaxed = rep.safe_cut = false;
    strategy_->invalidate_plan(false);
  }
  last_u_ = out.u;
  if (rep.shifted) flags |= kFlagShiftedPlan;
  if (rep.relaxed) flags |= kFlagRelaxedHard;
  if (rep.safe_cut) flags |= kFlagSafeCut;
  if (rep.safe_cut && rep.cut_phase >= 2) flags |= kFlagCutRelaxed;
  if (!is_solved(st) && (!(rep.shifted || rep.relaxed || rep.safe_cut) || rep.fell_back)) flags |= kFlagFallback;
  out.flags = flags;
  out.status = st;
  counts_[static_cast<int>(st)]++;
  out.solve_time = clock_->now() - t0;
  if (st == Status::kTimeLimit) {
    // The slice of the budget kept back for the cut path (the shifted plan's check, the safety
    // QP, the output; docs/theory.md 8.10), at most kCutReserveCap of the budget: a peak hold
    // of the cut path's measured time (from the clock read that cut the solve to the end of
    // update(); no extra read) that decays (a half-life of some 140 cut steps) to the cost
    // measured at setup (calibrate_cut()), and a cut step that still ends past the budget adds
    // its excess.
    const double over = out.solve_time - settings_.max_solve_time;
    const double cut_time = std::isfinite(rep.cut_at) ? std::max(0.0, t0 + out.solve_time - rep.cut_at) : 0.0;
    const double floor = clock_ == &SteadyClock::instance() ? cut_floor_ : 0.0;
    double r = std::max(cut_reserve_ * 0.995, cut_time);
    if (over > 0.0) r = std::max(r, cut_reserve_ + over);
    // with the setup's measure, a cut path dearer than kCutHold times it is the machine's
    // interruption (which no reserve can cover), not the code's cost: held up to there only
    if (floor > 0.0) r = std::min(std::max(r, floor), kCutHold * floor);
    cut_reserve_ = std::min((floor > 0.0 ? kCutReserveCap : 0.5) * settings_.max_solve_time, r);
  }
  return st;
}

}  // namespace mpic
