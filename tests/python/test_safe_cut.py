"""The command of a step cut by the time budget (MpicSettings.max_solve_time) keeps the limits
of the first stage (docs/theory.md 8.10). Cuts are forced with an injected StepClock, so that
the checks do not depend on this machine's timing.

Oracles, independent of the code under test:
* the QP itself (``problem.qp``, dense G): its first-stage rows, i.e. the rows that du_0 alone
  decides (x_1's velocity, position and direction-speed rows, u_0's acceleration rows) and the
  du_0 box;
* Clarabel (an interior-point solver) on two problems built here from those rows: the smallest
  largest violation of the soft first-stage rows any du_0 of the box can reach (an LP), and the
  full QP of the step, whose first-stage violations the cut must not exceed;
* the closed loop's true speed, against the same loop without a budget."""
import numpy as np
import pytest
from scipy import sparse

import mpic
from mpic.safety import reduced_speed_limits

M, H, DT = 6, 20, 0.002
IMP_DIAG = ([5.0] * 3 + [2.0] * 3, [77.5] * 3 + [63.2] * 3, [300.0] * 3 + [500.0] * 3)
TOL = 1e-6  # [du units, m/s^2]: the cut's rows against the oracles'


def _spd(rng, scale):
    Q, _ = np.linalg.qr(rng.normal(size=(M, M)))
    return Q @ np.diag(scale) @ Q.T


def _impedance(coupled, seed):
    if not coupled:
        return mpic.Impedance(*IMP_DIAG)
    rng = np.random.default_rng(seed)
    return mpic.Impedance(*(_spd(rng, s) for s in IMP_DIAG))


def _limits(hard_speed=False, force=True, box=True):
    lim = mpic.Limits(M)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    reduced_speed_limits(force_max=140.0).apply(lim)
    if not force:
        lim.force_max[:] = np.inf
    if box:
        lim.velocity_min[3:], lim.velocity_max[3:] = -0.5, 0.5  # per-axis rows (rotation speeds)
        lim.acceleration_min[:], lim.acceleration_max[:] = -6.0, 6.0
    lim.soft_velocity = not hard_speed
    return lim


def _reference(t):
    a, w = 0.3, np.pi  # 0.3 m at 0.5 Hz per axis
    xr, ur = np.zeros((H, 3 * M)), np.zeros((H, M))
    ph = w * (t + DT * np.arange(H))[:, None] + 2.0 * np.arange(3)[None, :]
    xr[:, :3], xr[:, 6:9], ur[:, :3] = a * w * np.cos(ph), a * np.sin(ph), -a * w * w * np.sin(ph)
    return xr, ur


def _first_stage(ctrl, x, u_prev, xr, ur):
    """The first-stage rows of the QP at (x, u_prev): G_1 (on du_0), lo, hi, hard mask, the du_0
    box, and the QP itself."""
    p = ctrl.problem
    qp = p.qp(x, u_prev, xr, ur)
    rows = p.rows
    idx = [r for r, row in enumerate(rows)
           if (row.kind == "acceleration" and row.step == 0) or (row.kind != "acceleration" and row.step == 1)]
    G = qp["G"][idx]
    assert np.all(G[:, M:p.n_du] == 0.0)  # decided by du_0 alone
    hard = np.array([rows[r].slack < 0 for r in idx], bool)
    return G[:, :M], qp["lbA"][idx], qp["ubA"][idx], hard, qp["lb"][:M], qp["ub"][:M], qp


def _violation(G1, lo, hi, du0):
    g = G1 @ du0
    return np.maximum(0.0, np.maximum(lo - g, g - hi))


def _clarabel(P, q, A, b, nonneg=None):
    """min 1/2 z'Pz + q'z s.t. A z <= b (Clarabel)."""
    import clarabel

    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-10
    s.max_iter = 300
    solver = clarabel.DefaultSolver(sparse.triu(sparse.csc_matrix(P), format="csc"), q, sparse.csc_matrix(A), b,
                                    [clarabel.NonnegativeConeT(A.shape[0])], s)
    sol = solver.solve()
    return np.array(sol.x), str(sol.status)


