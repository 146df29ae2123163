"""Contact and the Δu box: the figures of docs/theory.md 8.9 and of the README ("Contact and the
Δu box"), printed from scratch.

    python benchmarks/contact_feedthrough.py [--no-sim]

1. The task-space double integrator (eqs. 1-4 cancel the sampled contact force; the true force
   acts through the arm's inertia Λ = 3 kg for the sample's age) approaching a 4e5 N/m wall at
   0.1 m/s, reference 5 cm beyond it, the paper's impedance: the impact peak, the force at the
   end (eq. 5 at rest: K_v * 5 cm = 15 N) and its standard deviation over the last second, for
   IC and for MPIC with Δu boxes with and without force_feedthrough.
2. The simulated iiwa 14 of examples/iiwa14_table.yaml (the tool lowered onto the table at about
   3 cm/s, then across the bar): the peak contact force of IC, of MPIC with the file's
   force_feedthrough and with the paper's box, and with the Δu box as the only limit.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import mpic
from mpic import paper

DT, K_ENV, LAMBDA, V0, WALL = 0.002, 4e5, 3.0, 0.1, 0.01


def wall(law, T: float = 3.0) -> tuple:
    """(peak, final, std of the last second) of the wall force [N] under law(x, xr) -> u."""
    p, v, F = np.zeros(6), np.zeros(6), []
    for k in range(int(T / DT)):
        t = k * DT
        xr = np.zeros(18)
        xr[6] = min(V0 * t, WALL + 0.05)
        xr[0] = V0 if V0 * t < WALL + 0.05 else 0.0
        f = np.zeros(6)
        f[0] = K_ENV * (p[0] - WALL) if p[0] > WALL else 0.0
        u = law(np.r_[v, p, f], xr)
        h = DT / 20
        for _ in range(20):                    # the true force during the hold
            ft = K_ENV * (p[0] - WALL) if p[0] > WALL else 0.0
            a = u.copy()
            a[0] += (f[0] - ft) / LAMBDA
            v += h * a
            p += h * v
        F.append(f[0])
    F = np.asarray(F)
    return F.max(), F[-1], F[-int(1.0 / DT):].std()


def wall_table() -> None:
    imp = paper.impedance()
    ic = mpic.ImpedanceController(imp)
    rows = [("IC", wall(lambda x, xr: np.asarray(ic.update(x, xr, np.zeros(6)))))]
    for box in (1.0, 0.1):
        for ff in (False, True):
            lim = mpic.Limits(6)
            lim.delta_u_min, lim.delta_u_max = -box, box
            c = mpic.MPIC(imp, dt=DT, horizon=5, limits=lim, force_feedthrough=ff)
            state = {"u": np.zeros(6)}

            def law(x, xr, c=c, state=state):
                out = c.update(x, state["u"], np.tile(xr, (5, 1)), np.zeros((5, 6)))
                state["u"] = np.asarray(out.u)
                return state["u"]
            rows.append((f"MPIC, box ±{box:g}, " + ("force_feedthrough" if ff else "the paper's box"), wall(law)))
    print(f"wall: {K_ENV:.0e} N/m at {V0} m/s, the paper's impedance, H = 5, {1 / DT:.0f} Hz")
    print(f"{'controller':<44}{'peak [N]':>10}{'final [N]':>11}{'std, last s [N]':>17}")
    for name, (pk, fin, sd) in rows:
        print(f"{name:<44}{pk:10.1f}{fin:11.1f}{sd:17.2f}")


def sim_table() -> None:
    from mpic.tasks import load_task
    task = Path(__file__).resolve().parents[1] / "examples" / "iiwa14_table.yaml"
    cases = [("IC", {"controller.type": "ic"}),
             ("MPIC, force_feedthrough (the file)", {}),
             ("MPIC, the paper's box", {"controller.force_feedthrough": False}),
             ("MPIC, the Δu box alone, the paper's box",
              {"controller.force_feedthrough": False, "limits.velocity_min": None,
               "limits.velocity_max": None, "limits.force_max": None}),
             ("MPIC, the Δu box alone, force_feedthrough",
              {"limits.velocity_min": None, "limits.velocity_max": None, "limits.force_max": None})]
    print(f"\n{task.name} (9.5 s): the largest |f_xyz| of the run")
    print(f"{'controller':<44}{'peak [N]':>10}{'max |tau|/limit':>17}")
    for name, o in cases:
        t = load_task(task, o)
        sim = t.make_simulation()
        log = sim.run()
        F = np.linalg.norm(np.c_[log["f_x"], log["f_y"], log["f_z"]], axis=1)
        tau = np.column_stack([log[f"tau{i + 1}"] for i in range(sim.n)])
        ratio = float((np.abs(tau) / np.asarray(sim.robot.tau_max, float)).max())
        print(f"{name:<44}{F.max():10.1f}{ratio:17.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-sim", action="store_true", help="the wall only (no MuJoCo)")
    a = ap.parse_args(argv)
    wall_table()
    if not a.no_sim:
        sim_table()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
