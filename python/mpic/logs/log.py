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

import json
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "FAULT_COLUMNS", "IMPEDANCE_COLUMNS", "MCAP_CHANNELS", "MCAP_OPTIONAL_CHANNELS", "SimLog", "columns", "log_format", "read_csv",
           "read_mcap", "read_log"]

#: file formats by extension (lower case)
FORMATS = {".csv": "csv", ".mcap": "mcap"}

_xyz = ("x", "y", "z")


def _c(prefix, suffixes=_xyz):
    return [f"{prefix}_{s}" for s in suffixes]


#: the task-space columns, in order (then the joint columns q1..qn, dq1..dqn, tau1..taun)
TASK_COLUMNS = (
    ["t"] + _c("p") + _c("v") + _c("a") + _c("u") + _c("f")
    + _c("pr") + _c("vr") + _c("ar")
    + ["status", "slack", "solve_time"]
    + _c("o") + _c("w") + ["u_rx", "u_ry", "u_rz"] + _c("m")
)


def columns(n_joints: int = 7) -> list:
    """Column names of the log of an arm with ``n_joints`` joints: the task-space columns,
    then ``q1..qn``, ``dq1..dqn`` and ``tau1..taun``."""
    if isinstance(n_joints, bool) or not isinstance(n_joints, (int, np.integer)) or n_joints < 1:
        raise ValueError(f"n_joints={n_joints!r}: must be an integer >= 1")
    n = int(n_joints)
    return (list(TASK_COLUMNS) + [f"q{i}" for i in range(1, n + 1)]
            + [f"dq{i}" for i in range(1, n + 1)] + [f"tau{i}" for i in range(1, n + 1)])


def _joint_columns(cols, prefix: str) -> list:
    """``prefix1..prefixN`` present in cols, in joint order."""
    found = [(int(c[len(prefix):]), c) for c in cols
             if c.startswith(prefix) and c[len(prefix):].isdigit()]
    return [c for _, c in sorted(found)]


#: column names of a 7-joint arm (the bundled iiwa 14 and the FR3)
COLUMNS = columns(7)

#: extra columns written when a simulation logs its fault flags (appended after COLUMNS):
#: ``flags`` = mpic.sim.sensors.FaultFlag bits, ``ctrl_flags`` = the core's MpicOutput.flags
FAULT_COLUMNS = ("flags", "ctrl_flags")

_axes6 = ("x", "y", "z", "rx", "ry", "rz")

#: extra columns written when a simulation has an impedance schedule or an energy tank
#: (appended after COLUMNS and FAULT_COLUMNS): tank energy [J] (NaN without a tank), 1 when
#: the tank applied the desired change only in part (else 0), the diagonal of the desired
#: (schedule) and of the applied (after the tank) K_v [N/m | Nm/rad], axes x y z rx ry rz
IMPEDANCE_COLUMNS = (("tank_energy", "tank_limited") + tuple(_c("stiffness_desired", _axes6))
                     + tuple(_c("stiffness_applied", _axes6)))

#: MCAP channels: (topic, schema name, description, fields); a field is
#: (kind, key, columns, unit, description) with kind "vec" ({x, y, z}), "arr" (list),
#: "num" or "int" (one column).  Fields whose columns are not all in the log are left
#: out, channels without fields too; columns in no field go to ``/log/other``.
MCAP_CHANNELS = (
    ("/ee/pose", "mpic.EndEffectorPose", "tool-tip pose in the task frame (measured: encoders + FK)", (
        ("vec", "position", _c("p"), "m", "tool-tip position"),
        ("vec", "orientation", _c("o"), "rad", "orientation error log(R_ref^T R), a rotation vector "
                                              "in task axes"))),
    ("/ee/velocity", "mpic.EndEffectorVelocity", "tool-tip twist (the filtered estimate the "
                                                 "controller used)", (
        ("vec", "linear", _c("v"), "m/s", "linear velocity"),
        ("vec", "angular", _c("w"), "rad/s", "angular velocity"))),
    ("/ee/acceleration", "mpic.EndEffectorAcceleration", "tool-tip acceleration (causal estimate)", (
        ("vec", "linear", _c("a"), "m/s^2", "linear acceleration"),)),
    ("/command/u", "mpic.Command", "commanded task acceleration u (the controller's output)", (
        ("vec", "linear", _c("u"), "m/s^2", "linear part"),
        ("vec", "angular", ["u_rx", "u_ry", "u_rz"], "rad/s^2", "angular part"))),
    ("/wrench/measured", "mpic.Wrench", "filtered F/T wrench the end effector exerts on the "
                                        "environment, at the tool tip", (
        ("vec", "force", _c("f"), "N", "force"),
        ("vec", "torque", _c("m"), "Nm", "torque"))),
    ("/reference", "mpic.Reference", "reference trajectory, translational part", (
        ("vec", "position", _c("pr"), "m", "reference position p_r"),
        ("vec", "velocity", _c("vr"), "m/s", "reference velocity v_r"),
        ("vec", "acceleration", _c("ar"), "m/s^2", "reference acceleration a_r (feed-forward)"))),
    ("/controller/status", "mpic.ControllerStatus", "controller status of the step", (
        ("int", "status", ["status"], "", "mpic.Status value (IC: 0; braking: -1)"),
        ("num", "slack", ["slack"], "", "slack of the soft constraints"),
        ("num", "solve_time", ["solve_time"], "s", "controller update time"),
        ("int", "flags", ["flags"], "", "mpic.sim.sensors.FaultFlag bits"),
        ("int", "ctrl_flags", ["ctrl_flags"], "", "MpicOutput.flags of the core"))),
    # the joint columns are those of the log (q1..qn, any n): filled in by _mcap_channels
    ("/joints", "mpic.JointState", "joint state and commanded torque, joints 1..n", (
        ("arr", "q", "q", "rad", "measured joint positions"),
        ("arr", "dq", "dq", "rad/s", "joint velocities"),
        ("arr", "tau", "tau", "Nm", "commanded joint torques"))),
)