def _stack(G1, lo, hi, lb, ub, slack_col=None, slack_rows=None):
    """A z <= b for lo <= G1 du <= hi, lb <= du <= ub (z = [du; t], t relaxing slack_rows)."""
    n = G1.shape[1] + (slack_col is not None)
    A, b = [], []
    for r in range(G1.shape[0]):
        for sgn, bound in ((1.0, hi[r]), (-1.0, -lo[r])):
            if np.isfinite(bound):
                a = np.zeros(n)
                a[:M] = sgn * G1[r]
                if slack_col is not None and slack_rows[r]:
                    a[M] = -1.0
                A.append(a)
                b.append(bound)
    for i in range(M):
        for sgn, bound in ((1.0, ub[i]), (-1.0, -lb[i])):
            a = np.zeros(n)
            a[i] = sgn
            A.append(a)
            b.append(bound)
    if slack_col is not None:
        a = np.zeros(n)
        a[M] = -1.0
        A.append(a)
        b.append(0.0)
    return np.array(A), np.array(b)


def _least_violation(G1, lo, hi, hard, lb, ub):
    """Clarabel: the smallest largest violation of the soft first-stage rows [du units] with the
    hard ones and the box held (an LP; None when the hard rows cannot hold)."""
    A, b = _stack(G1, lo, hi, lb, ub, slack_col=True, slack_rows=~hard)
    c = np.zeros(M + 1)
    c[M] = 1.0
    z, status = _clarabel(np.zeros((M + 1, M + 1)), c, A, b)
    return float(z[M]) if status == "Solved" else None


def _full_qp_first_move(qp):
    """Clarabel on the step's full QP (du and slacks, every stage): its du_0."""
    P, q, G, lbv, ubv, lbA, ubA = (qp[k] for k in ("P", "q", "G", "lb", "ub", "lbA", "ubA"))
    n = P.shape[0]
    A = np.vstack([G, -G, np.eye(n), -np.eye(n)])
    b = np.r_[ubA, -lbA, ubv, -lbv]
    keep = np.isfinite(b)
    nrm = np.linalg.norm(A[keep], axis=1)
    z, status = _clarabel(P, q, A[keep] / nrm[:, None], b[keep] / nrm)
    return z[:M], status


def _cut_loop(coupled, seed, hard_speed, steps, budget_ticks, check_full, force=True):
    """Closed loop with a StepClock budget; yields (ctrl, x, u_prev, xr, ur, out) of every step."""
    ctrl = mpic.MPIC(_impedance(coupled, seed), dt=DT, horizon=H, limits=_limits(hard_speed, force),
                     max_solve_time=budget_ticks * 1e-6, time_check_interval=1)
    ctrl.set_clock(mpic.StepClock(1e-6))
    rng = np.random.default_rng(100 + seed)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    for k in range(steps):
        xr, ur = _reference(k * DT)
        x[12] = 40.0 if 60 <= k < 150 else 0.0  # the push
        if k % 29 == 0 and k > 0:                # adversarial: a kick of the speed
            x[:3] += rng.normal(0, 0.08, 3)
        out = ctrl.update(x, u, xr, ur)
        yield ctrl, x.copy(), u.copy(), xr, ur, out
        u = out.u.copy()
        x = A @ x + B @ u


@pytest.mark.parametrize("coupled,seed,hard_speed", [(False, 0, False), (True, 1, False), (True, 2, True),
                                                     (False, 3, True)])
def test_cut_keeps_the_first_stage_rows(coupled, seed, hard_speed):
    """Every cut step: the du_0 box and the acceleration rows hold; the first-stage rows all hold
    whenever some du_0 of the box keeps them all (Clarabel's LP: least violation 0); otherwise
    the hard ones hold when they can, and the largest soft violation is the least any du_0 of
    the box reaches. SHIFTED_PLAN and FALLBACK never come with a broken first-stage row that
    could have held."""
    n_cut = n_relaxed = 0
    for ctrl, x, u, xr, ur, out in _cut_loop(coupled, seed, hard_speed, 260, 6, False):
        assert np.all(np.isfinite(out.u))
        if out.status != mpic.Status.TIME_LIMIT:
            continue
        n_cut += 1
        G1, lo, hi, hard, lb, ub, _ = _first_stage(ctrl, x, u, xr, ur)
        du0 = out.u - u
        assert np.all(du0 >= lb - 1e-12) and np.all(du0 <= ub + 1e-12)
        v = _violation(G1, lo, hi, du0)
        least = _least_violation(G1, lo, hi, hard, lb, ub)
        if least is None:  # (a kick beyond a hard row: the full QP is infeasible too)
            continue
        assert np.all(v[hard] <= TOL), (v[hard].max(), out.flags)
        assert v[~hard].max(initial=0.0) <= least + TOL, (v[~hard].max(), least, out.flags)
        if least > TOL:
            n_relaxed += 1
            assert out.flags & int(mpic.Flag.CUT_RELAXED)
        else:
            assert v.max(initial=0.0) <= TOL
        assert out.flags & (int(mpic.Flag.SHIFTED_PLAN) | int(mpic.Flag.SAFE_CUT))
        assert not out.flags & int(mpic.Flag.FALLBACK)
    assert n_cut > 150 and (n_relaxed > 0 or hard_speed), (n_cut, n_relaxed)


