"""Closed-loop log: one row per control step, preallocated, written to CSV or MCAP.

All values in SI units, task frame (see :mod:`mpic.model.robot_model` for the conventions;
f is the wrench the end effector exerts on the environment).  The file format follows
the extension of the path: ``.csv`` or ``.mcap`` (:func:`log_format`).

CSV: written incrementally and flushed about once per simulated second, so a killed
process leaves a valid file up to the last flushed row.  Each flush is one ``write``
system call of whole rows on an unbuffered file; should a kill still cut a block short
(the kernel may stop a large write at a page boundary on a fatal signal),
:func:`read_csv` drops the incomplete last line, so every row it returns is complete.

MCAP (https://mcap.dev, opens in Foxglove and PlotJuggler): JSON-encoded messages, one
message per control step on each channel of :data:`MCAP_CHANNELS` (``/ee/pose``,
``/ee/velocity``, ``/ee/acceleration``, ``/command/u``, ``/wrench/measured``,
``/reference``, ``/controller/status``, ``/joints``; with an impedance schedule or a tank
also ``/impedance`` of :data:`MCAP_OPTIONAL_CHANNELS`; columns outside them go to
``/log/other``), each channel with a JSON Schema (encoding ``jsonschema``) that names
fields and units.  log_time = publish_time = the simulated time t [ns], sequence = the
step index.  Non-finite values are written as ``null`` (the schemas say ``number``; a
strict validator rejects such a sample) and read back as NaN.  The column order is
kept in the metadata record ``mpic.log`` and each channel's ``columns`` metadata, so
:func:`read_mcap` rebuilds the same table as :func:`read_csv`.

The rows of a flush (about one simulated second) become one chunk (zstd-compressed
when ``zstandard`` is installed) followed by its message indexes, and the whole block
goes to the file in one ``write`` call; the steps themselves only fill the
preallocated array (the encoding runs at the flush).  A killed process leaves the
header and every flushed chunk, but no summary or footer (written by :meth:`SimLog.close`
only): such a file is *unindexed*.  :func:`read_mcap` reads it up to the last complete
chunk (a chunk cut short is dropped); tools that need the summary can rebuild it with
``mcap recover`` of the mcap command-line tool.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mpic.logs.columns import (COLUMNS, FAULT_COLUMNS, IMPEDANCE_COLUMNS, TASK_COLUMNS,  # noqa: F401 (re-exported)
                               TASK_LAYOUT, _joint_columns, _xyz, columns)
from mpic.logs.mcap_format import (MCAP_CHANNELS, MCAP_OPTIONAL_CHANNELS, _mcap_channels,  # noqa: F401
                                   _McapSink, _write_all, mcap_channels, read_mcap_table)

__all__ = ["COLUMNS", "FAULT_COLUMNS", "IMPEDANCE_COLUMNS", "MCAP_CHANNELS", "MCAP_OPTIONAL_CHANNELS", "SimLog", "columns", "log_format", "read_csv",
           "read_mcap", "read_log"]

#: file formats by extension (lower case)
FORMATS = {".csv": "csv", ".mcap": "mcap"}


def log_format(path: str | os.PathLike) -> str:
    """"csv" or "mcap" from the extension of path (case-insensitive); ValueError otherwise."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"path={str(path)!r}: unknown log extension {ext or '(none)'!r} "
                         f"(expected {' or '.join(FORMATS)})")
    return FORMATS[ext]


class _CsvSink:
    """Rows as ``%.10g`` text, one write() per block on an unbuffered file."""

    def __init__(self, path: Path, columns):
        self._fh = open(path, "wb", buffering=0)
        _write_all(self._fh, (",".join(columns) + "\n").encode())
        self._fmt = ",".join(["%.10g"] * len(columns)) + "\n"

    def write(self, block: np.ndarray, start: int) -> None:
        fmt = self._fmt
        _write_all(self._fh, "".join(fmt % tuple(r) for r in block.tolist()).encode())

    def close(self) -> None:
        self._fh.close()


