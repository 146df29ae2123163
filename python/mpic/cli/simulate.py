"""``mpic simulate``: one closed-loop simulation from flags or a task file."""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from mpic import _core
from mpic._checks import check_number
# the report after a run (bounds, status meanings, hints)
from mpic.cli.simulate_report import (HOLD_FLOOR, _report_variable_impedance, _STATUS_MEANING,  # noqa: F401
                                      _UNITS, bound_report, delta_u_bounds, feedthrough_hint,
                                      invalid_input_report, print_bound_report, task_bounds)
from mpic.references import DEFAULT_TASK_IMPEDANCE, M_TASK, default_task_reference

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
                         "LOG_CONTROLLER_variable_impedance.png")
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
    ap.add_argument("--camera", nargs="+", default=None, metavar="NAME|KEY=VALUE",
                    help="--video camera: a model camera name, or any of lookat=X,Y,Z "
                         "distance=M azimuth=DEG elevation=DEG (default: framed on the path)")
    ap.add_argument("--compare", choices=("ic",), default=None,
                    help="also run the same task under IC and print every bound for both, "
                         "side by side (largest value, held or violated)")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="task file only: override any field, a dotted path as in mpic sweep "
                         "--grid (e.g. --set limits.velocity_max[0]=0.1 --set "
                         "controller.horizon=8); repeatable, applied after the other flags")
    ap.add_argument("--figure", default=None, metavar="FILE.png",
                    help="with --compare: the velocities of both runs, the reference and the "
                         "velocity bounds over time (PNG or SVG)")
    ap.add_argument("--no-limits", action="store_true",
                    help="built-in task only: no velocity bound (MPIC then equals IC)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--video", nargs="?", const="", default=None, metavar="PATH",
                    help="render an MP4 (H.264, 30 fps of simulated time, 640x480) offscreen "
                         "with the reference path and the bounds (PATH default: --out with "
                         ".mp4, else simulate.mp4)")
    from mpic.viz.cli import add_simulate_arguments   # --export, --live (mpic.viz)
    add_simulate_arguments(ap)


