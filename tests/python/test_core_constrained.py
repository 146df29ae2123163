"""Constrained MPIC against an independent QP solver, KKT conditions, and closed loops."""
import numpy as np
import pytest

import mpic
from oracles import clarabel_qp, ic_gain, mpic_qp, random_spd, zoh

INF = np.inf


def paper_impedance():
    return mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 31.6, 63.2, 63.2, 63.2], [300, 300, 50, 500, 500, 500])


def random_feasible_problem(rng):
    m = int(rng.choice([1, 2, 3, 6]))
    H = int(rng.choice([1, 2, 5, 10, 20]))
    dt = float(rng.choice([0.001, 0.002, 0.005]))
    M, D, K = random_spd(rng, m, 1, 6), random_spd(rng, m, 10, 80), random_spd(rng, m, 50, 600)
    if rng.uniform() < 0.5:
        M, D, K = (np.diag(np.diag(a)) for a in (M, D, K))
    A, B = zoh(m, dt)
    x0 = np.r_[rng.normal(size=m) * 0.05, rng.normal(size=m) * 0.01, rng.normal(size=m) * 3]
    x_ref = np.zeros((H, 3 * m))
    x_ref[:, :m] = rng.normal(size=m) * 0.05
    x_ref[:, m:2 * m] = rng.normal(size=m) * 0.02
    u_ref = rng.normal(size=(H, m)) * 0.5
    u_prev = rng.normal(size=m) * 0.5
    # a random plan that is feasible by construction; bounds are placed around its trajectory
    du_feas = rng.normal(size=(H, m)) * 0.05
    xs = [x0]
    us = []
    u = u_prev.copy()
    for k in range(H):
        u = u + du_feas[k]
        us.append(u)
        xs.append(A @ xs[-1] + B @ u)
    xs, us = np.array(xs[1:]), np.array(us)
    lim = mpic.Limits(m)
    lim.soft_position = False
    lim.soft_velocity = False
    margin = lambda: rng.uniform(0.0, 1.0)  # noqa: E731
    for i in range(m):
        if rng.uniform() < 0.8:
            lim.delta_u_min[i] = min(0.0, du_feas[:, i].min()) - 0.2 * margin()
            lim.delta_u_max[i] = max(0.0, du_feas[:, i].max()) + 0.2 * margin()
        if rng.uniform() < 0.5:
            lim.acceleration_min[i] = us[:, i].min() - 0.5 * margin()
        if rng.uniform() < 0.5:
            lim.acceleration_max[i] = us[:, i].max() + 0.5 * margin()
        if rng.uniform() < 0.5:
            lim.velocity_max[i] = xs[:, i].max() + 0.01 * margin()
        if rng.uniform() < 0.3:
            lim.velocity_min[i] = xs[:, i].min() - 0.01 * margin()
        if rng.uniform() < 0.5:
            lim.position_min[i] = xs[:, m + i].min() - 1e-4 * margin()
        if rng.uniform() < 0.3:
            lim.position_max[i] = xs[:, m + i].max() + 1e-4 * margin()
    return m, H, dt, M, D, K, A, B, x0, x_ref, u_ref, u_prev, lim


def lookahead_maps(A, B, H, m, x0, u_prev, L):
    """States x_{H+1}..x_{H+L} with the last planned input held, as affine maps of Δu (by rollouts)."""
    n = 3 * m

    def ext(x0_, up, du_flat):
        du = du_flat.reshape(H, m)
        x, u = x0_.copy(), up.copy()
        for k in range(H):
            u = u + du[k]
            x = A @ x + B @ u
        out = []
        for _ in range(L):
            x = A @ x + B @ u
            out.append(x)
        return np.array(out).reshape(-1)

    free = ext(x0, u_prev, np.zeros(m * H))
    cols = [ext(np.zeros(n), np.zeros(m), np.eye(m * H)[j]) for j in range(m * H)]
    return np.array(cols).T.reshape(L * n, m * H), free


