// mpic: the impedance controller (eq. 6, 14) and the model predictive impedance controller (eq. 15–25).
#pragma once

#include "mpic/qp/clock.hpp"
#include "mpic/mpc/condensed.hpp"
#include "mpic/mpc/impedance.hpp"
#include "mpic/mpc/limits.hpp"
#include "mpic/qp/qp_solver.hpp"
#include "mpic/control/status.hpp"

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

namespace mpic {

namespace detail {
class QpStrategy;  // how the QP of a valid step is solved (src/control/qp_strategy.hpp)
class ClampedIc;   // the clamped IC fallback
}  // namespace detail

/// Classical impedance control, eq. 6 in the state-feedback form of eq. 8 / 14:
///   u = u^r + K (x^r − x),  x = [ṗ; p; f_ext],  x^r = [ṗ_r; p_r; 0],  u^r = p̈_r.
class ImpedanceController {
 public:
  explicit ImpedanceController(const Impedance& imp);
  int dim() const { return m_; }
  /// Online impedance: the next update() uses imp. No allocation. Throws std::invalid_argument
  /// (and keeps the old impedance) when imp.dim() differs.
  void set_impedance(const Impedance& imp);
  /// u = u^r + K(x^r − x); x0, x_ref of size 3m, u_ref and u of size m. No allocation, never
  /// throws. Returns Status::kOptimal; Status::kInvalidInput on a wrong size (then u = 0 when u
  /// has size m, else u is not written) or when u would not be finite (then u = 0).
  Status update(const Eigen::Ref<const Eigen::VectorXd>& x0, const Eigen::Ref<const Eigen::VectorXd>& x_ref,
                const Eigen::Ref<const Eigen::VectorXd>& u_ref, Eigen::Ref<Eigen::VectorXd> u) const noexcept;
  const Eigen::MatrixXd& gain() const { return K_; }
  const Impedance& impedance() const { return imp_; }

