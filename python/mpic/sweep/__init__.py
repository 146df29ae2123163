"""``mpic sweep``: tuning at scale over parameter grids and Monte-Carlo seeds (issue #18).

    import mpic.sweep
    df = mpic.sweep.run("examples/sweep_horizon.yaml", grid={"controller.horizon": [5, 10, 20]},
                        seeds=20, executor="local", out="results/sweep")

Modules: :mod:`~mpic.sweep.spec` (the flags, paths into the task file, validation),
:mod:`~mpic.sweep.worker` (one run), :mod:`~mpic.sweep.metrics` (its row),
:mod:`~mpic.sweep.store` (runs/ files, results.parquet / .csv), :mod:`~mpic.sweep.executors`
(local, ray, dask), :mod:`~mpic.sweep.runner` (the driver), :mod:`~mpic.sweep.report`
(report.md and figures), :mod:`~mpic.sweep.cli` (``mpic sweep``).
"""
from mpic.sweep.executors import EXECUTORS, ExecutorError
from mpic.sweep.report import write_report
from mpic.sweep.runner import plan, run
from mpic.sweep.spec import SpecError
from mpic.sweep.worker import run_one

__all__ = ["run", "plan", "run_one", "write_report", "SpecError", "ExecutorError", "EXECUTORS"]
