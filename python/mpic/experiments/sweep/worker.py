"""One run of a sweep, as a picklable function of plain data (any executor can ship it):
validate the resolved task, build its Simulation with the run's seed, run it, compute the
metrics.  Never raises for a failed run: the row carries ``error`` instead."""
from __future__ import annotations

import os
import time
import traceback

__all__ = ["run_one", "warm_up", "RunTimeout"]


class RunTimeout(RuntimeError):
    """The run exceeded --run-timeout (wall time)."""


def warm_up(seconds: float = 0.2) -> int:
    """Import what a run needs (the task schema, the simulation, the metrics) in a worker, and
    stay busy a little, so that concurrent warm-ups land on different workers. Returns the pid."""
    import mpic.tasks  # noqa: F401
    import mpic.sim.simulation  # noqa: F401
    import mpic.experiments.sweep.metrics  # noqa: F401
    time.sleep(seconds)
    return os.getpid()


def run_one(payload: dict) -> dict:
    """payload: {key, index, overrides, seed, document, base_dir, source, identify,
    run_timeout, log_dir}.  Returns the row (overrides, seed, metrics, wall_s, error)."""
    w0 = time.perf_counter()
    row = {"key": payload["key"], "index": payload["index"], "seed": payload["seed"],
           **{f"ov.{k}": v for k, v in payload["overrides"].items()}}
    try:
        from mpic.tasks import parse_task
        from mpic.experiments.sweep.metrics import run_metrics
        task = parse_task(payload["document"], base_dir=payload["base_dir"], source=payload["source"])
        out = None
        if payload.get("log_dir"):
            os.makedirs(payload["log_dir"], exist_ok=True)
            out = os.path.join(payload["log_dir"], f"{payload['key']}.csv")
        kw = {}
        limit = payload.get("run_timeout")
        if limit:
            deadline = w0 + float(limit)
            pc = time.perf_counter

            def watchdog(sim, k):                   # after every control step; no effect on the run
                if k % 64 == 0 and pc() > deadline:
                    raise RunTimeout(f"run timeout: over {float(limit):g} s of wall time "
                                     f"(at t = {sim.t:.3f} s of {sim.duration:g} s)")
            kw["callback"] = watchdog
        sim = task.make_simulation(out=out, **kw)
        log = sim.run()
        row.update(run_metrics(task, sim, log, payload.get("identify") or ()))
        row["error"] = ""
    except Exception as e:                           # recorded, the sweep goes on
        msg = f"{type(e).__name__}: {e}".strip().replace("\n", " ")
        row["error"] = msg[:500]
        row["traceback"] = traceback.format_exc()[-4000:]
    row["wall_s"] = time.perf_counter() - w0
    row["pid"] = os.getpid()
    return row