def oracle_constraints(A, B, H, m, x0, u_prev, lim, Sx_du, Su_du, x_free, u_free, L=0):
    """Rows G Δu ≤ h of eq. 25 from the rollout maps (built independently of the library)."""
    n = 3 * m
    G, h = [], []

    def add(row, off, lo, hi):
        if np.isfinite(hi):
            G.append(row)
            h.append(hi - off)
        if np.isfinite(lo):
            G.append(-row)
            h.append(off - lo)

    for k in range(H):
        for i in range(m):
            e = np.zeros(m * H)
            e[k * m + i] = 1.0
            add(e, 0.0, lim.delta_u_min[i], lim.delta_u_max[i])
            add(Su_du[k * m + i], u_free[k * m + i], lim.acceleration_min[i], lim.acceleration_max[i])
            rv, rp = k * n + i, k * n + m + i  # x_{k+1}
            add(Sx_du[rv], x_free[rv], lim.velocity_min[i], lim.velocity_max[i])
            add(Sx_du[rp], x_free[rp], lim.position_min[i], lim.position_max[i])
    if L > 0:
        Se, fe = lookahead_maps(A, B, H, m, x0, u_prev, L)
        stride = max(1, (L + 7) // 8)
        for j in range(stride, L + 1, stride):  # look-ahead stage H + j
            for i in range(m):
                rv, rp = (j - 1) * n + i, (j - 1) * n + m + i
                add(Se[rv], fe[rv], lim.velocity_min[i], lim.velocity_max[i])
                add(Se[rp], fe[rp], lim.position_min[i], lim.position_max[i])
    return np.array(G).reshape(-1, m * H), np.array(h)


@pytest.mark.parametrize("backend, lookahead", [("dual_active_set", 0), ("qpoases", 0), ("dual_active_set", 12)])
def test_hard_constraints_match_clarabel_500(backend, lookahead):
    rng = np.random.default_rng(2024)
    worst, n_active = 0.0, 0
    for trial in range(500):
        m, H, dt, M, D, K, A, B, x0, x_ref, u_ref, u_prev, lim = random_feasible_problem(rng)
        if lookahead:  # look-ahead rows may make the random bounds infeasible: widen p/v bounds
            for arr, d in ((lim.position_min, -1e-3), (lim.position_max, 1e-3), (lim.velocity_min, -0.1), (lim.velocity_max, 0.1)):
                arr[:] = arr + d
        ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H, limits=lim, backend=backend, max_iterations=1000,
                         lookahead_steps=lookahead)
        if lookahead and ctrl.update(x0, u_prev, x_ref, u_ref).status != mpic.Status.OPTIMAL:
            continue
        out = ctrl.update(x0, u_prev, x_ref, u_ref)
        assert out.status == mpic.Status.OPTIMAL, (trial, out.status)
        P, q, c, Sx_du, Su_du, x_free, u_free = mpic_qp(A, B, ic_gain(M, D, K), np.eye(m), H, x0, u_prev, x_ref, u_ref)
        G, h = oracle_constraints(A, B, H, m, x0, u_prev, lim, Sx_du, Su_du, x_free, u_free, lookahead)
        z, status = clarabel_qp(P, q, G, h)
        assert status == "Solved", status
        worst = max(worst, np.abs(out.du - z).max() / max(1.0, np.abs(z).max()))
        n_active += int(np.any(G @ out.du - h > -1e-9))
        # primal feasibility of the plan in the oracle's constraints (qpOASES is known to be
        # less accurate: it reaches ~1e-7 here)
        feas_tol = 1e-8 if backend == "dual_active_set" else 1e-6
        assert np.all(G @ out.du - h <= feas_tol * np.maximum(1.0, np.abs(h)))
    # look-ahead rows are nearly parallel (held input): the interior-point oracle is only good
    # to ~1e-6 there, so allow 1e-5 for that variant; the paper's formulation is checked at 1e-6
    assert worst <= (1e-6 if lookahead == 0 else 1e-5), worst
    assert n_active > 200  # most problems really have active constraints


