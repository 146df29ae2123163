"""Direction-speed rows, the interaction-force limit, force plausibility and timestamps in the core."""
import numpy as np
import pytest

import mpic
from oracles import clarabel_qp, ic_gain, mpic_qp, random_spd, zoh


def test_direction_rows_match_oracle():
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(200):
        m, H, dt = int(rng.choice([2, 3])), int(rng.choice([3, 5, 10])), 0.002
        M, D, K = random_spd(rng, m, 1, 5), random_spd(rng, m, 10, 60), random_spd(rng, m, 50, 400)
        A, B = zoh(m, dt)
        x0 = np.r_[rng.normal(size=m) * 0.01, rng.normal(size=m) * 0.01, np.zeros(m)]
        x_ref = np.zeros((H, 3 * m))
        x_ref[:, :m] = rng.normal(size=m) * 0.2  # a fast reference: the speed rows bind
        u_ref, u_prev = np.zeros((H, m)), np.zeros(m)
        dirs = rng.normal(size=(6, m))
        vmax = np.abs(dirs @ x0[:m]) + 0.05  # feasible at the current velocity
        lim = mpic.Limits(m)
        lim.soft_velocity = False
        lim.set_velocity_directions(dirs, vmax)
        ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H, limits=lim, lookahead_steps=0)
        out = ctrl.update(x0, u_prev, x_ref, u_ref)
        if out.status != mpic.Status.OPTIMAL:
            continue
        P, q, c, Sx_du, Su_du, x_free, u_free = mpic_qp(A, B, ic_gain(M, D, K), np.eye(m), H, x0, u_prev, x_ref, u_ref)
        n = 3 * m
        G, h = [], []
        for k in range(H):  # x_{k+1}
            V = Sx_du[k * n:k * n + m]
            vf = x_free[k * n:k * n + m]
            for j in range(dirs.shape[0]):
                G.append(dirs[j] @ V)
                h.append(vmax[j] - dirs[j] @ vf)
        z, st = clarabel_qp(P, q, np.array(G), np.array(h))
        assert st == "Solved"
        assert np.abs(out.du - z).max() <= 1e-6 * max(1.0, np.abs(z).max())
        # and the predicted velocities obey every direction row
        assert np.all(out.x_pred[:, :m] @ dirs.T <= vmax + 1e-9)
        checked += 1
    assert checked > 150


def closed_loop(ctrl, steps, dt, ref):
    m = ctrl.dim
    A, B = zoh(m, dt)
    x, u = np.zeros(3 * m), np.zeros(m)
    X, XR, S = [], [], []
    H = ctrl.horizon
    for k in range(steps):
        rows = [ref((k + j) * dt) for j in range(H)]  # the reference over the horizon, stage by stage
        xr, ur = rows[0]
        out = ctrl.update(x, u, np.array([r[0] for r in rows]), np.array([r[1] for r in rows]))
        u = out.u
        X.append(x.copy())
        XR.append(xr.copy())
        S.append(out.status)
        x = A @ x + B @ u
    return np.array(X), np.array(XR), S


def test_speed_norm_polytope_closed_loop():
    m, dt = 2, 0.002
    imp = mpic.Impedance([5, 5], [77.5, 77.5], [300, 300])
    vmax = 0.05
    ang = np.arange(8) * np.pi / 4
    lim = mpic.Limits(m)
    lim.soft_velocity = False
    lim.set_velocity_directions(np.c_[np.cos(ang), np.sin(ang)], np.full(8, vmax * np.cos(np.pi / 8)))
    ctrl = mpic.MPIC(imp, dt=dt, horizon=10, limits=lim)

    def ref(t):  # a fast circle, r = 5 cm at 2 rad/s: 0.1 m/s
        w, r = 2.0, 0.05
        return np.r_[r * w * -np.sin(w * t), r * w * np.cos(w * t), r * np.cos(w * t) - r, r * np.sin(w * t), 0, 0], \
            -r * w * w * np.array([np.cos(w * t), np.sin(w * t)])

    X, _, S = closed_loop(ctrl, 3000, dt, ref)
    speed = np.linalg.norm(X[:, :2], axis=1)
    assert all(s == mpic.Status.OPTIMAL for s in S)
    assert speed.max() <= vmax + 1e-9   # the inscribed octagon keeps the norm below v_max
    assert speed.max() > 0.9 * vmax * np.cos(np.pi / 8)


