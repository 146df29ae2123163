"""mpic.safety: ISO/TS 15066 table values, the speed formula against hand-computed
numbers, the inscribed speed polytope, presets, and the validation messages."""
import math

import numpy as np
import pytest

import mpic
from mpic import safety
from mpic.safety import (BODY_REGIONS, ISO10218_REDUCED_SPEED, body_region, effective_robot_mass,
                         max_energy, max_speed, reduced_mass, reduced_speed_limits,
                         speed_limits_for, speed_polytope)

# ISO/TS 15066:2016 Table A.2 (quasi-static force [N]) and Table A.3 (k [N/mm], m_H [kg]),
# typed in here independently of the module
TABLE = {
    "skull_forehead": (130, 150, 4.4), "face": (65, 75, 4.4), "neck": (150, 50, 1.2),
    "back_shoulders": (210, 35, 40), "chest": (140, 25, 40), "abdomen": (110, 10, 40),
    "pelvis": (180, 25, 40), "upper_arm_elbow": (150, 30, 3), "lower_arm_wrist": (160, 40, 2),
    "hand_finger": (140, 75, 0.6), "thigh_knee": (220, 50, 75), "lower_leg": (130, 60, 75),
}


def test_table_values():
    assert set(BODY_REGIONS) == set(TABLE)
    for name, (F, k, mH) in TABLE.items():
        r = BODY_REGIONS[name]
        assert (r.quasi_static_force, r.spring_constant, r.effective_mass) == (F, k, mH), name
        assert r.k == k * 1000.0
        if r.transient_permitted:
            assert r.transient_force == 2 * F
        else:
            assert math.isnan(r.transient_force)
    assert not any(BODY_REGIONS[n].transient_permitted for n in ("skull_forehead", "face", "neck"))
    assert body_region("hand") is BODY_REGIONS["hand_finger"]
    assert body_region("Lower arm") is BODY_REGIONS["lower_arm_wrist"]
    assert body_region(BODY_REGIONS["chest"]) is BODY_REGIONS["chest"]


def test_formula_against_hand_computed_numbers():
    # robot: moving mass 25.61 kg, payload 1 kg -> m_R = 25.61/2 + 1 = 13.805 kg
    assert effective_robot_mass(25.61, 1.0) == pytest.approx(13.805)
    # hand: mu = 1 / (1/0.6 + 1/13.805) = 0.574999... ; by hand: 0.6*13.805/14.405
    mu_hand = 0.6 * 13.805 / 14.405
    assert mu_hand == pytest.approx(0.57501, abs=1e-5)
    assert reduced_mass(0.6, 13.805) == pytest.approx(mu_hand)
    # transient: F = 280 N, k = 75 N/mm = 75,000 N/m: v = 280 / sqrt(0.57501 * 75000)
    #   0.57501 * 75000 = 43125.8 ; sqrt = 207.668 ; 280 / 207.668 = 1.34831 m/s
    assert max_speed("hand", 25.61, payload=1.0) == pytest.approx(1.34831, rel=1e-4)
    # quasi-static: half of it
    assert max_speed("hand", 25.61, payload=1.0, transient=False) == pytest.approx(0.674155, rel=1e-4)
    # chest, no payload: m_R = 12.805, mu = 40*12.805/52.805 = 9.69984 kg,
    #   mu k = 9.69984 * 25000 = 242496 ; sqrt = 492.439 ; v = 280 / 492.439 = 0.568598 m/s
    assert max_speed("chest", 25.61) == pytest.approx(0.568598, rel=1e-4)
    # lower arm: mu = 2*12.805/14.805 = 1.72982, mu k = 69192.8, sqrt = 263.045, v = 320/263.045
    assert max_speed("lower_arm", 25.61) == pytest.approx(1.216522, rel=1e-4)
    # a robot that does not yield (m_R -> inf): mu = m_H
    assert reduced_mass(2.0, math.inf) == 2.0
    # energy E = F^2 / (2 k): hand transient 280^2 / 150000 = 0.522667 J
    assert max_energy("hand") == pytest.approx(0.522667, rel=1e-5)
    # the default robot mass is the iiwa 14 moving mass
    assert max_speed("chest") == max_speed("chest", safety.IIWA14_MOVING_MASS)


