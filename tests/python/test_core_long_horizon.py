"""Long horizons: the warm-started, per-axis solution is the exact QP optimum (KKT, interior point)."""
import numpy as np
import pytest

import mpic
from oracles import clarabel_qp, zoh


def paper(H):
    imp = mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 31.6, 63.2, 63.2, 63.2], [300, 300, 50, 500, 500, 500])
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    lim.position_min[0] = -0.006
    lim.velocity_min[:2], lim.velocity_max[:2] = -0.02, 0.02
    lim.acceleration_min[1] = -0.4
    return mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim)


@pytest.mark.parametrize("H", [50, 100])
def test_long_horizon_kkt_and_interior_point(H):
    ctrl = paper(H)
    A, B = zoh(6, 0.002)
    x, u = np.zeros(18), np.zeros(6)
    zr18, zr6 = np.zeros(18), np.zeros(6)
    checked = 0
    for k in range(160):
        x[12:14] = 5.0 if k > 20 else 0.0  # the 5 N push
        out = ctrl.update(x, u, zr18, zr6)
        assert out.status in (mpic.Status.OPTIMAL, mpic.Status.SOFT_CONSTRAINTS_RELAXED)
        if k in (30, 90, 159):
            qp = ctrl.problem.qp(x, u, zr18, zr6)
            st, z, y, _ = mpic.solve_qp(qp["P"], qp["q"], qp["G"], qp["lb"], qp["ub"], qp["lbA"], qp["ubA"],
                                        max_iterations=10000)
            assert st == mpic.QpStatus.OPTIMAL
            n = z.size
            scale = max(1.0, np.abs(qp["q"]).max())
            kkt = np.abs(qp["P"] @ z + qp["q"] - y[:n] - qp["G"].T @ y[n:]).max()
            assert kkt <= 1e-9 * scale, kkt
            assert np.abs(out.du - z[: 6 * H]).max() <= 1e-8  # warm per-axis = cold coupled
            # an interior-point solver at tight tolerance on the same QP
            Gin = np.vstack([np.eye(n), -np.eye(n), qp["G"], -qp["G"]])
            hin = np.r_[qp["ub"], -qp["lb"], qp["ubA"], -qp["lbA"]]
            keep = np.isfinite(hin)
            zc, s = clarabel_qp(qp["P"], qp["q"], Gin[keep], hin[keep])
            assert s == "Solved"
            assert np.abs(zc[: 6 * H] - out.du).max() <= 1e-6
            checked += 1
        u = out.u
        x = A @ x + B @ u
    assert checked == 3
