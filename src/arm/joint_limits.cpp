// The joint-limit rows (JL1)–(JL2) and their exact safety filter (JL3); see
// include/mpic/arm/joint_limits.hpp.
#include "mpic/arm/joint_limits.hpp"

#include "../validate.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mpic {

using detail::fail;

namespace {
constexpr double kInfinity = std::numeric_limits<double>::infinity();

// H restricted to the free joints, read in place (H(f_a, f_b))
struct Gathered {
  const Eigen::MatrixXd& H;
  const int* f;
  double operator()(int a, int b) const { return H(f[a], f[b]); }
};
}  // namespace

void JointLimitSettings::validate() const {
  auto check = [](const char* name, double v, bool strict) {
    if (!std::isfinite(v) || (strict ? !(v > 0.0) : !(v >= 0.0)))
      fail(std::string("joint_limits.") + name + ": must be finite and " + (strict ? "> 0" : ">= 0") + ", got " +
           detail::num(v));
  };
  check("position_margin [rad]", position_margin, false);
  check("velocity_margin [-]", velocity_margin, false);
  if (!(velocity_margin < 1.0)) fail("joint_limits.velocity_margin [-]: must be < 1, got " + detail::num(velocity_margin));
  check("brake_acceleration [rad/s^2]", brake_acceleration, true);
  check("correction_acceleration [rad/s^2]", correction_acceleration, true);
  check("regularization [-]", regularization, true);
  check("singular_value_threshold [m]", singular_value_threshold, false);
  check("singular_damping_time [s]", singular_damping_time, true);
  check("singular_acceleration [rad/s^2]", singular_acceleration, true);
  if (!(singular_acceleration >= correction_acceleration))
    fail("joint_limits.singular_acceleration [rad/s^2]: must be >= correction_acceleration (" +
         detail::num(correction_acceleration) + "), got " + detail::num(singular_acceleration));
  check("row_damping [m]", row_damping, true);
}

JointLimitFilter::JointLimitFilter(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                   const Eigen::VectorXd& velocity, const JointLimitSettings& s, double dt)
    : s_(s), dt_(dt), n_(static_cast<int>(lower.size())) {
  s_.validate();
  if (!(dt > 0.0) || !std::isfinite(dt)) fail("dt [s]: must be finite and > 0, got " + detail::num(dt));
  detail::check_size("joint upper limits", upper.size(), n_);
  detail::check_size("joint velocity limits", velocity.size(), n_);
  q_lo_ = lower;
  q_hi_ = upper;
  v_lim_ = velocity * (1.0 - s_.velocity_margin);
  for (int i = 0; i < n_; ++i) {
    const std::string j = "[" + std::to_string(i) + "]";
    if (std::isnan(lower[i]) || std::isnan(upper[i]) || !(lower[i] < upper[i]))
      fail("joint range" + j + ": lower " + detail::num(lower[i]) + " must be < upper " + detail::num(upper[i]));
    if (!(velocity[i] > 0.0)) fail("joint velocity limit" + j + ": must be > 0 (inf = none), got " + detail::num(velocity[i]));
    if (std::isfinite(lower[i]) && std::isfinite(upper[i])) {
      const double m = std::min(s_.position_margin, 0.25 * (upper[i] - lower[i]));  // a narrow range keeps half
      q_lo_[i] = lower[i] + m;
      q_hi_[i] = upper[i] - m;
    } else {
      if (std::isfinite(lower[i])) q_lo_[i] = lower[i] + s_.position_margin;
      if (std::isfinite(upper[i])) q_hi_[i] = upper[i] - s_.position_margin;
    }
  }
  lo_ = hi_ = vlo_ = vhi_ = Eigen::VectorXd::Zero(n_);
  pos_side_ = held_ = state_ = Eigen::Matrix<signed char, Eigen::Dynamic, 1>::Zero(n_);
  H_ = Eigen::MatrixXd::Zero(n_, n_);
  g_ = x_ = y_ = r_ = grad_ = ref_ = Eigen::VectorXd::Zero(n_);
  free_ = Eigen::VectorXi::Zero(n_);
  chol_.resize(n_);
}

