"""The time budget of MPIC.update (MpicSettings.max_solve_time), with an injected StepClock so
that the checks do not depend on this machine's timing.

Oracles: the hard rows of the QP itself (``problem.qp``: the delta-u box and the rows without
slack, evaluated with the dense G), the acceleration bounds on u_0 = u_prev + du_0, and the
previous step's own plan (the shifted plan must be exactly that plan moved by one stage)."""
import numpy as np
import pytest

import mpic
from mpic.safety import reduced_speed_limits

M = 6
IMP_DIAG = ([5.0] * 3 + [2.0] * 3, [77.5] * 3 + [63.2] * 3, [300.0] * 3 + [500.0] * 3)


def _spd(rng, scale):
    Q, _ = np.linalg.qr(rng.normal(size=(M, M)))
    return Q @ np.diag(scale) @ Q.T


def _limits(hard_speed):
    lim = mpic.Limits(M)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    lim.acceleration_min[:], lim.acceleration_max[:] = -3.0, 3.0
    reduced_speed_limits(force_max=140.0).apply(lim)
    lim.soft_velocity = not hard_speed
    return lim


def _reference(t, H, dt):
    a, w = 0.15, 0.94 / 0.15
    xr, ur = np.zeros((H, 3 * M)), np.zeros((H, M))
    for j in range(H):
        ph = w * (t + j * dt) + 2.0 * np.arange(3)
        xr[j, :3], xr[j, 6:9], ur[j, :3] = a * w * np.cos(ph), a * np.sin(ph), -a * w * w * np.sin(ph)
    return xr, ur


def _hard_rows_hold(ctrl, x0, u_prev, xr, ur, du, tol=1e-8, soft_too=False):
    """The delta-u box and every row without slack of the QP at (x0, u_prev), dense G (with
    soft_too, the soft rows with zero slack as well)."""
    qp = ctrl.problem.qp(x0, u_prev, xr, ur)
    nu = ctrl.problem.n_du
    z = np.zeros(ctrl.problem.n_var)
    z[:nu] = du
    if np.any(du < qp["lb"][:nu] - tol) or np.any(du > qp["ub"][:nu] + tol):
        return False
    g = qp["G"] @ z
    hard = np.array([r.slack < 0 or soft_too for r in ctrl.problem.rows], bool)
    if not hard.any():
        return True
    lo, hi = qp["lbA"][hard], qp["ubA"][hard]
    return bool(np.all(g[hard] >= lo - tol * (1 + np.abs(lo))) and np.all(g[hard] <= hi + tol * (1 + np.abs(hi))))


# (12 reads rather than 8 where the speed rows' look-ahead stages, docs/theory.md 8.2, make the QP
# larger: at 8 nearly every step is cut and no solved plan is left to shift)
@pytest.mark.parametrize("seed,coupled,hard_speed,budget_reads", [
    (0, False, False, 12), (1, True, False, 16), (2, True, True, 24), (3, False, True, 12)])
def test_cut_commands_keep_the_hard_bounds(seed, coupled, hard_speed, budget_reads):
    rng = np.random.default_rng(seed)
    imp = mpic.Impedance(*IMP_DIAG) if not coupled else mpic.Impedance(
        _spd(rng, IMP_DIAG[0]), _spd(rng, IMP_DIAG[1]), _spd(rng, IMP_DIAG[2]))
    lim = _limits(hard_speed)
    H, dt = 20, 0.002
    ctrl = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim, max_solve_time=budget_reads * 1e-6,
                     time_check_interval=1)
    clock = mpic.StepClock(1e-6)
    ctrl.set_clock(clock)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    prev_du, prev_u = None, None
    n_cut = n_shift = 0
    for k in range(600):
        xr, ur = _reference(k * dt, H, dt)
        x[12] = 40.0 if 200 <= k < 350 else 0.0
        if k % 37 == 0:                     # adversarial: state jumps and far references
            x[:3] += rng.normal(0, 0.05, 3)
            xr[:, 6:9] += rng.normal(0, 0.2, 3)
        out = ctrl.update(x, u, xr, ur)
        assert np.all(np.isfinite(out.u)) and np.all(np.isfinite(out.du))
        du0 = out.u - u
        assert np.all(du0 >= -0.1 - 1e-12) and np.all(du0 <= 0.1 + 1e-12)
        if out.status == mpic.Status.TIME_LIMIT:
            n_cut += 1
            assert np.all(out.u >= -3.0 - 1e-9) and np.all(out.u <= 3.0 + 1e-9)
            shifted = bool(out.flags & int(mpic.Flag.SHIFTED_PLAN))
            cut = bool(out.flags & int(mpic.Flag.SAFE_CUT))
            # one command source: the shifted plan, the safety QP or the fallback
            assert shifted + cut + bool(out.flags & int(mpic.Flag.FALLBACK)) == 1
            if shifted:
                n_shift += 1
                assert prev_du is not None
                # exactly the previous plan moved by one stage, the last stage held
                np.testing.assert_array_equal(out.du[:-M], prev_du[M:])
                np.testing.assert_array_equal(out.du[-M:], 0.0)
                # ... and it keeps every row, the soft ones too
                assert _hard_rows_hold(ctrl, x, u, xr, ur, out.du, soft_too=True)
            if cut:
                # the safety QP's plan: du_0, then u_0 held
                np.testing.assert_array_equal(out.du[M:], 0.0)
        prev_du = out.du.copy() if mpic.status_name(out.status) in (
            "optimal", "soft_constraints_relaxed") else None  # (a plan is shifted once at most)
        u = out.u.copy()
        x = A @ x + B @ u
    counts = ctrl.status_counts()
    assert counts["time_limit"] == n_cut
    assert n_cut > 20 and n_shift > 0, (n_cut, n_shift)


