"""Online impedance (set_impedance / set_limits / request_impedance) and the energy tank.

Oracles: the impedance law itself (unconstrained MPIC = IC, eq. 6 / 24), a controller built
fresh with the new impedance (the QP is strictly convex: same solution whatever the warm
start), an independent QP solver, and the energy of the impedance's virtual mass-spring,
S = 1/2 e_dot' M_v e_dot + 1/2 e' K_v e, on the exact ZOH double integrator (eq. 13).
"""
from __future__ import annotations

import threading

import numpy as np
import pytest

import mpic

DT = 0.002


def rand_spd(rng, m, lo, hi):
    q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    return q @ np.diag(rng.uniform(lo, hi, m)) @ q.T


def random_impedance(rng, m, full):
    if full:
        return mpic.Impedance(rand_spd(rng, m, 1, 8), rand_spd(rng, m, 20, 90), rand_spd(rng, m, 50, 800))
    return mpic.Impedance(rng.uniform(1, 8, m), rng.uniform(20, 90, m), rng.uniform(50, 800, m))


def ref(rng, m):
    """x^r = [v_r; p_r; 0] (eq. 8: the reference has no force)."""
    return np.r_[rng.normal(size=2 * m), np.zeros(m)]


def ic_law(imp, x, xr, ur):
    """u = u_r + M_v^-1 (D_v (v_r - v) + K_v (p_r - p) - f)  (eq. 6), written out."""
    m = imp.dim
    assert not np.any(xr[2 * m:])
    v, p, f = x[:m], x[m:2 * m], x[2 * m:]
    return ur + np.linalg.solve(imp.mass, imp.damping @ (xr[:m] - v) + imp.stiffness @ (xr[m:2 * m] - p) - f)


def plant(x, u):
    """Exact ZOH double integrator (eq. 13), f_ext held."""
    m = u.size
    x = x.copy()
    x[m:2 * m] += DT * x[:m] + 0.5 * DT * DT * u
    x[:m] += DT * u
    return x


@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("horizon", [5, 20])
def test_unconstrained_mpic_equals_ic_with_the_new_impedance_from_the_first_update(full, horizon):
    rng = np.random.default_rng(100 + horizon + full)
    m = 6 if not full else 4
    ctrl = mpic.MPIC(random_impedance(rng, m, full), dt=DT, horizon=horizon)
    assert ctrl.decoupled == (not full)
    for trial in range(8):
        x, xr = rng.normal(size=3 * m), ref(rng, m)
        ur, up = rng.normal(size=m), rng.normal(size=m)
        ctrl.update(x, up, xr, ur)  # some state under the old impedance
        new = random_impedance(rng, m, full)
        ctrl.set_impedance(new)
        x, xr = rng.normal(size=3 * m), ref(rng, m)
        out = ctrl.update(x, up, xr, ur)
        assert np.abs(out.u - ic_law(new, x, xr, ur)).max() < 1e-9, trial
        np.testing.assert_array_equal(ctrl.impedance.stiffness, new.stiffness)


@pytest.mark.parametrize("full", [False, True])
def test_set_impedance_under_constraints_equals_a_fresh_controller_and_keeps_the_du_box(full):
    rng = np.random.default_rng(7 + full)
    m = 3
    lim = mpic.Limits(m)
    lim.delta_u_min, lim.delta_u_max = -0.1 * np.ones(m), 0.1 * np.ones(m)
    lim.velocity_max = 0.02 * np.ones(m)
    lim.position_max = 0.01 * np.ones(m)
    ctrl = mpic.MPIC(random_impedance(rng, m, full), dt=DT, horizon=8, limits=lim)
    x, u = np.zeros(3 * m), np.zeros(m)
    worst = 0.0
    for k in range(300):
        if k % 40 == 20:
            ctrl.set_impedance(random_impedance(rng, m, full))
        xr = np.r_[np.zeros(m), 0.04 * np.sin(0.02 * k + np.arange(m)), np.zeros(m)]
        out = ctrl.update(x, u, xr, np.zeros(m))
        fresh = mpic.MPIC(ctrl.impedance, dt=DT, horizon=8, limits=lim).update(x, u, xr, np.zeros(m))
        worst = max(worst, np.abs(out.u - fresh.u).max())
        assert np.all(np.abs(out.u - u) <= 0.1 + 1e-12)  # a change never jumps u past the box
        u = out.u
        x = plant(x, u)
    assert worst < 1e-9


