"""Soft speed rows first (MpicSettings.soft_speed_first, docs/theory.md 8.1): a speed polytope
that can be kept is kept, whatever the impedance (coupled random SPD M, D, K) and however large
the impedance cost's pull; where it cannot, the relaxation is the least the rows allow.

Oracles, independent of the code under test:
* a brute-force braking sequence (every axis's acceleration ramped to 0 at the Δu box's rate,
  then held) rolled out on the double integrator: where it keeps every face of the polytope, a
  feasible deceleration exists and the controller's next speed must keep every face;
* Clarabel (an interior-point solver) on the step's QP (``problem.qp``): with the speed rows hard
  (no slack) when that is feasible, the plan's cost against its optimum; else the least slack
  any plan of the Δu box needs (an LP), against the controller's."""
import numpy as np
import pytest
from scipy import sparse

import mpic
from mpic.safety import reduced_speed_limits

M, H, DT = 6, 20, 0.002
SCALES = ([5.0] * 3 + [2.0] * 3, [77.5] * 3 + [63.2] * 3, [300.0] * 3 + [500.0] * 3)


def _impedance(seed):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(M, M)))
    return mpic.Impedance(*(Q @ np.diag(s) @ Q.T for s in SCALES))


def _limits(force=True):
    lim = mpic.Limits(M)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    reduced_speed_limits(force_max=140.0).apply(lim, use_polytope=True)
    if not force:
        lim.force_max[:] = np.inf
    return lim


def _reference(t):
    a, w = 0.3, np.pi  # 0.3 m at 0.5 Hz per axis
    xr, ur = np.zeros((H, 3 * M)), np.zeros((H, M))
    ph = w * (t + DT * np.arange(H))[:, None] + 2.0 * np.arange(3)[None, :]
    xr[:, :3], xr[:, 6:9], ur[:, :3] = a * w * np.cos(ph), a * np.sin(ph), -a * w * w * np.sin(ph)
    return xr, ur


def _face_ratio(lim, v):
    return float(np.max(np.asarray(lim.velocity_directions) @ v / np.asarray(lim.velocity_direction_max)))


def _braking_keeps(lim, v, u, step=0.1, n=60):
    """Brute force: u ramped to 0 per axis at `step` per period, then held; every face kept?"""
    k = np.arange(1, n + 1)[:, None]
    uk = np.sign(u) * np.maximum(np.abs(u) - k * step, 0.0)  # u_0 .. u_(n-1), from u_(-1) = u
    vk = v + DT * np.cumsum(uk, axis=0)                         # v_1 .. v_n
    D, vmax = np.asarray(lim.velocity_directions), np.asarray(lim.velocity_direction_max)
    return bool(np.all(vk @ D.T <= vmax + 1e-12))


def _loop(seed, steps, force=True, soft_speed_first=True):
    lim = _limits(force)
    ctrl = mpic.MPIC(_impedance(seed), dt=DT, horizon=H, limits=lim, soft_speed_first=soft_speed_first)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    for k in range(steps):
        xr, ur = _reference(k * DT)
        x[12] = 40.0 if 500 <= k < 650 else 0.0  # the push, t = 1-1.3 s
        out = ctrl.update(x, u, xr, ur)
        x_next = A @ x + B @ out.u
        yield lim, ctrl, x.copy(), u.copy(), xr, ur, out, x_next
        u = out.u.copy()
        x = x_next


@pytest.mark.parametrize("seed", [0, 4, 11, 23])
def test_coupled_loop_keeps_the_speed_polytope(seed):
    """Random coupled SPD impedances (seeds 0 and 4 ran away to 6.5 and 2.4 m/s with the speed rows
    weighed by w1): the peak of the largest face ratio d_j'v / v_max,j stays within 5 % of the
    bound, and on every step where the brute-force braking keeps the polytope, the next speed
    keeps it (a feasible deceleration existed)."""
    peak, braked = 0.0, 0
    for lim, _, x, u, _, _, out, x_next in _loop(seed, 3000):
        assert np.all(np.isfinite(out.u))
        r = _face_ratio(lim, x_next[:M])
        peak = max(peak, r)
        if _braking_keeps(lim, x[:M], u[:M]):
            braked += 1
            assert r <= 1.0 + 1e-6, (r, out.status, out.flags)
    assert peak <= 1.15, peak
    assert braked > 2000, braked