@pytest.mark.parametrize("n", range(8, 17))
def test_polytope_3d_inscribed(n):
    vmax = 0.4
    P = speed_polytope(vmax, n, 3)
    assert P.directions.shape == (n, 3) and P.offsets.shape == (n,)
    assert np.allclose(np.linalg.norm(P.directions, axis=1), 1.0)
    norms = np.linalg.norm(P.vertices, axis=1)
    assert norms.max() <= vmax * (1 + 1e-9)                  # inside the ball
    assert norms.max() == pytest.approx(vmax, rel=1e-9)      # and touching it
    # contains the ball of radius vmax cos(half angle): random directions on that sphere
    r_in = vmax * math.cos(P.half_angle)
    rng = np.random.default_rng(n)
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert P.contains(u * r_in * (1 - 1e-9)).all()
    # not too conservative: octahedron (8) has cos = 1/sqrt(3); 12+ faces >= 0.7
    assert math.cos(P.half_angle) >= (0.55 if n < 10 else 0.7)
    # every vertex is on the polytope boundary (tight on at least one face)
    assert np.all(np.isclose((P.vertices @ P.directions.T - P.offsets).max(axis=1), 0, atol=1e-9))


@pytest.mark.parametrize("n", [3, 8, 12, 16])
def test_polytope_2d(n):
    P = speed_polytope(0.25, n, dim=2)
    assert np.linalg.norm(P.vertices, axis=1).max() <= 0.25 * (1 + 1e-9)
    assert P.inradius == pytest.approx(0.25 * math.cos(math.pi / n))   # regular n-gon
    ang = np.linspace(0, 2 * np.pi, 1000)
    assert P.contains(0.25 * math.cos(math.pi / n) * (1 - 1e-9) * np.c_[np.cos(ang), np.sin(ang)]).all()


def test_presets():
    L = reduced_speed_limits()
    assert ISO10218_REDUCED_SPEED == 0.25 and L.v_max == 0.25
    assert L.directions.shape == (12, 6) and np.all(L.directions[:, 3:] == 0)
    assert np.allclose(L.box[:3], 0.25 / math.sqrt(3)) and np.all(np.isinf(L.box[3:]))
    L2 = reduced_speed_limits(plane="xy", n_faces=8)
    assert L2.directions.shape == (8, 6) and np.all(L2.directions[:, 2:] == 0)
    H = speed_limits_for("hand", payload=1.0)
    assert H.v_max == pytest.approx(max_speed("hand", payload=1.0))
    assert np.all(H.force_max[:3] == 140) and np.all(np.isinf(H.force_max[3:]))
    assert speed_limits_for("chest", safety_factor=2).v_max == pytest.approx(max_speed("chest") / 2)
    assert speed_limits_for("face", transient=False).v_max == pytest.approx(max_speed("face", transient=False))
    # into an mpic.Limits: polytope rows if the core has them, else the inscribed box
    lim = L.limits()
    if safety.core_supports_polytope():
        assert np.allclose(np.asarray(lim.velocity_direction_max), L.offsets)
        assert np.allclose(np.asarray(lim.force_max), L.force_max)
    else:
        assert np.allclose(np.asarray(lim.velocity_max)[:3], 0.25 / math.sqrt(3))
        assert np.allclose(np.asarray(lim.velocity_min)[:3], -0.25 / math.sqrt(3))
        assert np.all(np.isinf(np.asarray(lim.velocity_max)[3:]))
        assert "not applied" in L.applied["force_max"]
        with pytest.raises(ValueError, match="use_polytope=True"):
            L.limits(use_polytope=True)
    # an existing tighter bound is kept
    lim = mpic.Limits(6)
    lim.velocity_max[0] = 0.02
    L.apply(lim, use_polytope=False)
    assert lim.velocity_max[0] == 0.02 and lim.velocity_max[1] == pytest.approx(0.25 / math.sqrt(3))


def _speed_run(limits, steps=1500):
    """Peak task speed [m/s] of MPIC on the linearized model (double integrator, eq. 4)
    while the reference runs away at 1.26 m/s (its spring stretches without bound)."""
    imp = mpic.Impedance([5] * 3 + [2] * 3, [77.5, 77.5, 31.6, 63.2, 63.2, 63.2],
                         [300, 300, 50, 500, 500, 500])
    ctrl = mpic.MPIC(imp, dt=0.002, horizon=5, limits=limits)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(18), np.zeros(6)
    vmax = 0.0
    for k in range(steps):
        t = k * 0.002
        xr = np.zeros(18)
        xr[0:3] = [1.0, 0.7, -0.3]           # reference velocity [m/s]
        xr[6:9] = xr[0:3] * t
        out = ctrl.update(x, u, xr, np.zeros(6))
        u = np.asarray(out.u)
        assert np.all(np.isfinite(u))
        x = A @ x + B @ u
        vmax = max(vmax, np.linalg.norm(x[0:3]))
    return vmax


