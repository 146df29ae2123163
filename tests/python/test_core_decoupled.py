"""The per-axis split gives the coupled solution (the QP separates exactly for diagonal data)."""
import numpy as np

import mpic
from oracles import zoh


def paper_limits(soft=True):
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    lim.position_min[0] = -0.006
    lim.velocity_max[:2] = 0.02
    lim.velocity_min[:2] = -0.02
    lim.acceleration_min[1] = -0.4
    lim.soft_position = lim.soft_velocity = soft
    return lim


def test_decoupled_equals_coupled_in_closed_loop():
    imp = mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 31.6, 63.2, 63.2, 63.2], [300, 300, 50, 500, 500, 500])
    for H, soft in ((5, True), (20, False), (50, True)):
        a = mpic.MPIC(imp, dt=0.002, horizon=H, limits=paper_limits(soft))
        b = mpic.MPIC(imp, dt=0.002, horizon=H, limits=paper_limits(soft), decouple=0)
        assert a.decoupled and not b.decoupled
        A, B = zoh(6, 0.002)
        x, u = np.zeros(18), np.zeros(6)
        worst = 0.0
        for k in range(600):
            x[12:14] = [5.0, 5.0] if k > 50 else [0.0, 0.0]  # a 5 N push in x and y
            oa = a.update(x, u, np.zeros(18), np.zeros(6))
            ob = b.update(x, u, np.zeros(18), np.zeros(6))
            assert oa.status == ob.status
            worst = max(worst, np.abs(oa.u - ob.u).max(), np.abs(oa.du - ob.du).max(),
                        np.abs(oa.x_pred - ob.x_pred).max(), np.abs(oa.slack_variables - ob.slack_variables).max(initial=0.0))
            u = oa.u
            x = A @ x + B @ u
        assert worst <= 1e-9, (H, worst)


def test_coupled_data_is_not_split():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    K = q @ np.diag([100.0, 200.0, 300.0]) @ q.T
    ctrl = mpic.MPIC(mpic.Impedance(np.eye(3), 20 * np.eye(3), K), limits=mpic.Limits(3))
    assert not ctrl.decoupled
    import pytest

    with pytest.raises(ValueError, match="decouple: the problem does not split"):
        mpic.MPIC(mpic.Impedance(np.eye(3), 20 * np.eye(3), K), decouple=1)


def test_decoupled_equals_coupled_random_references():
    """Seeded random closed loops with reference steps on every axis: the axes with only the
    du box (no rows) hit the box and leave it again, the others meet their rows; the split path
    follows the coupled solution throughout."""
    rng = np.random.default_rng(11)
    for trial in range(6):
        H = int(rng.choice([3, 5, 8]))
        M = rng.uniform(1.0, 6.0, 6)
        K = rng.uniform(50.0, 600.0, 6)
        D = 2.0 * rng.uniform(0.5, 1.2, 6) * np.sqrt(M * K)
        imp = mpic.Impedance(M, D, K)
        lim = mpic.Limits(6)
        lim.delta_u_min, lim.delta_u_max = -0.05, 0.05
        lim.velocity_max[0], lim.velocity_min[0] = 0.03, -0.03
        lim.position_min[1] = -0.01
        lim.acceleration_min[2] = -0.3
        a = mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim)
        b = mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim, decouple=0)
        assert a.decoupled and not b.decoupled
        A, B = zoh(6, 0.002)
        x, u = np.zeros(18), np.zeros(6)
        xr = np.zeros(18)
        worst, at_box, inside = 0.0, 0, 0
        for k in range(400):
            if k % 60 == 0:
                xr[6:12] = rng.uniform(-0.01, 0.01, 6)   # reference position steps on every axis
            oa = a.update(x, u, xr, np.zeros(6))
            ob = b.update(x, u, xr, np.zeros(6))
            assert oa.status == ob.status
            worst = max(worst, np.abs(oa.u - ob.u).max(), np.abs(oa.du - ob.du).max(),
                        np.abs(oa.x_pred - ob.x_pred).max())
            du0 = np.abs(oa.du[3:6])                   # box-only axes (no rows): 3, 4, 5
            at_box += int((du0 > 0.05 - 1e-12).sum())
            inside += int((du0 < 0.05 - 1e-6).sum())
            u = oa.u
            x = A @ x + B @ u
        assert worst <= 1e-8, (trial, worst)
        assert at_box > 20 and inside > 20, (trial, at_box, inside)   # both cases, (axis, step) pairs