def test_kkt_of_the_mpic_qp():
    """The library's own QP (with its duals) satisfies the KKT conditions."""
    rng = np.random.default_rng(99)
    for trial in range(200):
        m, H, dt, M, D, K, A, B, x0, x_ref, u_ref, u_prev, lim = random_feasible_problem(rng)
        ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H, limits=lim, lookahead_steps=int(rng.integers(0, 10)))
        qp = ctrl.problem.qp(x0, u_prev, x_ref, u_ref)
        st, z, y, it = mpic.solve_qp(qp["P"], qp["q"], qp["G"], qp["lb"], qp["ub"], qp["lbA"], qp["ubA"])
        if st == mpic.QpStatus.INFEASIBLE:  # look-ahead rows can cut off the random feasible point
            ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H, limits=lim, lookahead_steps=0)
            qp = ctrl.problem.qp(x0, u_prev, x_ref, u_ref)
            st, z, y, it = mpic.solve_qp(qp["P"], qp["q"], qp["G"], qp["lb"], qp["ub"], qp["lbA"], qp["ubA"])
        assert st == mpic.QpStatus.OPTIMAL
        n = z.size
        Gz = qp["G"] @ z
        scale = max(1.0, np.abs(qp["q"]).max())
        stat = qp["P"] @ z + qp["q"] - y[:n] - qp["G"].T @ y[n:]
        assert np.abs(stat).max() <= 1e-9 * scale
        assert np.all(z >= qp["lb"] - 1e-9) and np.all(z <= qp["ub"] + 1e-9)
        assert np.all(Gz >= qp["lbA"] - 1e-9) and np.all(Gz <= qp["ubA"] + 1e-9)
        # dual signs and complementarity
        for val, lo, hi, yy in ((z, qp["lb"], qp["ub"], y[:n]), (Gz, qp["lbA"], qp["ubA"], y[n:])):
            assert np.all(yy[yy > 0] * (val[yy > 0] - lo[yy > 0]) <= 1e-9 * scale)
            assert np.all(yy[yy < 0] * (hi[yy < 0] - val[yy < 0]) <= 1e-9 * scale)
        out = ctrl.update(x0, u_prev, x_ref, u_ref)
        assert np.allclose(out.du, z[: m * H], atol=1e-12)


def test_solve_qp_random_against_clarabel():
    rng = np.random.default_rng(31)
    for _ in range(200):
        n, nc = int(rng.integers(2, 30)), int(rng.integers(0, 40))
        P = random_spd(rng, n, 0.1, 10)
        q = rng.normal(size=n) * 3
        z0 = rng.normal(size=n) * 0.3
        lb, ub = z0 - rng.uniform(0.01, 1, n), z0 + rng.uniform(0.01, 1, n)
        G = rng.normal(size=(nc, n))
        lbA = G @ z0 - rng.uniform(0.0, 0.5, nc)
        ubA = np.where(rng.uniform(size=nc) < 0.5, G @ z0 + rng.uniform(0, 0.5, nc), INF)
        st, z, y, _ = mpic.solve_qp(P, q, G, lb, ub, lbA, ubA)
        assert st == mpic.QpStatus.OPTIMAL
        Gin = np.vstack([np.eye(n), -np.eye(n), G, -G])
        hin = np.r_[ub, -lb, ubA, -lbA]
        keep = np.isfinite(hin)
        zc, s = clarabel_qp(P, q, Gin[keep], hin[keep])
        assert s == "Solved"
        assert np.abs(z - zc).max() <= 1e-6


def closed_loop(ctrl, steps, A, B, push, x0=None, ref=None):
    m = ctrl.dim
    x = np.zeros(3 * m) if x0 is None else x0.copy()
    u = np.zeros(m)
    log = []
    for k in range(steps):
        f = push(k)
        x[2 * m:] = f  # measured external force (held over the horizon, eq. 7)
        xr, ur = ref(k)
        out = ctrl.update(x, u, xr, ur)
        u = out.u
        log.append((x.copy(), u.copy(), out.status, out.slack))
        # plant: the linearized robot p̈ = u (eq. 4): the measured f_ext is compensated by the
        # Jᵀf_ext term of the linearization, so a push acts through the impedance law only
        x = A @ x + B @ u
    return log