#: MCAP channels of optional column groups, in the form of MCAP_CHANNELS, written after them
#: when the log has their columns: ``/impedance`` (IMPEDANCE_COLUMNS: impedance schedule, tank)
MCAP_OPTIONAL_CHANNELS = (
    ("/impedance", "mpic.VariableImpedance", "online variable impedance: the schedule's "
                                             "stiffness, the applied one and the energy tank", (
        ("arr", "stiffness_desired", _c("stiffness_desired", _axes6), "N/m, Nm/rad",
         "diagonal of the desired K_v (x y z rx ry rz)"),
        ("arr", "stiffness_applied", _c("stiffness_applied", _axes6), "N/m, Nm/rad",
         "diagonal of the applied K_v, after the energy tank (x y z rx ry rz)"),
        ("num", "tank_energy", ["tank_energy"], "J", "energy tank level (null: no tank)"),
        ("int", "tank_limited", ["tank_limited"], "", "1: the tank applied the change only in part"))),
)

_MCAP_META = "mpic.log"        # name of the metadata record holding the column order
_MCAP_FORMAT = "mpic-simlog-1"


def log_format(path: str | os.PathLike) -> str:
    """"csv" or "mcap" from the extension of path (case-insensitive); ValueError otherwise."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"path={str(path)!r}: unknown log extension {ext or '(none)'!r} "
                         f"(expected {' or '.join(FORMATS)})")
    return FORMATS[ext]


def _write_all(fh, b) -> None:
    """Write all of b to a raw file (which may accept less than asked)."""
    view = memoryview(b)
    while len(view):
        k = fh.write(view)
        view = view[k:]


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


class _OneWrite:
    """Output stream for the mcap Writer: collects what it writes and hands it to the file
    in one write() call per :meth:`flush` (tell() counts what is pending)."""

    def __init__(self, fh):
        self._fh, self._buf, self._pos = fh, bytearray(), 0

    def write(self, b) -> int:
        self._buf += b
        return len(b)

    def tell(self) -> int:
        return self._pos + len(self._buf)

    def flush(self) -> None:
        if self._buf:
            _write_all(self._fh, self._buf)
            self._pos += len(self._buf)
            self._buf = bytearray()


class _Channel:
    """One MCAP channel: the columns it carries and the printf templates of its JSON."""

    def __init__(self, topic, schema_name, description, fields, index):
        props, fast, slow, cols, ints = {}, [], [], [], []
        for kind, key, fcols, unit, desc in fields:
            d = f"{desc} [{unit}]" if unit else desc
            k = json.dumps(key).replace("%", "%%")
            ph = "%d" if kind == "int" else "%r"    # %r: shortest repr that round-trips
            if kind == "vec":
                props[key] = {"type": "object", "description": d,
                              "properties": {a: {"type": "number"} for a in _xyz},
                              "required": list(_xyz)}
                form = k + ':{"x":%s,"y":%s,"z":%s}'
            elif kind == "arr":
                props[key] = {"type": "array", "description": d, "items": {"type": "number"},
                              "minItems": len(fcols), "maxItems": len(fcols)}
                form = k + ":[" + ",".join(["%s"] * len(fcols)) + "]"
            else:
                props[key] = {"type": "integer" if kind == "int" else "number", "description": d}
                form = k + ":%s"
            slow.append(form)
            fast.append(form[:len(k)] + form[len(k):].replace("%s", ph))
            cols += list(fcols)
            ints += [kind == "int"] * len(fcols)
        self.topic = topic
        self.columns = cols
        self.idx = [index[c] for c in cols]
        self.schema_name = schema_name
        self.schema = json.dumps({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": schema_name,
            "description": description + " (SI units; null = a non-finite sample)",
            "type": "object", "properties": props, "required": list(props),
        }).encode()
        self._fast = "{" + ",".join(fast) + "}"   # all values finite
        self._slow = "{" + ",".join(slow) + "}"   # strings, for rows with NaN / inf
        self._ints = ints

    def encode(self, block: np.ndarray) -> list:
        """JSON text of every row of block (bytes); NaN / inf -> null; a non-integral value
        in an integer field is written as it is (a number), not truncated."""
        sub = block[:, self.idx]
        fast = self._fast
        ok = np.isfinite(sub).all(axis=1)
        if any(self._ints):
            si = sub[:, self._ints]
            ok &= (si == np.round(si)).all(axis=1)
        if ok.all():
            return [(fast % tuple(r)).encode() for r in sub.tolist()]
        out = []
        ints = self._ints
        for good, r in zip(ok.tolist(), sub.tolist()):
            if good:
                out.append((fast % tuple(r)).encode())
            else:
                vals = tuple("null" if not math.isfinite(v) else
                             (str(int(v)) if i and v.is_integer() else repr(v))
                             for v, i in zip(r, ints))
                out.append((self._slow % vals).encode())
        return out


def _mcap_channels(columns) -> list:
    index = {c: i for i, c in enumerate(columns)}
    if "t" not in index:
        raise ValueError("MCAP log: needs a column 't' (the log time)")
    used, chans = {"t"}, []
    for topic, name, desc, fields in MCAP_CHANNELS + MCAP_OPTIONAL_CHANNELS:
        # a field given by a prefix (str) takes that prefix's joint columns
        fields = [(k, key, _joint_columns(columns, fc) if isinstance(fc, str) else fc, u, d)
                  for k, key, fc, u, d in fields]
        fs = [f for f in fields if f[2] and all(c in index for c in f[2])]
        if fs:
            chans.append(_Channel(topic, name, desc, fs, index))
            used.update(c for f in fs for c in f[2])
    rest = [c for c in columns if c not in used]
    if rest:
        chans.append(_Channel("/log/other", "mpic.Other", "further log columns",
                              [("num", c, [c], "", f"column {c}") for c in rest], index))
    return chans


class _McapSink:
    """JSON messages with JSON Schema channel schemas; one chunk per flush."""

    def __init__(self, path: Path, columns):
        from mcap.writer import CompressionType, Writer
        try:
            import zstandard  # noqa: F401
            comp = CompressionType.ZSTD
        except ImportError:
            comp = CompressionType.NONE
        from mpic import __version__
        self._fh = open(path, "wb", buffering=0)
        self._out = _OneWrite(self._fh)
        self._w = Writer(self._out, compression=comp)
        self._w.start(profile="", library=f"mpic {__version__}")
        self._w.add_metadata(_MCAP_META, {"format": _MCAP_FORMAT, "columns": ",".join(columns),
                                          "units": "SI", "frame": "task"})
        self._chans = _mcap_channels(columns)
        self._ids = []
        for ch in self._chans:
            sid = self._w.register_schema(ch.schema_name, "jsonschema", ch.schema)
            self._ids.append(self._w.register_channel(ch.topic, "json", sid,
                                                      {"columns": ",".join(ch.columns)}))
        self._t = columns.index("t")
        self._out.flush()                     # magic, header, metadata on disk now

    def write(self, block: np.ndarray, start: int) -> None:
        t = block[:, self._t]
        if not (np.all(np.isfinite(t)) and np.all(t >= 0)):
            k = int(np.flatnonzero(~(np.isfinite(t) & (t >= 0)))[0])
            raise ValueError(f"MCAP log: row {start + k}: t={t[k]!r}, MCAP log times must be "
                             "finite and >= 0")
        ns = np.rint(t * 1e9).astype(np.int64).tolist()
        enc = [ch.encode(block) for ch in self._chans]
        add = self._w.add_message
        for j, tn in enumerate(ns):
            seq = (start + j) & 0xFFFFFFFF
            for cid, msgs in zip(self._ids, enc):
                add(cid, tn, msgs[j], tn, seq)
        self._flush_chunk()

    def _flush_chunk(self) -> None:
        w = self._w
        if hasattr(w, "flush"):               # mcap >= 1.3: finish the chunk, flush the stream
            w.flush()
        else:                                 # older mcap: the same through its private method
            w._Writer__finalize_chunk()
        self._out.flush()

    def close(self) -> None:
        self._w.finish()                      # summary, footer, magic
        self._out.flush()
        self._fh.close()


class SimLog:
    """Preallocated log of ``n_rows`` control steps.

    Attributes ``data`` (n_rows x len(COLUMNS)), ``n`` (rows filled), and per-quantity
    views via ``log["p_x"]`` or :meth:`block` (e.g. ``log.block("p")`` -> (n, 3)).
    ``path``: optional log file written incrementally, CSV or MCAP by its extension
    (``.csv``, ``.mcap``; see the module docstring); ``flush_rows``: rows per flush.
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


