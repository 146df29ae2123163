"""``mpic plot``: the standard figures of a CSV or MCAP log."""
from __future__ import annotations

import argparse
import sys

from mpic.logs.figures import FORMATS  # numpy only: matplotlib is imported when a figure is drawn

DESCRIPTION = ("standard figures of a CSV or MCAP log: path in the table "
               "plane, p, v, u (with measured a) and f against time with the "
               "reference, controller update time and status")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("log", help="log file (.csv or .mcap, as written by mpic simulate --out)")
    ap.add_argument("--out", default=None, help="output directory (default: the log's directory)")
    ap.add_argument("--task", default=None, metavar="TASK.yaml",
                    help="draw the bounds of this task file's limits (position, velocity, "
                         "acceleration) as lines on the time figures")
    ap.add_argument("--format", default="png", help=f"comma-separated formats among {','.join(FORMATS)} "
                                                    "(default png)")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    import os

    formats = [f.strip().lower() for f in a.format.split(",") if f.strip()]
    if not formats:
        ap.error(f"--format={a.format!r}: expected some of {','.join(FORMATS)}")
    for i, f in enumerate(formats):
        if f not in FORMATS:
            ap.error(f"--format[{i}]={f!r}: expected one of {', '.join(FORMATS)}")
    from mpic.logs.log import log_format, read_log

    try:
        log_format(a.log)
    except ValueError as e:
        ap.error(str(e))
    if not os.path.isfile(a.log):
        ap.error(f"log {a.log!r}: no such file")
    from mpic.logs.figures import plot_log

    out = a.out if a.out is not None else (os.path.dirname(a.log) or ".")
    bounds = None
    if a.task is not None:
        from mpic.cli.simulate import task_bounds
        from mpic.tasks import load_task
        try:
            t = load_task(a.task)
            bounds = task_bounds(t.make_limits() if t.limits.position_frame != "start" else None)
        except ValueError as e:
            print(f"mpic plot: --task: {e}", file=sys.stderr)
            return 2
    try:
        log = read_log(a.log)
        paths = plot_log(log, out, stem=os.path.splitext(os.path.basename(a.log))[0], formats=formats,
                         bounds=bounds)
    except (ValueError, KeyError) as e:
        print(f"mpic plot: {a.log}: {e}", file=sys.stderr)
        return 2
    print(f"{len(paths)} files in {out}: " + ", ".join(os.path.basename(str(p)) for p in paths))
    return 0


def main(argv=None) -> int:
    """``mpic plot ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["plot", *(argv or [])])
