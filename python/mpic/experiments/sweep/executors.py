"""Executors of a sweep: every one is a ``concurrent.futures.Executor`` (``submit`` returns a
``concurrent.futures.Future``), so one code path submits runs to any of them.

* ``local``: ``ProcessPoolExecutor`` (workers default: the core count);
* ``ray``: ``ray.init(address=...)``, or a local cluster bound to 127.0.0.1
  (``_node_ip_address="127.0.0.1"``, no dashboard, usage statistics off) when no address is
  given; runs are Ray tasks, their ObjectRefs turned into futures;
* ``dask``: ``distributed.Client(address)``, or a ``LocalCluster(host="127.0.0.1")``; the
  client's ``get_executor()``.

Ray and Dask are optional extras (``pip install mpic[ray]`` / ``mpic[dask]``), imported only
when chosen.  :func:`open_executor` is a context manager that also shuts down what it started;
:func:`addresses` lists the addresses a cluster reports (the tests check they are loopback).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os

__all__ = ["EXECUTORS", "ExecutorError", "open_executor", "RayExecutor", "default_workers"]

EXECUTORS = ("local", "ray", "dask")


class ExecutorError(ValueError):
    """Unknown executor name or an optional extra that is not installed."""


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                     # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_executor(name) -> None:
    if isinstance(name, cf.Executor):
        return
    if name not in EXECUTORS:
        raise ExecutorError(f"--executor {name!r}: unknown (expected one of: {', '.join(EXECUTORS)}, "
                            "or a concurrent.futures.Executor in Python)")
    mod = {"ray": "ray", "dask": "distributed"}.get(name)
    if mod is not None:
        import importlib.util
        if importlib.util.find_spec(mod) is None:
            raise ExecutorError(f"--executor {name}: the package {mod!r} is not installed "
                                f"(pip install 'mpic[{name}]')")


class RayExecutor(cf.Executor):
    """Ray tasks behind the concurrent.futures interface (``ray`` already initialised)."""

    def __init__(self, num_cpus: float = 1.0):
        import ray
        self._ray = ray
        self._remote = {}
        self._num_cpus = num_cpus

    def submit(self, fn, /, *args, **kwargs):
        r = self._remote.get(fn)
        if r is None:
            r = self._remote[fn] = self._ray.remote(num_cpus=self._num_cpus, max_retries=0)(fn)
        return r.remote(*args, **kwargs).future()

    def shutdown(self, wait=True, *, cancel_futures=False):
        pass


_SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _ray_env() -> None:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


@contextlib.contextmanager
def open_executor(executor="local", address: str | None = None, workers: int | None = None):
    """Yields (executor, info) with info = {"name", "workers", "addresses", ...}."""
    if isinstance(executor, cf.Executor):
        yield executor, {"name": type(executor).__name__, "workers": workers, "addresses": []}
        return
    check_executor(executor)
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ExecutorError(f"--workers {workers}: must be >= 1")
    if executor == "local":
        import multiprocessing as mp
        # one thread per worker for the BLAS/OpenMP pools (as Ray and Dask set for theirs):
        # the workers already fill the cores; the children inherit the environment at spawn
        saved = {k: os.environ.get(k) for k in _SINGLE_THREAD_ENV}
        for k in _SINGLE_THREAD_ENV:
            os.environ.setdefault(k, "1")
        ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"))
        try:
            yield ex, {"name": "local", "workers": n, "addresses": []}
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        return
    if executor == "ray":
        _ray_env()
        import ray
        started = not ray.is_initialized()
        if started:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=n, _node_ip_address="127.0.0.1", include_dashboard=False,
                         log_to_driver=False, configure_logging=False)
        try:
            yield RayExecutor(), {"name": "ray", "workers": n, "addresses": ray_addresses()}
        finally:
            if started:
                ray.shutdown()
        return
    # dask
    from distributed import Client, LocalCluster
    cluster = None
    if address:
        client = Client(address)
    else:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    try:
        yield client.get_executor(pure=False), {"name": "dask", "workers": n,
                                                 "addresses": dask_addresses(client),
                                                 "client": client}
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def ray_addresses() -> list:
    """Every address the Ray cluster reports for its nodes (NodeManagerAddress, GCS ...)."""
    import ray
    out = []
    for node in ray.nodes():
        for k in ("NodeManagerAddress", "NodeManagerHostname"):
            v = node.get(k)
            if v and k == "NodeManagerAddress":
                out.append(v)
    ctx = ray.get_runtime_context()
    gcs = getattr(ctx, "gcs_address", None)
    if gcs:
        out.append(gcs.rsplit(":", 1)[0])
    return out


def dask_addresses(client) -> list:
    """The scheduler's and every worker's address (host part)."""
    from urllib.parse import urlparse
    info = client.scheduler_info()
    addrs = [info.get("address", "")] + list(info.get("workers", {}))
    return [urlparse(a).hostname or a for a in addrs if a]
