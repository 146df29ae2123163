"""The fallback command (clamped IC law, used when the QP hits its iteration cap, fails or the
input is invalid/stale) keeps the velocity bounds on the double integrator (eq. 4) by its
jerk-aware braking clamp: a physical invariant checked on seeded random cases."""
import numpy as np
import pytest

import mpic


def _case(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 4))
    imp = mpic.Impedance(rng.uniform(1, 5, m), rng.uniform(20, 80, m), rng.uniform(50, 400, m))
    lim = mpic.Limits(m)
    du = rng.uniform(0.05, 1.0)
    lim.delta_u_min[:], lim.delta_u_max[:] = -du, du
    vb = rng.uniform(0.05, 0.3, m)
    lim.velocity_max[:], lim.velocity_min[:] = vb, -vb
    return rng, m, imp, lim, vb


@pytest.mark.parametrize("seed", range(12))
def test_iteration_cap_fallback_keeps_velocity_box(seed):
    rng, m, imp, lim, vb = _case(seed)
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=5, limits=lim)
    ctrl.set_max_iterations(1)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * m), np.zeros(m)
    vr = rng.uniform(-2, 2, m)           # the reference runs away (its spring stretches)
    worst = 0.0
    for k in range(3000):
        if k == 1500:
            vr = -vr                      # and back: the other bound
        xr = np.zeros(3 * m)
        xr[:m], xr[m:2 * m] = vr, vr * k * 0.002
        out = ctrl.update(x, u, xr, np.zeros(m))
        u = np.asarray(out.u)
        assert np.all(np.isfinite(u))
        assert np.all(np.abs(np.asarray(out.du)[:m]) <= lim.delta_u_max[0] * (1 + 1e-12))
        x = A @ x + B @ u
        worst = max(worst, float(np.max(np.abs(x[:m]) / vb)))
    assert ctrl.status_counts()["iteration_limit"] > 2000   # the fallback did the work
    assert worst <= 1.0 + 1e-9, worst
    assert worst > 0.9                                     # and it is not needlessly slow


@pytest.mark.parametrize("seed", range(4))
def test_stale_input_brakes_within_velocity_box(seed):
    """Timestamps that do not advance: braking command (damping term), speed bounded."""
    rng, m, imp, lim, vb = _case(100 + seed)
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=5, limits=lim)
    A, B = ctrl.problem.A, ctrl.problem.B
    x = np.zeros(3 * m)
    x[:m] = vb * rng.uniform(-0.99, 0.99, m)
    u = rng.uniform(-2, 2, m)
    out = ctrl.update(x, u, np.zeros(3 * m), np.zeros(m), t=1.0)
    speed0 = np.abs(x[:m]).max()
    for k in range(2000):
        out = ctrl.update(x, u, np.zeros(3 * m), np.zeros(m), t=1.0)   # frozen clock
        assert out.status == mpic.Status.STALE_INPUT
        u = np.asarray(out.u)
        x = A @ x + B @ u
        assert np.all(np.abs(x[:m]) <= vb * (1 + 1e-9))
    assert np.abs(x[:m]).max() < 0.05 * speed0 + 1e-6      # it has stopped


@pytest.mark.parametrize("seed", range(6))
def test_fallback_brakes_a_speed_beyond_the_polytope(seed):
    """Started at 2-6 times the speed of a 12-face polytope (hard rows: every QP infeasible until
    the speed is back), with the reference running away, the fallback decelerates along the
    velocity: the speed never grows and ends inside the polytope. (Projecting onto the violated
    faces one after the other instead accelerated outwards: 1 m/s became 5 m/s.)"""
    from mpic.safety import reduced_speed_limits
    rng = np.random.default_rng(100 + seed)
    imp = mpic.Impedance([5.0] * 3 + [2.0] * 3, [77.5] * 3 + [63.2] * 3, [300.0] * 3 + [500.0] * 3)
    lim = mpic.Limits(6)
    d = rng.uniform(0.05, 0.5)
    lim.delta_u_min[:], lim.delta_u_max[:] = -d, d
    lim.acceleration_min[:], lim.acceleration_max[:] = -3.0, 3.0
    sl = reduced_speed_limits()
    sl.apply(lim, use_polytope=True)
    lim.soft_velocity = False
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=10, limits=lim)
    A, B = ctrl.problem.A, ctrl.problem.B
    v0 = rng.normal(size=3)
    v0 *= rng.uniform(2, 6) * sl.v_max / np.linalg.norm(v0)
    x, u = np.zeros(18), np.zeros(6)
    x[:3] = v0
    speed0, top = np.linalg.norm(v0), 0.0
    for k in range(1500):
        xr = np.zeros(18)
        xr[:3], xr[6:9] = v0, v0 * k * 0.002          # the reference keeps going
        out = ctrl.update(x, u, xr, np.zeros(6))
        u = np.asarray(out.u)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 3.0 + 1e-9)
        x = A @ x + B @ u
        top = max(top, float(np.linalg.norm(x[:3])))
    assert top <= speed0 * (1 + 1e-9), (top, speed0)
    assert np.all(sl.directions[:, :3] @ x[:3] <= sl.offsets + 1e-6)