def test_set_impedance_through_the_arguments_and_the_impedance_controller():
    rng = np.random.default_rng(3)
    new = random_impedance(rng, 6, True)
    ic = mpic.ImpedanceController(random_impedance(rng, 6, True))
    ic.set_impedance(new.mass, new.damping, new.stiffness)
    x, xr, ur = rng.normal(size=18), ref(rng, 6), rng.normal(size=6)
    assert np.abs(ic.update(x, xr, ur) - ic_law(new, x, xr, ur)).max() < 1e-9
    ctrl = mpic.MPIC(random_impedance(rng, 6, False), dt=DT)
    ctrl.set_impedance([2.0] * 6, [40.0] * 6, [400.0] * 6)  # vectors = diagonal
    np.testing.assert_array_equal(np.diag(ctrl.impedance.stiffness), [400.0] * 6)


def test_set_limits_changes_bound_values_in_place_and_matches_a_fresh_controller():
    rng = np.random.default_rng(4)
    imp = random_impedance(rng, 3, False)
    lim = mpic.Limits(3)
    lim.delta_u_min, lim.delta_u_max = -0.1 * np.ones(3), 0.1 * np.ones(3)
    lim.position_max = np.array([0.02, 0.02, 0.02])
    ctrl = mpic.MPIC(imp, dt=DT, horizon=10, limits=lim)
    x, u = np.zeros(9), np.zeros(3)
    xr = np.r_[np.zeros(3), 0.05 * np.ones(3), np.zeros(3)]
    tight = mpic.Limits(3)
    tight.delta_u_min, tight.delta_u_max = -0.05 * np.ones(3), 0.05 * np.ones(3)
    tight.position_max = np.array([0.005, 0.01, 0.015])
    for k in range(200):
        if k == 50:
            ctrl.set_limits(tight)
            np.testing.assert_array_equal(ctrl.limits.position_max, tight.position_max)
        out = ctrl.update(x, u, xr, np.zeros(3))
        fresh = mpic.MPIC(imp, dt=DT, horizon=10, limits=tight if k >= 50 else lim).update(x, u, xr, np.zeros(3))
        assert np.abs(out.u - fresh.u).max() < 1e-9, k
        u = out.u
        x = plant(x, u)


def test_bad_changes_are_rejected_with_the_parameter_named_and_the_old_ones_kept():
    rng = np.random.default_rng(5)
    imp = random_impedance(rng, 6, False)
    ctrl = mpic.MPIC(imp, dt=DT, limits=mpic.Limits(6))
    bad_k = np.diag([300.0, 300, -50, 500, 500, 500])
    with pytest.raises(ValueError, match="stiffness"):
        ctrl.set_impedance(imp.mass, imp.damping, bad_k)
    with pytest.raises(ValueError, match="mass"):
        ctrl.set_impedance(np.full(6, np.nan), imp.damping, imp.stiffness)
    with pytest.raises(ValueError, match="dimension"):
        ctrl.set_impedance(random_impedance(rng, 3, False))
    np.testing.assert_array_equal(ctrl.impedance.stiffness, imp.stiffness)
    with pytest.raises(ValueError, match=r"velocity_max\[0\]"):
        nan_lim = mpic.Limits(6)
        nan_lim.velocity_max = np.array([np.nan, 1, 1, 1, 1, 1])
        ctrl.set_limits(nan_lim)
    ic = mpic.ImpedanceController(imp)
    with pytest.raises(ValueError, match="damping"):
        ic.set_impedance(imp.mass, -imp.damping, imp.stiffness)
    np.testing.assert_array_equal(ic.impedance.damping, imp.damping)
    for args, name in [((1.0, 2.0, 5.0), "energy"), ((6.0, 0.0, 5.0), "energy"), ((1.0, -1.0, 5.0), "energy_min"),
                       ((1.0, 0.5, 0.2), "energy_max"), ((np.nan, 0.0, 5.0), "energy")]:
        with pytest.raises(ValueError, match=name):
            mpic.EnergyTank(*args)
    tank = mpic.EnergyTank(1.0, 0.1, 5.0, imp)
    with pytest.raises(ValueError, match="stiffness"):
        tank.step((imp.mass, imp.damping, bad_k), np.zeros(12), np.zeros(12), DT)
    np.testing.assert_array_equal(tank.applied.stiffness, imp.stiffness)
    with pytest.raises(ValueError, match="x"):
        tank.step(imp, np.zeros(5), np.zeros(5), DT)


