"""Closed-loop log: one row per control step, preallocated, written to CSV.

All values in SI units, task frame (see :mod:`mpic.robot.model` for the conventions;
f is the wrench the end effector exerts on the environment).  The CSV is written
incrementally and flushed about once per simulated second, so a killed process leaves
a valid file up to the last flushed row.  Each flush is one ``write`` system call of
whole rows on an unbuffered file; should a kill still cut a block short (the kernel
may stop a large write at a page boundary on a fatal signal), :func:`read_csv` drops
the incomplete last line, so every row it returns is complete.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "FAULT_COLUMNS", "SimLog", "read_csv"]

_xyz = ("x", "y", "z")


def _c(prefix, suffixes=_xyz):
    return [f"{prefix}_{s}" for s in suffixes]


#: column names, in order
COLUMNS = (
    ["t"] + _c("p") + _c("v") + _c("a") + _c("u") + _c("f")
    + _c("pr") + _c("vr") + _c("ar")
    + ["status", "slack", "solve_time"]
    + _c("o") + _c("w") + ["u_rx", "u_ry", "u_rz"] + _c("m")
    + [f"q{i}" for i in range(1, 8)] + [f"dq{i}" for i in range(1, 8)]
    + [f"tau{i}" for i in range(1, 8)]
)

#: extra columns written when a simulation logs its fault flags (appended after COLUMNS):
#: ``flags`` = mpic.sim.sensors.FaultFlag bits, ``ctrl_flags`` = the core's MpicOutput.flags
FAULT_COLUMNS = ("flags", "ctrl_flags")


class SimLog:
    """Preallocated log of ``n_rows`` control steps.

    Attributes ``data`` (n_rows x len(COLUMNS)), ``n`` (rows filled), and per-quantity
    views via ``log["p_x"]`` or :meth:`block` (e.g. ``log.block("p")`` -> (n, 3)).
    ``path``: optional CSV file written incrementally; ``flush_rows``: rows per flush.
    """

    # slices of the row (class constants)
    T = 0
    P = slice(1, 4)
    V = slice(4, 7)
    A = slice(7, 10)
    U = slice(10, 13)
    F = slice(13, 16)
    PR = slice(16, 19)
    VR = slice(19, 22)
    AR = slice(22, 25)
    STATUS, SLACK, SOLVE_TIME = 25, 26, 27
    O = slice(28, 31)
    W = slice(31, 34)
    UR = slice(34, 37)
    M = slice(37, 40)
    Q = slice(40, 47)
    DQ = slice(47, 54)
    TAU = slice(54, 61)
    FLAGS, CTRL_FLAGS = 61, 62   # with FAULT_COLUMNS: FaultFlag bits; MpicOutput.flags

    def __init__(self, n_rows: int, path: str | os.PathLike | None = None,
                 flush_rows: int = 500, columns=COLUMNS):
        if n_rows < 0:
            raise ValueError(f"n_rows={n_rows!r}: must be >= 0")
        if flush_rows < 1:
            raise ValueError(f"flush_rows={flush_rows!r}: must be >= 1")
        self.columns = list(columns)
        self.index = {c: i for i, c in enumerate(self.columns)}
        self.data = np.full((int(n_rows), len(self.columns)), np.nan)
        self.n = 0
        self.flush_rows = int(flush_rows)
        self.path = None if path is None else Path(path)
        self._fh = None
        self._written = 0
        self._fmt = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb", buffering=0)     # one write() per block
            self._write((",".join(self.columns) + "\n").encode())
            self._fmt = ",".join(["%.10g"] * len(self.columns)) + "\n"

    # ------------------------------------------------------------------ writing
    def next_row(self) -> np.ndarray:
        """View of the next row to fill (advances ``n``; flushes when due)."""
        if self.n >= len(self.data):
            raise ValueError(f"SimLog: all {len(self.data)} rows used")
        row = self.data[self.n]
        self.n += 1
        if self._fh is not None and self.n - self._written > self.flush_rows:
            self.flush(upto=self.n - 1)   # the new row is not filled yet
        return row

    def flush(self, upto: int | None = None) -> None:
        """Write filled rows [written, upto) to the CSV and flush the file."""
        if self._fh is None:
            return
        upto = self.n if upto is None else upto
        if upto > self._written:
            fmt = self._fmt
            block = "".join(fmt % tuple(r) for r in self.data[self._written:upto].tolist())
            self._write(block.encode())
            self._written = upto

    def _write(self, b: bytes) -> None:
        """Write all of b (a raw file may accept less than asked)."""
        view = memoryview(b)
        while len(view):
            k = self._fh.write(view)
            view = view[k:]

    def close(self) -> None:
        """Flush everything and close the CSV (the log stays readable in memory)."""
        if self._fh is not None:
            self.flush()
            self._fh.close()
            self._fh = None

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
        e.g. "p" -> p_x p_y p_z, "q" -> q1..q7."""
        cols = [i for c, i in self.index.items()
                if c.startswith(prefix + "_") and c[len(prefix) + 1:] in _xyz
                or (c.startswith(prefix) and c[len(prefix):].isdigit())]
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