def test_closed_loop_hard_constraints_hold():
    m, dt, H = 2, 0.002, 10
    imp = mpic.Impedance([5, 5], [77.5, 77.5], [300, 300])
    lim = mpic.Limits(m)
    lim.soft_position = lim.soft_velocity = False
    lim.position_min[0] = -0.006
    lim.velocity_max[:] = 0.02
    lim.acceleration_min[1] = -0.4
    lim.acceleration_max[:] = 3.0
    lim.acceleration_min[0] = -3.0
    ctrl = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim)
    A, B = zoh(m, dt)

    def ref(k):  # a circle that leaves the allowed region
        t = k * dt
        w = 2.0
        p = 0.04 * np.array([np.cos(w * t) - 1.0, np.sin(w * t)])
        v = 0.04 * w * np.array([-np.sin(w * t), np.cos(w * t)])
        a = -0.04 * w * w * np.array([np.cos(w * t), np.sin(w * t)])
        return np.r_[v, p, 0, 0], a

    log = closed_loop(ctrl, 4000, A, B, lambda k: np.zeros(m), ref=ref)
    X = np.array([r[0] for r in log])
    U = np.array([r[1] for r in log])
    assert all(r[2] == mpic.Status.OPTIMAL for r in log)
    assert X[:, m].min() >= -0.006 - 1e-9          # p_x ≥ −0.006
    assert X[:, :m].max() <= 0.02 + 1e-9           # v ≤ 0.02
    assert U[:, 1].min() >= -0.4 - 1e-9            # a_y ≥ −0.4
    # the constraints were really active (IC would violate them)
    assert X[:, m].min() < -0.006 + 1e-4 and X[:, :m].max() > 0.02 - 1e-4


def test_closed_loop_soft_constraints_under_push():
    m, dt, H = 2, 0.002, 5
    imp = mpic.Impedance([5, 5], [77.5, 77.5], [300, 300])

    def make(soft):
        lim = mpic.Limits(m)
        lim.soft_position = lim.soft_velocity = soft
        lim.position_min[0] = -0.006
        lim.velocity_max[:] = 0.02
        lim.delta_u_min[:] = -0.1
        lim.delta_u_max[:] = 0.1
        return mpic.MPIC(imp, dt=dt, horizon=H, limits=lim)

    A, B = zoh(m, dt)
    push = lambda k: np.array([8.0, 0.0]) if 200 <= k < 500 else np.zeros(m)  # noqa: E731  robot pushed in −x
    ref = lambda k: (np.zeros(2 * m + m), np.zeros(m))  # noqa: E731
    soft = closed_loop(make(True), 3000, A, B, push, ref=ref)
    hard = closed_loop(make(False), 3000, A, B, push, ref=ref)
    assert any(r[2] == mpic.Status.INFEASIBLE for r in hard)  # hard bounds cannot hold under the push
    X = np.array([r[0] for r in soft])
    assert all(np.all(np.isfinite(r[1])) for r in soft)
    assert any(r[3] > 0 for r in soft) and any(r[2] == mpic.Status.SOFT_CONSTRAINTS_RELAXED for r in soft)
    viol = np.maximum(0.0, -0.006 - X[:, m])
    assert viol[200:500].max() > 1e-4
    # once the push ends the violation shrinks and disappears
    peak = 200 + int(np.argmax(viol[200:700]))
    assert viol[-1] < 1e-9 and viol[peak:].max() == pytest.approx(viol[peak])
    assert viol[peak + 500] < 0.5 * viol[peak]


def test_infeasible_hard_bounds_give_closest_admissible_command():
    imp = mpic.Impedance([1.0], [10.0], [100.0])
    lim = mpic.Limits(1)
    lim.acceleration_min[0], lim.acceleration_max[0] = -1.0, 1.0
    lim.delta_u_min[0], lim.delta_u_max[0] = -0.1, 0.1
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=5, limits=lim)
    # u_prev = 5 is far above the acceleration bound: one step can only move it by 0.1
    out = ctrl.update(np.zeros(3), [5.0], np.zeros(3), [0.0])
    assert out.status == mpic.Status.INFEASIBLE
    assert out.u[0] == pytest.approx(4.9)
    assert np.all(np.isfinite(out.x_pred))
    assert ctrl.status_counts()["infeasible"] == 1


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e300])
def test_bad_inputs_give_status_and_finite_command(bad):
    ctrl = mpic.MPIC(paper_impedance(), dt=0.002, horizon=5, limits=mpic.Limits(6))
    x0 = np.zeros(18)
    ctrl.update(x0, np.zeros(6), np.zeros(18), np.zeros(6))
    for where in range(4):
        args = [x0.copy(), np.zeros(6), np.zeros(18), np.zeros(6)]
        args[where][where] = bad
        out = ctrl.update(*args)
        assert out.status == mpic.Status.INVALID_INPUT
        assert np.all(np.isfinite(out.u)) and np.all(np.isfinite(out.du)) and np.all(np.isfinite(out.x_pred))


