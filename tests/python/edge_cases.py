"""The out-of-reach cases of the joint-limit rows (docs/safety-edges.md), with and without the
rows, measured on the simulated arm: peak task speed against the bound, closest approach of any
joint to its range (the simulator's range), where the tool stops and the messages.

    python tests/python/edge_cases.py            # the table, rows off and on, IC and MPIC

Under IC "rows on" also switches on the task speed filter (arm_controller.task_velocity_filter).
"""
from __future__ import annotations

import sys

import numpy as np

import mpic.tasks as C

BOUND = 0.15  # [m/s] per axis

CASES = {
    # a waypoint 0.5 m out in x and 0.45 m down, then one 0.9 m out in y (the cases)
    "x+0.5 z-0.45": [0.5, 0.0, -0.45],
    "y+0.9": [0.0, 0.9, 0.0],
}


def task(point, controller="mpic", rows=True, robot="iiwa14", duration=8.0, move=3.0, filter=True, qp_rows=True):
    doc = {
        "name": "out_of_reach", "duration": duration,
        "robot": {"model": robot},
        "controller": {"type": controller, "horizon": 5, "rate": 500},
        "limits": {"velocity_min": [-BOUND] * 3, "velocity_max": [BOUND] * 3},
        "reference": {"type": "waypoints", "start": 0.3, "points": [list(point)], "durations": [move]},
        "scene": {"table": False},
        "arm_controller": {"joint_limits": bool(rows)},
    }
    if not filter:    # the joint-limit filter (JL3) off: the MPIC's QP rows (JR1)-(JR4) alone
        doc["arm_controller"]["joint_limit_filter"] = False
    if not qp_rows:   # the QP rows off: the filter alone
        doc["arm_controller"]["joint_limit_rows"] = False
    if controller == "ic":  # the IC keeps the same bound through its safety filter (TV1)-(TV2)
        doc["arm_controller"]["task_velocity_filter"] = bool(rows)
    return C.parse_task(doc)


def measure(point, controller="mpic", rows=True, robot="iiwa14", duration=8.0, filter=True, qp_rows=True):
    sim = task(point, controller, rows, robot, duration, filter=filter, qp_rows=qp_rows).make_simulation()
    log = sim.run()
    q = log.block("q")
    v = log.block("v")[:, :3]
    jid = [sim.model.joint(n).id for n in (sim.arm.joint_names if sim.arm else [])] or list(range(sim.n))
    rng = sim.model.jnt_range[jid]
    limited = sim.model.jnt_limited[jid].astype(bool) if hasattr(sim.model, "jnt_limited") else np.ones(len(jid), bool)
    gap = np.minimum(q - rng[:, 0], rng[:, 1] - q)[:, limited]  # [rad] to the range
    p, pr = log.block("p")[:, :3], log.block("pr")[:, :3]
    tail = log["t"] > duration - 0.5
    return dict(
        peak_speed=float(np.abs(v).max()),          # per axis, against the per-axis bound
        peak_speed_norm=float(np.linalg.norm(v, axis=1).max()),
        closest_deg=float(np.degrees(gap.min())),
        closest_joint=int(np.argmin(gap.min(axis=0))) + 1,
        final_speed=float(np.linalg.norm(v[tail], axis=1).max()),
        final_error=float(np.linalg.norm(p[-1] - pr[-1])),
        final_drift=float(np.linalg.norm(p[tail][-1] - p[tail][0])),
        messages=sim.safety_messages(),
    )


def main(argv=None) -> int:
    rows = []
    # (controller, joint limits on, filter (JL3), MPIC QP rows (JR1)-(JR4), label)
    variants = [("mpic", False, True, True, "off"), ("mpic", True, True, True, "on "),
                ("mpic", True, False, True, "QP rows only"), ("mpic", True, True, False, "filter only"),
                ("ic", False, True, True, "off"), ("ic", True, True, True, "on ")]
    for name, point in CASES.items():
        for ctrl, on, filt, qpr, label in variants:
            if True:
                m = measure(point, ctrl, on, filter=filt, qp_rows=qpr)
                rows.append((name, ctrl, on, m))
                print(f"{name:14s} {ctrl:4s} rows {label}: peak |v| {m['peak_speed']:.3f} m/s"
                      f" (bound {BOUND:.2f}); closest joint "
                      f"{m['closest_joint']} at {m['closest_deg']:.2f} deg of its range; last 0.5 s: speed <= "
                      f"{m['final_speed'] * 1e3:.1f} mm/s, drift {m['final_drift'] * 1e3:.1f} mm, "
                      f"{m['final_error'] * 1e3:.0f} mm short of the waypoint", flush=True)
                for line in m["messages"]:
                    print("    " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
