"""mpic sweep (issue #18): same rows under local / Ray / Dask, resume after SIGKILL, failed runs
recorded, bad input refused before any run, rows reproducible with a plain Simulation."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

import mpic.experiments.sweep as sweep  # noqa: E402
from mpic.experiments.sweep.metrics import run_metrics  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable

TASK = """\
name: sweep_short
duration: {duration}
robot:
  model: iiwa14
controller:
  type: mpic
  horizon: 5
  rate: 500
limits:
  delta_u_min: -0.1
  delta_u_max: 0.1
  velocity_max: [0.05, 0.05, null]
  position_min: [-0.004, null, null]
reference:
  type: waypoints
  start: 0.1
  points:
    - [-0.01, 0.01, -0.03]
  durations: [0.4]
scene:
  table: true
"""
GRID = {"controller.horizon": [5, 10], "limits.delta_u_max": [0.05, 0.1]}
#: columns that depend on the machine's timing, not on the simulation
TIMING = ("wall_s", "update_p99_us", "pid")


def _task(tmp_path, duration=0.6) -> Path:
    p = tmp_path / "short.yaml"
    p.write_text(TASK.format(duration=duration))
    return p


def _metrics(df):
    cols = [c for c in df.columns if c not in TIMING]
    return df.sort_values("key")[cols].reset_index(drop=True)


def _cli(*args, **kw):
    return subprocess.run([PY, "-m", "mpic.cli", "sweep", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, **kw)


# ------------------------------------------------------------------ (a) same rows everywhere
def _can_unshare() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare / ip not found"
    r = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up && ip -o addr"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return f"unshare -n failed ({r.stderr.strip()[:80]}): needs root"
    return None


CLUSTER_SCRIPT = """\
import json, sys
import mpic.experiments.sweep as sweep
from mpic.experiments.sweep.executors import open_executor

if __name__ == "__main__":
    name, task, grid = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    with open_executor(name, workers=2) as (ex, info):
        addrs = list(info["addresses"])
        df = sweep.run(task, grid=grid, seeds=3, executor=ex, progress=False)
        if name == "ray":
            from mpic.experiments.sweep.executors import ray_addresses
            addrs += ray_addresses()
        else:
            from mpic.experiments.sweep.executors import dask_addresses
            addrs += dask_addresses(info["client"])
    print("RESULT" + json.dumps({"addresses": addrs, "rows": df.to_dict(orient="records")}, default=str))