def run(args: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    """``mpic simulate [TASK.yaml] [--robot NAME|FILE [--ee-frame F]] --controller {ic,mpic}
    --duration 10 [--out FILE.csv] [--rate 500] [--fault KIND@T0[:DUR] ...]
    [--speed-limit reduced|REGION]``.  Without a task file: the iiwa 14 table task; with
    one (:mod:`mpic.tasks`), the flags given override the file's values."""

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
                             or args.package_dirs is not None or args.set):
            raise ValueError("--robot/--ee-frame/--package-dirs/--set: need a task file (mpic "
                             "simulate TASK.yaml --robot fr3)")
        for flag, v, lo, lo_open, unit in (("--duration", args.duration, 0.0, False, "s"),
                                           ("--rate", args.rate, 0.0, True, "Hz"),
                                           ("--timestep", args.timestep, 0.0, True, "s"),
                                           ("--depth", args.depth, None, False, "m")):
            check_number(flag, v, lo=lo, lo_open=lo_open, unit=unit)
        if args.horizon < 1:
            raise ValueError(f"--horizon={args.horizon}: must be >= 1")
        if args.camera is not None and args.video is None:
            raise ValueError("--camera: needs --video")
        if args.compare is not None and args.compare == args.controller:
            raise ValueError(f"--compare {args.compare}: the run is {args.controller.upper()} "
                             "already (--controller mpic compares MPIC with IC)")
        if args.figure is not None:
            if args.compare is None:
                raise ValueError("--figure: needs --compare ic")
            if os.path.splitext(args.figure)[1].lower() not in (".png", ".svg"):
                raise ValueError(f"--figure={args.figure!r}: must end in .png or .svg")
        faults = [_parse_fault(i, f) for i, f in enumerate(args.fault)]
        if task is not None:
            sim.faults = faults
            if faults:
                sim.sensors.faults += faults
                sim.log_flags = True
        else:
            if args.speed_limit is not None and args.controller != "mpic":
                raise ValueError(f"--speed-limit={args.speed_limit!r}: needs --controller mpic")
            limits = builtin_limits(args)
            if args.speed_limit is not None:
                from mpic import safety
                sl = (safety.reduced_speed_limits() if args.speed_limit == "reduced"
                      else safety.speed_limits_for(args.speed_limit))
                limits = sl.apply(limits if limits is not None else _core.Limits(M_TASK))
            if args.no_limits and args.speed_limit is None:
                limits = None
        if sl is not None and limits is not None:
            print(f"speed limit: {sl.v_max:.3f} m/s ({sl.source}); set: {sl.applied}")
        if task is None:
            if args.no_limits and args.speed_limit is None:
                pass
            elif limits is not None:
                print("built-in task: MPIC bounds " + ", ".join(
                    f"{sig} {'>=' if k == 'min' else '<='} {v:g}" for sig, k, v in
                    task_bounds(limits, sl)) + " (SI units; --no-limits: none)")
            sim = _builtin_simulation(args, args.controller, args.out, faults,
                                      limits if args.controller == "mpic" else None)
        if task is not None and args.no_limits:
            raise ValueError("--no-limits: only for the built-in task (edit the task file's limits)")
        report_limits = limits
        if report_limits is None and task is not None:
            report_limits = task.make_limits(      # IC: the task's bounds, reported only
                sim.dt, p0=getattr(sim, "p0", None) if task.limits.position_frame == "start" else None)
        elif report_limits is None and not args.no_limits:
            report_limits = builtin_limits(args)
        rec = None
        if args.video is not None:                    # offscreen MP4 (mpic.sim.video)
            from mpic.sim.video import VideoRecorder, check_video_path
            vpath = args.video or (os.path.splitext(args.out)[0] + ".mp4" if args.out
                                   else "simulate.mp4")
            from mpic.sim.video import parse_camera
            check_video_path(vpath, "--video")
            rec = VideoRecorder(vpath, title=f"mpic simulate: {args.controller.upper()}",
                                bounds=task_bounds(report_limits, sl),
                                camera=parse_camera(args.camera))
            rec.open(sim)
            sim.callback = rec
        from mpic.viz.cli import start as viz_start   # --export / --live (mpic.viz)
        viz = viz_start(args, sim)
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
    from mpic.viz.cli import finish as viz_finish
    viz_finish(args, sim, log, viz)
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
    bad = invalid_input_report(log)
    if bad:
        print(bad, file=sys.stderr)
    bounds = task_bounds(report_limits, sl)
    settings = getattr(sim.controller, "settings", None)
    if settings is None or not settings.force_feedthrough:
        bounds += delta_u_bounds(report_limits)    # with feedthrough the box moves by design
    K = _stiffness(task) if (report_limits is not None and np.any(np.isfinite(
        np.asarray(report_limits.force_max, float)[:3]))) else None
    fmax = None if K is None else np.asarray(report_limits.force_max, float)[:3]
    runs = {}
    if log.n and (bounds or fmax is not None):
        runs[args.controller] = bound_report(bounds, log, _spring(log, K), fmax)
    if args.compare is not None and log.n:
        try:
            faults2 = [_parse_fault(i, f) for i, f in enumerate(args.fault)]   # fresh state
            if task is not None:
                other = _task_simulation(args, controller=args.compare)[1]
                if faults2:
                    other.faults = faults2
                    other.sensors.faults += faults2
                    other.log_flags = True
            else:
                other = _builtin_simulation(args, args.compare, None, faults2, None)
        except (ValueError, RuntimeError) as e:
            print(f"mpic simulate: error: --compare: {e}", file=sys.stderr)
            return 2
        w1 = time.perf_counter()
        olog = other.run(progress=not args.quiet)
        e_other = ""
        if task is not None and olog.n:
            eo = np.linalg.norm(olog.block("p") - olog.block("pr"), axis=1)
            e_other = f"; tracking error max {eo.max() * 1e3:.2f} mm"
        print(f"{args.compare}: {olog.n} steps in {time.perf_counter() - w1:.2f} s; max |f| = "
              f"{np.abs(olog.block('f')).max() if olog.n else 0:.2f} N{e_other}")
        if runs:
            runs = {args.compare: bound_report(bounds, olog, _spring(olog, K), fmax), **runs}
        if args.figure:
            from mpic.experiments import figures as plots
            vb = {ax: [v for sig, _, v in bounds if sig == f"v_{ax}"] for ax in "xy"}
            ic_log, mp_log = (olog, log) if args.compare == "ic" else (log, olog)
            fig = plots.time_figure(ic_log, mp_log, "v", f"{args.task or 'built-in table task'}: "
                                    "IC and MPIC against the velocity bounds (red)", bounds=vb)
            stem, ext = os.path.splitext(args.figure)
            path = plots.save(fig, stem, formats=(ext.lstrip(".").lower() or "png",))[0]
            print(f"figure: {path}")
    if runs:
        print_bound_report(runs)
    hint = feedthrough_hint(sim, log)
    if hint:
        print(hint)
    for line in sim.safety_messages():   # joint limits, singular poses (docs/safety-edges.md)
        print(line)
    if faults:
        h = sim.status_history()
        print(f"faults: {h['loop']}; controller: {h['controller']}")
    if task is not None and task.variable_impedance and log.n:
        _report_variable_impedance(task, sim, log, out_dir, args.out)
    return 0