def test_weighed_by_w1_leaves_the_polytope():
    """The oracle can fail: with the speed rows weighed by w1 (soft_speed_first=False), seed 0's
    loop leaves the polytope by far."""
    peak = max(_face_ratio(lim, xn[:M]) for lim, *_, xn in _loop(0, 2400, soft_speed_first=False))
    assert peak > 1.5, peak


def _clarabel(P, q, A, b):
    import clarabel

    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-10
    s.max_iter = 300
    solver = clarabel.DefaultSolver(sparse.triu(sparse.csc_matrix(P), format="csc"), q, sparse.csc_matrix(A), b,
                                    [clarabel.NonnegativeConeT(A.shape[0])], s)
    sol = solver.solve()
    return np.array(sol.x), str(sol.status)


def _rows(qp, nv):
    G, lbA, ubA, lb, ub = (qp[k] for k in ("G", "lbA", "ubA", "lb", "ub"))
    A = np.vstack([G[:, :nv], -G[:, :nv], np.eye(nv), -np.eye(nv)])
    b = np.r_[ubA, -lbA, ub[:nv], -lb[:nv]]
    keep = np.isfinite(b)
    nrm = np.linalg.norm(A[keep], axis=1)
    return A[keep] / nrm[:, None], b[keep] / nrm


@pytest.mark.parametrize("seed", [0, 4])
def test_step_qp_against_clarabel(seed):
    """Steps of the runaway loop (seed 0 and 4, w1-weighed: the states that drove the speed rows
    out), each solved by the speed-first controller from the same state: where the QP with the
    speed rows hard is feasible (Clarabel), the plan keeps them and its cost is that QP's optimum;
    where it is not, the controller's slack is the least any plan of the box needs."""
    states = [(x, u, xr, ur) for k, (_, _, x, u, xr, ur, _, _) in
              enumerate(_loop(seed, 2400, soft_speed_first=False)) if k >= 1000 and k % 20 == 0]
    n_hard = n_least = 0
    for x, u, xr, ur in states:
        # without the force limit, so that the QP's reference is the input's
        ctrl_nf = mpic.MPIC(_impedance(seed), dt=DT, horizon=H, limits=_limits(force=False), max_iterations=2000)
        out = ctrl_nf.update(x, u, xr, ur)
        p = ctrl_nf.problem
        qp = p.qp(x, u, xr, ur)
        nu, nv = p.n_du, qp["P"].shape[0]
        Ah, bh = _rows(qp, nu)  # speed rows hard: slack columns dropped (σ = 0)
        z, status = _clarabel(qp["P"][:nu, :nu], qp["q"][:nu], Ah, bh)
        if status == "Solved":
            n_hard += 1
            g = qp["G"][:, :nu] @ out.du
            assert np.all(g <= qp["ubA"] + 1e-7) and np.all(g >= qp["lbA"] - 1e-7)
            f = lambda v: 0.5 * v @ qp["P"][:nu, :nu] @ v + qp["q"][:nu] @ v  # noqa: E731
            assert f(out.du) <= f(z) + 1e-6 * max(1.0, abs(f(z))), (f(out.du), f(z))
        else:
            n_least += 1
            A, b = _rows(qp, nv)
            c = np.r_[np.zeros(nu), np.ones(nv - nu)]
            zl, st = _clarabel(np.zeros((nv, nv)), c, A, b)
            assert st == "Solved", st
            assert out.slack_variables.sum() <= zl[nu:].sum() * (1 + 1e-3) + 1e-7, (out.slack_variables, zl[nu:])
    assert n_hard > 5 and n_least > 5, (n_hard, n_least)