@pytest.mark.parametrize("poly, du", [(False, None), (False, 0.5), (True, None)])
def test_closed_loop_speed(poly, du):
    """The box (poly=False) or the polytope rows (poly=True, the core's
    velocity_directions) of the ISO 10218 preset bound the task speed."""
    if poly and not safety.core_supports_polytope():
        pytest.skip("this core has no Limits.velocity_directions")
    lim = reduced_speed_limits().limits(use_polytope=poly)
    if du is not None:
        lim.delta_u_min, lim.delta_u_max = -du, du
    vmax = _speed_run(lim)
    assert vmax <= ISO10218_REDUCED_SPEED * (1 + 1e-3)
    # not needlessly slow: at least the inscribed ball (polytope) / the cube's edge (box)
    assert vmax >= ISO10218_REDUCED_SPEED * (0.79 if poly else 1 / math.sqrt(3)) * 0.99


@pytest.mark.parametrize("du", [0.1, 0.5])
def test_closed_loop_speed_polytope_with_du_box(du):
    """Look-ahead rows also on the direction rows keep the polytope under a jerk box."""
    if not safety.core_supports_polytope():
        pytest.skip("this core has no Limits.velocity_directions")
    lim = reduced_speed_limits().limits(use_polytope=True)
    lim.delta_u_min, lim.delta_u_max = -du, du
    assert _speed_run(lim) <= ISO10218_REDUCED_SPEED * 1.01


@pytest.mark.parametrize("call, message", [
    (lambda: body_region("elbowz"), r"region='elbowz': unknown body region"),
    (lambda: body_region(3), r"region=3: expected a body-region name"),
    (lambda: effective_robot_mass(-1), r"M_robot_moving=-1: must be >= 0"),
    (lambda: effective_robot_mass(float("nan")), r"M_robot_moving=nan: is NaN"),
    (lambda: effective_robot_mass(10, payload=-0.5), r"payload=-0.5: must be >= 0"),
    (lambda: effective_robot_mass(0, 0), r"M/2 \+ m_L must be > 0"),
    (lambda: effective_robot_mass("heavy"), r"M_robot_moving='heavy': expected a number"),
    (lambda: reduced_mass(0, 5), r"m_H=0: must be > 0"),
    (lambda: reduced_mass(2, -5), r"m_R=-5: must be >= 0|m_R=-5: must be > 0"),
    (lambda: reduced_mass(2, float("-inf")), r"m_R=-inf: must be finite"),
    (lambda: max_speed("face"), r"region='face': ISO/TS 15066 gives no transient force"),
    (lambda: max_speed("hand", robot_mass=float("inf"), payload=float("inf")),
     r"payload=inf: must be finite"),
    (lambda: speed_polytope(0.0), r"v_max=0.0: must be > 0"),
    (lambda: speed_polytope(0.25, 7), r"n_faces=7: must be in \[8, 16\]"),
    (lambda: speed_polytope(0.25, 17, dim=2), r"n_faces=17: must be in \[3, 16\]"),
    (lambda: speed_polytope(0.25, 12.0), r"n_faces=12.0: expected an integer"),
    (lambda: speed_polytope(0.25, 12, dim=4), r"dim=4: must be in \[2, 3\]"),
    (lambda: speed_limits_for("hand", safety_factor=0.5), r"safety_factor=0.5: must be >= 1"),
    (lambda: speed_limits_for("hand", plane="xw"), r"plane='xw': expected one of"),
    (lambda: speed_limits_for("hand", m=2, plane="xyz"), r"plane='xyz': needs task dimension m > 2"),
    (lambda: speed_limits_for("hand", m=1), r"m=1: must be >= 2"),
    (lambda: reduced_speed_limits(force_max=-3), r"force_max=-3: must be > 0"),
    (lambda: reduced_speed_limits().apply(mpic.Limits(3)), r"limits.dim=3: these speed limits are for m=6"),
])
def test_validation_messages(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize("n_faces, dim", [(n, 3) for n in range(8, 17)] + [(n, 2) for n in (3, 5, 8, 16)])
def test_polytope_vertices_match_an_independent_halfspace_intersection(n_faces, dim):
    """The numpy vertex enumeration against scipy's HalfspaceIntersection (Qhull), as sets."""
    spatial = pytest.importorskip("scipy.spatial")
    P = safety.speed_polytope(0.25, n_faces, dim)
    ref = spatial.HalfspaceIntersection(np.hstack([P.directions, -P.offsets[:, None]]),
                                        np.zeros(dim)).intersections
    d = np.linalg.norm(ref[:, None, :] - P.vertices[None, :, :], axis=2)
    assert d.min(axis=1).max() < 1e-9 and d.min(axis=0).max() < 1e-9    # each in the other
    assert len(P.vertices) == len(np.unique(np.round(P.vertices, 9), axis=0))
