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

}  // namespace detail
}  // namespace mpic