"""


def _cluster_rows(name, task, tmp_path):
    script = tmp_path / f"cluster_{name}.py"
    script.write_text(CLUSTER_SCRIPT)
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    # a private network namespace with only a loopback interface: no other address exists
    cmd = f"ip link set lo up && exec {PY} {script} {name} {task} '{json.dumps(GRID)}'"
    r = subprocess.run(["unshare", "-n", "sh", "-c", cmd], capture_output=True, text=True, env=env,
                       timeout=240)
    line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT")), None)
    if line is None:
        pytest.skip(f"{name} cluster did not start in the loopback namespace (rc {r.returncode}): "
                    f"{r.stderr.strip().splitlines()[-1:] }")
    res = json.loads(line[len("RESULT"):])
    return res["addresses"], pd.DataFrame(res["rows"])


@pytest.mark.cluster
@pytest.mark.parametrize("name", ["ray", "dask"])
def test_same_rows_local_and_cluster(name, tmp_path, local_rows):
    pytest.importorskip({"ray": "ray", "dask": "distributed"}[name])
    why = _can_unshare()
    if why:
        pytest.skip(why)
    task, ref = local_rows
    addrs, df = _cluster_rows(name, task, tmp_path)
    assert addrs and all(a == "127.0.0.1" for a in addrs), addrs
    assert len(df) == 12 and (df["error"] == "").all(), df["error"].tolist()
    a, b = _metrics(ref), _metrics(df)
    assert list(a["key"]) == list(b["key"])
    num = [c for c in a.columns if c not in ("key", "error") and not c.startswith("ov.")]
    np.testing.assert_array_equal(a[num].to_numpy(float), b[num].to_numpy(float))


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    d = tmp_path_factory.mktemp("local")
    task = _task(d)
    df = sweep.run(task, grid=GRID, seeds=3, executor="local", workers=2, out=d / "sweep",
                   progress=False)
    return task, df


def test_local_sweep_table(local_rows, tmp_path):
    task, df = local_rows
    assert len(df) == 12 and df["key"].is_unique and (df["error"] == "").all()
    assert set(df["seed"]) == {0, 1, 2}
    for c in ("track_err_max", "track_err_rms", "viol_max", "viol_position_min_x",
              "viol_velocity_max_x", "viol_velocity_max_y", "viol_delta_u_max_x", "force_peak",
              "time_optimal", "update_p99_us", "wall_s"):
        assert c in df.columns and df[c].notna().all(), c
    out = Path(task).parent / "sweep"
    t = pd.read_parquet(out / "results.parquet")
    assert len(t) == 12 and len(pd.read_csv(out / "results.csv")) == 12
    assert (out / "report.md").is_file() and (out / "heatmap_track_err_rms.png").is_file()
    assert (out / "pareto.png").is_file() and not (out / "logs").exists()
    # the report from the table alone
    for p in out.glob("*.png"):
        p.unlink()
    r = _cli("--report", out)
    assert r.returncode == 0, r.stderr
    assert len(list(out.glob("*.png"))) >= 4
    # the same sweep again: nothing to do, the same table
    again = sweep.run(task, grid=GRID, seeds=3, out=out, progress=False, report=False)
    pd.testing.assert_frame_equal(_metrics(again), _metrics(df))
    # a plain concurrent.futures executor is accepted
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(1) as ex:
        one = sweep.run(task, grid={"controller.horizon": [5]}, seeds=[1], executor=ex, progress=False)
    row = df[(df["ov.controller.horizon"] == 5) & (df["ov.limits.delta_u_max"] == 0.1) & (df["seed"] == 1)]
    assert one["key"].iloc[0] == row["key"].iloc[0]     # horizon 5 and du 0.1 are the file's values
    assert one["track_err_max"].iloc[0] == row["track_err_max"].iloc[0]


# ------------------------------------------------------------------ (e) reproducible
def test_row_reproduced_by_a_plain_simulation(local_rows):
    from mpic.tasks import load_task
    task, df = local_rows
    row = df.iloc[7]
    ov = {k[3:]: (v.item() if hasattr(v, "item") else v) for k, v in row.items() if k.startswith("ov.")}
    ov["seed"] = int(row["seed"])
    cfg = load_task(task, ov)
    sim = cfg.make_simulation()
    m = run_metrics(cfg, sim, sim.run())
    for k, v in m.items():
        if k in TIMING:
            continue
        assert abs(v - row[k]) <= 1e-12 * max(1.0, abs(v)), (k, v, row[k])


# ------------------------------------------------------------------ (b) resume after SIGKILL
def test_resume_after_sigkill(tmp_path):
    task = _task(tmp_path, duration=1.0)
    out = tmp_path / "sweep"
    args = [task, "--grid", "controller.horizon=5,10", "--grid", "limits.delta_u_max=0.05,0.1",
            "--seeds", "3", "--out", out, "--workers", "1", "--quiet"]
    p = subprocess.Popen([PY, "-m", "mpic.cli", "sweep", *map(str, args)], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    runs = out / "runs"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60:
        if runs.is_dir() and len(list(runs.glob("*.json"))) >= 5:
            break
        time.sleep(0.01)
    os.killpg(p.pid, signal.SIGKILL)                 # the sweep and its worker processes
    p.wait()
    before = {f.name: (f.stat().st_mtime_ns, f.read_text()) for f in runs.glob("*.json")}
    assert 5 <= len(before) < 12, len(before)
    r = _cli(*args)
    assert r.returncode == 0, r.stderr
    t = pd.read_parquet(out / "results.parquet")
    assert len(t) == 12 and t["key"].is_unique and (t["error"] == "").all()
    assert sorted(t["index"]) == list(range(12))
    for name, (mtime, text) in before.items():      # finished runs were not redone
        f = runs / name
        assert f.stat().st_mtime_ns == mtime and f.read_text() == text
    assert len(list(runs.glob("*.json"))) == 12 and not list(runs.glob(".*.tmp"))


# ------------------------------------------------------------------ (c) failures recorded
def test_failed_runs_recorded(tmp_path):
    task = _task(tmp_path)
    # 300 Hz: the control period is no multiple of the 1 ms physics step -> Simulation raises
    df = sweep.run(task, grid={"controller.rate": [500, 300]}, seeds=2, workers=2,
                   out=tmp_path / "sweep", progress=False)
    assert len(df) == 4
    bad, good = df[df["ov.controller.rate"] == 300], df[df["ov.controller.rate"] == 500]
    assert (bad["error"].str.contains("control period")).all(), bad["error"].tolist()
    assert (good["error"] == "").all() and good["track_err_max"].notna().all()
    assert "Failed runs" in (tmp_path / "sweep" / "report.md").read_text()
    # a run over --run-timeout is recorded as such
    t = sweep.run(task, grid={"controller.horizon": [7]}, seeds=1, workers=1, run_timeout=0.01,
                  out=tmp_path / "timeout", progress=False)
    assert t["error"].iloc[0].startswith("RunTimeout"), t["error"].iloc[0]


# ------------------------------------------------------------------ (d) bad input
@pytest.mark.parametrize("args, expect", [
    (["--grid", "controller.horizn=5,10"], "controller.horizn: unknown key (did you mean 'horizon'?)"),
    (["--grid", "controller.horizon=5,abc"], "controller.horizon: must be an integer, got 'abc'"),
    (["--grid", "scene.table.friction=0.1"], "did you mean scene.friction?"),
    (["--grid", "impedance.stiffness[9]=100"], "index 9 out of range"),
    (["--grid", "controller.horizon=5", "--executor", "spark"], "--executor 'spark': unknown"),
    (["--random", "scene.friction=gauss(0,1)"], "expected one of normal"),
    (["--grid", "controller.horizon=5", "--seeds", "3-1"], "--seeds"),
])
def test_bad_input_exit_2_before_any_run(tmp_path, args, expect):
    task = _task(tmp_path)
    out = tmp_path / "sweep"
    r = _cli(task, *args, "--out", out)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mpic sweep: error: "), r.stderr
    assert expect in lines[0], lines[0]
    assert not out.exists()                             # nothing ran, nothing written