def _polytope_limits(soft, plane="xyz", n_faces=12):
    from mpic.safety import reduced_speed_limits

    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    lim.acceleration_min[1] = -0.4
    lim.position_min[0] = -0.02
    reduced_speed_limits(6, n_faces=n_faces, plane=plane).apply(lim, force=False)
    lim.soft_position = lim.soft_velocity = soft
    return lim


def test_speed_polytope_groups_its_axes_and_equals_the_coupled_qp():
    """Diagonal impedance with the ISO 10218 speed polytope on x, y, z: the QP separates into the
    group {x, y, z} (the polytope's rows and its one slack) and rx, ry, rz alone. Seeded random
    closed loops with pushes and fast references drive the polytope, the position bound and the
    boxes; the grouped path follows the coupled solution (and its slacks) to 1e-9, also after the
    limits and the impedance change in place."""
    rng = np.random.default_rng(23)
    A, B = zoh(6, 0.002)
    for trial, (H, soft, plane) in enumerate(((5, True, "xyz"), (20, False, "xyz"), (12, True, "xy"),
                                             (8, False, "xy"))):
        M = rng.uniform(1.0, 6.0, 6)
        K = rng.uniform(50.0, 600.0, 6)
        D = 2.0 * rng.uniform(0.5, 1.2, 6) * np.sqrt(M * K)
        imp = mpic.Impedance(M, D, K)
        lim = _polytope_limits(soft, plane)
        a = mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim)
        b = mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim, decouple=0)
        assert a.decoupled and not b.decoupled
        x, u = np.zeros(18), np.zeros(6)
        xr = np.zeros(18)
        worst, on_polytope = 0.0, 0
        dirs = np.asarray(lim.velocity_directions)
        vmax = np.asarray(lim.velocity_direction_max)
        for k in range(500):
            if k % 70 == 0:
                xr[6:12] = rng.uniform(-0.08, 0.08, 6)      # steps far beyond the speed bound
            if k == 250:                                    # in place: new bounds and impedance
                lim2 = _polytope_limits(soft, plane)
                lim2.set_velocity_directions(dirs, 0.8 * vmax)
                lim2.delta_u_min, lim2.delta_u_max = -0.07, 0.07
                a.set_limits(lim2)
                b.set_limits(lim2)
                imp2 = mpic.Impedance(M * 1.3, D * 0.9, K * 1.1)
                a.set_impedance(imp2)
                b.set_impedance(imp2)
                vmax = 0.8 * vmax
            x[12:15] = [20.0, -15.0, 0.0] if 150 < k < 200 else 0.0   # a push
            oa = a.update(x, u, xr, np.zeros(6))
            ob = b.update(x, u, xr, np.zeros(6))
            assert oa.status == ob.status, (trial, k, oa.status, ob.status)
            worst = max(worst, np.abs(oa.u - ob.u).max(), np.abs(oa.du - ob.du).max(),
                        np.abs(oa.x_pred - ob.x_pred).max(),
                        np.abs(oa.slack_variables - ob.slack_variables).max(initial=0.0))
            v1 = (A @ x + B @ oa.u)[:6]
            on_polytope += int(np.any(dirs @ v1 > vmax - 1e-6))
            u = oa.u
            x = A @ x + B @ u
        assert a.decoupled, trial                           # the in-place changes kept the groups
        # 1e-8 (2e-9 measured, trial 2): with the speed rows first (theory 8.1) each QP weighs the
        # speed slack by its own w1' (its own gradient bound, ~1e6-1e7), and a soft solve cancels
        # magnitudes of w1'/w2 in the slack
        assert worst <= 1e-8, (trial, worst)
        assert on_polytope > 20, (trial, on_polytope)       # the polytope was active


def test_polytope_on_every_axis_or_a_coupled_impedance_does_not_split():
    lim = mpic.Limits(3)
    lim.set_velocity_directions(np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]]), np.array([0.2, 0.2]))
    imp = mpic.Impedance([1, 1, 1], [20, 20, 20], [100, 100, 100])
    assert not mpic.MPIC(imp, limits=lim).decoupled
    import pytest

    with pytest.raises(ValueError, match="decouple: the problem does not split"):
        mpic.MPIC(imp, limits=lim, decouple=1)
    lim.set_velocity_directions(np.array([[1.0, 1.0, 0.0]]), np.array([0.2]))
    assert mpic.MPIC(imp, limits=lim).decoupled             # {x, y} and z