class SimLog:
    """Preallocated log of ``n_rows`` control steps.

    Attributes ``data`` (n_rows x len(COLUMNS)), ``n`` (rows filled), and per-quantity
    views via ``log["p_x"]`` or :meth:`block` (e.g. ``log.block("p")`` -> (n, 3)).
    ``path``: optional log file written incrementally, CSV or MCAP by its extension
    (``.csv``, ``.mcap``; see the module docstring); ``flush_rows``: rows per flush.
    """

    # the task slices of the row (class constants T, P, V, ..., M: the column map
    # TASK_LAYOUT of mpic.logs.columns, set below the class)
    # the joint slices Q, DQ, TAU (q1..qn, dq1..dqn, tau1..taun) and the column numbers FLAGS,
    # CTRL_FLAGS (with FAULT_COLUMNS: FaultFlag bits; MpicOutput.flags) depend on the columns:
    # instance attributes, set by __init__ (None when the log has no such columns)

    def __init__(self, n_rows: int, path: str | os.PathLike | None = None,
                 flush_rows: int = 500, columns=COLUMNS):
        if n_rows < 0:
            raise ValueError(f"n_rows={n_rows!r}: must be >= 0")
        if flush_rows < 1:
            raise ValueError(f"flush_rows={flush_rows!r}: must be >= 1")
        self.columns = list(columns)
        self.index = {c: i for i, c in enumerate(self.columns)}
        for attr, prefix in (("Q", "q"), ("DQ", "dq"), ("TAU", "tau")):
            cols = _joint_columns(self.columns, prefix)
            idx = [self.index[c] for c in cols]
            contiguous = bool(idx) and idx == list(range(idx[0], idx[0] + len(idx)))
            setattr(self, attr, slice(idx[0], idx[0] + len(idx)) if contiguous else (idx or None))
        self.n_joints = len(_joint_columns(self.columns, "q"))
        self.FLAGS = self.index.get("flags")
        self.CTRL_FLAGS = self.index.get("ctrl_flags")
        self.data = np.full((int(n_rows), len(self.columns)), np.nan)
        self.n = 0
        self.flush_rows = int(flush_rows)
        self.path = None if path is None else Path(path)
        self.format = None if path is None else log_format(path)
        self._sink = None
        self._written = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sink = _McapSink if self.format == "mcap" else _CsvSink
            self._sink = sink(self.path, self.columns)

    @staticmethod
    def check_path(path):
        """path unchanged if None or its extension names a log format; ValueError otherwise."""
        if path is not None:
            log_format(path)
        return path

    # ------------------------------------------------------------------ writing
    def next_row(self) -> np.ndarray:
        """View of the next row to fill (advances ``n``; flushes when due)."""
        if self.n >= len(self.data):
            raise ValueError(f"SimLog: all {len(self.data)} rows used")
        row = self.data[self.n]
        self.n += 1
        if self._sink is not None and self.n - self._written > self.flush_rows:
            self.flush(upto=self.n - 1)   # the new row is not filled yet
        return row

    def reserve(self, count: int) -> np.ndarray:
        """View (count, columns) of the next ``count`` rows to fill (advances ``n``; flushes the
        rows filled before them when due)."""
        if count < 0 or self.n + count > len(self.data):
            raise ValueError(f"SimLog: {count} rows asked, {len(self.data) - self.n} left")
        rows = self.data[self.n:self.n + count]
        n0 = self.n
        self.n += count
        if self._sink is not None and self.n - self._written > self.flush_rows:
            self.flush(upto=n0)
        return rows

    def flush(self, upto: int | None = None) -> None:
        """Write filled rows [written, upto) to the file and flush it."""
        if self._sink is None:
            return
        upto = self.n if upto is None else upto
        if upto > self._written:
            self._sink.write(self.data[self._written:upto], self._written)
            self._written = upto

    def close(self) -> None:
        """Flush everything and close the file (the log stays readable in memory)."""
        if self._sink is not None:
            try:
                self.flush()
            finally:
                sink, self._sink = self._sink, None
                sink.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ reading
    def __len__(self):
        return self.n

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.index:
            raise ValueError(f"column {name!r}: unknown (columns: {self.columns})")
        return self.data[: self.n, self.index[name]]

    def block(self, prefix: str) -> np.ndarray:
        """(n, k) array of the columns ``prefix_*`` / ``prefix<digit>`` in order,
        e.g. "p" -> p_x p_y p_z, "q" -> q1..qn (in joint order)."""
        cols = [i for c, i in self.index.items() if c.startswith(prefix + "_") and c[len(prefix) + 1:] in _xyz]
        cols += [self.index[c] for c in _joint_columns(self.columns, prefix)]
        if not cols:
            raise ValueError(f"prefix {prefix!r}: no such columns")
        return self.data[: self.n, cols]

    @property
    def t(self) -> np.ndarray:
        return self.data[: self.n, 0]

    def pose(self) -> np.ndarray:
        """(n, 6) [p; o]."""
        return np.hstack([self.block("p"), self.block("o")])

    def to_dict(self) -> dict:
        return {c: self.data[: self.n, i] for c, i in self.index.items()}


for _key, _where in TASK_LAYOUT.items():
    setattr(SimLog, _key, _where)
del _key, _where


def read_csv(path: str | os.PathLike) -> SimLog:
    """Load a CSV written by :class:`SimLog` (rows up to the last flush; an incomplete
    last line, left by a process killed in the middle of a write, is dropped)."""
    path = Path(path)
    with open(path) as fh:
        text = fh.read()
    lines = text.split("\n")
    if not lines or not lines[0]:
        raise ValueError(f"path={str(path)!r}: no header line")
    header = lines[0].strip().split(",")
    body = lines[1:-1]            # the last element is "" or an incomplete line
    for i, ln in enumerate(body):
        if ln.count(",") != len(header) - 1:
            raise ValueError(f"path={str(path)!r}: row {i}: {ln.count(',') + 1} values, "
                             f"{len(header)} columns")
    arr = (np.loadtxt(body, delimiter=",", ndmin=2) if body
           else np.zeros((0, len(header))))
    if arr.size and arr.shape[1] != len(header):
        raise ValueError(f"path={str(path)!r}: {arr.shape[1]} values per row, {len(header)} columns")
    log = SimLog(len(arr), columns=header)
    log.data[:] = arr.reshape(len(arr), len(header))
    log.n = len(arr)
    return log

def read_mcap(path: str | os.PathLike) -> SimLog:
    """Load an MCAP written by :class:`SimLog` (the same table as :func:`read_csv` of the
    same run, values exact to the float).  A file left by a killed process (no summary,
    maybe a chunk cut short) is read up to its last complete chunk."""
    return read_mcap_table(path, lambda n, cols: SimLog(n, columns=cols))


def read_log(path: str | os.PathLike) -> SimLog:
    """Load a log written by :class:`SimLog`, CSV or MCAP by the extension of path."""
    fmt = log_format(path)
    if not Path(path).is_file():
        raise FileNotFoundError(f"path={str(path)!r}: no such file")
    return read_mcap(path) if fmt == "mcap" else read_csv(path)