def test_requests_from_another_thread_arrive_whole():
    """A thread requests 2,000 impedance changes (alternating) while this one updates: every
    command is the IC law of one of the two impedances (the unconstrained MPIC), never a mix."""
    rng = np.random.default_rng(6)
    a, b = random_impedance(rng, 3, True), random_impedance(rng, 3, True)
    ctrl = mpic.MPIC(a, dt=DT, horizon=5)
    done = threading.Event()

    def requester():
        for r in range(2000):
            ctrl.request_impedance(b if r % 2 == 0 else a)
        done.set()

    t = threading.Thread(target=requester)
    t.start()
    torn = updates = 0
    while not done.is_set() or ctrl.request_pending:
        x, xr, ur, up = rng.normal(size=9), ref(rng, 3), rng.normal(size=3), rng.normal(size=3)
        u = ctrl.update(x, up, xr, ur).u
        da = np.abs(u - ic_law(a, x, xr, ur)).max()
        db = np.abs(u - ic_law(b, x, xr, ur)).max()
        torn += not (min(da, db) < 1e-9)
        updates += 1
    t.join()
    assert torn == 0, f"{torn} of {updates}"
    assert ctrl.requests_applied >= 1
    np.testing.assert_array_equal(ctrl.impedance.stiffness, a.stiffness)  # the last request (r = 1999)


# ---------------------------------------------------------------- passivity (energy tank)
def pumped_run(*, tank=None, limits=None, seconds=20.0, k_low=100.0, k_high=130.0, mass=1.0, damping=0.3):
    """1-D double integrator at rest reference, no external force, e(0) = 1 cm. The stiffness
    pumps in phase with the motion at the resonance: it is raised where |e| peaks (the spring
    is stretched most: raising it there injects 1/2 dK e^2) and lowered where e crosses zero
    (which costs nothing), twice per period. Returns the stored energy S and the tank energy."""
    low = mpic.Impedance([mass], [damping], [k_low])
    high = mpic.Impedance([mass], [damping], [k_high])
    ctrl = mpic.MPIC(low, dt=DT, horizon=5, limits=limits)
    tk = mpic.EnergyTank(*tank, initial=low) if tank else None
    x, xr, u = np.array([0.0, 0.01, 0.0]), np.zeros(3), np.zeros(1)
    desired = applied = low
    prev = None
    S, T = [], []
    for _ in range(int(seconds / DT)):
        e, ed = -x[1], -x[0]
        if prev is not None:
            if ed != 0 and np.sign(ed) != np.sign(prev[1]):
                desired = high
            if np.sign(e) != np.sign(prev[0]):
                desired = low
        prev = (e, ed)
        new = tk.step(desired, x[:2], xr[:2], DT) if tk else desired
        if not np.array_equal(new.stiffness, applied.stiffness) or not np.array_equal(new.mass, applied.mass):
            ctrl.set_impedance(new)
            applied = new
        S.append(mpic.EnergyTank.stored_energy(applied, x, xr))
        T.append(tk.energy if tk else 0.0)
        u = ctrl.update(x, u, xr, np.zeros(1)).u
        x = plant(x, u)
    return np.array(S), np.array(T)


def test_without_the_tank_the_pumped_stiffness_grows_the_energy_tenfold():
    S, _ = pumped_run()
    assert S.max() >= 10 * S[0]
    assert S[-1] >= 10 * S[0]


def test_with_the_tank_stored_plus_tank_energy_never_exceeds_its_start():
    S, T = pumped_run(tank=(0.002, 0.0, 0.01))
    total = S + T
    assert total.max() <= 1.01 * total[0]
    assert S.max() <= 1.01 * total[0]  # the stored energy alone stays bounded
    assert T.min() >= -1e-9  # energy_min = 0, up to round-off


def test_with_mpic_under_the_paper_limits_and_the_tank_the_stored_energy_stays_below_1p5x():
    lim = mpic.Limits(1)
    lim.delta_u_min, lim.delta_u_max = np.array([-0.1]), np.array([0.1])  # the paper's box
    lim.acceleration_min = np.array([-0.4])
    S, T = pumped_run(tank=(0.002, 0.0, 0.01), limits=lim)
    assert S.max() <= 1.5 * S[0]
    S_free, _ = pumped_run(limits=lim)  # the same limits without the tank do not stop the pump
    assert S_free.max() >= 10 * S_free[0]


