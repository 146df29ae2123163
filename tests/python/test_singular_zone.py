"""The singular zone of the arm step (docs/safety-edges.md, "The singular zone"): the step's
sigma_min estimate against an SVD of the same J, with the nullspace posture on and off, and the
singular zone's least squares bounded by construction (|nu_i| <= A_s, hence
|tau - tau_prev| <= 2 A_s ||M||_inf at a still state), on seeded states at and near singular
poses of the iiwa 14, with the estimate forced to 0 relative to its threshold."""
from __future__ import annotations

import numpy as np
import pytest

import mpic
from mpic.assets import IIWA14_XML

DT = 0.002
IMP = ([5, 5, 5, 2, 2, 2], [77.5, 77.5, 77.5, 63.2, 63.2, 63.2], [300, 300, 300, 500, 500, 500])


def controller(posture: bool, **kw):
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    c = mpic.ArmController(arm, mpic.Impedance(*IMP), dt=DT, collision_detection=False,
                           mismatch_detection=False, **kw)
    if posture:
        c.posture = (None, np.full(7, 20.0), np.full(7, 2.0))
    return arm, c


def step(c, q, dq, u):
    z = np.zeros(6)
    return c.step(None, q, dq, z, z, z, z, u=np.asarray(u, float))


def singular_states(arm, rng, count):
    """Stretched arm (joints 2, 4, 6 near 0), wrist singularity (joint 6 near 0: axes 5 and 7
    aligned), and random states, each with a small random offset."""
    lo, hi = arm.position_lower, arm.position_upper
    out = []
    for k in range(count):
        kind = k % 3
        q = lo + (hi - lo) * rng.uniform(0.25, 0.75, 7)
        if kind == 0:
            q[[1, 3, 5]] = rng.normal(0.0, 0.03, 3)
        elif kind == 1:
            q[5] = rng.normal(0.0, 0.02)
        q = np.clip(q, lo + 0.1, hi - 0.1)
        out.append(q)
    return out


@pytest.mark.parametrize("posture", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_sigma_estimate_is_sigma_min_of_J(posture, seed):
    # the estimate is inverse iteration on the factor of J J^T (+ lambda^2 I), warm-started from
    # the last tick: from above on every tick, and converged after ticks at the same state
    rng = np.random.default_rng(3000 + seed)
    arm, c = controller(posture)
    for q in singular_states(arm, rng, 6):
        dq = np.zeros(7)
        u = rng.normal(size=6) * 0.1
        first = step(c, q, dq, u).min_singular_value
        J = c.last_dynamics()["J"]
        sigma = np.linalg.svd(J, compute_uv=False).min()
        assert first >= sigma - 1e-9, (first, sigma)
        for _ in range(40):
            out = step(c, q, dq, u)
        assert out.flags & int(mpic.ArmFlag.BRAKE) == 0
        np.testing.assert_allclose(c.last_dynamics()["J"], J, atol=1e-12)   # the same J
        assert out.min_singular_value >= sigma - 1e-9
        # the documented accuracy: sigma_est^2 + lambda^2 is the Rayleigh-type bound 1/mu of
        # (J J^T + lambda^2 I)^-1, from above, converged here to 1e-4 of sigma_min^2 + lambda^2
        lam2 = c.settings.pinv_damping ** 2 * max(0.0, 1 - np.sqrt(max(np.linalg.det(J @ J.T), 0)) / c.settings.pinv_threshold) ** 2
        err = out.min_singular_value ** 2 - sigma ** 2
        assert -1e-12 <= err <= 1e-4 * (sigma ** 2 + lam2), (posture, q, sigma, out.min_singular_value)
        if sigma ** 2 > 100 * lam2:
            assert out.min_singular_value == pytest.approx(sigma, rel=1e-4), (posture, q, sigma)


def test_sigma_estimate_does_not_depend_on_the_posture():
    rng = np.random.default_rng(77)
    _, c0 = controller(False)
    arm, c1 = controller(True)
    for q in singular_states(arm, rng, 9):
        dq = rng.uniform(-0.05, 0.05, 7)
        u = rng.normal(size=6) * 0.1
        assert step(c0, q, dq, u).min_singular_value == step(c1, q, dq, u).min_singular_value


@pytest.mark.parametrize("posture", [False, True])
@pytest.mark.parametrize("threshold", [None, 1e3])   # 1e3: sigma / threshold ~ 0, the estimate "forced to 0"
@pytest.mark.parametrize("seed", range(3))
def test_singular_zone_is_bounded(posture, threshold, seed):
    rng = np.random.default_rng(4000 + seed)
    kw = {} if threshold is None else {"singular_value_threshold": threshold}
    arm, c = controller(posture, **kw)
    A = c.settings.singular_acceleration
    worst_nu = worst_dtau = 0.0
    zone = 0
    for q in singular_states(arm, rng, 6):
        dq = np.zeros(7)     # almost still: the case of the spike
        prev = None
        for k in range(8):
            u = rng.normal(size=6) * 40.0        # large task accelerations, changing every tick
            out = step(c, q, dq, u)
            assert np.all(np.isfinite(out.nu)) and np.all(np.isfinite(out.tau))
            if out.min_singular_value >= c.settings.singular_value_threshold:
                prev = None
                continue
            zone += 1
            M = c.last_dynamics()["M"]
            assert np.abs(out.nu).max() <= A * (1 + 1e-12), out.nu
            worst_nu = max(worst_nu, np.abs(out.nu).max())
            if prev is not None:
                # the same (q, dq): tau - tau_prev = M (nu - nu_prev), |nu_i| <= A_s each tick
                bound = 2.0 * A * np.abs(M).sum(axis=1)
                dtau = np.abs(out.tau - prev.tau)
                assert np.all(dtau <= bound + 1e-9), (dtau, bound)
                np.testing.assert_allclose(out.tau - prev.tau, M @ (out.nu - prev.nu), atol=1e-8)
                worst_dtau = max(worst_dtau, dtau.max())
            prev = out
    assert zone > 0, "the cases must reach the singular zone"
    print(f"\nsingular zone ticks {zone}: max |nu| {worst_nu:.2f} rad/s^2 (A_s {A}), max |dtau| {worst_dtau:.1f} N m")


def test_singular_acceleration_is_validated():
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    with pytest.raises(ValueError, match="singular_acceleration"):
        mpic.ArmController(arm, mpic.Impedance(*IMP), dt=DT, singular_acceleration=5.0)