def test_iteration_cap_falls_back():
    lim = mpic.Limits(6)
    lim.delta_u_min[:] = -0.1
    lim.delta_u_max[:] = 0.1
    ctrl = mpic.MPIC(paper_impedance(), dt=0.002, horizon=5, limits=lim, max_iterations=1)
    x0 = np.zeros(18)
    x0[6] = 0.05  # far from the reference: many Δu bounds active
    out = ctrl.update(x0, np.zeros(6), np.zeros(18), np.zeros(6))
    assert out.status == mpic.Status.ITERATION_LIMIT
    assert np.all(np.abs(out.u) <= 0.1 + 1e-12)


def test_soft_equals_hard_when_hard_is_feasible():
    """The slack penalty is exact: with feasible hard bounds the soft problem has the same solution."""
    rng = np.random.default_rng(4242)
    worst = 0.0
    for _ in range(300):
        m, H, dt, M, D, K, A, B, x0, x_ref, u_ref, u_prev, lim = random_feasible_problem(rng)
        imp = mpic.Impedance(M, D, K)
        hard = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim, lookahead_steps=0).update(x0, u_prev, x_ref, u_ref)
        lim.soft_position = lim.soft_velocity = True
        soft = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim, lookahead_steps=0).update(x0, u_prev, x_ref, u_ref)
        assert hard.status == mpic.Status.OPTIMAL and soft.status == mpic.Status.OPTIMAL
        worst = max(worst, np.abs(hard.du - soft.du).max())
    assert worst <= 1e-8, worst


def oracle_soft_qp(A, B, H, m, dt, lim, P, q, Sx_du, Su_du, x_free, u_free, w1, w2):
    """The soft QP of the library's formulation, built from the rollout maps: z = [Δu; σ], one
    slack per soft family (velocity, then position) and axis with a finite bound, the exact
    penalty ½ w₂ σ² + w₁ σ, and rows y + s₁σ ≥ lo, y − s₁σ ≤ hi with s₁ = dt (velocity),
    dt²/2 (position). Returns (P, q, G, h, number of slacks)."""
    n, nu = 3 * m, m * H
    fams = []  # (offset in x, lo, hi, s1)
    for off, lo, hi, s1 in ((0, lim.velocity_min, lim.velocity_max, dt), (m, lim.position_min, lim.position_max, 0.5 * dt * dt)):
        for i in range(m):
            if np.isfinite(lo[i]) or np.isfinite(hi[i]):
                fams.append((off + i, lo[i], hi[i], s1))
    ns = len(fams)
    rows, h = [], []
    def add(a, b):  # a·z ≤ b
        rows.append(a)
        h.append(b)
    for k in range(H):
        for i in range(m):
            e = np.zeros(nu + ns)
            e[k * m + i] = 1.0
            if np.isfinite(lim.delta_u_max[i]):
                add(e, lim.delta_u_max[i])
            if np.isfinite(lim.delta_u_min[i]):
                add(-e, -lim.delta_u_min[i])
            a = np.r_[Su_du[k * m + i], np.zeros(ns)]
            if np.isfinite(lim.acceleration_max[i]):
                add(a, lim.acceleration_max[i] - u_free[k * m + i])
            if np.isfinite(lim.acceleration_min[i]):
                add(-a, u_free[k * m + i] - lim.acceleration_min[i])
        for j, (r, lo, hi, s1) in enumerate(fams):
            a = np.r_[Sx_du[k * n + r], np.zeros(ns)]
            off = x_free[k * n + r]
            if np.isfinite(hi):
                b = a.copy()
                b[nu + j] = -s1
                add(b, hi - off)
            if np.isfinite(lo):
                b = -a
                b[nu + j] = -s1
                add(b, off - lo)
    for j in range(ns):  # σ ≥ 0
        e = np.zeros(nu + ns)
        e[nu + j] = -1.0
        add(e, 0.0)
    Ps = np.zeros((nu + ns, nu + ns))
    Ps[:nu, :nu] = P
    Ps[nu:, nu:] = w2 * np.eye(ns)
    return Ps, np.r_[q, w1 * np.ones(ns)], np.array(rows), np.array(h), ns


