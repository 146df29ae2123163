"""Hard position/velocity rows that turn infeasible: the soft version of the same QP is solved
before the clamped IC fallback (which knows no position bound).

Oracles: an MPIC built with the same bounds declared soft (the command must be the same when the
hard one is infeasible), and the physics of the jerk-limited stop (the position cannot be held
better than the shortest stop under the delta-u box allows)."""
import math

import numpy as np
import pytest

import mpic


def _limits(soft, du=0.1):
    L = mpic.Limits(6)
    L.delta_u_min, L.delta_u_max = -du, du
    L.position_min[0] = -0.006
    L.velocity_max[:2], L.velocity_min[:2] = 0.02, -0.02
    L.soft_position = L.soft_velocity = soft
    return L


@pytest.mark.parametrize("decouple", [-1, 0])
@pytest.mark.parametrize("H,du", [(5, 0.1), (10, 0.2), (20, 0.05)])
@pytest.mark.parametrize("speed_first", [True, False])
def test_infeasible_hard_rows_solve_the_soft_qp(H, du, decouple, speed_first):
    imp = mpic.Impedance([5] * 6, [77.5] * 6, [300] * 6)
    hard = mpic.MPIC(imp, dt=0.002, horizon=H, limits=_limits(False, du), decouple=decouple,
                     soft_speed_first=speed_first)
    # the oracle is the soft QP with the same weighing of the speed rows' slacks (w1', speed rows
    # first, or w1 with soft_speed_first off; docs/theory.md 8.1): the relaxed path solves that QP
    soft = mpic.MPIC(imp, dt=0.002, horizon=H, limits=_limits(True, du), decouple=decouple,
                     soft_speed_first=speed_first)
    assert hard.decoupled == (decouple == -1)
    A, B = hard.problem.A, hard.problem.B
    x, u = np.zeros(18), np.zeros(6)
    v0, p0 = -0.05, -0.0058          # moving out through the bound at 5 cm/s, just inside it
    lowest, n_inf, worst_diff = 0.0, 0, 0.0
    for k in range(1500):
        if k % 300 == 100:
            x[0], x[6], u[:] = v0, p0, 0.0
        xr = np.zeros(18)
        xr[6] = -0.03                  # the reference lies beyond the bound
        oh = hard.update(x, u, xr, np.zeros(6))
        if oh.status == mpic.Status.INFEASIBLE:
            n_inf += 1
            assert oh.flags & int(mpic.Flag.RELAXED_HARD) and not oh.flags & int(mpic.Flag.FALLBACK)
            os_ = soft.update(x, u, xr, np.zeros(6))
            worst_diff = max(worst_diff, float(np.abs(oh.u - os_.u).max()))
            assert oh.slack > 0
        assert np.all(np.abs(oh.u - u) <= du + 1e-12)
        u = oh.u.copy()
        x = A @ x + B @ u
        lowest = min(lowest, x[6])
    assert n_inf > 10
    assert worst_diff <= 1e-9, worst_diff
    # the shortest stop from v0 under the jerk bound j = du/dt, starting from zero acceleration:
    # v(t) = v0 + j t^2 / 2 = 0 at t = sqrt(2|v0|/j), distance |v0| t - j t^3 / 6
    j = du / 0.002
    t = math.sqrt(2 * abs(v0) / j)
    stop = abs(v0) * t - j * t ** 3 / 6
    assert lowest >= p0 - stop - 1e-4, (lowest, p0 - stop)
