"""The relaxed QP of infeasible hard speed rows (the hard velocity box and direction speeds made
soft, docs/theory.md 8.1 "Speed rows first") weighs their slacks by w1', as the soft speed rows
are: the relaxation is the least the rows allow, not one the impedance cost buys at the price w1.

States: the hard-speed polytope on the coupled loop of test_speed_first, driven by a controller
that weighs the speed rows by w1 (soft_speed_first=False), which leaves the polytope; each state
is then solved by a fresh speed-first controller. Oracle (independent of the code under test):
Clarabel's LP on the same step's QP with the speed rows soft (a twin with soft_velocity=True):
the least total slack any plan of the delta-u box needs, against the slack the controller's
relaxed plan needs (a second LP, its plan fixed)."""
import numpy as np
import pytest

import mpic
from test_speed_first import DT, H, M, _clarabel, _impedance, _reference, _rows
from mpic.safety import reduced_speed_limits


def _limits(soft):
    lim = mpic.Limits(M)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    reduced_speed_limits(force_max=140.0).apply(lim, use_polytope=True)
    lim.force_max[:] = np.inf
    lim.soft_velocity = soft
    return lim


def _states(seed, steps):
    ctrl = mpic.MPIC(_impedance(seed), dt=DT, horizon=H, limits=_limits(True), soft_speed_first=False)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    for k in range(steps):
        xr, ur = _reference(k * DT)
        x[12] = 40.0 if 500 <= k < 650 else 0.0
        out = ctrl.update(x, u, xr, ur)
        if k >= 1000 and k % 10 == 0:
            yield x.copy(), u.copy(), xr, ur
        u = out.u.copy()
        x = A @ x + B @ out.u


def _least_slack(qp, nu, du=None):
    """LP: the least total slack over the plans of the box (du None) or for the plan du."""
    nv = qp["P"].shape[0]
    A, b = _rows(qp, nv)
    c = np.r_[np.zeros(nu), np.ones(nv - nu)]
    if du is None:
        z, st = _clarabel(np.zeros((nv, nv)), c, A, b)
        assert st == "Solved", st
        return float(z[nu:].sum())
    As, bs = A[:, nu:], b - A[:, :nu] @ du
    keep = np.any(As != 0.0, axis=1) | (bs < 0.0)  # rows the slacks do not touch: kept by du
    assert np.all(bs[~keep] >= -1e-7), bs[~keep].min()
    z, st = _clarabel(np.zeros((nv - nu, nv - nu)), np.ones(nv - nu), As[keep], bs[keep])
    assert st == "Solved", st
    return float(z.sum())


@pytest.mark.parametrize("seed", [0, 4])
def test_relaxed_speed_rows_least_relaxation(seed):
    n = 0
    for x, u, xr, ur in _states(seed, 2400):
        hard = mpic.MPIC(_impedance(seed), dt=DT, horizon=H, limits=_limits(False), max_iterations=4000)
        out = hard.update(x, u, xr, ur)
        if not out.flags & int(mpic.Flag.RELAXED_HARD):
            continue
        n += 1
        soft = mpic.MPIC(_impedance(seed), dt=DT, horizon=H, limits=_limits(True))
        qp = soft.problem.qp(x, u, xr, ur)
        nu = soft.problem.n_du
        least = _least_slack(qp, nu)
        mine = _least_slack(qp, nu, out.du)
        assert mine <= least * (1 + 1e-3) + 1e-6, (mine, least)
    assert n > 5, n