def _shape_oracle(x0, XR, UR, Kv, F):
    """Independent statement of the force-limit shaping (README): per stage, the spring force
    f = K_v (p_r - p) clamped to +-F, p_r moved to p + K_v^-1 f, and on a clamped axis the
    reference velocity and acceleration set to zero."""
    m = len(F)
    XR, UR = XR.copy(), UR.copy()
    p = x0[m:2 * m]
    for k in range(XR.shape[0]):
        f = Kv @ (XR[k, m:2 * m] - p)
        cl = np.abs(f) > F
        if cl.any():
            f = np.clip(f, -F, F)
            XR[k, m:2 * m] = p + np.linalg.solve(Kv, f)
            XR[k, :m][cl] = 0.0
            UR[k][cl] = 0.0
    return XR, UR


@pytest.mark.parametrize("seed", range(20))
def test_force_limit_equals_mpic_on_the_shaped_reference(seed):
    """MPIC with force_max equals MPIC without it on the shaped reference (oracle above),
    for diagonal and full K_v, with and without other limits; flag FORCE_LIMIT set exactly
    when the shaping changed something."""
    rng = np.random.default_rng(seed)
    m, H = int(rng.integers(1, 4)), int(rng.integers(1, 8))
    full = seed % 2 == 1
    if full:
        def spd(lo, hi):
            Q, _ = np.linalg.qr(rng.normal(size=(m, m)))
            return Q @ np.diag(rng.uniform(lo, hi, m)) @ Q.T
        Mv, Dv, Kv = spd(1, 5), spd(20, 80), spd(50, 400)
    else:
        Mv, Dv, Kv = (np.diag(rng.uniform(a, b, m)) for a, b in ((1, 5), (20, 80), (50, 400)))
    imp = mpic.Impedance(Mv, Dv, Kv)
    F = rng.uniform(1, 20, m)
    lim_f, lim_0 = mpic.Limits(m), mpic.Limits(m)
    lim_f.force_max = F
    if seed % 4 >= 2:
        for L in (lim_f, lim_0):
            L.delta_u_min, L.delta_u_max = -0.3 * np.ones(m), 0.3 * np.ones(m)
            L.velocity_max = 0.2 * np.ones(m)
    a = mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim_f)
    b = mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim_0)
    for _ in range(30):
        x0 = rng.normal(scale=0.05, size=3 * m)
        u_prev = rng.normal(scale=0.1, size=m)
        XR = rng.normal(scale=rng.choice([0.01, 0.2]), size=(H, 3 * m))
        UR = rng.normal(scale=0.5, size=(H, m))
        XRs, URs = _shape_oracle(x0, XR, UR, Kv, F)
        oa = a.update(x0, u_prev, XR, UR)
        ob = b.update(x0, u_prev, XRs, URs)
        assert np.allclose(oa.u, ob.u, atol=1e-9, rtol=0)
        changed = not (np.array_equal(XRs, XR) and np.array_equal(URs, UR))
        assert bool(oa.flags & int(mpic.Flag.FORCE_LIMIT)) == changed
        if changed:   # the applied spring force on each stage is within the bound
            for k in range(H):
                assert np.all(np.abs(Kv @ (XRs[k, m:2 * m] - x0[m:2 * m])) <= F * (1 + 1e-12))
        a.reset(np.zeros(m))
        b.reset(np.zeros(m))


def test_force_limit_runaway_reference_approach_speed():
    """A reference far away (a jump): the spring force is held at F, so the tool approaches
    at about F / D_v instead of IC's K_v * distance / D_v."""
    dt = 0.002
    imp = mpic.Impedance([5.0], [77.5], [300.0])
    lim = mpic.Limits(1)
    lim.force_max = [10.0]
    ctrl = mpic.MPIC(imp, dt=dt, horizon=5, limits=lim)
    X, XR, S = closed_loop(ctrl, 1500, dt, lambda t: (np.array([0.0, 1.0, 0.0]), np.array([0.0])))
    assert np.abs(X[:, 0]).max() <= 10.0 / 77.5 * (1 + 1e-6)
    assert X[-1, 1] > 0.3                                   # it does approach the reference
    ic = mpic.ImpedanceController(imp)
    A, B = zoh(1, dt)
    x, vic = np.zeros(3), 0.0
    for k in range(1500):
        x = A @ x + B @ ic.update(x, [0.0, 1.0, 0.0], [0.0])
        vic = max(vic, x[0])
    assert vic > 5 * 10.0 / 77.5