double JointLimitFilter::braking_speed(double d) const noexcept {
  const double a = s_.brake_acceleration;
  if (!(d >= 0.0)) return -std::sqrt(2.0 * a * std::abs(d));
  if (!std::isfinite(d)) return kInfinity;
  // the discrete braking covers dt Σ_k max(v − k a dt, 0) ≤ v²/(2a) + v dt/2 + a dt²/8
  const double h = 0.5 * a * dt_;
  const double de = std::max(0.0, d - 0.125 * a * dt_ * dt_);
  return -h + std::sqrt(h * h + 2.0 * a * de);
}

void JointLimitFilter::bounds(const Eigen::VectorXd& q, const Eigen::VectorXd& dq) noexcept {
  const double ac = s_.correction_acceleration;
  for (int i = 0; i < n_; ++i) {
    double vh = v_lim_[i], vl = -v_lim_[i];
    signed char side = 0;
    const double bh = braking_speed(q_hi_[i] - q[i]);   // toward the upper end
    const double bl = -braking_speed(q[i] - q_lo_[i]);  // toward the lower end
    if (bh < vh) vh = bh, side |= 2;
    if (bl > vl) vl = bl, side |= 1;
    if (!(vl <= vh)) {  // q non-finite, or both ends at once (a range narrower than the margins)
      const double mid = std::isfinite(vl + vh) ? 0.5 * (vl + vh) : 0.0;
      vl = vh = mid;
    }
    vlo_[i] = vl;
    vhi_[i] = vh;
    pos_side_[i] = side;
    double h = (vh - dq[i]) / dt_, l = (vl - dq[i]) / dt_;  // (JL2)
    if (!(h >= -ac)) h = -ac;  // above the bound: slow at a_c (NaN q̇: hold at ±a_c)
    if (!(l <= ac)) l = ac;
    if (!(l <= h)) l = h = 0.0;
    lo_[i] = l;
    hi_[i] = h;
  }
}

bool JointLimitFilter::apply(const Eigen::Matrix<double, 6, Eigen::Dynamic>& J, const Eigen::Matrix<double, 6, 1>& a,
                             Eigen::Ref<Eigen::VectorXd> nu) noexcept {
  first_pos_ = first_vel_ = -1;
  iterations_ = 0;
  held_.setZero();
  bool inside = true;
  for (int i = 0; i < n_; ++i)
    if (!(nu[i] >= lo_[i] && nu[i] <= hi_[i])) inside = false;
  if (inside) return false;
  return qp(J, a, nu, s_.regularization, nullptr);
}

bool JointLimitFilter::solve(const Eigen::Matrix<double, 6, Eigen::Dynamic>& J, const Eigen::Matrix<double, 6, 1>& a,
                             Eigen::Ref<Eigen::VectorXd> nu, double rho, const Eigen::VectorXd& nu_reg,
                             double nu_abs_max) noexcept {
  first_pos_ = first_vel_ = -1;
  iterations_ = 0;
  held_.setZero();
  if (!(rho > 0.0) || !std::isfinite(rho)) rho = s_.regularization;
  if (nu_abs_max > 0.0) {  // the box (JL2) ∩ [−A, A]; a side already beyond ±A stays (the box stays non-empty)
    for (int i = 0; i < n_; ++i) {
      lo_[i] = std::min(std::max(lo_[i], -nu_abs_max), hi_[i]);
      hi_[i] = std::max(std::min(hi_[i], nu_abs_max), lo_[i]);
    }
  }
  return qp(J, a, nu, rho, &nu_reg);
}

