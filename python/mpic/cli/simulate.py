"""``mpic simulate``: one closed-loop simulation from flags or a task file."""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from mpic import _core
from mpic._checks import check_number
from mpic.references import M_TASK, default_task_reference

DESCRIPTION = ("Closed-loop simulation under IC or MPIC: a task "
               "file (mpic.tasks, any arm) or the iiwa 14 table "
               "task (paper Fig. 1).")


def _parse_fault(i: int, spec: str):
    """``KIND@T0[:DURATION]``, KIND in dropout, spike, freeze, encoder (times in s)."""
    from mpic.sim.sensors import EncoderDropout, FTDropout, FTSpike, SensorFreeze
    kinds = {"dropout": (FTDropout, 0.1), "freeze": (SensorFreeze, 0.2),
             "encoder": (EncoderDropout, 0.02), "spike": (FTSpike, None)}
    name = f"--fault[{i}]={spec!r}"
    kind, sep, rest = spec.partition("@")
    if not sep or kind not in kinds:
        raise ValueError(f"{name}: expected KIND@T0[:DURATION] with KIND one of "
                         f"{', '.join(kinds)}")
    t_text, _, d_text = rest.partition(":")
    vals = []
    for label, text in (("time", t_text), ("duration", d_text)):
        if label == "duration" and not text:
            vals.append(None)
            continue
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"{name}: {label} {text!r} is not a number [s]") from None
        if not np.isfinite(v) or v < 0 or (label == "duration" and v == 0):
            raise ValueError(f"{name}: {label} {v!r} must be finite and "
                             f"{'> 0' if label == 'duration' else '>= 0'} [s]")
        vals.append(v)
    cls, default = kinds[kind]
    if kind == "spike":
        if vals[1] is not None:
            raise ValueError(f"{name}: a spike is a single sample (no duration)")
        return cls([vals[0]], 500.0)
    return cls(vals[0], default if vals[1] is None else vals[1])


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("task", nargs="?", default=None,
                    help="YAML task file (robot, impedance, controller, limits, reference, "
                         "scene); flags given override it")
    ap.add_argument("--robot", default=None, metavar="NAME|FILE",
                    help="task file only: arm (iiwa14, fr3, or an MJCF/URDF file)")
    ap.add_argument("--ee-frame", default=None,
                    help="task file only: end-effector site/body/link of --robot")
    ap.add_argument("--package-dirs", default=None, metavar="DIR[:DIR]",
                    help="task file only: directories holding the ROS packages of a URDF's "
                         "package:// URIs (searched before robot.package_dirs, ROS_PACKAGE_PATH "
                         "and AMENT_PREFIX_PATH/share)")
    ap.add_argument("--controller", choices=("ic", "mpic"), default=None, help="default mpic")
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default 10)")
    ap.add_argument("--out", default=None,
                    help="log file: .csv or .mcap; or a directory (an existing one, or a path "
                         "without extension) for TASK.csv (simulate.csv without a task file) "
                         "and, when the task has an impedance schedule or a tank, "
                         "variable_impedance.png")
    ap.add_argument("--rate", type=float, default=None, help="control rate [Hz] (default 500)")
    ap.add_argument("--timestep", type=float, default=None,
                    help="physics step [s] (<= 0.001, default 0.001)")
    ap.add_argument("--horizon", type=int, default=None, help="MPIC horizon H (default 5)")
    ap.add_argument("--depth", type=float, default=None,
                    help="reference depth below the table [m] (built-in task; default 0.02)")
    ap.add_argument("--no-obstacle", action="store_true", help="remove the box obstacle")
    ap.add_argument("--meshes", default=None,
                    help="Menagerie root for visual meshes (default: $MENAGERIE_ROOT if set)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--fault", action="append", default=[], metavar="KIND@T0[:DUR]",
                    help="inject a sensor fault: dropout (F/T NaN, default 0.1 s), spike "
                         "(one 500 N F/T sample), freeze (whole stream, default 0.2 s), "
                         "encoder (NaN, default 0.02 s); repeatable, e.g. --fault freeze@2:0.2")
    ap.add_argument("--speed-limit", default=None, metavar="reduced|REGION",
                    help="MPIC only: bound the tool speed with the ISO 10218 reduced speed "
                         "(0.25 m/s) or the ISO/TS 15066 transient limit of a body region "
                         "(e.g. hand, chest), as a 12-face polytope")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--video", nargs="?", const="", default=None, metavar="PATH",
                    help="render an MP4 (H.264, 30 fps of simulated time, 640x480) offscreen "
                         "with the reference path and the bounds (PATH default: --out with "
                         ".mp4, else simulate.mp4)")


