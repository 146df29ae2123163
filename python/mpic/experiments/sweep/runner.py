"""The sweep driver: resolve and validate every run, skip the finished ones, submit the rest to
an executor, store each row as it comes, keep the table current, report at the end."""
from __future__ import annotations

import concurrent.futures as cf
import os
import shutil
import tempfile
import time
from pathlib import Path

from mpic.experiments.sweep.executors import check_executor, open_executor
from mpic.experiments.sweep.spec import parse_grid, parse_random, parse_seeds, resolve_runs
from mpic.experiments.sweep.store import Store
from mpic.experiments.sweep.worker import run_one, warm_up

__all__ = ["run", "plan"]

TABLE_EVERY_S = 2.0     # rewrite results.parquet / .csv at most this often while running
TABLE_SHARE = 0.05      # ... and so that rewriting takes at most this share of the driver's time


def plan(task, grid=None, random=None, seeds=None, identify=()):
    """Every run of the sweep, validated (list of mpic.experiments.sweep.spec.RunSpec), duplicates of the
    same resolved task and seed removed.  Raises SpecError (one line) on a bad path or value."""
    g, r, s = parse_grid(grid or {}), parse_random(random or ()), parse_seeds(seeds)
    extra = {"identify": list(identify)} if identify else None
    runs = resolve_runs(task, g, r, s, extra)
    seen, out = set(), []
    for x in runs:
        if x.key not in seen:
            seen.add(x.key)
            out.append(x)
    return out, g, r, s


def run(task, grid=None, random=None, seeds=None, executor="local", *, address=None,
        workers=None, out=None, run_timeout=None, keep_logs=False, identify=(), progress=True,
        retry_failed=False, report=True):
    """Run a sweep and return its table (pandas DataFrame, one row per run).

    task: task file path; grid: {PATH: [values]} or ["PATH=V1,V2", ...]; random:
    {PATH: "normal(mu,sigma)"} or ["PATH=DIST", ...]; seeds: N, "A-B" or a list (None: the
    task's seed); executor: "local", "ray", "dask" or any concurrent.futures.Executor;
    out: the sweep directory (results.parquet, results.csv, runs/, report.md; None: a
    temporary one, removed after); identify: task axes for the eq. 5 fit (e.g. ("x", "y")).
    """
    check_executor(executor)
    runs, g, r, s = plan(task, grid, random, seeds, identify)
    tmp = None
    if out is None:
        tmp = out = tempfile.mkdtemp(prefix="mpic-sweep-")
        report = False
    try:
        store = Store(out).create()
        store.write_meta({"task": str(Path(task).resolve()), "grid": g,
                          "random": {x.path: x.text() for x in r}, "seeds": s,
                          "identify": list(identify), "runs": len(runs)})
        df, (start_s, stop_s) = _execute(runs, store, task, executor, address, workers, run_timeout,
                                         keep_logs, identify, progress, retry_failed)
        df.attrs["executor_start_s"] = start_s   # executor + workers started and warmed up [s]
        df.attrs["executor_stop_s"] = stop_s     # last result -> executor shut down [s]
        if report and len(df):
            from mpic.experiments.sweep.report import write_report
            write_report(out, df)
        return df
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _payload(run, task, store, run_timeout, keep_logs, identify) -> dict:
    return {"key": run.key, "index": run.index, "overrides": run.overrides, "seed": run.seed,
            "document": run.document, "base_dir": str(Path(task).resolve().parent),
            "source": str(task), "identify": list(identify), "run_timeout": run_timeout,
            "log_dir": str(store.dir / "logs") if keep_logs else None}


def _execute(runs, store, task, executor, address, workers, run_timeout, keep_logs, identify,
             progress, retry_failed):
    done = store.done_keys()
    if retry_failed:
        for k in store.failed_keys():
            store.forget(k)
        done = store.done_keys()
    keys = {x.key for x in runs}
    todo = [x for x in runs if x.key not in done]
    n_failed = sum(1 for row in store.rows() if row["key"] in keys and row.get("error"))
    skipped = len(runs) - len(todo)
    if skipped:                     # a resumed sweep: say what it does not run again
        import sys
        print(f"mpic sweep: resuming: {skipped} of {len(runs)} runs already in {store.dir} are "
              f"skipped ({n_failed} of them failed; --retry-failed reruns those), "
              f"{len(todo)} to run", file=sys.stderr, flush=True)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", dynamic_ncols=True,
                   desc="sweep")
        bar.set_postfix(failed=n_failed, refresh=False)
    last = time.monotonic()
    every = TABLE_EVERY_S
    futures = {}
    start_s = stop_s = 0.0
    try:
        if todo:
            t_open = time.perf_counter()
            with open_executor(executor, address, workers) as (ex, info):
                n_warm = min(len(todo), int(info.get("workers") or 1))
                for f in [ex.submit(warm_up) for _ in range(n_warm)]:
                    f.result()                       # workers started and imported (or raise here)
                start_s = time.perf_counter() - t_open
                for x in todo:
                    futures[ex.submit(run_one, _payload(x, task, store, run_timeout, keep_logs,
                                                        identify))] = x
                for f in cf.as_completed(futures):
                    x = futures.pop(f)
                    try:
                        row = f.result()
                    except Exception as e:          # the executor lost the run (worker died ...)
                        row = {"key": x.key, "index": x.index, "seed": x.seed,
                               **{f"ov.{k}": v for k, v in x.overrides.items()},
                               "error": f"executor: {type(e).__name__}: {e}"[:500], "wall_s": float("nan")}
                    store.add(row)
                    if row.get("error"):
                        n_failed += 1
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(failed=n_failed, refresh=False)
                    if time.monotonic() - last > every:
                        t_w = time.monotonic()
                        store.write_table()          # O(rows): spaced out as the table grows
                        last = time.monotonic()
                        every = max(TABLE_EVERY_S, (last - t_w) / TABLE_SHARE)
                t_done = time.perf_counter()
            stop_s = time.perf_counter() - t_done
    except KeyboardInterrupt:
        for f in futures:
            f.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
        df = store.write_table()
    return df[df["key"].isin(keys)].reset_index(drop=True), (start_s, stop_s)
