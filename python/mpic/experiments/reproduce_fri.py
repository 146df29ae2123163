"""The paper's case 2 over FRI: ``mpic reproduce --case position --over-fri [--quick]``.

The experiment of ``mpic reproduce --case position`` (p_x >= -6 mm in the task frame, the same
path, table, bar, impedance, du box and horizon) with the plant behind KUKA FRI: for IC and
for MPIC, an ``mpic fri-sim`` robot (another process, real-time paced, 2 ms send period, the
table scene of the simulation, its F/T sensor served over ATI RDT) and the iiwa driver
(:class:`mpic.drivers.iiwa.IiwaDriver`: FRI 2.7 over loopback UDP, the wrench from the RDT
client).  The driver works in the robot's base frame: the reference is the simulation's path
shifted by the task frame's origin, the bound p_x >= origin_x - 6 mm, and the log's p_x is taken
back to the task frame for the check.  Acceptance as in simulation: MPIC holds the bound within
the case's tolerance (0.5 mm), IC (without the bound) goes past it.

Outputs: ``DIR/position/ic_fri.csv``, ``DIR/position/mpic_fri.csv`` (the driver's logs) and
``DIR/position/fri_summary.json``.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mpic import paper
from mpic.experiments import reproduce as R
from mpic.references import Reference

__all__ = ["run_position_over_fri"]

FT_COUNTS = (1e6, 1e6)       # the simulated box's counts per N and per N m


class _Shifted(Reference):
    """A reference translated by a constant offset (task frame -> robot base frame)."""

    def __init__(self, ref: Reference, offset):
        self.ref, self.offset = ref, np.asarray(offset, float).reshape(6)

    def sample(self, t):
        P, V, A = self.ref.sample(t)
        return np.asarray(P) + self.offset, V, A


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _robot_side(port: int, ft_port: int, duration: float, rt: int) -> int:
    """The child process: mpic fri-sim's FriSim on the simulation's table scene."""
    from mpic.sim.fri_sim import FriSim
    sim = FriSim(client=("127.0.0.1", port), bind=("127.0.0.1", 0), duration=duration, ft_port=ft_port,
                 ft_counts=FT_COUNTS, model=R.build_spec(), rt_priority=rt)
    st = sim.run()
    return 0 if not st.stop else 1


def run_position_over_fri(out: Path, quick: bool = False, rt: int | None = None, say=print) -> dict:
    """IC and MPIC of case 2 over FRI (see the module docstring); the summary dict."""
    import mpic
    from mpic.drivers.iiwa import IiwaDriver
    from mpic.drivers.rdt import RdtClient
    from mpic.sim.scene import task_frame
    if rt is None:
        rt = 20 if hasattr(os, "geteuid") and os.geteuid() == 0 else 0
    case = R.CASES["position"]
    bound = case.bounds[0]
    path = R.QUICK_PATH if quick else R.PATH
    origin = task_frame(R.build_model())
    off = np.r_[origin, 0.0, 0.0, 0.0]
    d = Path(out) / case.name
    d.mkdir(parents=True, exist_ok=True)
    res = {"title": case.title + " (over FRI: mpic fri-sim, FRI 2.7, loopback UDP, F/T over RDT)",
           "bound": bound.describe(), "task_origin_m": origin.tolist(), "duration_s": path.duration, "runs": {}}
    for name in ("ic", "mpic"):
        port, ft_port = _free_port(), _free_port()
        sim_time = path.duration + 2.5          # monitoring and the start of commanding first
        child = subprocess.Popen([sys.executable, "-m", "mpic.experiments.reproduce_fri", "--robot-side", str(port),
                                  str(ft_port), str(sim_time), str(rt)],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            if name == "ic":
                controller = "ic"
            else:
                def controller(dt):
                    L = R.make_limits(case)
                    pmin = np.array(L.position_min, float)
                    pmin[0] += origin[0]                  # the bound in the base frame
                    L.position_min = pmin
                    return mpic.MPIC(paper.impedance(), dt=dt, horizon=R.HORIZON, limits=L)
            ft = RdtClient("127.0.0.1", ft_port, counts_per_force=FT_COUNTS[0], counts_per_torque=FT_COUNTS[1])
            drv = IiwaDriver(port, controller=controller, horizon=R.HORIZON,
                             reference=lambda p0: _Shifted(R.make_reference(p0 - off, path), off),
                             ft=ft, rt_priority=rt, log=lambda s: None, timeout=20.0)
            w = time.perf_counter()
            log, st = drv.run(path.duration, d / f"{name}_fri.csv")
            wall = time.perf_counter() - w
            ft.close()
        finally:
            try:
                sim_out, _ = child.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                child.kill()
                sim_out, _ = child.communicate()
        if st.exit_code != 0:
            raise RuntimeError(f"over FRI, {name}: the driver ended with exit {st.exit_code}: {st.end}; "
                               f"robot side: {sim_out.strip()[-400:]}")
        px = log["p_x"][: log.n] - origin[0]
        viol = float(max(0.0, bound.value - px.min()))
        c = np.asarray(st.compute)
        res["runs"][name] = {"min_p_x_m": float(px.min()), "violation_m": viol, "steps": int(log.n),
                             "wall_s": wall, "end": st.end,
                             "compute_us": {"median": float(np.median(c) * 1e6), "p99": float(np.percentile(c, 99) * 1e6),
                                            "max": float(c.max() * 1e6)},
                             "ft_fallback": st.quirks.get("ft_fallback", 0), "robot_side": sim_out.strip().splitlines()[-1:]}
        say(f"over FRI, {name:4s}: min p_x {px.min() * 1e3:+.2f} mm (bound {bound.value * 1e3:+.1f} mm, "
            f"violation {viol * 1e3:.2f} mm), {log.n} steps, {st.end}")
    tol = case.tolerance
    res["acceptance"] = {
        f"MPIC holds {bound.describe()} within {tol * 1e3:g} mm over FRI": res["runs"]["mpic"]["violation_m"] <= tol,
        "IC (no bound) goes past it over FRI": res["runs"]["ic"]["violation_m"] > tol,
    }
    (d / "fri_summary.json").write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--robot-side":
        sys.exit(_robot_side(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])))
    print("internal entry point: use mpic reproduce --case position --over-fri", file=sys.stderr)
    sys.exit(2)
