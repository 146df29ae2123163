"""Crash-safe results of a sweep in DIR.

* ``DIR/runs/<key>.json``: one small file per finished run (its row), written to a temporary
  name and renamed, so a killed sweep (Ctrl+C, SIGKILL) leaves only whole rows;
* ``DIR/results.parquet`` (pyarrow) and ``DIR/results.csv``: the table of every row of
  ``runs/``, rewritten atomically (temporary file + rename) while the sweep goes and at its
  end; a restarted sweep merges ``runs/`` again, so the table is complete even when a kill
  came between a run and the next rewrite.
* ``DIR/sweep.json``: the command (task, grid, random, seeds, options) for ``--report``.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

__all__ = ["Store", "FIRST_COLUMNS"]

FIRST_COLUMNS = ("key", "index", "seed", "error", "wall_s")


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Store:
    def __init__(self, out_dir):
        self.dir = Path(out_dir)
        self.runs = self.dir / "runs"

    def create(self) -> "Store":
        self.runs.mkdir(parents=True, exist_ok=True)
        # a killed sweep can leave the temporary file of a row it was writing (never renamed,
        # so never read): a new sweep on the directory removes them (the run is redone)
        for tmp in list(self.runs.glob(".*.tmp")) + list(self.dir.glob(".*.tmp")):
            try:
                tmp.unlink()
            except OSError:
                pass
        return self

    def done_keys(self) -> set:
        """Keys of the runs with a row in runs/ (failed ones included)."""
        if not self.runs.is_dir():
            return set()
        return {p.stem for p in self.runs.glob("*.json")}

    def failed_keys(self) -> set:
        return {r["key"] for r in self.rows() if r.get("error")}

    def add(self, row: dict) -> None:
        data = json.dumps({k: _clean(v) for k, v in row.items()}, sort_keys=True).encode()
        _atomic_write(self.runs / f"{row['key']}.json", data)

    def forget(self, key: str) -> None:
        try:
            (self.runs / f"{key}.json").unlink()
        except FileNotFoundError:
            pass

    def rows(self) -> list:
        out = []
        for p in sorted(self.runs.glob("*.json")) if self.runs.is_dir() else ():
            try:
                out.append(json.loads(p.read_text()))
            except (OSError, ValueError):       # not ours (renamed files are always whole)
                continue
        return out

    def table(self):
        """The rows as a pandas DataFrame, in run order."""
        import pandas as pd
        rows = self.rows()
        df = pd.DataFrame(rows)
        if df.empty:
            return pd.DataFrame(columns=list(FIRST_COLUMNS))
        df = df.drop(columns=[c for c in ("traceback", "pid") if c in df.columns])
        for c in df.columns:
            if df[c].dtype == object and c not in ("key", "error") and not c.startswith("ov."):
                df[c] = pd.to_numeric(df[c].replace({"inf": math.inf, "-inf": -math.inf}), errors="coerce")
        ov = sorted(c for c in df.columns if c.startswith("ov."))
        first = [c for c in ("key", "index") if c in df.columns] + ov + \
                [c for c in FIRST_COLUMNS[2:] if c in df.columns]
        df = df[first + [c for c in df.columns if c not in first]]
        return df.sort_values("index", kind="stable").reset_index(drop=True)

    def write_table(self):
        """Rewrite results.parquet and results.csv from runs/ (atomic); returns the table."""
        import io

        df = self.table()
        pq = df.copy()
        for c in pq.columns:        # override columns may mix types (null, lists): as text
            if c.startswith("ov.") and pq[c].map(type).nunique() > 1:
                pq[c] = pq[c].map(json.dumps)
            elif c.startswith("ov.") and len(pq) and isinstance(pq[c].iloc[0], (list, dict)):
                pq[c] = pq[c].map(json.dumps)
        buf = io.BytesIO()
        pq.to_parquet(buf, engine="pyarrow", index=False)
        _atomic_write(self.dir / "results.parquet", buf.getvalue())
        _atomic_write(self.dir / "results.csv", df.to_csv(index=False).encode())
        return df

    def write_meta(self, meta: dict) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        _atomic_write(self.dir / "sweep.json", json.dumps(meta, indent=1, default=str).encode())

    def read_meta(self) -> dict:
        p = self.dir / "sweep.json"
        return json.loads(p.read_text()) if p.is_file() else {}
