"""``mpic run``: IC / MPIC on a real robot: the Franka FR3 through pylibfranka (or franky-sim),
or a KUKA LBR iiwa over FRI (or ``mpic fri-sim``); the driver comes from the registry
:data:`mpic.drivers.base.DRIVERS`."""
from __future__ import annotations

import argparse
import importlib
import math
import os
import signal
import sys

import numpy as np

from mpic import _core
from mpic._extras import MissingExtra, require
from mpic.drivers.base import DRIVERS
from mpic.drivers.franka import DEFAULT_CUTOFF, DELTA_T, MAX_CUTOFF, FrankaDriver, default_limits
from mpic.references import CircleReference

DESCRIPTION = ("IC / MPIC on a real robot: Franka FR3 through pylibfranka (1 kHz torque "
               "loop) or franky-sim (--robot franka --host HOST), or a KUKA LBR iiwa over FRI in "
               "torque mode or mpic fri-sim (--robot iiwa [--fri-port 30200]). Default task: a small "
               "circle in x-y through the start pose under MPIC with a velocity limit.")


def _num(ap, flag, text, lo=None, lo_open=False, hi=None, unit=""):
    u = f" [{unit}]" if unit else ""
    try:
        v = float(text)
    except (TypeError, ValueError):
        ap.error(f"{flag}={text!r}: expected a number{u}")
    if not math.isfinite(v):
        ap.error(f"{flag}={text!r}: must be finite{u}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        ap.error(f"{flag}={text!r}: must be {'>' if lo_open else '>='} {lo:g}{u}")
    if hi is not None and v > hi:
        ap.error(f"{flag}={text!r}: must be <= {hi:g}{u}")
    return v


def _int(ap, flag, text, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        ap.error(f"{flag}={text!r}: expected an integer >= {lo}")
    if v < lo:
        ap.error(f"{flag}={text!r}: must be >= {lo}")
    return v


def _load_ft_sensor(ap, spec: str):
    mod, sep, name = spec.partition(":")
    if not sep or not mod or not name:
        ap.error(f"--ft-sensor={spec!r}: expected MODULE:FACTORY (a callable returning an "
                 f"object with read())")
    try:
        factory = getattr(importlib.import_module(mod), name)
    except (ImportError, AttributeError) as e:
        ap.error(f"--ft-sensor={spec!r}: cannot load: {e}")
    if not callable(factory):
        ap.error(f"--ft-sensor={spec!r}: {name} is a {type(factory).__name__}, not a callable")
    try:
        sensor = factory()
    except Exception as e:          # noqa: BLE001 - any failure of the user's factory
        ap.error(f"--ft-sensor={spec!r}: {name}() failed: {type(e).__name__}: {e}")
    if not callable(getattr(sensor, "read", None)):
        ap.error(f"--ft-sensor={spec!r}: {name}() returned {type(sensor).__name__}, which has "
                 f"no read() method")
    return sensor


def _from_config(ap, path: str, dt: float):
    """(controller, reference factory, online impedance keywords of FrankaDriver) from
    mpic.tasks.load_task."""
    try:
        config = importlib.import_module("mpic.tasks")
    except ImportError as e:
        ap.error(f"--config={path!r}: mpic.tasks is not available ({e})")
    if not os.path.isfile(path):
        ap.error(f"--config={path!r}: no such file")
    try:
        task = config.load_task(path)
        c = task.make_controller(dt)
        if isinstance(c, str):
            if c != "ic":
                raise ValueError(f"make_controller returned {c!r}, expected 'ic' or an MPIC")
            imp = task.make_impedance()
            core = _core
            c = imp if hasattr(imp, "update") else core.ImpedanceController(imp)
        online = {"impedance_schedule": task.make_impedance_schedule(), "tank": task.make_tank(),
                  "arm_settings": task.arm_controller.overrides()}
        if isinstance(c, _core.ImpedanceController) and task.arm_controller.overrides().get("task_velocity_filter"):
            online["limits"] = task.make_limits(dt, np.zeros(6))   # IC: the speed bound of its safety filter (velocity only)
    except (ValueError, TypeError, KeyError, OSError) as e:
        ap.error(f"--config={path!r}: {e}")
    return c, task.make_reference, online


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--robot", required=True, help=f"robot type: {' or '.join(DRIVERS)}")
    ap.add_argument("--host", default=None, help="franka: robot address (franky-sim: 127.0.0.1)")
    ap.add_argument("--fri-port", default="30200", help="iiwa: FRI UDP port to bind (default 30200)")
    ap.add_argument("--fri-host", default=None, metavar="ADDR",
                    help="iiwa: the robot controller's address; datagrams from any other source are "
                         "dropped (default: lock onto the source of the first session datagram)")
    ap.add_argument("--fri-bind", default="0.0.0.0", metavar="ADDR",
                    help="iiwa: local address the FRI port is bound on (default 0.0.0.0, all)")
    ap.add_argument("--fri-version", default="auto", help="iiwa: auto, 1, 2.5 or 2.7 (default auto: "
                                                          "detected from the first datagrams)")
    ap.add_argument("--fri-timeout", default="10", help="iiwa: wait for the robot's first datagram [s]")
    ap.add_argument("--rt-priority", default="0", help="iiwa: SCHED_FIFO priority 1..99 of the control "
                                                       "process (0 = off, the default)")
    ap.add_argument("--cpu", default=None, metavar="N", help="iiwa: pin the control process to CPU N (default: any)")
    ap.add_argument("--no-mlock", action="store_true", help="iiwa: do not lock the memory (mlockall and a "
                                                            "prefaulted stack are on with --rt-priority)")
    ap.add_argument("--busy-poll", default="0", metavar="US", help="iiwa: spin on the socket US microseconds "
                    "around each datagram's due time instead of sleeping (0 = off, the default; the send "
                    "period or more: the whole period)")
    ap.add_argument("--warm-up", default="0", metavar="US", help="iiwa: US microseconds before each datagram is "
                    "due, run the tick once on the last datagram into scratch outputs, so that caches and "
                    "predictors are warm when it comes (0 = off, the default; busy-polls at least 2 x US)")
    ap.add_argument("--ft-host", default=None, metavar="ADDR", help="iiwa: ATI Net F/T box (RDT over UDP)")
    ap.add_argument("--ft-port", default="49152", help="iiwa: RDT port of the F/T box (default 49152)")
    ap.add_argument("--ft-counts", default=None, metavar="CPF,CPT",
                    help="iiwa: counts per force and per torque unit of the F/T calibration (required "
                         "with --ft-host; the box's netftapi2.xml cfgcpf, cfgcpt)")
    ap.add_argument("--config", default=None, help="task file (mpic.tasks.load_task)")
    ap.add_argument("--duration", default="5", help="run time [s] of robot time (default 5)")
    ap.add_argument("--out", default=None, help="CSV log (columns of mpic simulate)")
    ap.add_argument("--controller", default="mpic", help="mpic or ic (default mpic)")
    ap.add_argument("--horizon", default="5", help="MPIC horizon H (default 5)")
    ap.add_argument("--radius", default="0.03", help="circle radius [m] (default 0.03, max 0.1)")
    ap.add_argument("--period", default="4", help="time per turn [s] (default 4)")
    ap.add_argument("--velocity-limit", default="0.04",
                    help="MPIC bound on |v_x|, |v_y|, |v_z| [m/s] (default 0.04, max 0.5)")
    ap.add_argument("--dynamics", default="pinocchio", help="pinocchio or libfranka")
    ap.add_argument("--urdf", default=None, help="model for --dynamics pinocchio "
                                                  "(default: franky_sim's fr3.urdf)")
    ap.add_argument("--wrench", default="auto", help="auto, estimate, torque or none")
    ap.add_argument("--ft-sensor", default=None, metavar="MODULE:FACTORY",
                    help="external F/T sensor: FACTORY() returns an object with read() -> 6 values")
    ap.add_argument("--cutoff", default=str(DEFAULT_CUTOFF),
                    help="libfranka torque low-pass cutoff [Hz] (default 100; 1000 = off)")
    ap.add_argument("--max-recoveries", default="1", help="automatic error recoveries (default 1)")
    ap.add_argument("--realtime", default="enforce", help="enforce or ignore (franky-sim: ignore)")
    ap.add_argument("--sim-plant", default="auto",
                    help="auto, on or off: add franky-sim's joint armature to M and compensate its "
                         "joint friction, which a real FR3 compensates itself (auto: when "
                         "franky-sim is detected)")
    ap.add_argument("--live", nargs="?", const="", default=None, metavar="[HOST:]PORT",
                    help="stream the run to Foxglove while it runs (mpic[viz]; the topics of mpic "
                         "simulate --live; default 127.0.0.1:8765, another host is opt-in and "
                         "warned about; publish only, off the control loop)")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    """``mpic run --robot franka --host HOST [--config task.yaml] [--duration S] [--out LOG]``, or
    ``mpic run --robot iiwa [--fri-port 30200] [--fri-host ADDR] ...``."""

    if a.robot not in DRIVERS:
        ap.error(f"--robot={a.robot!r}: unknown robot (supported: {', '.join(DRIVERS)})")
    if a.robot == "iiwa":
        return _run_iiwa(a, ap)
    try:
        require("mpic run --robot franka", ("pylibfranka",), ("franka",))
    except MissingExtra as e:
        print(e, file=sys.stderr)
        return 2
    if a.host is None:
        ap.error("--robot franka needs --host HOST (franky-sim: 127.0.0.1)")
    if not a.host.strip() or any(c.isspace() for c in a.host):
        ap.error(f"--host={a.host!r}: expected a host name or IP address")
    duration = _num(ap, "--duration", a.duration, lo=0.0, lo_open=True, unit="s")
    horizon = _int(ap, "--horizon", a.horizon, 1)
    radius = _num(ap, "--radius", a.radius, lo=0.0, hi=0.1, unit="m")
    period = _num(ap, "--period", a.period, lo=0.0, lo_open=True, unit="s")
    vlim = _num(ap, "--velocity-limit", a.velocity_limit, lo=0.0, lo_open=True, hi=0.5, unit="m/s")
    cutoff = _num(ap, "--cutoff", a.cutoff, lo=0.0, lo_open=True, hi=MAX_CUTOFF, unit="Hz")
    max_rec = _int(ap, "--max-recoveries", a.max_recoveries, 0)
    for flag, val, choices in (("--controller", a.controller, ("mpic", "ic")),
                               ("--dynamics", a.dynamics, ("pinocchio", "libfranka")),
                               ("--wrench", a.wrench, ("auto", "estimate", "torque", "none")),
                               ("--realtime", a.realtime, ("enforce", "ignore")),
                               ("--sim-plant", a.sim_plant, ("auto", "on", "off"))):
        if val not in choices:
            ap.error(f"{flag}={val!r}: expected one of {', '.join(choices)}")
    if a.urdf is not None and not os.path.isfile(a.urdf):
        ap.error(f"--urdf={a.urdf!r}: no such file")
    if a.urdf is not None and a.dynamics != "pinocchio":
        ap.error(f"--urdf={a.urdf!r}: only used with --dynamics pinocchio")
    if a.out is not None:
        d = os.path.dirname(os.path.abspath(a.out))
        if os.path.isdir(a.out):
            ap.error(f"--out={a.out!r}: is a directory, expected a CSV file name")
        if os.path.exists(d) and not os.access(d, os.W_OK):
            ap.error(f"--out={a.out!r}: directory {d!r} is not writable")
    if a.config is not None:
        given = [f for f, v, dflt in (("--controller", a.controller, "mpic"),
                                      ("--horizon", a.horizon, "5"), ("--radius", a.radius, "0.03"),
                                      ("--period", a.period, "4"),
                                      ("--velocity-limit", a.velocity_limit, "0.04")) if v != dflt]
        if given:
            ap.error(f"--config={a.config!r}: the task file sets the controller and reference; "
                     f"drop {', '.join(given)}")
    if radius > 0 and 2 * math.pi * radius / period > 0.25:
        ap.error(f"--radius={a.radius!r} with --period={a.period!r}: reference speed "
                 f"{2 * math.pi * radius / period:.3f} m/s exceeds 0.25 m/s (ISO 10218 reduced speed)")
    ft = _load_ft_sensor(ap, a.ft_sensor) if a.ft_sensor is not None else None
    if a.config is not None:
        controller, reference, online = _from_config(ap, a.config, DELTA_T)
        task = f"task {a.config}"
    if a.config is None:
        online = {}
        controller = a.controller
        reference = (lambda p0: CircleReference(p0, radius, period)) if radius > 0 else None
        task = (f"circle r={radius * 1e3:g} mm, {period:g} s/turn "
                f"(peak {2 * math.pi * radius / period * 1e3:.1f} mm/s)"
                + (f", |v| <= {vlim * 1e3:g} mm/s per axis" if a.controller == "mpic" else ""))
    try:
        limits = default_limits(vlim) if (a.config is None and a.controller == "mpic") else None
        if a.config is not None:
            limits = online.pop("limits", None)    # IC with task_velocity_filter: the file's bound
        drv = FrankaDriver(a.host, controller=controller, reference=reference, horizon=horizon,
                           limits=limits, dynamics=a.dynamics, urdf=a.urdf, wrench=a.wrench,
                           ft_sensor=ft, cutoff=cutoff, max_recoveries=max_rec,
                           realtime=a.realtime, sim_plant=a.sim_plant, **online)
    except (ValueError, RuntimeError) as e:
        print(f"mpic run: error: {e}", file=sys.stderr)
        return 2
    q = drv.quirks
    print(f"connected to {a.host}: {drv.kind}, {task}, dynamics {drv.dynamics}, wrench {drv.wrench}",
          flush=True)
    if drv.plant is not None:
        print("franky-sim plant terms: armature " + np.array2string(drv.plant["armature"], precision=3)
              + " kg m^2 added to M; friction compensated (viscous + Coulomb, tanh)", flush=True)
    if drv.sim:
        print("franky-sim detected: O_ddP_O = 0 (gravity passed explicitly), O_F_ext_hat_K = 0, "
              "tau_ext_hat_filtered = tau_J (includes gravity); no contact estimate"
              + (" -> wrench none" if a.wrench == "auto" else ""), flush=True)
    elif any(q[k] for k in ("o_ddp_o_zero", "wrench_zero", "tau_ext_is_tau_j")):
        print(f"state checks: {q}", flush=True)
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, drv.request_stop)
        except ValueError:         # not the main thread
            pass
    try:
        log, st = _drive(a, drv, duration)
    except Exception as e:        # noqa: BLE001 - report, robot already stopped
        print(f"mpic run: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1) if log.n else np.zeros(1)
    vmax = np.abs(log.block("v")).max() if log.n else 0.0
    print(f"{st.steps} steps in {st.robot_time:.3f} s robot time ({st.rate:.0f} Hz, {st.missed} "
          f"ticks missed), {st.wall_time:.2f} s wall ({st.realtime_factor:.2f}x real time); "
          f"compute per tick median {np.median(st.compute or [0]) * 1e6:.1f} us, p99 "
          f"{np.percentile(st.compute or [0], 99) * 1e6:.1f} us, max {st.max_compute * 1e6:.1f} us",
          flush=True)
    print(f"tracking |p - p_r|: max {e.max() * 1e3:.2f} mm, rms {np.sqrt(np.mean(e ** 2)) * 1e3:.2f} mm; "
          f"peak |v_i| {vmax * 1e3:.1f} mm/s" + (f" (limit {vlim * 1e3:g})" if limits is not None else "")
          + f"; recoveries {st.recoveries}" + (f"; log: {a.out}" if a.out else ""), flush=True)
    if not st.ok:
        print(f"mpic run: error: stopped after control exceptions: {st.errors}", file=sys.stderr)
        return 1
    return 0


def _run_iiwa(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    """``mpic run --robot iiwa``: IC / MPIC on a KUKA LBR iiwa over FRI (or ``mpic fri-sim``)."""
    from mpic.drivers.iiwa import IiwaDriver

    if a.host is not None:
        ap.error(f"--host={a.host!r}: a franka option; the iiwa is reached with --fri-port / --fri-host")
    port = _int(ap, "--fri-port", a.fri_port, 1)
    if port > 65535:
        ap.error(f"--fri-port={a.fri_port!r}: must be <= 65535")
    if a.fri_version not in ("auto", "1", "2.5", "2.7"):
        ap.error(f"--fri-version={a.fri_version!r}: expected one of auto, 1, 2.5, 2.7")
    rt = _int(ap, "--rt-priority", a.rt_priority, 0)
    if rt > 99:
        ap.error(f"--rt-priority={a.rt_priority!r}: must be <= 99")
    cpu = None if a.cpu is None else _int(ap, "--cpu", a.cpu, 0)
    spin = _num(ap, "--busy-poll", a.busy_poll, lo=0.0, hi=5000.0, unit="us")
    warm = _num(ap, "--warm-up", a.warm_up, lo=0.0, hi=4000.0, unit="us")
    rt_opts = dict(cpu=cpu, lock_memory=False if a.no_mlock else None, busy_poll=spin * 1e-6, warm_up=warm * 1e-6)
    timeout = _num(ap, "--fri-timeout", a.fri_timeout, lo=0.0, lo_open=True, unit="s")
    duration = _num(ap, "--duration", a.duration, lo=0.0, lo_open=True, unit="s")
    horizon = _int(ap, "--horizon", a.horizon, 1)
    radius = _num(ap, "--radius", a.radius, lo=0.0, hi=0.1, unit="m")
    period = _num(ap, "--period", a.period, lo=0.0, lo_open=True, unit="s")
    vlim = _num(ap, "--velocity-limit", a.velocity_limit, lo=0.0, lo_open=True, hi=0.5, unit="m/s")
    if a.controller not in ("mpic", "ic"):
        ap.error(f"--controller={a.controller!r}: expected one of mpic, ic")
    if a.wrench not in ("auto", "torque", "none"):
        ap.error(f"--wrench={a.wrench!r}: expected auto, torque or none for the iiwa")
    if radius > 0 and 2 * math.pi * radius / period > 0.25:
        ap.error(f"--radius={a.radius!r} with --period={a.period!r}: reference speed "
                 f"{2 * math.pi * radius / period:.3f} m/s exceeds 0.25 m/s (ISO 10218 reduced speed)")
    ft = None
    if a.ft_host is not None:
        ft_port = _int(ap, "--ft-port", a.ft_port, 1)
        if a.ft_counts is None:
            ap.error("--ft-host needs --ft-counts CPF,CPT (counts per N and per N m of the F/T calibration)")
        try:
            cpf, cpt = (float(x) for x in a.ft_counts.split(","))
        except ValueError:
            ap.error(f"--ft-counts={a.ft_counts!r}: expected two numbers CPF,CPT")
        if not (cpf > 0 and cpt > 0 and math.isfinite(cpf) and math.isfinite(cpt)):
            ap.error(f"--ft-counts={a.ft_counts!r}: both must be finite and > 0")
        from mpic.drivers.rdt import RdtClient
        try:
            ft = RdtClient(a.ft_host, ft_port, counts_per_force=cpf, counts_per_torque=cpt)
        except (ValueError, OSError) as e:
            print(f"mpic run: error: --ft-host={a.ft_host!r}: {e}", file=sys.stderr)
            return 2
    elif a.ft_counts is not None:
        ap.error("--ft-counts: only with --ft-host")
    if a.config is not None:
        given = [f for f, v, dflt in (("--controller", a.controller, "mpic"), ("--horizon", a.horizon, "5"),
                                      ("--radius", a.radius, "0.03"), ("--period", a.period, "4"),
                                      ("--velocity-limit", a.velocity_limit, "0.04")) if v != dflt]
        if given:
            ap.error(f"--config={a.config!r}: the task file sets the controller and reference; "
                     f"drop {', '.join(given)}")
        _, reference, online = _from_config(ap, a.config, 0.002)      # checks the file now
        controller = lambda dt: _from_config(ap, a.config, dt)[0]      # noqa: E731 - dt from the robot
        task = f"task {a.config}"
        limits = online.pop("limits", None)        # IC with task_velocity_filter: the file's bound
    else:
        online = {}
        controller = a.controller
        reference = (lambda p0: CircleReference(p0, radius, period)) if radius > 0 else None
        limits = default_limits(vlim) if a.controller == "mpic" else None
        task = (f"circle r={radius * 1e3:g} mm, {period:g} s/turn"
                + (f", |v| <= {vlim * 1e3:g} mm/s per axis" if a.controller == "mpic" else ""))
    if a.out is not None:
        from mpic.logs.log import SimLog
        try:
            SimLog.check_path(a.out)
        except ValueError as e:
            ap.error(f"--out={a.out!r}: {e}")
    try:
        drv = IiwaDriver(port, a.fri_host, version=a.fri_version, bind=a.fri_bind, controller=controller, reference=reference,
                         horizon=horizon, limits=limits, ft=ft, wrench=a.wrench, timeout=timeout, rt_priority=rt, **rt_opts, **online)
    except (ValueError, RuntimeError) as e:
        print(f"mpic run: error: {e}", file=sys.stderr)
        return 2
    print(f"waiting for the robot's FRI datagrams on UDP port {port}"
          + (f" from {a.fri_host}" if a.fri_host else "") + f" ({task}, FRI version {a.fri_version})", flush=True)
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, drv.request_stop)
        except ValueError:
            pass
    try:
        log, st = _drive(a, drv, duration)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if ft is not None:
            ft.close()
    q = st.quirks
    if st.steps:
        e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
        vmax = np.abs(log.block("v")).max()
        print(f"{st.steps} steps in {st.robot_time:.3f} s robot time ({st.rate:.0f} Hz), {st.wall_time:.2f} s "
              f"wall; compute per tick median {np.median(st.compute) * 1e6:.1f} us, p99 "
              f"{np.percentile(st.compute, 99) * 1e6:.1f} us, max {st.max_compute * 1e6:.1f} us", flush=True)
        print(f"tracking |p - p_r|: max {e.max() * 1e3:.2f} mm, rms {np.sqrt(np.mean(e ** 2)) * 1e3:.2f} mm; "
              f"peak |v_i| {vmax * 1e3:.1f} mm/s" + (f" (limit {vlim * 1e3:g})" if limits is not None else "")
              + f"; wrench {st.wrench}" + (f"; log: {a.out}" if a.out else ""), flush=True)
    fri = q.get("fri", {})
    if fri:
        print(f"FRI {q.get('version')}: {fri['accepted']} datagrams accepted, {fri['malformed']} malformed"
              + (f" {fri['errors']}" if fri["errors"] else "") + f", {fri['answered']} answered; "
              f"{q['foreign']} from other sources dropped"
              + (f" ({', '.join(q['foreign_sources'])})" if q["foreign"] else ""), flush=True)
    if ft is not None:
        print(f"F/T: {ft.summary()}; {q.get('ft_fallback', 0)} ticks on the externalTorque wrench "
              f"(F/T faulted or stale)", flush=True)
    line = f"mpic run: {st.end}" + (f" (exit {st.exit_code})" if st.exit_code else "")
    print(line, file=sys.stderr if st.exit_code else sys.stdout, flush=True)
    return st.exit_code


def _drive(a, drv, duration):
    """drv.run(duration, a.out), with the live stream of mpic.viz when --live is given (exit 2
    with one line when the stream cannot start: the robot is not touched then)."""
    if getattr(a, "live", None) is None:
        return drv.run(duration, a.out)
    try:
        require("mpic run --live", ("foxglove",), ("viz",))
        from mpic.viz.run_live import run_with_stream
    except (MissingExtra, ImportError) as e:
        print(f"mpic run: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        return run_with_stream(a.live, drv, duration, a.out)
    except RuntimeError as e:
        if str(e).startswith("--live"):
            print(f"mpic run: error: {e}", file=sys.stderr)
            raise SystemExit(2) from None
        raise


def main(argv=None) -> int:
    """``mpic run ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["run", *(argv or [])])
