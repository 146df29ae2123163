"""A time budget does not raise the peak speed (issue: "the peak speed is within 5 % of the
unbudgeted peak"), on the closed loop of `mpic bench --scenario safety`: the ISO 10218
reduced-speed polytope, the force limit, the delta-u box +-0.1, H = 20, dt = 2 ms, 0.3 m sine per
axis at 0.5 Hz, a 40 N push at t = 1-1.3 s; diagonal and seeded random coupled SPD impedances.

The budget is counted in clock reads (`mpic.StepClock`, one tick per read, a read per solver
iteration), so every run is the same on any machine: 12 reads cut 10-30 % of the steps, 50 and
100 reads (a 50 and 100 us budget at 1 us per iteration) fewer.

Oracles, independent of the code under test:
* the polytope itself: the speed's largest face ratio d_j'v / v_max,j, from the simulated state;
* the unbudgeted controller's own loop (same impedance, same reference): its peak;
* a brute-force braking sequence (test_speed_first._braking_keeps): on every step from which
  one keeps every face, the budgeted loop's next speed keeps every face too."""
import numpy as np
import pytest

import mpic
from test_speed_first import DT, H, M, SCALES, _braking_keeps, _face_ratio, _impedance, _limits, _reference

STEPS = 3000


def _imp(seed):
    return mpic.Impedance(*SCALES) if seed is None else _impedance(seed)


def _run(seed, reads):
    """The loop; returns the peak face ratio, the peak translational speed [m/s], the cut count
    and the number of steps where braking existed but the next speed left a face."""
    lim = _limits()
    kw = {} if reads is None else dict(max_solve_time=reads * 1e-6, time_check_interval=1)
    ctrl = mpic.MPIC(_imp(seed), dt=DT, horizon=H, limits=lim, **kw)
    if reads is not None:
        ctrl.set_clock(mpic.StepClock(1e-6))
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(3 * M), np.zeros(M)
    peak = speed = 0.0
    broken = 0
    for k in range(STEPS):
        xr, ur = _reference(k * DT)
        x[12] = 40.0 if 500 <= k < 650 else 0.0
        out = ctrl.update(x, u, xr, ur)
        assert np.all(np.isfinite(out.u))
        x_next = A @ x + B @ out.u
        r = _face_ratio(lim, x_next[:M])
        if r > 1.0 + 1e-6 and _braking_keeps(lim, x[:M], u[:M]):
            broken += 1
        peak, speed = max(peak, r), max(speed, float(np.linalg.norm(x_next[:3])))
        u, x = out.u.copy(), x_next
    return peak, speed, ctrl.status_counts()["time_limit"], broken


@pytest.mark.parametrize("seed", [None, 0, 3, 6])  # None: the diagonal impedance
def test_budget_keeps_the_unbudgeted_peak(seed):
    p0, s0, c0, b0 = _run(seed, None)
    assert c0 == 0
    # the unbudgeted peak is within 5 % of the polytope's bound (a braking sequence exists from
    # the start at rest), and no face is left from a state that can brake
    assert p0 <= 1.05, p0
    assert b0 == 0, b0
    for reads in (12, 50, 100):
        p, s, cuts, broken = _run(seed, reads)
        print(f"seed {seed} reads {reads}: cuts {cuts}, peak ratio {p:.4f} (unbudgeted {p0:.4f}), "
              f"speed {s:.4f} m/s (unbudgeted {s0:.4f})")
        assert p <= 1.05 * p0, (reads, p, p0)
        assert s <= 1.05 * s0, (reads, s, s0)
        assert broken == 0, (reads, broken)
        if reads == 12:
            assert cuts > STEPS // 10, cuts  # the cut path is what is tested
