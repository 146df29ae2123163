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