 private:
  Impedance imp_;
  int m_;
  Eigen::MatrixXd K_;
};

struct MpicSettings {
  double dt = 0.002;                   ///< sampling period T_s [s]
  int horizon = 5;                     ///< H (eq. 15)
  Eigen::MatrixXd weight;              ///< R (m×m SPD), empty = identity
  QpBackend backend = QpBackend::kDualActiveSet;
  /// The built-in solver's factorization (QpFactorization): the same iterations either way, a
  /// choice of speed, not of solution (docs/theory.md 8.8 has the measured trade-off).
  QpFactorization factorization = QpFactorization::kNullSpace;
  int max_iterations = 0;              ///< QP iteration cap per QP (per axis on the split path); 0 = auto, 3·(variables + rows), ≥ 100
  double soft_penalty_linear = 1e3;    ///< w₁: exact-penalty weight on the slack σ (Δu units)
  double soft_penalty_quadratic = 1.0; ///< w₂: keeps the QP strictly convex in the slacks
  /// Soft speed rows (velocity box, direction speeds) first (docs/theory.md 8.1): kept whenever
  /// the QP can keep them, else relaxed by the least amount (the slack weighed above the cost's
  /// gradient); false: weighed by w₁ like the other soft rows. Built-in backend only.
  bool soft_speed_first = true;
  double max_abs_input = 1e6;          ///< plausibility bound on every input entry
  /// L: position, velocity and direction-speed bounds are also imposed on L look-ahead stages
  /// after the horizon with the last planned input held (≤ 8 sampled rows per bound). −1 = auto:
  /// 0 without a Δu box or without such bounds, otherwise enough stages to cover 40 ms, and at
  /// least H with velocity or direction-speed bounds (the terminal condition of docs/theory.md
  /// 8.2). 0 = the paper's formulation.
  int lookahead_steps = -1;
  /// Split into axis groups: with diagonal M_v, D_v, K_v, R the QP separates into one QP per
  /// axis, except that the axes a direction row touches form one group (a speed polytope on
  /// x, y, z: one QP of 3H variables, and H each for rx, ry, rz), solved one after the other.
  /// −1 = auto, 0 = off, 1 = required.
  int decouple = -1;
  /// Force plausibility: a force entry that jumps by more than this from the last accepted
  /// sample is rejected (last value kept, kFlagForceJump) for at most force_jump_hold samples.
  double max_force_jump = std::numeric_limits<double>::infinity();  // [N]
  int force_jump_hold = 2;
  /// With finite timestamps MpicInput::t: a timestamp not after the previous one, or more than
  /// max_time_gap after it, gives Status::kStaleInput and a braking command. 0 = auto (5·dt).
  double max_time_gap = 0.0;  // [s]
  /// Time budget of one update() [s] (inf = none). The solver reads the clock (MPIC::set_clock)
  /// before its first iteration and every time_check_interval iterations, and starts no
  /// iteration after a read past t_start + max_solve_time − r, nor after a read from which the
  /// next interval between reads (1.5 × the running average of the measured ones, kept across
  /// updates) would end past it; r is the slice kept back for the cut path (the excess of cut
  /// steps that ended late, up to half the budget, decaying while they do not). The cut step
  /// returns Status::kTimeLimit with (docs/theory.md 8.10): the last step's solution shifted by
  /// one stage when it keeps every row of the QP at the new state (kFlagShiftedPlan), else the
  /// first-stage safety QP's command (kFlagSafeCut; kFlagCutRelaxed when the first-stage rows
  /// cannot all hold), which keeps every first-stage row the full QP keeps and violates the
  /// others by no more than it; the clamped IC fallback (kFlagFallback) only when the Δu box
  /// and the acceleration bounds leave no command. update() then returns within the budget
  /// plus the cut path's cost beyond r (bench: `mpic bench --scenario safety --budget ...`);
  /// an iteration dearer than the whole budget is tried once in some 200 updates.
  double max_solve_time = std::numeric_limits<double>::infinity();  // [s]
  int time_check_interval = 1;  ///< solver iterations between clock reads (with max_solve_time)
  /// Force feedthrough of the Δu box. The impedance law answers a change Δf of the measured
  /// force with Δu = −M_v⁻¹ Δf at once (eq. 6); a hard Δu box (eq. 25) that also rate-limits that
  /// answer lets the linearized arm (eqs. 1–4 cancel the contact force) press on a stiff
  /// obstacle until u catches up: impacts several times harder than IC's and a sustained
  /// bouncing against the obstacle (docs/theory.md §8.9). true: the box
  /// bounds Δu₀ + M_v⁻¹ (f₀ − f₋₁), i.e. u₋₁ is taken as u₋₁ − M_v⁻¹ (f₀ − f₋₁), f₋₁ the force
  /// of the last valid update (none after construction or reset()); the QP, its cost and the
  /// other rows are unchanged, and with a constant force the step is the paper's. false: the
  /// paper's box on Δu₀ alone (the default: eq. 25 as written).
  bool force_feedthrough = false;
  void validate() const;               ///< throws std::invalid_argument
};

/// Inputs of one update (sized by MPIC::make_input()).
struct MpicInput {
  Eigen::VectorXd x0;      ///< measured state [ṗ; p; f_ext] (3m)
  Eigen::VectorXd u_prev;  ///< last applied input u_{−1} (m) [m/s²]
  RowMatrixXd x_ref;       ///< H × 3m, row k = x^r_k = [ṗ_r; p_r; 0] at stage k
  RowMatrixXd u_ref;       ///< H × m, row k = u^r_k = p̈_r at stage k
  double t = std::numeric_limits<double>::quiet_NaN();  ///< measurement time [s]; NaN = unchecked
  /// Same reference at every stage.
  void set_constant_reference(const Eigen::Ref<const Eigen::VectorXd>& x_ref_row,
                              const Eigen::Ref<const Eigen::VectorXd>& u_ref_row);
};

/// Outputs of one update (sized by MPIC::make_output()).
struct MpicOutput {
  Eigen::VectorXd u;        ///< command u_0 = u_{−1} + Δu_0 (m) [m/s²]
  Eigen::VectorXd du;       ///< planned Δu_0..Δu_{H−1} (mH)
  RowMatrixXd x_pred;       ///< predicted x_1..x_H (H × 3m)
  /// QP slack variables (normalized units). Sized by make_output(); after a change of the soft
  /// families (set_limits that rebuilt the problem, a requested controller) make a new output:
  /// update() never resizes it, and fills only the entries it has.
  Eigen::VectorXd slack_variables;
  Status status = Status::kOptimal;
  unsigned flags = 0;       ///< bitwise OR of mpic::Flag
  int iterations = 0;       ///< QP active-set iterations (summed over the axes on the split path)
  int active_constraints = 0;  ///< constraints active at the solution (−1 if unknown)
  double slack = 0.0;       ///< largest predicted violation of a soft bound, physical units
  double solve_time = 0.0;  ///< wall time of update() [s]
};

/// Model predictive impedance controller (the paper's MPIC).
///
/// Allocation: the constructor is the only function of the control thread that allocates
/// (with the default backend). update() allocates nothing, has a bounded cost (iteration
/// cap), never throws and always returns a finite command with a status. set_impedance() and
/// set_limits() change the controller in place without allocation; request_impedance() and
/// request_limits() allocate, on the caller's (non-real-time) thread.
class MPIC {
 public:
  MPIC(const Impedance& imp, const Limits& limits, const MpicSettings& settings = {});
  ~MPIC();
  MPIC(MPIC&&) noexcept;
  /// Move assignment keeps this controller's request channel (request_impedance).
  MPIC& operator=(MPIC&&) noexcept;

