"""``mpic sweep``: tuning at scale over parameter grids and Monte-Carlo seeds (issue #18).

    import mpic.experiments.sweep
    df = mpic.experiments.sweep.run("examples/sweep_horizon.yaml", grid={"controller.horizon": [5, 10, 20]},
                        seeds=20, executor="local", out="results/sweep")

Modules: :mod:`~mpic.experiments.sweep.spec` (the flags, paths into the task file, validation),
:mod:`~mpic.experiments.sweep.worker` (one run), :mod:`~mpic.experiments.sweep.metrics` (its row),
:mod:`~mpic.experiments.sweep.store` (runs/ files, results.parquet / .csv), :mod:`~mpic.experiments.sweep.executors`
(local, ray, dask), :mod:`~mpic.experiments.sweep.runner` (the driver), :mod:`~mpic.experiments.sweep.report`
(report.md and figures), :mod:`~mpic.cli.sweep` (``mpic sweep``).
"""
from mpic.experiments.sweep.executors import EXECUTORS, ExecutorError
from mpic.experiments.sweep.report import write_report
from mpic.experiments.sweep.runner import plan, run
from mpic.experiments.sweep.spec import SpecError
from mpic.experiments.sweep.worker import run_one

__all__ = ["run", "plan", "run_one", "write_report", "SpecError", "ExecutorError", "EXECUTORS"]
