"""The viewer flags of ``mpic simulate`` (``--export``, ``--live``, ``--viewer``): parsing, the
extras they need, and what they do before and after the run."""
from __future__ import annotations

import argparse

from mpic._extras import MissingExtra, require

__all__ = ["add_simulate_arguments", "start", "finish"]


def add_simulate_arguments(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("seeing the run (mpic[viz])")
    g.add_argument("--export", action="append", default=[], metavar="FILE.mcap|FILE.rrd",
                   help="after the run, write it for a viewer: .mcap for Foxglove (frame tree, "
                        "robot, reference path, bounds, time series with units), .rrd for Rerun; "
                        "repeatable")
    g.add_argument("--live", nargs="?", const="", default=None, metavar="[HOST:]PORT",
                   help="stream the run to Foxglove while it runs, paced to real time (Foxglove "
                        "WebSocket, default 127.0.0.1:8765; another host is opt-in and warned "
                        "about; publish only)")
    g.add_argument("--live-fast", action="store_true",
                   help="with --live: do not pace the simulation to real time")
    g.add_argument("--viewer", action="store_true",
                   help="interactive 3D window (MuJoCo's viewer) paced to real time until the "
                        "window is closed or --duration is reached: Ctrl + right-drag pushes a "
                        "body (the tool: the F/T sensor measures it); keys: space pause, -/= "
                        "slow motion, backspace reset, enter IC/MPIC; without a display a page "
                        "on 127.0.0.1 (--viewer-port)")
    g.add_argument("--viewer-port", type=int, default=8780, metavar="PORT",
                   help="port of the page when there is no display (default 8780; 0: any free)")


def start(args, sim):
    """Check the flags and the extras, start the live stream: the state for :func:`finish`.
    ValueError / RuntimeError with a one-line message; MissingExtra when mpic[viz] is missing."""
    from mpic.viz.export import check_export_path
    state = {"live": None, "exports": []}
    for i, p in enumerate(args.export or []):
        state["exports"].append(check_export_path(p, f"--export[{i}]" if len(args.export) > 1
                                                  else "--export"))
    if args.live_fast and args.live is None:
        raise ValueError("--live-fast: only with --live")
    needs = []
    if args.live is not None or any(p.lower().endswith(".mcap") for p in state["exports"]):
        needs.append("foxglove")
    if any(p.lower().endswith(".rrd") for p in state["exports"]):
        needs.append("rerun")
    if needs:
        try:
            require("mpic simulate " + " ".join(
                f for f, on in (("--live", args.live is not None), ("--export", bool(state["exports"])))
                if on), needs, ("viz",))
        except MissingExtra as e:
            raise RuntimeError(str(e)) from None
    if args.viewer:
        if args.video is not None:
            raise ValueError("--viewer: not with --video (the viewer is interactive)")
        state["viewer"] = _viewer_run(args, sim)
    if args.live is not None:
        from mpic.viz.live import LiveStream, parse_address
        host, port = parse_address(args.live)
        state["live"] = LiveStream(sim, host, port, realtime=not args.live_fast).start()
    return state


def _make_sim_factory(args, sim):
    """kind -> a Simulation of the same task under "ic" or "mpic" (the one made is reused)."""
    def make(kind):
        if kind == sim.kind:
            return sim
        if args.task is not None:
            from mpic.tasks import load_task
            ov = {"controller.type": kind}
            for flag, key in (("duration", "duration"), ("rate", "controller.rate"),
                              ("timestep", "scene.timestep"), ("horizon", "controller.horizon"),
                              ("seed", "seed"), ("robot", "robot.model"), ("ee_frame", "robot.ee_frame")):
                if getattr(args, flag, None) is not None:
                    ov[key] = getattr(args, flag)
            if getattr(args, "no_obstacle", False):
                ov["scene.obstacle"] = None
            return load_task(args.task, ov).make_simulation()
        from mpic.references import DEFAULT_TASK_IMPEDANCE, default_task_reference
        from mpic.sim.scene import DEFAULT_OBSTACLE
        from mpic.sim.simulation import Simulation
        scene = dict(timestep=args.timestep, obstacle=None if args.no_obstacle else DEFAULT_OBSTACLE,
                     meshes=args.meshes)
        limits = sim.controller.limits if sim.kind == "mpic" else None
        return Simulation(kind, lambda s: default_task_reference(s.p0, args.depth),
                          duration=args.duration, control_rate=args.rate, horizon=args.horizon,
                          impedance=DEFAULT_TASK_IMPEDANCE, scene=scene, seed=args.seed,
                          limits=limits if kind == "mpic" else None)
    return make


def _front(make, sim, args, bounds=None):
    """(window or page, InteractiveRun) of the interactive run; RuntimeError when neither can open."""
    from mpic.viz.interactive import InteractiveRun
    from mpic.viz.viewer import NoDisplay, WindowViewer, has_display
    ir = InteractiveRun(make, sim.kind, bounds=bounds)
    for s in ir.sims.values():
        s.out = None                       # the interactive run is written once, at the end
    front = None
    if has_display():
        try:
            front = WindowViewer(ir).open()
        except NoDisplay as e:
            reason = str(e)
        else:
            reason = None
    else:
        reason = "no display"
    if front is None:
        from mpic.viz.page import NoPage, PageViewer
        try:
            front = PageViewer(ir, port=args.viewer_port).open()
        except NoPage as e:
            raise RuntimeError(f"--viewer: {reason}, and no page either ({e})") from None
        print(f"viewer: {reason}: open http://127.0.0.1:{front.port}/ in a browser "
              "(Ctrl-C to stop)", flush=True)
    return front, ir


def _run_front(front, ir, args):
    """Run the viewer until the window closes / Ctrl-C / the duration; its log (written to
    args.out when given)."""
    try:
        front.run(duration=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        front.close()
    log = ir.log()
    if args.out:
        from mpic.logs.log import SimLog
        with SimLog(log.n, args.out, columns=log.columns) as f:
            f.reserve(log.n)[:] = log.data[:log.n]
    print(f"viewer: {front.frames} frames, {len(ir.controllers)} controller period(s) "
          f"({', '.join(f'{k.upper()} from row {r}' for r, k in ir.controllers)})")
    return log


def _viewer_run(args, sim):
    """The viewer replaces sim.run: the window (or the page) runs the interactive run and
    returns its log, so the command's summary describes what was run."""
    front, ir = _front(_make_sim_factory(args, sim), sim, args)
    sim.run = lambda progress=False: _run_front(front, ir, args)
    return front


def finish(args, sim, log, state) -> None:
    """Stop the stream (its statistics line) and write the exports."""
    live = state.get("live")
    if live is not None:
        live.close()
        print(live.stats())
    if state.get("exports"):
        from mpic.viz.export import export_run, frame_tree, run_bounds
        tree, bounds = frame_tree(sim), run_bounds(sim)
        for p in state["exports"]:
            out = export_run(p, log, tree, bounds=bounds)
            kind = "Foxglove MCAP" if str(out).lower().endswith(".mcap") else "Rerun recording"
            print(f"export: {out} ({kind}, {log.n} rows)")


def add_reproduce_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--viewer", default=None, metavar="CASE",
                    help="instead of the experiments: the interactive viewer on one case (IC and "
                         "MPIC with the case's bounds; keys and mouse as mpic simulate --viewer)")
    ap.add_argument("--viewer-port", type=int, default=8780, metavar="PORT",
                    help="with --viewer: port of the page when there is no display")


def reproduce_viewer(a) -> int:
    """``mpic reproduce --viewer CASE``: the exit code."""
    import sys
    from mpic.experiments import reproduce as rp
    from mpic.sim.simulation import Simulation
    if a.viewer not in rp.CASES:
        print(f"mpic reproduce: error: --viewer={a.viewer!r}: unknown case (expected one of "
              f"{', '.join(rp.CASES)})", file=sys.stderr)
        return 2
    case = rp.CASES[a.viewer]
    path = rp.PATH

    def make(kind):
        ctrl = rp.make_mpic(rp.make_limits(case)) if kind == "mpic" else "ic"
        return Simulation(ctrl, lambda s: rp.make_reference(s.p0, path), model=rp.build_model(),
                          duration=path.duration, control_rate=1.0 / rp.DT, horizon=rp.HORIZON)
    ns = argparse.Namespace(duration=path.duration, out=None, viewer_port=a.viewer_port)
    sim = make("mpic")
    sim.kind = "mpic"
    try:
        front, ir = _front(make, sim, ns, bounds=[(b.signal, b.kind, b.value) for b in case.bounds])
    except RuntimeError as e:
        print(f"mpic reproduce: error: {e}", file=sys.stderr)
        return 2
    log = _run_front(front, ir, ns)
    print(f"{case.name}: {log.n} steps, {log.n * rp.DT:.2f} s simulated")
    return 0