bool JointLimitFilter::qp(const Eigen::Matrix<double, 6, Eigen::Dynamic>& J, const Eigen::Matrix<double, 6, 1>& a,
                          Eigen::Ref<Eigen::VectorXd> nu, double rho, const Eigen::VectorXd* nu_reg) noexcept {
  // (JL3): H = Jᵀ J + ρ I, g = Jᵀ a + ρ ν_reg (ν_reg = ν_ref unless given); start from the
  // clipped ν_ref (feasible)
  H_.noalias() = J.transpose().lazyProduct(J);  // (coefficient-wise: n × 6 × n is small)
  H_.diagonal().array() += rho;
  ref_ = nu;
  g_.noalias() = J.transpose() * a;
  g_ += rho * (nu_reg ? *nu_reg : ref_);
  bool finite = g_.allFinite() && H_.allFinite();
  for (int i = 0; i < n_; ++i) {
    double v = ref_[i];
    if (!std::isfinite(v)) v = 0.0;
    state_[i] = 0;
    if (v <= lo_[i]) v = lo_[i], state_[i] = -1;
    if (v >= hi_[i]) v = hi_[i], state_[i] = 1;
    x_[i] = v;
  }
  if (finite) {
    const int max_it = 3 * n_ + 3;
    const double tol = 1e-12;
    for (int it = 0; it < max_it; ++it) {
      ++iterations_;
      // the subproblem on the free joints F, the others fixed at their bounds:
      // H_FF y_F = g_F − H_F,fixed x_fixed, y_fixed = x_fixed (factored on F alone)
      int m = 0;
      for (int i = 0; i < n_; ++i)
        if (state_[i] == 0) free_[m++] = i;
      for (int a = 0; a < m; ++a) {
        const int j = free_[a];
        double s = g_[j];
        for (int i = 0; i < n_; ++i)
          if (state_[i] != 0) s -= H_(j, i) * x_[i];
        r_[a] = s;
      }
      const Gathered HF{H_, free_.data()};
      if (!chol_.factor(HF, m)) break;
      chol_.solve_in_place(r_.data());
      y_ = x_;
      for (int a = 0; a < m; ++a) y_[free_[a]] = r_[a];
      // step from x toward y until a free joint meets its bound
      double alpha = 1.0;
      int block = -1;
      signed char block_side = 0;
      for (int i = 0; i < n_; ++i) {
        if (state_[i] != 0) continue;
        const double d = y_[i] - x_[i];
        if (y_[i] < lo_[i] - tol && d < 0.0) {
          const double s = (lo_[i] - x_[i]) / d;
          if (s < alpha) alpha = s, block = i, block_side = -1;
        } else if (y_[i] > hi_[i] + tol && d > 0.0) {
          const double s = (hi_[i] - x_[i]) / d;
          if (s < alpha) alpha = s, block = i, block_side = 1;
        }
      }
      alpha = std::max(0.0, alpha);
      x_ += alpha * (y_ - x_);
      if (block >= 0) {
        x_[block] = block_side < 0 ? lo_[block] : hi_[block];
        state_[block] = block_side;
        continue;
      }
      // optimal on this face: release the fixed joint whose multiplier has the wrong sign
      grad_.noalias() = H_ * x_;
      grad_ -= g_;
      int release = -1;
      double worst = 1e-12 * (1.0 + g_.cwiseAbs().maxCoeff());
      for (int i = 0; i < n_; ++i) {
        const double lam = state_[i] < 0 ? grad_[i] : (state_[i] > 0 ? -grad_[i] : 0.0);  // ≥ 0 at the optimum
        if (-lam > worst) worst = -lam, release = i;
      }
      if (release < 0) break;
      state_[release] = 0;
    }
  }
  for (int i = 0; i < n_; ++i) {  // the box holds whatever happened above
    x_[i] = std::min(std::max(x_[i], lo_[i]), hi_[i]);
    const bool at_hi = state_[i] > 0 || (x_[i] >= hi_[i] && ref_[i] > hi_[i]);
    const bool at_lo = state_[i] < 0 || (x_[i] <= lo_[i] && ref_[i] < lo_[i]);
    if (at_hi || at_lo) {
      const bool pos = (pos_side_[i] & (at_hi ? 2 : 1)) != 0;
      held_[i] = pos ? kJointPosition : kJointVelocity;
      if (pos && first_pos_ < 0) first_pos_ = i;
      if (!pos && first_vel_ < 0) first_vel_ = i;
    }
  }
  nu = x_;
  return true;
}

