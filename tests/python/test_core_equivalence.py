"""Unconstrained MPIC is impedance control (paper sec. III), and the condensed matrices are the rollout."""
import numpy as np
import pytest

import mpic
from oracles import ic_gain, ic_rollout, mpic_qp, prediction_matrices, random_spd, rollout, zoh


def random_case(rng):
    m = int(rng.choice([1, 2, 3, 6]))
    H = int(rng.choice([1, 2, 5, 20]))
    dt = float(np.exp(rng.uniform(np.log(5e-4), np.log(1e-2))))
    M = random_spd(rng, m, 0.5, 10.0)
    D = random_spd(rng, m, 5.0, 100.0)
    K = random_spd(rng, m, 10.0, 1000.0)
    x0 = rng.normal(size=3 * m) * np.r_[0.1 * np.ones(m), 0.05 * np.ones(m), 5 * np.ones(m)]
    x_ref = rng.normal(size=(H, 3 * m)) * 0.05
    x_ref[:, 2 * m:] = 0.0  # eq. 10: x^r = [ṗ_r; p_r; 0]
    u_ref = rng.normal(size=(H, m))
    u_prev = rng.normal(size=m)
    return m, H, dt, M, D, K, x0, x_ref, u_ref, u_prev


def test_zoh_matches_matrix_exponential():
    for m in (1, 3, 6):
        for dt in (5e-4, 2e-3, 1e-2):
            A, B = zoh(m, dt)
            dm = mpic.DiscreteModel(m, dt)
            assert np.abs(dm.A - A).max() < 1e-14
            assert np.abs(dm.B - B).max() < 1e-14


def test_gain_is_eq11():
    rng = np.random.default_rng(1)
    M, D, K = (random_spd(rng, 4, 1, 5) for _ in range(3))
    imp = mpic.Impedance(M, D, K)
    assert np.allclose(imp.gain, np.linalg.solve(M, np.hstack([D, K, np.eye(4)])), rtol=1e-13, atol=1e-13)
    assert not imp.is_diagonal
    assert mpic.Impedance([1, 2], [3, 4], [5, 6]).is_diagonal


def test_ic_is_eq6():
    rng = np.random.default_rng(2)
    m = 3
    M, D, K = (random_spd(rng, m, 1, 5) for _ in range(3))
    ic = mpic.ImpedanceController(mpic.Impedance(M, D, K))
    v, p, f = rng.normal(size=(3, m))
    vr, pr, ar = rng.normal(size=(3, m))
    u = ic.update(np.r_[v, p, f], np.r_[vr, pr, np.zeros(m)], ar)
    # eq. 6: u = p̈_r + M⁻¹(D(ṗ_r − ṗ) + K(p_r − p) − f_ext)
    expected = ar + np.linalg.solve(M, D @ (vr - v) + K @ (pr - p) - f)
    assert np.allclose(u, expected, rtol=1e-12, atol=1e-12)
    # and the impedance law eq. 5 holds for the resulting acceleration p̈ = u
    assert np.allclose(M @ (ar - u) + D @ (vr - v) + K @ (pr - p), f, atol=1e-10)


def test_unconstrained_mpic_equals_ic_1000_cases():
    rng = np.random.default_rng(12345)
    worst_first, worst_seq = 0.0, 0.0
    for _ in range(1000):
        m, H, dt, M, D, K, x0, x_ref, u_ref, u_prev = random_case(rng)
        imp = mpic.Impedance(M, D, K)
        ctrl = mpic.MPIC(imp, dt=dt, horizon=H)
        ic = mpic.ImpedanceController(imp)
        out = ctrl.update(x0, u_prev, x_ref, u_ref)
        assert out.status == mpic.Status.OPTIMAL
        u_ic = ic.update(x0, x_ref[0], u_ref[0])
        worst_first = max(worst_first, np.linalg.norm(out.u - u_ic) / max(1.0, np.linalg.norm(u_ic)))
        # whole plan against an IC rollout of the exact discrete model
        A, B = zoh(m, dt)
        du_ic = ic_rollout(A, B, ic_gain(M, D, K), x0, u_prev, x_ref, u_ref)
        worst_seq = max(worst_seq, np.linalg.norm(out.du - du_ic.reshape(-1)) / max(1.0, np.linalg.norm(du_ic)))
        # and eq. 24 itself, solved densely here: update() computes it as a rollout
        th = ctrl.problem.theta(x0, u_prev, x_ref, u_ref)
        assert np.allclose(ctrl.problem.unconstrained_gain @ th, out.du[:m], rtol=1e-8, atol=1e-8)
        du24 = -np.linalg.solve(ctrl.problem.Hess, ctrl.problem.F @ th)
        assert np.allclose(du24, out.du, rtol=1e-8, atol=1e-8 * max(1.0, np.abs(du24).max()))
    assert worst_first <= 1e-8, worst_first
    assert worst_seq <= 1e-8, worst_seq


def test_constant_reference_broadcast():
    rng = np.random.default_rng(3)
    imp = mpic.Impedance([2.0, 3.0], [20.0, 30.0], [100.0, 200.0])
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=4)
    x0, xr = rng.normal(size=4 * 0 + 6), rng.normal(size=6)
    xr[4:] = 0
    ur = rng.normal(size=2)
    a = ctrl.update(x0, np.zeros(2), xr, ur)
    b = ctrl.update(x0, np.zeros(2), np.tile(xr, (4, 1)), np.tile(ur, (4, 1)))
    assert np.array_equal(a.du, b.du)


