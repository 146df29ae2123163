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
    if args.live is not None:
        from mpic.viz.live import LiveStream, parse_address
        host, port = parse_address(args.live)
        state["live"] = LiveStream(sim, host, port, realtime=not args.live_fast).start()
    return state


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