#: a bound counts as held up to these floors (display resolution; SI units)


BUILTIN_VELOCITY_MAX = 0.15


def builtin_limits(args):
    """The built-in table task's limits: the velocity bound :data:`BUILTIN_VELOCITY_MAX` on x
    and y, which IC's tracking of the path exceeds (None with --no-limits)."""
    if getattr(args, "no_limits", False):
        return None
    lim = _core.Limits(M_TASK)
    v = np.full(M_TASK, np.inf)
    v[:2] = BUILTIN_VELOCITY_MAX
    lim.velocity_min, lim.velocity_max = -v, v
    return lim


def parse_sets(specs) -> list:
    """``--set PATH=VALUE`` (a dotted path into the task file, list indices as in
    ``mpic sweep --grid``: limits.velocity_max[0]=0.1; the value is YAML) -> [(path, value)]."""
    from mpic.experiments.sweep.spec import _flag_kv, _value
    out = []
    for spec in specs:
        path, text = _flag_kv(spec, "--set")
        out.append((path, _value(text, f"--set {path}")))
    return out


def _load_with_sets(path, ov, sets):
    """The task file with the flags' overrides ``ov`` and then every ``--set`` applied."""
    import yaml

    from mpic.experiments.sweep.spec import set_path
    from mpic.tasks import load_task, parse_task
    base = load_task(path)                   # the file as it is (for indexed --set paths)
    p = os.path.abspath(path)
    with open(p) as fh:
        doc = yaml.safe_load(fh) or {}
    for k, v in ov.items():
        set_path(doc, k, v, base)
    for k, v in sets:
        set_path(doc, k, v, base)
    return parse_task(doc, base_dir=os.path.dirname(p), source=str(path))


def _builtin_simulation(args, controller, out, faults, limits):
    from mpic.sim.scene import DEFAULT_OBSTACLE
    from mpic.sim.simulation import Simulation
    scene = dict(timestep=args.timestep, obstacle=None if args.no_obstacle else DEFAULT_OBSTACLE,
                 meshes=args.meshes)
    return Simulation(controller, lambda s: default_task_reference(s.p0, args.depth),
                      duration=args.duration, control_rate=args.rate, horizon=args.horizon,
                      impedance=DEFAULT_TASK_IMPEDANCE, scene=scene, out=out, seed=args.seed,
                      faults=list(faults), limits=limits)


def _stiffness(task):
    """K_v of the task (6 x 6), the default impedance for the built-in task."""
    if task is not None:
        return np.asarray(task.make_impedance().stiffness, float)
    return np.diag(DEFAULT_TASK_IMPEDANCE["stiffness"])


def _spring(log, K):
    """(n, 3) steady contact force [N]: the measured force through a 0.1 s running median (at
    rest in contact eq. 5 gives f = K_v (p_r - p) for the reference force_max shapes, which the
    log does not hold; the median drops the impact peaks), or None without a force bound."""
    if K is None or not log.n:
        return None
    from scipy.ndimage import median_filter
    dt = float(np.median(np.diff(log.t))) if log.n > 1 else 0.002
    w = max(1, int(round(0.1 / dt)) | 1)
    return median_filter(log.block("f"), size=(w, 1), mode="nearest")


def _task_simulation(args, controller=None):
    """(task, Simulation, limits or None, speed limits or None) of ``mpic simulate TASK``,
    the flags given overriding the file (:func:`mpic.tasks.load_task` overrides);
    ``controller`` overrides --controller (``--compare``; then no log is written)."""
    from mpic.tasks import load_task
    if args.depth is not None and controller is None:   # (--compare: the defaults are set)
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
    if controller is not None:
        ov["controller.type"] = controller
        ov.pop("limits.speed_limit", None) if controller != "mpic" else None
    sets = parse_sets(getattr(args, "set", None) or [])
    if sets:
        task = _load_with_sets(args.task, ov, sets)
    else:
        task = load_task(args.task, ov)
    if controller is not None:
        sim = task.make_simulation(out=None)
        return task, sim, (task.make_limits(sim.dt) if controller == "mpic" else None), None
    if args.speed_limit is not None and task.controller.type != "mpic":
        raise ValueError(f"--speed-limit={args.speed_limit!r}: needs --controller mpic")
    arm = task.make_arm()
    for w in arm.warnings:                       # one line per kind of substitution
        if "visual mesh" in w:                   # cosmetic: the video only
            if os.environ.get("MPIC_NO_MESH_WARNING"):
                continue
            w += " (the video only; MPIC_NO_MESH_WARNING=1 silences this)"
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