def test_condensed_matrices_against_rollout():
    rng = np.random.default_rng(777)
    worst = 0.0
    for _ in range(200):
        m, H, dt, M, D, K, x0, x_ref, u_ref, u_prev = random_case(rng)
        ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H)
        pb = ctrl.problem
        A, B = zoh(m, dt)
        du = rng.normal(size=(H, m))
        xs, us = rollout(A, B, x0, u_prev, du)
        # stacked prediction x_0..x_H = Sx x0 + Su u_prev + Sdu Δu (eq. 20)
        pred = pb.Sx @ x0 + pb.Su @ u_prev + pb.Sdu @ du.reshape(-1)
        scale = max(1.0, np.abs(xs).max())
        worst = max(worst, np.abs(pred - xs.reshape(-1)).max() / scale)
        assert np.allclose(pb.T @ du.reshape(-1) + np.tile(u_prev, H), us.reshape(-1), atol=1e-12)
        # 𝓗 and 𝓕θ (eq. 22) against the cost built from rollouts
        P, q, *_ = mpic_qp(A, B, ic_gain(M, D, K), np.eye(m), H, x0, u_prev, x_ref, u_ref)
        th = pb.theta(x0, u_prev, x_ref, u_ref)
        assert np.allclose(pb.Hess, P, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(P).max()))
        assert np.allclose(pb.F @ th, q, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(q).max()))
        # the controller's own predicted states
        out = ctrl.update(x0, u_prev, x_ref, u_ref)
        xs2, _ = rollout(A, B, x0, u_prev, out.du.reshape(H, m))
        assert np.allclose(out.x_pred, xs2[1:], rtol=1e-10, atol=1e-10 * max(1.0, np.abs(xs2).max()))
    assert worst <= 1e-10, worst


def test_cost_is_zero_exactly_on_the_impedance_law():
    """eq. 15: J(Δu) = 0 for the IC plan, > 0 for any other plan."""
    rng = np.random.default_rng(5)
    m, H, dt = 3, 5, 0.002
    M, D, K = (random_spd(rng, m, lo, hi) for lo, hi in ((1, 5), (10, 50), (100, 500)))
    A, B = zoh(m, dt)
    Kg = ic_gain(M, D, K)
    x0 = rng.normal(size=3 * m)
    x_ref = rng.normal(size=(H, 3 * m))
    x_ref[:, 2 * m:] = 0
    u_ref, u_prev = rng.normal(size=(H, m)), rng.normal(size=m)
    P, q, c, *_ = mpic_qp(A, B, Kg, np.eye(m), H, x0, u_prev, x_ref, u_ref)
    const = 0.5 * c @ c

    def J(du):
        return 0.5 * du @ P @ du + q @ du + const

    du_ic = ic_rollout(A, B, Kg, x0, u_prev, x_ref, u_ref).reshape(-1)
    assert abs(J(du_ic)) < 1e-16 * max(1.0, const) + 1e-18 + 1e-12 * const
    for _ in range(10):
        assert J(du_ic + 1e-3 * rng.normal(size=du_ic.size)) > 0


def test_weight_does_not_change_unconstrained_solution():
    rng = np.random.default_rng(8)
    imp = mpic.Impedance(random_spd(rng, 3, 1, 4), random_spd(rng, 3, 10, 40), random_spd(rng, 3, 50, 300))
    x0 = rng.normal(size=9)
    xr = rng.normal(size=9)
    xr[6:] = 0
    a = mpic.MPIC(imp, dt=0.001, horizon=10).update(x0, np.zeros(3), xr, np.zeros(3))
    b = mpic.MPIC(imp, dt=0.001, horizon=10, weight=random_spd(rng, 3, 0.1, 10)).update(x0, np.zeros(3), xr, np.zeros(3))
    assert np.allclose(a.du, b.du, rtol=1e-8, atol=1e-10)


def test_unconstrained_point_is_minus_pinv_q():
    """problem.unconstrained_point (the rollout the built-in solver starts from) against the
    dense -P^-1 q of the QP it belongs to, with soft rows (slacks), weights and full impedances."""
    rng = np.random.default_rng(77)
    for _ in range(200):
        m, H, dt, M, D, K, x0, x_ref, u_ref, u_prev = random_case(rng)
        lim = mpic.Limits(m)
        lim.velocity_max[:] = 0.05
        lim.position_min[:] = -0.01
        w = np.diag(rng.uniform(0.5, 2.0, size=m)) if rng.uniform() < 0.5 else random_spd(rng, m, 0.5, 2.0)
        ctrl = mpic.MPIC(mpic.Impedance(M, D, K), dt=dt, horizon=H, limits=lim, weight=w, decouple=0)
        qp = ctrl.problem.qp(x0, u_prev, x_ref, u_ref)
        dense = -np.linalg.solve(qp["P"], qp["q"])
        z = ctrl.problem.unconstrained_point(x0, u_prev, x_ref, u_ref)
        assert z.shape == dense.shape and ctrl.problem.n_slack > 0
        assert np.allclose(z, dense, rtol=1e-8, atol=1e-8 * max(1.0, np.abs(dense).max()))
