"""Every safety limit on (the closed loop of `mpic bench --scenario safety`): the speed polytope
of ISO 10218 reduced speed, the delta-u box and a 40 N push, with the diagonal and a coupled SPD
impedance at H = 20 and 50. Oracles: Clarabel (interior point, polished) on the very QPs of
the recorded closed-loop sequence, and the KKT conditions of the built-in solver's duals."""
import numpy as np
import pytest

import mpic
from mpic.experiments.bench import _safety_reference
from mpic.safety import reduced_speed_limits
from oracles import clarabel_qp, kkt_residual, random_spd

M_IMP = ([5.0, 5, 5, 2, 2, 2], [77.5, 77.5, 31.6, 63.2, 63.2, 63.2], [300.0, 300, 50, 500, 500, 500])


def _controller(coupled, H, dt=0.002, factorization=mpic.QpFactorization.NULL_SPACE):
    rng = np.random.default_rng(7)
    if coupled:
        imp = mpic.Impedance(random_spd(rng, 6, 2, 5), random_spd(rng, 6, 30, 80), random_spd(rng, 6, 50, 500))
    else:
        imp = mpic.Impedance(*M_IMP)
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    reduced_speed_limits().apply(lim, use_polytope=True)
    # the oracle is the w1-weighed soft QP (problem.qp): soft_speed_first off, so that the
    # controller solves that QP (speed rows first is tested in test_speed_first.py)
    return mpic.MPIC(imp, dt=dt, horizon=H, limits=lim, factorization=factorization, soft_speed_first=False)


def _as_inequalities(qp):
    """lb <= z <= ub, lbA <= G z <= ubA as Gin z <= hin (infinite sides dropped)."""
    n = qp["P"].shape[0]
    rows, rhs = [], []
    for A, lo, hi in ((np.eye(n), qp["lb"], qp["ub"]), (qp["G"], qp["lbA"], qp["ubA"])):
        for r in range(A.shape[0]):
            if np.isfinite(hi[r]):
                rows.append(A[r]), rhs.append(hi[r])
            if np.isfinite(lo[r]):
                rows.append(-A[r]), rhs.append(-lo[r])
    return np.array(rows), np.array(rhs)


FACTORIZATIONS = [mpic.QpFactorization.NULL_SPACE, mpic.QpFactorization.RANGE_SPACE]


@pytest.mark.parametrize("factorization", FACTORIZATIONS, ids=["null_space", "range_space"])
@pytest.mark.parametrize("coupled,H,steps", [
    (False, 20, 60), (True, 20, 60),
    pytest.param(False, 50, 25, marks=pytest.mark.slow), pytest.param(True, 50, 25, marks=pytest.mark.slow)])
def test_safety_sequence_matches_clarabel_and_kkt(coupled, H, steps, factorization):
    dt = 0.002
    ctrl = _controller(coupled, H, dt, factorization)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(18), np.zeros(6)
    worst_u = worst_kkt = 0.0
    active = 0
    for k in range(steps):
        t = 0.9 + k * dt                    # the push starts at t = 1 s inside the window
        xr, ur = _safety_reference(t, H, dt)
        x[12] = 40.0 if t >= 1.0 else 0.0
        out = ctrl.update(x, u, xr, ur)
        assert mpic.status_name(out.status) in ("optimal", "soft_constraints_relaxed")
        qp = ctrl.problem.qp(x, u, xr, ur)
        Gin, hin = _as_inequalities(qp)
        z, st = clarabel_qp(qp["P"], qp["q"], Gin, hin)
        assert st == "Solved", st
        worst_u = max(worst_u, float(np.abs((u + z[:6]) - out.u).max()))
        # KKT of the built-in solver on the same QP: stationarity, feasibility, complementarity
        st2, z2, y, _ = mpic.solve_qp(qp["P"], qp["q"], qp["G"], qp["lb"], qp["ub"], qp["lbA"], qp["ubA"],
                                      factorization=factorization)
        assert st2 == mpic.QpStatus.OPTIMAL
        worst_kkt = max(worst_kkt, kkt_residual(qp, z2, y))
        active += int(np.any(np.abs(y[z2.size:]) > 0))
        u = np.asarray(out.u).copy()
        x = A @ x + B @ u
    assert worst_kkt <= 1e-9, worst_kkt
    # the KKT conditions above are the exact check (a strictly convex QP: they make the solution
    # unique); the interior-point oracle reaches ~3e-7 on the coupled problems, where many
    # nearly parallel speed rows are active, and 1e-9 on the diagonal ones; with the speed rows'
    # look-ahead stages (theory 8.2, 312 rows at H = 20) 1.3e-5 on the coupled ones, where the
    # controller and the active-set solve above agree to 1e-12
    assert worst_u <= (5e-5 if coupled else 1e-8), worst_u
    assert active > steps // 2          # the speed rows really are active