def _leaves(obj, out: list) -> None:
    """Numbers of a decoded JSON message depth-first, in text order (null -> NaN)."""
    if isinstance(obj, dict):
        for v in obj.values():
            _leaves(v, out)
    elif isinstance(obj, list):
        for v in obj:
            _leaves(v, out)
    else:
        out.append(np.nan if obj is None else float(obj))


def read_mcap(path: str | os.PathLike) -> SimLog:
    """Load an MCAP written by :class:`SimLog` (the same table as :func:`read_csv` of the
    same run, values exact to the float).  A file left by a killed process (no summary,
    maybe a chunk cut short) is read up to its last complete chunk."""
    from mcap.exceptions import EndOfFile, InvalidMagic, McapError
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    class _Exact:
        """A file whose read(n) raises EndOfFile unless it gets n bytes: a record cut
        short by a kill ends the reading before it is parsed."""

        def __init__(self, fh):
            self.read_ = fh.read

        def read(self, n):
            b = self.read_(n)
            if len(b) < n:
                raise EndOfFile()
            return b

    path = Path(path)
    meta, chans, msgs, times = None, {}, {}, {}
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(_Exact(fh)).records:
                if isinstance(rec, Message):
                    if rec.channel_id in msgs:
                        msgs[rec.channel_id].append(rec.data)
                        times[rec.channel_id].append(rec.log_time)
                elif isinstance(rec, Channel):
                    if "columns" in rec.metadata and rec.id not in chans:
                        chans[rec.id] = rec
                        msgs[rec.id], times[rec.id] = [], []
                elif isinstance(rec, Metadata) and rec.name == _MCAP_META:
                    meta = rec.metadata
        except InvalidMagic:
            raise ValueError(f"path={str(path)!r}: not an MCAP file") from None
        except EndOfFile:
            pass                  # unindexed file of a killed run: keep the complete records
        except McapError as e:
            raise ValueError(f"path={str(path)!r}: {e}") from None
    if meta is None or "columns" not in meta:
        raise ValueError(f"path={str(path)!r}: no {_MCAP_META!r} metadata "
                         "(not written by mpic.logs.log.SimLog)")
    columns = meta["columns"].split(",")
    index = {c: i for i, c in enumerate(columns)}
    n = min((len(m) for m in msgs.values()), default=0)
    log = SimLog(n, columns=columns)
    for cid, ch in chans.items():
        cols = ch.metadata["columns"].split(",")
        bad = [c for c in cols if c not in index]
        if bad:
            raise ValueError(f"path={str(path)!r}: channel {ch.topic}: unknown columns {bad}")
        idx = [index[c] for c in cols]
        decoded = json.loads(b"[" + b",".join(msgs[cid][:n]) + b"]")
        vals = []
        for k, obj in enumerate(decoded):
            before = len(vals)
            _leaves(obj, vals)
            if len(vals) - before != len(idx):
                raise ValueError(f"path={str(path)!r}: channel {ch.topic}: message {k}: "
                                 f"{len(vals) - before} values, expected {len(idx)}")
        if n:
            log.data[:, idx] = np.asarray(vals, float).reshape(n, len(idx))
    if n and "t" in index:
        first = next(iter(times))
        log.data[:, index["t"]] = np.asarray(times[first][:n], float) * 1e-9
    log.n = n
    return log


def read_log(path: str | os.PathLike) -> SimLog:
    """Load a log written by :class:`SimLog`, CSV or MCAP by the extension of path."""
    fmt = log_format(path)
    if not Path(path).is_file():
        raise FileNotFoundError(f"path={str(path)!r}: no such file")
    return read_mcap(path) if fmt == "mcap" else read_csv(path)


def mcap_channels(columns) -> list:
    """The MCAP channels that :class:`SimLog` writes for a log with these columns, for other
    writers of the same messages (mpic.viz: Foxglove files and live streams).  Each has
    ``topic``, ``schema_name``, ``schema`` (JSON Schema, bytes; units in the field
    descriptions), ``columns`` and ``encode(block) -> [JSON bytes per row]``."""
    return _mcap_channels(list(columns))
