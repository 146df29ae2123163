"""What ``pip install mpic`` without extras must do (issue: core-only install), run as a script in
such an environment, or with ``--block`` in a full one, where it hides every module of an extra:

    python core_only_check.py URDF [--block]

It builds an MPIC and an ArmController from the core alone, checks one update and one step against
the impedance law, and that no module of an extra was imported.  Prints "core only: ok"."""
from __future__ import annotations

import sys

EXTRA_MODULES = ("mujoco", "scipy", "matplotlib", "yaml", "pydantic", "pandas", "pyarrow", "mcap",
                 "tqdm", "imageio_ffmpeg", "pylibfranka", "pinocchio", "ray", "dask", "daqp", "osqp",
                 "proxsuite", "piqp", "clarabel")


class _Block:
    """A meta-path finder that makes the extras' modules unimportable."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in EXTRA_MODULES:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None


def main(urdf: str) -> None:
    import numpy as np

    import mpic
    from mpic import controllers, paper, references, safety, schedules  # noqa: F401 - the core layers

    imp = paper.impedance()
    rng = np.random.default_rng(3)
    x0 = np.r_[rng.normal(0, 0.01, 12), rng.normal(0, 1.0, 6)]
    xr = np.zeros(18)
    ur = np.zeros(6)
    # unconstrained, MPIC is IC (eq. 6 = the minimiser of eq. 23 without rows)
    mp = mpic.MPIC(imp, dt=paper.DT, horizon=paper.HORIZON)
    out = mp.update(x0, np.zeros(6), np.tile(xr, (paper.HORIZON, 1)), np.tile(ur, (paper.HORIZON, 1)))
    u_ic = mpic.ImpedanceController(imp).update(x0, xr, ur)
    assert out.status == mpic.Status.OPTIMAL, out.status
    M, D, K = (np.asarray(v) for v in (paper.MASS, paper.DAMPING, paper.STIFFNESS))
    u_law = (D * (xr[:6] - x0[:6]) + K * (xr[6:12] - x0[6:12]) - x0[12:]) / M   # eq. 5 solved for p_ddot
    assert np.allclose(u_ic, u_law, atol=1e-9) and np.allclose(out.u, u_law, atol=1e-7), (out.u, u_law)

    arm = mpic.ArmModel(urdf, "tool0", [])
    ctl = mpic.ArmController(arm, imp, dt=paper.DT,
                             controller=mpic.MPIC(imp, dt=paper.DT, horizon=paper.HORIZON,
                                                  limits=paper.limits()))
    q = np.full(arm.dof, 0.3)
    dq = np.zeros(arm.dof)
    p, _ = ctl.task_state(q, dq)
    H = ctl.horizon
    res = ctl.step(0.0, q, dq, np.zeros(6), np.tile(p, (H, 1)), np.zeros((H, 6)), np.zeros((H, 6)))
    assert np.all(np.isfinite(res.tau)) and res.tau.shape == (arm.dof,), res.tau
    assert mpic.status_name(res.status) == "optimal", mpic.status_name(res.status)
    # at rest on the reference, the torque is the gravity of the model (eq. 1 with nu = 0, f = 0)
    g = ctl.last_dynamics()["nle"]                  # C dq + G = G at dq = 0
    assert np.allclose(res.tau, g, atol=1e-6 * max(1.0, np.abs(g).max())), (res.tau, g)
    loaded = sorted(m for m in sys.modules if m.split(".")[0] in EXTRA_MODULES)
    assert not loaded, f"the core imported modules of extras: {loaded}"
    print("core only: ok")


if __name__ == "__main__":
    if "--block" in sys.argv:
        sys.meta_path.insert(0, _Block())
    main(sys.argv[1])