  // ---------------------------------------------------------------- online changes
  /// Online impedance, on the control thread: the next update() uses M_v, D_v, K_v of imp.
  /// Nothing else changes: the limits, the last applied u_{−1} of the input (so the Δu box
  /// bounds the jump of u), and the warm start (the last active set, re-imposed under the new
  /// Hessian). No allocation; the cost is a rebuild of the impedance-dependent terms of
  /// eq. 11 and 22–24 and a refactorization of the QP (per axis on the split path), O((mH)³):
  /// bench_online prints it. Where that does not fit one control period (coupled impedances,
  /// long horizons), use request_impedance(). The one structure change, a coupled impedance on
  /// a per-axis controller (decoupled()), builds the coupled problem anew: that call allocates.
  /// Throws std::invalid_argument and keeps the old impedance when imp.dim() differs (or for a
  /// coupled impedance under decouple = 1).
  void set_impedance(const Impedance& imp);
  /// Online limits, on the control thread: new bound values (position, velocity, acceleration,
  /// Δu, direction speeds, force) in place without allocation when the rows stay (no bound
  /// turning finite or infinite, the same direction rows and soft flags); otherwise the problem
  /// is built anew (that call allocates; from a real-time loop use request_limits()). Throws
  /// std::invalid_argument (and keeps the old limits) when lim is invalid.
  void set_limits(const Limits& lim);
  /// Off the control thread (any one thread at a time; allocates there): builds a controller
  /// with imp and the current requested limits, which the next update() swaps in at its start,
  /// in O(1) and without allocation. Latency: the first update() that starts after this call
  /// returns (one tick); the controllers swapped out before are freed by the next request (or
  /// the destructor), never by update(). The run-time state (u_{−1} is the input's,
  /// the warm start, status counts, timestamps, fallback data, clock) carries over. Throws
  /// std::invalid_argument (nothing staged) on a bad impedance.
  void request_impedance(const Impedance& imp);
  /// request_impedance() for limits, with any change of rows.
  void request_limits(const Limits& lim);
  /// A requested controller is staged and not yet swapped in.
  bool request_pending() const noexcept;
  /// How many requested controllers update() has swapped in.
  std::uint64_t requests_applied() const noexcept;

  int dim() const { return problem_.m(); }
  int horizon() const { return problem_.horizon(); }
  MpicInput make_input() const;
  MpicOutput make_output() const;

  /// One control step. Never throws; see Status for the fallbacks.
  Status update(const MpicInput& in, MpicOutput& out) noexcept;
  /// Clears the warm start and sets the last valid applied input.
  void reset(const Eigen::VectorXd& u_prev);

  /// The full problem. On a per-axis controller (decoupled()) set_impedance() defers its
  /// O((mH)³) terms (Hess(), F(), P(), ...; CondensedProblem::stale()): refreshed_problem() has them.
  const CondensedProblem& problem() const { return problem_; }
  /// problem() with the deferred terms built (no allocation; O((mH)³) when stale): for inspection.
  const CondensedProblem& refreshed_problem() noexcept {
    problem_.refresh();
    return problem_;
  }
  const MpicSettings& settings() const { return settings_; }
  /// True when update() solves independent axis-group QPs (see MpicSettings::decouple).
  bool decoupled() const;
  const Impedance& impedance() const { return imp_; }
  const Limits& limits() const { return problem_.limits(); }
  /// How often each Status was returned since construction (index = int(Status)).
  const std::array<std::uint64_t, kStatusCount>& status_counts() const { return counts_; }
  void set_max_iterations(int n);
  /// The clock of max_solve_time and of MpicOutput::solve_time (nullptr = SteadyClock). Not
  /// owned: it must outlive the controller. For tests (StepClock) and for robot clocks.
  void set_clock(Clock* clock);

