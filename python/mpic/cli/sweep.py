"""``mpic sweep``: a parameter grid x Monte-Carlo seeds over a task file.

    mpic sweep TASK.yaml --grid PATH=V1,V2,... [--grid ...] [--random PATH=DIST] [--seeds N|A-B]
               --out DIR [--executor local|ray|dask] [--address ADDR] [--workers N]
               [--run-timeout S] [--keep-logs] [--identify x,y] [--retry-failed] [--quiet]
    mpic sweep --report DIR

Exit codes: 0 done (failed runs are rows with their error), 2 bad input (nothing ran),
130 interrupted (the table holds every finished run; rerun the same command to resume).
"""
from __future__ import annotations

import argparse
import sys

DESCRIPTION = ("Run a task file over a parameter grid and Monte-Carlo seeds; one row per run in "
               "DIR/results.parquet (+ results.csv), DIR/report.md with figures.  Resumable: rerun "
               "the same command to finish an interrupted sweep.")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("task", nargs="?", help="YAML task file (mpic.tasks)")
    ap.add_argument("--grid", action="append", default=[], metavar="PATH=V1,V2,...",
                    help="grid parameter, a dotted path into the task file (controller.horizon, "
                         "impedance.stiffness[0], limits.delta_u_max, scene.friction ...); repeatable "
                         "(the grid is the product)")
    ap.add_argument("--random", action="append", default=[], metavar="PATH=DIST",
                    help="random parameter drawn per seed: normal(mu,sigma), uniform(a,b), "
                         "lognormal(mu,sigma), randint(a,b), choice(v1,...)")
    ap.add_argument("--seeds", default=None, metavar="N|A-B",
                    help="seeds (the task's seed: sensor noise; and the random draws): N = 0..N-1, "
                         "A-B = A..B (default: the task's seed)")
    ap.add_argument("--out", default=None, metavar="DIR", help="sweep directory (required)")
    ap.add_argument("--executor", default="local", help="local (default), ray or dask")
    ap.add_argument("--address", default=None,
                    help="ray / dask cluster address (default: a local cluster on 127.0.0.1)")
    ap.add_argument("--workers", type=int, default=None, help="workers (default: the core count)")
    ap.add_argument("--run-timeout", type=float, default=None, metavar="S",
                    help="wall time limit of one run [s]; a run over it is recorded as failed")
    ap.add_argument("--keep-logs", action="store_true", help="keep each run's log as DIR/logs/KEY.csv")
    ap.add_argument("--identify", default=None, metavar="AXES",
                    help="fit eq. 5 (M, D, K) on these task axes of every run, e.g. x,y")
    ap.add_argument("--retry-failed", action="store_true", help="run the failed runs of DIR again")
    ap.add_argument("--report", default=None, metavar="DIR",
                    help="only redraw DIR/report.md and its figures from DIR/results.parquet")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    err = lambda m: (print(f"mpic sweep: error: {m}", file=sys.stderr), 2)[1]  # noqa: E731
    if a.report is not None:
        import os
        if a.task is not None or a.grid or a.random:
            return err("--report DIR takes no task or grid")
        if not os.path.isfile(os.path.join(a.report, "results.parquet")):
            return err(f"--report {a.report}: no results.parquet there")
        from mpic.experiments.sweep.report import write_report
        p = write_report(a.report)
        print(f"report: {p}")
        return 0
    if a.task is None:
        return err("a task file is required (mpic sweep TASK.yaml --grid ... --out DIR)")
    if a.out is None:
        return err("--out DIR is required")
    if a.workers is not None and a.workers < 1:
        return err(f"--workers {a.workers}: must be >= 1")
    if a.run_timeout is not None and not a.run_timeout > 0:
        return err(f"--run-timeout {a.run_timeout}: must be > 0 [s]")
    identify = ()
    if a.identify:
        identify = tuple(x.strip() for x in a.identify.split(",") if x.strip())
        bad = [x for x in identify if x not in ("x", "y", "z")]
        if bad or not identify:
            return err(f"--identify {a.identify!r}: expected axes among x,y,z")
    from mpic.experiments.sweep.executors import ExecutorError, check_executor
    from mpic.experiments.sweep.runner import plan, run
    from mpic.experiments.sweep.spec import SpecError
    try:
        check_executor(a.executor)
        runs, *_ = plan(a.task, a.grid, a.random, a.seeds, identify)
    except (SpecError, ExecutorError) as e:
        return err(str(e).replace("\n", " "))
    print(f"mpic sweep: {len(runs)} runs validated; executor {a.executor}", file=sys.stderr)
    try:
        df = run(a.task, a.grid, a.random, a.seeds, a.executor, address=a.address, workers=a.workers,
                 out=a.out, run_timeout=a.run_timeout, keep_logs=a.keep_logs, identify=identify,
                 progress=not a.quiet)
    except KeyboardInterrupt:
        print(f"mpic sweep: interrupted; finished runs are in {a.out}/results.parquet "
              "(rerun the same command to resume)", file=sys.stderr)
        return 130
    except (SpecError, ExecutorError) as e:
        return err(str(e).replace("\n", " "))
    nf = int((df["error"].fillna("") != "").sum()) if "error" in df.columns else 0
    print(f"{len(df)} runs ({nf} failed): {a.out}/results.parquet, results.csv, report.md")
    return 0


def main(argv=None) -> int:
    """``mpic sweep ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["sweep", *(argv or [])])