@pytest.mark.parametrize("decouple", [0, 1])
def test_soft_qp_matches_clarabel(decouple):
    """Soft bounds tightened past the feasible plan (so that some problems must relax them) and
    penalties from exact to weak (so that relaxing can also be the cheaper choice): the plan and
    the slacks against the soft QP built independently and solved by an interior-point method.
    Covers both outcomes of the controller's hard-first solve (σ = 0 accepted, soft QP solved)."""
    rng = np.random.default_rng(777)
    worst, relaxed, held = 0.0, 0, 0
    for trial in range(300):
        m, H, dt, M, D, K, A, B, x0, x_ref, u_ref, u_prev, lim = random_feasible_problem(rng)
        if decouple:
            M, D, K = (np.diag(np.diag(a)) for a in (M, D, K))
        lim.soft_position = lim.soft_velocity = True
        shrink = rng.uniform(0.0, 0.03)
        vmin, vmax = np.array(lim.velocity_min) + shrink, np.array(lim.velocity_max) - shrink
        both = np.isfinite(vmin) & np.isfinite(vmax)
        mid = np.where(both, 0.5 * (np.where(both, vmin, 0.0) + np.where(both, vmax, 0.0)), 0.0)
        crossed = both & (vmin > vmax)
        vmin[crossed] = vmax[crossed] = mid[crossed]
        lim.velocity_min, lim.velocity_max = vmin, vmax
        w1 = float(rng.choice([1e3, 1.0, 0.05]))
        ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H, limits=lim, lookahead_steps=0,
                         soft_penalty_linear=w1, decouple=decouple if m > 1 else -1, max_iterations=1000,
                         soft_speed_first=False)  # the w1-weighed soft QP (speed rows too)
        out = ctrl.update(x0, u_prev, x_ref, u_ref)
        if out.status not in (mpic.Status.OPTIMAL, mpic.Status.SOFT_CONSTRAINTS_RELAXED):
            continue  # hard rows (Δu box, acceleration) may be infeasible after the shrink
        P, q, c, Sx_du, Su_du, x_free, u_free = mpic_qp(A, B, ic_gain(M, D, K), np.eye(m), H, x0, u_prev, x_ref, u_ref)
        Ps, qs, G, h, ns = oracle_soft_qp(A, B, H, m, dt, lim, P, q, Sx_du, Su_du, x_free, u_free, w1, 1.0)
        z, status = clarabel_qp(Ps, qs, G, h)
        assert status == "Solved", (trial, status)
        assert out.slack_variables.size == ns
        nu = m * H
        zl = np.r_[out.du, out.slack_variables]
        f = lambda v: 0.5 * v @ Ps @ v + qs @ v  # noqa: E731
        # the plan is feasible for the oracle's rows and no worse than the interior-point optimum
        # (the QP is strictly convex, so this pins it down); the interior point itself is only
        # accurate to ~1e-5 when slacks are active, which bounds the distance check
        assert np.all(G @ zl - h <= 1e-9 * np.maximum(1.0, np.abs(h))), trial
        assert f(zl) <= f(z) + 1e-8 * max(1.0, abs(f(z))), (trial, f(zl) - f(z))  # IPM feasibility × w₁
        worst = max(worst, np.abs(zl - z).max() / max(1.0, np.abs(z).max()))
        relaxed += int(np.any(zl[nu:] > 1e-6))
        held += int(ns > 0 and np.all(zl[nu:] < 1e-12) and np.any(G[:, :nu] @ out.du - h[:] > -1e-9))
    assert worst <= 1e-4, worst
    assert relaxed > 30 and held > 30, (relaxed, held)
