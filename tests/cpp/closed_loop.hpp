// The closed-loop scaffolding of the loop tests (no allocation, online changes): the controller's
// own discrete model as the plant, x ← A x + B u (eq. 13's one-step model), tracking a sine
// reference through a 5 N push.
#pragma once

#include <cmath>

#include "common.hpp"

namespace mpic_test {

struct ClosedLoop {
  /// Input and output sized for ctrl, the state at rest; steps: the run's length (the push acts
  /// on steps k with steps/3 < k < steps/2).
  ClosedLoop(const mpic::MPIC& ctrl, int steps)
      : m(ctrl.dim()),
        steps(steps),
        dt(ctrl.settings().dt),
        in(ctrl.make_input()),
        out(ctrl.make_output()),
        A(ctrl.problem().model().A),
        B(ctrl.problem().model().B),
        x(Eigen::VectorXd::Zero(3 * m)),
        xn(3 * m),
        u(Eigen::VectorXd::Zero(m)),
        xr(Eigen::VectorXd::Zero(3 * m)),
        ur(Eigen::VectorXd::Zero(m)) {}

  /// Step k's input: the reference p_r,i = 0.05 sin(0.01 k + i) with its speed, the push in the
  /// state's force part, the state and the last command (no allocation).
  void load(int k) {
    for (int i = 0; i < m; ++i) {
      xr[m + i] = 0.05 * std::sin(0.01 * k + i);
      xr[i] = 0.05 * 0.01 / dt * std::cos(0.01 * k + i);
      x[2 * m + i] = (k > steps / 3 && k < steps / 2) ? 5.0 : 0.0;  // 5 N push
    }
    in.x0 = x;
    in.u_prev = u;
    in.set_constant_reference(xr, ur);
  }

  /// The command out.u applied: one step of the plant.
  void advance() {
    u = out.u;
    xn = A * x + B * u;
    x = xn;
  }

  const int m, steps;
  const double dt;
  mpic::MpicInput in;
  mpic::MpicOutput out;
  const Eigen::MatrixXd &A, &B;
  Eigen::VectorXd x, xn, u, xr, ur;
};

}  // namespace mpic_test