def test_tank_spends_exactly_the_injected_energy_and_interpolates_when_short():
    rng = np.random.default_rng(8)
    m = 3
    old, new = random_impedance(rng, m, True), random_impedance(rng, m, True)
    x, xr = rng.normal(size=2 * m) * 0.01, np.zeros(2 * m)
    e, ed = xr[m:] - x[m:], xr[:m] - x[:m]
    injected = 0.5 * e @ (new.stiffness - old.stiffness) @ e + 0.5 * ed @ (new.mass - old.mass) @ ed
    rich = mpic.EnergyTank(10.0, 0.0, np.inf, old)
    applied = rich.step(new, x, xr, DT)
    np.testing.assert_allclose(applied.stiffness, new.stiffness, atol=1e-12)
    assert rich.spent == pytest.approx(injected, rel=1e-12, abs=1e-15)
    if injected > 0:
        poor = mpic.EnergyTank(0.25 * injected, 0.0, np.inf, old)
        applied = poor.step(new, x, xr, DT)
        assert poor.limited and poor.fraction == pytest.approx(0.25, rel=1e-9)
        np.testing.assert_allclose(applied.stiffness, old.stiffness + 0.25 * (new.stiffness - old.stiffness),
                                   atol=1e-9)
        np.testing.assert_allclose(applied.damping, new.damping, atol=1e-12)  # damping: as desired


def test_tank_fill_tends_to_the_dissipated_power():
    """fill / dt -> e_dot' D_v e_dot as dt -> 0 (the tank's fill is the dissipated power)."""
    rng = np.random.default_rng(9)
    imp = random_impedance(rng, 3, True)
    x, xr = rng.normal(size=6) * 0.01, np.zeros(6)
    ed = -x[:3]
    power = ed @ imp.damping @ ed
    for dt in (1e-4, 1e-5):
        tank = mpic.EnergyTank(1.0, 0.0, np.inf, imp)
        tank.step(imp, x, xr, dt)
        assert tank.filled / dt == pytest.approx(power, rel=1e3 * dt)


@pytest.mark.parametrize("law", ["ic", "mpic"])
def test_arm_controller_set_impedance_reaches_the_impedance_law(law):
    """After ArmController.set_impedance, out.u is the IC law (eq. 6) of the new impedance on
    out.p, out.v (the MPIC unconstrained), from the next step on."""
    pytest.importorskip("pinocchio")
    from mpic.assets import IIWA14_XML

    rng = np.random.default_rng(10)
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    old, new = random_impedance(rng, 6, False), random_impedance(rng, 6, False)
    mp = mpic.MPIC(old, dt=DT, horizon=5) if law == "mpic" else None
    ctl = mpic.ArmController(arm, old, DT, controller=mp)
    q = np.array([0.1, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    for k in range(5):
        dq, f = rng.normal(0, 0.2, 7), rng.normal(0, 5, 6)
        pr, vr, ar = rng.normal(0, 0.05, 6), rng.normal(0, 0.05, 6), rng.normal(0, 0.2, 6)
        ctl.set_impedance(new if k % 2 == 0 else old)
        imp = new if k % 2 == 0 else old
        out = ctl.step(float("nan"), q, dq, f, pr, vr, ar)
        u_ic = ic_law(imp, np.r_[out.v, out.p, f], np.r_[vr, pr, np.zeros(6)], ar)
        assert np.abs(out.u - u_ic).max() < 1e-9, k
        np.testing.assert_array_equal(ctl.impedance.stiffness, imp.stiffness)
    with pytest.raises(ValueError, match="6-D"):
        ctl.set_impedance(random_impedance(rng, 3, False))


def test_structure_changes_build_anew_and_equal_a_fresh_controller():
    """A coupled impedance on a per-axis controller, and limits that add rows: set_impedance /
    set_limits build the new problem (allocating) and command what a fresh controller does."""
    rng = np.random.default_rng(11)
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    ctrl = mpic.MPIC(random_impedance(rng, 6, False), dt=DT, limits=lim)
    assert ctrl.decoupled
    full = random_impedance(rng, 6, True)
    ctrl.set_impedance(full)
    assert not ctrl.decoupled
    more = mpic.Limits(6)
    more.delta_u_min, more.delta_u_max = -0.1, 0.1
    more.position_max = np.full(6, 0.01)
    ctrl.set_limits(more)
    x, xr, up = rng.normal(size=18) * 0.01, ref(rng, 6) * 0.01, np.zeros(6)
    out = ctrl.update(x, up, xr, np.zeros(6))
    fresh = mpic.MPIC(full, dt=DT, limits=more).update(x, up, xr, np.zeros(6))
    assert np.abs(out.u - fresh.u).max() < 1e-9
    np.testing.assert_array_equal(ctrl.limits.position_max, more.position_max)