// ---------------------------------------------------------------- the task speed bound (TV1)–(TV2)
void TaskVelocityFilter::set_limits(const Eigen::Matrix<double, 6, 1>& lo, const Eigen::Matrix<double, 6, 1>& hi,
                                    double dt, double correction) {
  if (!(dt > 0.0) || !std::isfinite(dt)) fail("dt [s]: must be finite and > 0, got " + detail::num(dt));
  if (!(correction > 0.0) || !std::isfinite(correction))
    fail("task_correction_acceleration [m/s^2]: must be finite and > 0, got " + detail::num(correction));
  bool any = false;
  for (int i = 0; i < 6; ++i) {
    const std::string j = "[" + std::to_string(i) + "]";
    if (std::isnan(lo[i]) || !(lo[i] <= 0.0))
      fail("task velocity_min" + j + ": must be <= 0 (-inf = none), got " + detail::num(lo[i]));
    if (std::isnan(hi[i]) || !(hi[i] >= 0.0))
      fail("task velocity_max" + j + ": must be >= 0 (inf = none), got " + detail::num(hi[i]));
    if (!(lo[i] < hi[i]))
      fail("task velocity" + j + ": velocity_min " + detail::num(lo[i]) + " must be < velocity_max " + detail::num(hi[i]));
    if (std::isfinite(lo[i]) || std::isfinite(hi[i])) any = true;
  }
  v_lo_ = lo;
  v_hi_ = hi;
  dt_ = dt;
  ac_ = correction;
  active_ = any;
  u_lo_.setConstant(-kInfinity);
  u_hi_.setConstant(kInfinity);
}

void TaskVelocityFilter::bounds(const Eigen::Matrix<double, 6, 1>& v) noexcept {
  for (int i = 0; i < 6; ++i) {
    double h = std::isfinite(v_hi_[i]) ? (v_hi_[i] - v[i]) / dt_ : kInfinity;  // (TV1)
    double l = std::isfinite(v_lo_[i]) ? (v_lo_[i] - v[i]) / dt_ : -kInfinity;
    if (!(h >= -ac_)) h = -ac_;  // beyond the bound: slow at a_c (NaN v: ±a_c)
    if (!(l <= ac_)) l = ac_;
    if (!(l <= h)) l = h = 0.0;
    u_lo_[i] = l;
    u_hi_[i] = h;
  }
}

bool TaskVelocityFilter::clip(Eigen::Matrix<double, 6, 1>& u) const noexcept {
  bool changed = false;
  for (int i = 0; i < 6; ++i) {
    const double c = std::min(std::max(u[i], u_lo_[i]), u_hi_[i]);
    if (c != u[i]) u[i] = c, changed = true;
  }
  return changed;
}

double TaskVelocityFilter::hold(const Eigen::Matrix<double, 6, 1>& u_s, const Eigen::Matrix<double, 6, 1>& u_f,
                                Eigen::Ref<Eigen::VectorXd> nu, const Eigen::VectorXd& nu_s) const noexcept {
  double t = 1.0;
  for (int i = 0; i < 6; ++i) {
    const double d = u_f[i] - u_s[i];
    // u_s + t d ≤ u_hi: an axis that u_s already breaks keeps t = 0 (ν_s is the safest ν there is)
    if (u_f[i] > u_hi_[i] && d > 0.0) t = std::min(t, std::max(0.0, (u_hi_[i] - u_s[i]) / d));
    if (u_f[i] < u_lo_[i] && d < 0.0) t = std::min(t, std::max(0.0, (u_lo_[i] - u_s[i]) / d));
  }
  if (!(t >= 0.0)) t = 0.0;  // NaN
  if (t < 1.0) nu = nu_s + t * (nu - nu_s);
  return t;
}

}  // namespace mpic