def run(args: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    """``mpic simulate [TASK.yaml] [--robot NAME|FILE [--ee-frame F]] --controller {ic,mpic}
    --duration 10 [--out FILE.csv] [--rate 500] [--fault KIND@T0[:DUR] ...]
    [--speed-limit reduced|REGION]``.  Without a task file: the iiwa 14 table task; with
    one (:mod:`mpic.tasks`), the flags given override the file's values."""
    from mpic.sim.scene import DEFAULT_OBSTACLE
    from mpic.sim.simulation import Simulation

    out_dir = None
    if args.out is not None:
        if os.path.isdir(args.out) or not os.path.splitext(args.out.rstrip("/" + os.sep))[1] \
                or args.out.endswith(("/", os.sep)):
            out_dir = args.out              # a directory: the log goes in as TASK.csv
            stem = os.path.splitext(os.path.basename(args.task))[0] if args.task else "simulate"
            args.out = os.path.join(out_dir, stem + ".csv")
        else:
            out_dir = os.path.dirname(args.out) or "."
    task = limits = sl = None
    if args.task is not None:
        try:
            task, sim, limits, sl = _task_simulation(args)
        except (ValueError, RuntimeError) as e:
            print(f"mpic simulate: error: {e}", file=sys.stderr)
            return 2
    for k, v in (("controller", "mpic"), ("duration", 10.0), ("rate", 500.0),
                 ("timestep", 0.001), ("horizon", 5), ("depth", 0.02), ("seed", 0)):
        if getattr(args, k) is None:
            setattr(args, k, v if task is None else {
                "controller": task.controller.type, "duration": task.duration,
                "rate": task.controller.rate, "timestep": task.scene.timestep,
                "horizon": task.controller.horizon, "seed": task.seed}.get(k, v))
    try:
        if task is None and (args.robot is not None or args.ee_frame is not None
                             or args.package_dirs is not None):
            raise ValueError("--robot/--ee-frame/--package-dirs: need a task file (mpic simulate "
                             "TASK.yaml --robot fr3)")
        for flag, v, lo, lo_open, unit in (("--duration", args.duration, 0.0, False, "s"),
                                           ("--rate", args.rate, 0.0, True, "Hz"),
                                           ("--timestep", args.timestep, 0.0, True, "s"),
                                           ("--depth", args.depth, None, False, "m")):
            check_number(flag, v, lo=lo, lo_open=lo_open, unit=unit)
        if args.horizon < 1:
            raise ValueError(f"--horizon={args.horizon}: must be >= 1")
        faults = [_parse_fault(i, f) for i, f in enumerate(args.fault)]
        if task is not None:
            sim.faults = faults
            if faults:
                sim.sensors.faults += faults
                sim.log_flags = True
        elif args.speed_limit is not None:
            if args.controller != "mpic":
                raise ValueError(f"--speed-limit={args.speed_limit!r}: needs --controller mpic")
            from mpic import safety
            core = _core
            sl = (safety.reduced_speed_limits() if args.speed_limit == "reduced"
                  else safety.speed_limits_for(args.speed_limit))
            limits = sl.apply(core.Limits(M_TASK))
        else:
            limits = None
        if sl is not None and limits is not None:
            print(f"speed limit: {sl.v_max:.3f} m/s ({sl.source}); set: {sl.applied}")
        if task is None:
            scene = dict(timestep=args.timestep,
                         obstacle=None if args.no_obstacle else DEFAULT_OBSTACLE,
                         meshes=args.meshes)
            sim = Simulation(args.controller, lambda s: default_task_reference(s.p0, args.depth),
                             duration=args.duration, control_rate=args.rate,
                             horizon=args.horizon, scene=scene, out=args.out, seed=args.seed,
                             faults=faults, limits=limits)
        rec = None
        if args.video is not None:                    # offscreen MP4 (mpic.sim.video)
            from mpic.sim.video import VideoRecorder, check_video_path
            vpath = args.video or (os.path.splitext(args.out)[0] + ".mp4" if args.out
                                   else "simulate.mp4")
            check_video_path(vpath, "--video")
            rec = VideoRecorder(vpath, title=f"mpic simulate: {args.controller.upper()}",
                                bounds=[("speed", "max", sl.v_max)] if limits is not None else ())
            rec.open(sim)
            sim.callback = rec
    except (ValueError, RuntimeError) as e:
        print(f"mpic simulate: error: {e}", file=sys.stderr)
        return 2
    w0 = time.perf_counter()
    try:
        log = sim.run(progress=not args.quiet)
    finally:
        if rec is not None:
            rec.close()
    wall = time.perf_counter() - w0
    if rec is not None:
        print(f"video: {rec.path} ({rec.frames} frames at {rec.fps:g} fps; rendering and "
              f"encoding {rec.render_time:.1f} s of the {wall:.1f} s)")
    f = log.block("f")
    tau = log.block("tau")
    print(f"{args.controller}: {log.n} steps, {args.duration:g} s simulated in {wall:.2f} s "
          f"({args.duration / max(wall, 1e-9):.1f}x real time); max |f| = "
          f"{np.abs(f).max() if log.n else 0:.2f} N; max |tau|/limit = "
          f"{(np.abs(tau) / sim.robot.tau_max).max() if log.n else 0:.2f}"
          + (f"; log: {args.out}" if args.out else ""))
    if task is not None and log.n:
        e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
        v = np.abs(log.block("v")).max(axis=0)
        vb = np.maximum(np.abs(np.asarray(limits.velocity_min[:3])),
                        np.asarray(limits.velocity_max[:3])) if limits is not None else None
        if vb is not None and not np.any(np.isfinite(vb)):
            vb = None
        print(f"task {args.task} on {sim.arm.name}: tracking error max {e.max() * 1e3:.2f} mm, "
              f"rms {np.sqrt(np.mean(e ** 2)) * 1e3:.2f} mm; max |v| x y z = "
              f"{' '.join(f'{x * 1e3:.1f}' for x in v)} mm/s"
              + (f" (bounds {' '.join(f'{x * 1e3:.1f}' for x in vb)} mm/s)" if vb is not None else ""))
    hint = feedthrough_hint(sim, log)
    if hint:
        print(hint)
    for line in sim.safety_messages():   # joint limits, singular poses (docs/safety-edges.md)
        print(line)
    if faults:
        h = sim.status_history()
        print(f"faults: {h['loop']}; controller: {h['controller']}")
    if task is not None and task.variable_impedance and log.n:
        _report_variable_impedance(task, sim, log, out_dir)
    return 0


def feedthrough_hint(sim, log) -> str | None:
    """A one-line hint when MPIC's Δu box, without force_feedthrough, rate-limited the impedance
    law's answer to the measured force (eq. 6: Δu = -M_v^-1 Δf): the steps in which that answer
    exceeded twice the box on some axis (sensor noise stays far below it), when there are at
    least 10. None otherwise."""
    c = sim.controller
    settings = getattr(c, "settings", None)
    if settings is None or settings.force_feedthrough or not log.n:
        return None
    lim = c.limits
    box = np.minimum(-np.asarray(lim.delta_u_min, float), np.asarray(lim.delta_u_max, float))
    if not np.any(np.isfinite(box)):
        return None
    from mpic.experiments.sweep.metrics import force_answer
    answer = np.abs(force_answer(log, c.impedance.mass))
    n = int(np.count_nonzero((answer > 2.0 * box).any(axis=1)))
    if n < 10:   # a light touch: 20 ms of rate-limited answers at 500 Hz is the least reported
        return None
    return (f"note: in {n} steps the impedance law's answer to a force change (M_v^-1 df) exceeded "
            f"twice the delta_u box, which rate-limits it: contacts are hit harder than under IC "
            f"and may be bounced on. For tasks with contact set controller.force_feedthrough: true "
            f"(README, Constraints: 'Contact and the delta-u box').")


def _report_variable_impedance(task, sim, log, out_dir) -> None:
    """Summary line of the schedule / tank and, with --out, variable_impedance.png."""
    vi = sim.variable_impedance
    ka = log.block("stiffness_applied")
    E = log["tank_energy"]
    line = (f"variable impedance: {vi.changes} changes; applied K x y z min "
            f"{' '.join(f'{x:.0f}' for x in ka.min(axis=0))}, max "
            f"{' '.join(f'{x:.0f}' for x in ka.max(axis=0))} N/m")
    if task.tank is not None:
        line += (f"; tank {E[0]:.4g} -> {E[-1]:.4g} J (min {np.nanmin(E):.4g}, energy_min "
                 f"{task.tank.energy_min:g}), limited in {vi.limited_steps} steps")
    if out_dir is not None:
        from mpic.experiments import figures as plots
        s = task.impedance.schedule
        th = rel = None
        if s is not None and s.type == "contact":
            th = s.force_threshold
            rel = th if s.release_threshold is None else s.release_threshold
        fig = plots.variable_impedance_figure(
            log, energy_min=None if task.tank is None else task.tank.energy_min,
            energy_max=None if task.tank is None else task.tank.cap, force_threshold=th,
            release_threshold=rel,
            title=f"{task.name or 'task'}: online variable impedance ({sim.kind.upper()})")
        path = plots.save(fig, os.path.join(out_dir, "variable_impedance"), formats=("png",))[0]
        line += f"; figure: {path}"
    print(line)


def _task_simulation(args):
    """(task, Simulation, limits or None, speed limits or None) of ``mpic simulate TASK``,
    the flags given overriding the file (:func:`mpic.tasks.load_task` overrides)."""
    from mpic.tasks import load_task
    if args.depth is not None:
        raise ValueError("--depth: only for the built-in table task (the task file sets the "
                         "reference)")
    if args.meshes is not None:
        raise ValueError("--meshes: only for the built-in table task")
    ov = {}
    for flag, key in (("controller", "controller.type"), ("duration", "duration"),
                      ("rate", "controller.rate"), ("timestep", "scene.timestep"),
                      ("horizon", "controller.horizon"), ("seed", "seed"),
                      ("robot", "robot.model"), ("ee_frame", "robot.ee_frame")):
        if getattr(args, flag) is not None:
            ov[key] = getattr(args, flag)
    if args.robot is not None and os.path.isfile(args.robot):
        ov["robot.model"] = os.path.abspath(args.robot)   # a file on the command line: from cwd
    if args.package_dirs is not None:
        ov["robot.package_dirs"] = [os.path.abspath(d) for d in args.package_dirs.split(os.pathsep) if d]
    if args.no_obstacle:
        ov["scene.obstacle"] = None
    if args.speed_limit is not None:
        ov["limits.speed_limit"] = {"preset": args.speed_limit}
    if args.robot is not None:
        # the file's arm-specific settings do not carry over to another arm
        for k in ("ee_offset", "home", "torque_limits", "controller_model",
                  "controller_ee_frame", "controller_ee_offset"):
            ov[f"robot.{k}"] = None
        ov.setdefault("robot.ee_frame", None)
    task = load_task(args.task, ov)
    if args.speed_limit is not None and task.controller.type != "mpic":
        raise ValueError(f"--speed-limit={args.speed_limit!r}: needs --controller mpic")
    arm = task.make_arm()
    for w in arm.warnings:                       # one line per kind of substitution
        print(f"mpic simulate: warning: {w}", file=sys.stderr)
    if arm.builtin is None:                      # a model file: check the model pair once
        chk = arm.model_check()
        if chk:
            worst = max(chk.values())
            line = (f"model check (Pinocchio vs MuJoCo, 3 configurations): largest relative difference "
                    f"M {chk['M']:.1e}, C dq + G {chk['bias']:.1e}, J {chk['J']:.1e}")
            print(line if worst <= 1e-6 else f"mpic simulate: warning: {line} (above 1e-6: the "
                  "controller's model is not the simulated arm)", file=sys.stderr if worst > 1e-6 else sys.stdout)
    sim = task.make_simulation(out=args.out)
    limits = task.make_limits(sim.dt) if task.controller.type == "mpic" else None
    sl = task.make_speed_limits()
    return task, sim, limits, sl


def main(argv=None) -> int:
    """``mpic simulate ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["simulate", *(argv or [])])