def test_force_jump_is_rejected_then_accepted():
    imp = mpic.Impedance([5.0], [77.5], [300.0])
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=5, max_force_jump=50.0, force_jump_hold=2)
    ic = mpic.ImpedanceController(imp)
    ctrl.update([0, 0, 1.0], [0.0], [0, 0, 0], [0.0])
    out = ctrl.update([0, 0, 501.0], [0.0], [0, 0, 0], [0.0])  # spike of +500 N
    assert out.flags & int(mpic.Flag.FORCE_JUMP)
    assert out.u == pytest.approx(ic.update([0, 0, 1.0], [0, 0, 0], [0.0]), abs=1e-9)  # the old force is used
    ctrl.update([0, 0, 501.0], [0.0], [0, 0, 0], [0.0])
    out = ctrl.update([0, 0, 501.0], [0.0], [0, 0, 0], [0.0])  # persists: accepted after the hold
    assert not out.flags & int(mpic.Flag.FORCE_JUMP)


def test_stale_timestamps_brake():
    imp = mpic.Impedance([5.0], [77.5], [300.0])
    lim = mpic.Limits(1)
    lim.delta_u_min, lim.delta_u_max = -1.0, 1.0
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=5, limits=lim)
    x = np.array([0.1, 0.0, 0.0])  # moving at 0.1 m/s
    ref = np.array([0.1, 0.0, 0.0])
    out = ctrl.update(x, [0.0], ref, [0.0], t=1.000)
    assert out.status == mpic.Status.OPTIMAL
    out = ctrl.update(x, out.u, ref, [0.0], t=1.000)  # repeated timestamp: stale data
    assert out.status == mpic.Status.STALE_INPUT and out.flags & int(mpic.Flag.TIME_BACKWARDS)
    assert out.u[0] < 0  # brakes against the motion
    out = ctrl.update(x, out.u, ref, [0.0], t=0.990)  # backwards
    assert out.status == mpic.Status.STALE_INPUT
    out = ctrl.update(x, out.u, ref, [0.0], t=1.100)  # a 100 ms gap (> 5 dt)
    assert out.status == mpic.Status.STALE_INPUT and out.flags & int(mpic.Flag.TIME_GAP)
    out = ctrl.update(x, out.u, ref, [0.0], t=1.102)
    assert out.status == mpic.Status.OPTIMAL
    assert ctrl.status_counts()["stale_input"] == 3


def test_safety_row_validation():
    lim = mpic.Limits(2)
    with pytest.raises(ValueError, match=r"limits\.force_max\[1\]: must be > 0"):
        lim.force_max = [1.0, -1.0]
        mpic.MPIC(mpic.Impedance([1, 1], [1, 1], [1, 1]), limits=lim)
    lim = mpic.Limits(2)
    with pytest.raises(ValueError, match=r"limits\.velocity_direction_max: expected 2 entries"):
        lim.set_velocity_directions(np.eye(2), [1.0])
    with pytest.raises(ValueError, match=r"limits\.velocity_directions: expected 2 columns"):
        lim.set_velocity_directions(np.ones((1, 3)), [1.0])
    lim.set_velocity_directions(np.array([[0.0, 0.0]]), [1.0])
    with pytest.raises(ValueError, match=r"limits\.velocity_directions\[0\]: must be finite and nonzero"):
        mpic.MPIC(mpic.Impedance([1, 1], [1, 1], [1, 1]), limits=lim)
    with pytest.raises(ValueError, match=r"max_force_jump: must be > 0"):
        mpic.MPIC(mpic.Impedance([1], [1], [1]), max_force_jump=-1.0)
    with pytest.raises(ValueError, match=r"max_time_gap: must be >= 0"):
        mpic.MPIC(mpic.Impedance([1], [1], [1]), max_time_gap=-1.0)