 private:
  struct Exchange;  // the staged controller of request_impedance/request_limits (controller.cpp)
  // rebuild every impedance-dependent part from imp_ (no allocation with the built-in solver)
  bool rebuild_impedance() noexcept;
  void adopt_pending() noexcept;
  // the built parts of n swapped in, the run-time state kept (no allocation)
  void swap_in(MPIC& n) noexcept;
  // a controller built anew with imp, lim and swapped in (allocates; set_* on a structure change)
  void rebuild_with(const Impedance& imp, const Limits& lim);
  // the exchange's copy of the impedance / limits in use, for later requests
  void remember(const Impedance* imp, const Limits* lim);
  void stage(std::unique_ptr<MPIC> next);
  bool input_valid(const MpicInput& in, unsigned& flags) const;
  // update() with wrongly sized input or output (kFlagBadSize): no allocation, no indexing past
  // a vector's end
  Status bad_size(const MpicInput& in, MpicOutput& out, double t0) noexcept;
  double cut_reserve_ = 0.0;  // [s] of max_solve_time kept back for the cut path (update())
  // [s] the cut path's cost measured at setup on the default clock (calibrate_cut()): the
  // reserve's floor while that clock is in use
  double cut_floor_ = 0.0;
  void calibrate_cut(const Limits& limits);
  // the clamped IC law on the last valid data (invalid or stale input; brake: stale)
  void fallback(const MpicInput& in, bool brake, MpicOutput& out);
  bool shape_reference(const MpicInput& in);
  bool feed_force(const MpicInput& use);

  Impedance imp_;
  MpicSettings settings_;
  CondensedProblem problem_;  // the full problem (eq. 15–25)
  // the QP of a valid step on problem_: coupled or split per axis (src/control/qp_strategy.hpp)
  std::unique_ptr<detail::QpStrategy> strategy_;
  std::unique_ptr<detail::ClampedIc> ic_;  // the fallback's data
  // the checked input: the state (force jumps rejected) and the last valid data
  Eigen::VectorXd xw_;
  Eigen::VectorXi force_rejects_;
  double last_t_ = std::numeric_limits<double>::quiet_NaN();
  bool have_force_ = false;
  Eigen::VectorXd last_x0_, last_u_, last_xr_, last_ur_;
  // force limit (Limits::force_max): the shaped copy of the input and K_v⁻¹
  bool force_limit_ = false;
  MpicInput shaped_;
  Eigen::MatrixXd Kv_inv_;
  Eigen::VectorXd fs_, es_;
  Eigen::MatrixXd Kv_llt_;  // workspace of rebuild_impedance (K_v⁻¹, M_v⁻¹)
  // force feedthrough (MpicSettings::force_feedthrough): M_v⁻¹, the force change, the input with
  // u₋₁ − M_v⁻¹ Δf, and whether a last valid force exists
  Eigen::MatrixXd Mv_inv_;
  Eigen::VectorXd df_;
  MpicInput fed_;
  bool have_fed_force_ = false;
  std::array<std::uint64_t, kStatusCount> counts_{};
  Clock* clock_ = nullptr;  // of max_solve_time and solve_time
  // The request channel stays with its controller: a move constructor takes it, a move
  // assignment leaves it as it is, so that adopt_pending() swaps everything else without
  // writing the pointer a requesting thread reads.
  struct ExchangeSlot {
    std::unique_ptr<Exchange> p;
    ExchangeSlot();
    ExchangeSlot(ExchangeSlot&& o) noexcept;
    ExchangeSlot& operator=(ExchangeSlot&&) noexcept { return *this; }
    ~ExchangeSlot();
    Exchange* operator->() const { return p.get(); }
    explicit operator bool() const { return p != nullptr; }
  };
  ExchangeSlot exchange_;
  MPIC* retired_next_ = nullptr;  // the exchange's list of swapped-out controllers
};

}  // namespace mpic