def _soft_violation(ctrl, x0, u_prev, xr, ur, du):
    """The largest violation of a soft row (physical units) by the plan du with zero slack, dense
    G of the QP (the row's QP value over its scale)."""
    qp = ctrl.problem.qp(x0, u_prev, xr, ur)
    z = np.zeros(ctrl.problem.n_var)
    z[:ctrl.problem.n_du] = du
    g = qp["G"] @ z
    worst = 0.0
    for r, row in enumerate(ctrl.problem.rows):
        if row.slack >= 0:
            worst = max(worst, (qp["lbA"][r] - g[r]) / row.scale, (g[r] - qp["ubA"][r]) / row.scale)
    return worst


@pytest.mark.parametrize("seed,coupled,position,speed", [
    (4, False, True, True), (5, True, True, True), (6, True, False, True), (7, True, True, False), (8, False, True, False)])
def test_cut_slack_is_the_plans_soft_violation(seed, coupled, position, speed):
    """On a safety-QP cut the reported slack is the largest violation of a soft row by the plan
    [du_0; 0; ...] (u_0 held), against the dense G of the QP: soft speed rows, soft position rows
    (a box the reference pulls through) and the acceleration rows."""
    rng = np.random.default_rng(seed)
    imp = mpic.Impedance(*IMP_DIAG) if not coupled else mpic.Impedance(
        _spd(rng, IMP_DIAG[0]), _spd(rng, IMP_DIAG[1]), _spd(rng, IMP_DIAG[2]))
    lim = _limits(False)
    if not speed:  # the position rows alone carry slack
        lim = mpic.Limits(M)
        lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
        lim.acceleration_min[:], lim.acceleration_max[:] = -3.0, 3.0
    if position:
        lim.position_min[:3], lim.position_max[:3] = -0.08, 0.08
    H, dt = 20, 0.002
    ctrl = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim, max_solve_time=10e-6, time_check_interval=1)
    ctrl.set_clock(mpic.StepClock(1e-6))
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    n_cut = n_violated = 0
    for k in range(300):
        xr, ur = _reference(k * dt, H, dt)
        x[12] = 40.0 if 100 <= k < 200 else 0.0
        if k % 23 == 0:
            x[:3] += rng.normal(0, 0.08, 3)
        out = ctrl.update(x, u, xr, ur)
        if out.status == mpic.Status.TIME_LIMIT and out.flags & int(mpic.Flag.SAFE_CUT):
            n_cut += 1
            ref = _soft_violation(ctrl, x, u, xr, ur, out.du)
            assert abs(out.slack - ref) <= 1e-9 * (1 + ref), (k, out.slack, ref)
            n_violated += ref > 1e-6
        u = out.u.copy()
        x = A @ x + B @ u
    assert n_cut > 50 and n_violated > 5, (n_cut, n_violated)


def test_no_budget_no_cut_and_same_commands():
    """A budget that is never reached changes nothing: the same commands, bit for bit."""
    lim = _limits(False)
    H, dt = 20, 0.002
    a = mpic.MPIC(mpic.Impedance(*IMP_DIAG), dt=dt, horizon=H, limits=lim)
    b = mpic.MPIC(mpic.Impedance(*IMP_DIAG), dt=dt, horizon=H, limits=lim, max_solve_time=1.0)
    assert a.max_solve_time == np.inf and b.max_solve_time == 1.0
    x, u = np.zeros(3 * M), np.zeros(M)
    for k in range(300):
        xr, ur = _reference(k * dt, H, dt)
        x[12] = 40.0 if k > 100 else 0.0
        oa, ob = a.update(x, u, xr, ur), b.update(x, u, xr, ur)
        np.testing.assert_array_equal(oa.u, ob.u)
        assert ob.status != mpic.Status.TIME_LIMIT
        u = oa.u.copy()
        x = a.problem.A @ x + a.problem.B @ u
    assert b.status_counts()["time_limit"] == 0


def test_update_returns_within_budget_plus_margin():
    """With a StepClock every clock read costs one tick: update() reads it once at the start,
    the solver at most once per time_check_interval iterations until the first read past the
    budget, and once at the end; so solve_time <= budget + 2 ticks whatever the input."""
    lim = _limits(False)
    H, dt, tick = 50, 0.002, 1e-6
    for interval in (1, 4):
        ctrl = mpic.MPIC(mpic.Impedance(*IMP_DIAG), dt=dt, horizon=H, limits=lim,
                         max_solve_time=5 * tick, time_check_interval=interval)
        ctrl.set_clock(mpic.StepClock(tick))
        x, u = np.zeros(3 * M), np.zeros(M)
        worst = 0.0
        for k in range(200):
            xr, ur = _reference(k * dt, H, dt)
            x[12] = 40.0 if k > 60 else 0.0
            out = ctrl.update(x, u, xr, ur)
            worst = max(worst, out.solve_time)
            u = out.u.copy()
            x = ctrl.problem.A @ x + ctrl.problem.B @ u
        assert worst <= 5 * tick + 2 * tick + 1e-12
        assert ctrl.status_counts()["time_limit"] > 0


def test_budget_validation():
    imp = mpic.Impedance(*IMP_DIAG)
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="max_solve_time"):
            mpic.MPIC(imp, max_solve_time=bad)
    with pytest.raises(ValueError, match="time_check_interval"):
        mpic.MPIC(imp, max_solve_time=1e-4, time_check_interval=0)
