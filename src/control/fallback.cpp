// mpic: the clamped IC fallback of the QP strategies (ClampedIc).
#include "qp_strategy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "validate.hpp"

namespace mpic {
namespace detail {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// Largest acceleration a applied now such that the speed margin `room` [m/s] is not used up when
// the acceleration can afterwards only be lowered by `step` [m/s²] per period dt (the Δu box):
// the speed gained is dt·Σₖ (a − k·step)⁺ ≤ room. With c = room/dt and K + 1 positive terms,
// (K + 1)·a − step·K(K + 1)/2 ≤ c, and K is the largest with step·K(K + 1)/2 ≤ c, so
// K = ⌊(√(1 + 8c/step) − 1)/2⌋ and a = (c + step·K(K + 1)/2)/(K + 1) (exact, not a bound).
// Without a Δu box (step = inf) this is the one-step bound a ≤ c; a negative room gives the
// one-step acceleration back to the bound. This sets the target only; the command is certified
// against the speed rows afterwards (ClampedIc::speed_excess).
double braking_accel(double room, double step, double dt) {
  const double c = room / dt;
  if (c <= 0.0 || !std::isfinite(step)) return c;
  if (!(step > 0.0)) return 0.0;
  double K = std::floor(0.5 * (std::sqrt(1.0 + 8.0 * c / step) - 1.0));
  if (step * (K + 1.0) * (K + 2.0) * 0.5 <= c) K += 1.0;  // rounding of the square root
  if (K > 0.0 && step * K * (K + 1.0) * 0.5 > c) K -= 1.0;
  return (c + step * K * (K + 1.0) * 0.5) / (K + 1.0);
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
}  // namespace

// ---------------------------------------------------------------- the clamped IC fallback
ClampedIc::ClampedIc(int m) {
  x.setZero(3 * m);
  u.setZero(m);
  xr.setZero(3 * m);
  ur.setZero(m);
  uic_.setZero(m);
  ub_.setZero(m);
  uc_.setZero(m);
  w_.setZero(m);
  lam_.setZero(m);
  stop_.setZero(m);
  group_.setZero(m);
}

// The certificate (theory 8.6). The uniform braking of a command w lowers it as w·λₜ, λₜ =
// max(1 − (t+1)·δ, 0) with δ the largest rate every axis of its group can follow (|w_i|·δ ≤ its Δu
// side towards 0): the velocity then moves from v' = v + dt·w along the straight segment to the
// stop speed v' + dt·w·Λ, Λ = Σₜ λₜ = K − δ·K(K+1)/2, K = ⌈1/δ⌉ − 1. Groups are the axes that
// the direction rows couple (an axis alone otherwise), so every speed row sees one segment. If
// v' and the stop speed both keep every speed row, so does the whole braking (the rows are
// convex), and the braking is itself a command in the Δu box that keeps the stop speed: the set
// {(v, u₋₁): excess ≤ 0} is invariant under the fallback.
double ClampedIc::speed_excess(const Limits& L, double dt, const VectorXd& w) {
  const int m = static_cast<int>(w.size());
  lam_.setZero();
  for (int g = 0; g < m; ++g) {
    double delta = kInf;
    bool any = false;
    for (int i = 0; i < m; ++i) {
      if (group_[i] != g || w[i] == 0.0) continue;
      any = true;
      const double side = w[i] > 0.0 ? -L.delta_u_min[i] : L.delta_u_max[i];
      delta = std::min(delta, std::max(side, 0.0) / std::abs(w[i]));
    }
    if (!any || !(delta < 1.0)) continue;  // stops in the next step: Λ = 0
    if (!(delta > 1e-12)) return kInf;     // a zero Δu side: w cannot be braked
    double K = std::ceil(1.0 / delta) - 1.0;
    if ((K + 1.0) * delta < 1.0) K += 1.0;  // rounding of 1/δ: the terms 1 − (t+1)δ > 0
    lam_[g] = std::max(0.0, K - delta * K * (K + 1.0) * 0.5);
  }
  double worst = -kInf;
  for (int i = 0; i < m; ++i) {
    const double vn = x[i] + dt * w[i];
    stop_[i] = vn + dt * w[i] * lam_[group_[i]];
    if (std::isfinite(L.velocity_max[i]))
      worst = std::max(worst, std::max(vn, stop_[i]) - L.velocity_max[i]);
    if (std::isfinite(L.velocity_min[i]))
      worst = std::max(worst, L.velocity_min[i] - std::min(vn, stop_[i]));
  }
  const int nd = static_cast<int>(L.velocity_directions.rows());
  for (int j = 0; j < nd; ++j) {
    if (!std::isfinite(L.velocity_direction_max[j])) continue;
    double dd = 0.0, sv = 0.0, ss = 0.0;
    for (int i = 0; i < m; ++i) {
      const double d = L.velocity_directions(j, i);
      dd += d * d;
      sv += d * (x[i] + dt * w[i]);
      ss += d * stop_[i];
    }
    if (!(dd > 0.0)) continue;
    worst = std::max(worst, (std::max(sv, ss) - L.velocity_direction_max[j]) / std::sqrt(dd));
  }
  return std::isnan(worst) ? kInf : worst;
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
  for (int i = 0; i < m; ++i) {
    double target = std::min(std::max(uic_[i], L.acceleration_min[i]), L.acceleration_max[i]);
    if (!std::isfinite(target)) target = u[i];
    const double d = std::min(std::max(target - u[i], L.delta_u_min[i]), L.delta_u_max[i]);
    uc_[i] = u[i] + (std::isfinite(d) ? d : 0.0);
  }
  // The certificate against the speed rows (speed_excess): the groups the direction rows couple
  const int nd = static_cast<int>(L.velocity_directions.rows());
  for (int i = 0; i < m; ++i) group_[i] = i;
  for (int j = 0; j < nd; ++j) {
    int first = -1;
    for (int i = 0; i < m; ++i) {
      if (L.velocity_directions(j, i) == 0.0) continue;
      if (first < 0) first = group_[i];
      const int old = group_[i];
      if (old == first) continue;
      for (int k = 0; k < m; ++k)
        if (group_[k] == old) group_[k] = first;
    }
  }
  // the uniform braking of u₋₁: u_b = u₋₁·(1 − δ)⁺, δ per group as in speed_excess
  for (int g = 0; g < m; ++g) {
    double delta = kInf;
    for (int i = 0; i < m; ++i) {
      if (group_[i] != g || u[i] == 0.0) continue;
      const double side = u[i] > 0.0 ? -L.delta_u_min[i] : L.delta_u_max[i];
      delta = std::min(delta, std::max(side, 0.0) / std::abs(u[i]));
    }
    for (int i = 0; i < m; ++i)
      if (group_[i] == g) ub_[i] = std::isfinite(u[i]) ? u[i] * std::max(0.0, 1.0 - delta) : 0.0;
  }
  // The command: the clamped target if it keeps the certificate, else the largest blend
  // u_b + θ(u_c − u_b) that does (bisection from θ = 0, where the braking keeps it whenever the
  // state came from this fallback); from a state beyond it (a push, another strategy's command),
  // the blend of least excess on a grid. Every blend lies in the Δu box (and the acceleration box
  // when u₋₁ does): both ends do.
  constexpr double kTol = 1e-14;  // [m/s] rounding of the stop speed from one step to the next
  if (!(speed_excess(L, dt, uc_) <= 0.0)) {
    const double e0 = speed_excess(L, dt, ub_);
    double theta = 0.0;
    if (e0 <= kTol) {
      double hi = 1.0;
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (theta + hi);
        w_ = ub_ + mid * (uc_ - ub_);
        (speed_excess(L, dt, w_) <= 0.0 ? theta : hi) = mid;
      }
    } else {
      double best = e0;
      for (int k = 1; k <= 16; ++k) {
        w_ = ub_ + (k / 16.0) * (uc_ - ub_);
        const double e = speed_excess(L, dt, w_);
        if (e <= best) best = e, theta = k / 16.0;
      }
    }
    uc_ = ub_ + theta * (uc_ - ub_);
  }
  out.du.setZero();
  for (int i = 0; i < m; ++i) {
    const double d = uc_[i] - u[i];
    out.du[i] = std::isfinite(d) ? std::min(std::max(d, L.delta_u_min[i]), L.delta_u_max[i]) : 0.0;
    out.u[i] = u[i] + out.du[i];
  }
  p.predict(x, u, out.du, out.x_pred);
  out.slack = 0.0;
  out.slack_variables.setZero();
}

}  // namespace detail
}  // namespace mpic
