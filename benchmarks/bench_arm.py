"""The arm controller's step, in C++, through the binding, and the former Python stack, in one run.

    python benchmarks/bench_arm.py [--steps 5000] [--horizon 5]

* C++: the ``mpic_bench_arm`` executable installed with the package (benchmarks/bench_arm.cpp):
  the iiwa 14 in a closed loop on a rigid-body plant (Pinocchio ABA), MPIC with the paper's
  impedance and constraints (Δu box, p_x ≥ −6 mm, |v_x|, |v_y| ≤ 20 mm/s, a_y ≥ −0.4) on a 5 cm
  circle at 157 mm/s, so that the bounds are active; ``ArmOutput::step_time``.
* Binding: the same loop in Python (plant: Pinocchio's Python ABA), recorded; then the recorded
  inputs are replayed through a fresh ``ArmController.step`` alone, timed around the call
  (conversion of the inputs, the C++ step, the copy of the output). The closed loop's own call
  times are printed too: there the Python plant between the calls leaves the caches cold.
* Python stack: the control step as it ran in Python before the arm controller (RobotModel
  with Pinocchio's Python API, the core MPIC through the binding, the numpy torque law:
  tests/python/arm_oracle.py), replaying the same inputs in the same run.

Prints median, p99 and max in microseconds. Timings, not assertions: the machine's noise shows
in p99 and max.
"""
import argparse
import os
import re
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "python"))


def _stats(t):
    t = np.asarray(t, float) * 1e6
    return np.median(t), np.percentile(t, 99), t.max()


def _cpp(steps, H, ic):
    import mpic._core as core
    from mpic.assets import IIWA14_XML
    exe = os.path.join(os.path.dirname(os.path.abspath(core.__file__)), "bin", "mpic_bench_arm")
    args = [exe, str(IIWA14_XML), "tip", "--steps", str(steps), "--horizon", str(H)] + (["--ic"] if ic else [])
    out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    m = re.search(r"step \(C\+\+\)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)", out)
    return tuple(float(x) for x in m.groups()), out


def _python_loop(steps, H, ic):
    import pinocchio as pin

    import mpic
    from arm_oracle import PythonStep
    from mpic.assets import IIWA14_XML, TORQUE_LIMITS
    from mpic.model.robot_model import RobotModel

    P_ = dict(mass=[5, 5, 5, 2, 2, 2], damping=[77.5, 77.5, 31.6, 63.2, 63.2, 63.2],
              stiffness=[300, 300, 50, 500, 500, 500])
    imp = mpic.Impedance(P_["mass"], P_["damping"], P_["stiffness"])

    def law():
        if ic:
            return mpic.ImpedanceController(imp)
        lim = mpic.Limits(6)
        lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
        lim.position_min[0] = -0.006
        lim.velocity_max[0] = lim.velocity_max[1] = 0.02
        lim.acceleration_min[1] = -0.4
        return mpic.MPIC(imp, dt=0.002, horizon=H, limits=lim)

    robot = RobotModel(IIWA14_XML, "tip", friction_compensation=False, torque_limits=TORQUE_LIMITS)
    q = np.array([0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0])
    dq = np.zeros(7)
    x0, R0 = robot.frame_pose(q)
    robot.task_origin, robot.R_ref = x0, R0
    inner = law()
    ctl = mpic.ArmController(robot.arm_model(), imp, 0.002, controller=None if ic else inner)
    ctl.task_origin, ctl.R_ref = x0, R0
    ctl.posture = (q.copy(), 10.0, 4.0)
    plant = pin.buildModelFromMJCF(str(IIWA14_XML))
    pd = plant.createData()
    Hr = 1 if ic else H
    r, w, dt = 0.05, np.pi, 0.002
    rec, t_loop, taus = [], [], []
    f = np.zeros(6)
    for k in range(steps):                       # 1. the closed loop, recorded
        t = (k + np.arange(Hr)) * dt
        s = np.minimum(1.0, t)[:, None]
        P, V, A = np.zeros((Hr, 6)), np.zeros((Hr, 6)), np.zeros((Hr, 6))
        P[:, 0], P[:, 1] = r * (np.cos(w * t) - 1), r * np.sin(w * t)
        V[:, 0], V[:, 1] = -r * w * np.sin(w * t), r * w * np.cos(w * t)
        A[:, 0], A[:, 1] = -r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t)
        P, V, A = s * P, s * V, s * A
        c0 = time.perf_counter()
        out = ctl.step(k * dt, q, dq, f, P, V, A)
        t_loop.append(time.perf_counter() - c0)
        rec.append((k * dt, q.copy(), dq.copy(), P, V, A))
        taus.append(out.tau.copy())
        for _ in range(4):                       # plant: q'' = ABA(q, q', tau)
            dq = dq + 0.25 * dt * pin.aba(plant, pd, q, dq, out.tau)
            q = q + 0.25 * dt * dq
    fresh = mpic.ArmController(robot.arm_model(), imp, 0.002, controller=None if ic else law())
    fresh.task_origin, fresh.R_ref = x0, R0
    fresh.posture = (rec[0][1].copy(), 10.0, 4.0)
    t_bind, t_cpp = [], []
    for (tk, qk, dqk, P, V, A) in rec:           # 2. the binding alone, same inputs
        c0 = time.perf_counter()
        out = fresh.step(tk, qk, dqk, f, P, V, A)
        t_bind.append(time.perf_counter() - c0)
        t_cpp.append(out.step_time)
    oracle = PythonStep(robot, law(), (rec[0][1].copy(), 10.0, 4.0))
    t_py, dtau = [], 0.0
    for (tk, qk, dqk, P, V, A), tau in zip(rec, taus):   # 3. the former Python stack, same inputs
        c0 = time.perf_counter()
        tau_py, *_ = oracle.step(qk, dqk, f, P, V, A)
        t_py.append(time.perf_counter() - c0)
        dtau = max(dtau, float(np.abs(tau - tau_py).max()))
    return _stats(t_bind), _stats(t_cpp), _stats(t_py), _stats(t_loop), dtau


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--horizon", type=int, default=5)
    a = ap.parse_args(argv)
    if a.steps < 10 or a.horizon < 1:
        ap.error("--steps must be >= 10 and --horizon >= 1")
    print(f"arm step, iiwa 14 (7 joints), dt = 2 ms, {a.steps} closed-loop steps per row; "
          f"median / p99 / max [us]")
    print(f"{'':44s}{'median':>9s}{'p99':>9s}{'max':>9s}")
    for ic in (False, True):
        name = "IC" if ic else f"MPIC H={a.horizon}, paper's constraints"
        cpp, _ = _cpp(a.steps, a.horizon, ic)
        bind, inside, py, loop, dtau = _python_loop(a.steps, a.horizon, ic)
        print(f"{name}")
        for label, s in (("  C++ step (mpic_bench_arm)", cpp), ("  through the binding (ArmController.step)", bind),
                         ("  C++ step_time inside those calls", inside), ("  former Python stack", py),
                         ("  binding, inside the Python closed loop", loop)):
            print(f"{label:44s}{s[0]:9.1f}{s[1]:9.1f}{s[2]:9.1f}")
        print(f"  max |tau_binding - tau_Python| = {dtau:.1e} N m")


if __name__ == "__main__":
    main()