@pytest.mark.parametrize("coupled,seed", [(False, 0), (True, 4)])
def test_cut_violates_no_more_than_the_full_qp(coupled, seed):
    """Against the full QP of the same step (Clarabel, all H stages and slacks; no force limit,
    so that the QP's reference is the input's): every first-stage row the full QP keeps, the cut
    keeps when the full QP keeps them all, and the cut's largest first-stage violation is never
    larger than the full QP's."""
    checked = both_kept = 0
    for k, (ctrl, x, u, xr, ur, out) in enumerate(_cut_loop(coupled, seed, False, 200, 6, True, force=False)):
        if out.status != mpic.Status.TIME_LIMIT or k % 3:
            continue
        G1, lo, hi, hard, lb, ub, qp = _first_stage(ctrl, x, u, xr, ur)
        du_full, status = _full_qp_first_move(qp)
        assert status == "Solved"
        v_full = _violation(G1, lo, hi, du_full)
        v_cut = _violation(G1, lo, hi, out.u - u)
        checked += 1
        if v_full.max(initial=0.0) <= 1e-9:
            both_kept += 1
            assert v_cut.max(initial=0.0) <= TOL, (v_cut.max(), out.flags)
        assert v_cut.max(initial=0.0) <= v_full.max(initial=0.0) + TOL
    assert checked > 30 and both_kept > 10, (checked, both_kept)


def _peak_speed(coupled, seed, budget_ticks, steps=1500):
    kw = {} if budget_ticks is None else dict(max_solve_time=budget_ticks * 1e-6, time_check_interval=1)
    ctrl = mpic.MPIC(_impedance(coupled, seed), dt=DT, horizon=H, limits=_limits(box=False), **kw)
    if budget_ticks is not None:
        ctrl.set_clock(mpic.StepClock(1e-6))
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    peak, cuts = 0.0, 0
    for k in range(steps):
        xr, ur = _reference(k * DT)
        x[12] = 40.0 if 1.0 <= k * DT < 1.3 else 0.0
        out = ctrl.update(x, u, xr, ur)
        cuts += out.status == mpic.Status.TIME_LIMIT
        u = out.u.copy()
        x = A @ x + B @ u
        peak = max(peak, float(np.linalg.norm(x[:3])))
    return peak, cuts


@pytest.mark.parametrize("coupled,seed", [(False, 0), (True, 0), (True, 1)])
def test_peak_speed_under_cuts(coupled, seed):
    """The closed loop of the safety scenario with most steps cut: its peak speed is within 5 %
    of the unbudgeted loop's (the ISO 10218 reduced speed bounds it)."""
    ref, _ = _peak_speed(coupled, seed, None)
    for ticks in (4, 12):
        peak, cuts = _peak_speed(coupled, seed, ticks)
        assert cuts > 50, cuts
        assert peak <= 1.05 * ref, (peak, ref, ticks, cuts)


def test_cut_path_reads_no_clock():
    """The cut path reads the clock no more: solve_time <= budget + 2 ticks (the first read past
    the budget and the final read), whatever the phase of the safety QP."""
    tick = 1e-6
    ctrl = mpic.MPIC(_impedance(True, 5), dt=DT, horizon=H, limits=_limits(), max_solve_time=5 * tick,
                     time_check_interval=1)
    ctrl.set_clock(mpic.StepClock(tick))
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    worst, seen = 0.0, set()
    for k in range(300):
        xr, ur = _reference(k * DT)
        x[12] = 40.0 if 50 <= k < 120 else 0.0
        out = ctrl.update(x, u, xr, ur)
        worst = max(worst, out.solve_time)
        seen.add(out.flags & (int(mpic.Flag.SAFE_CUT) | int(mpic.Flag.CUT_RELAXED)))
        u = out.u.copy()
        x = A @ x + B @ u
    assert worst <= 5 * tick + 2 * tick + 1e-12
    assert int(mpic.Flag.SAFE_CUT) in seen
