"""MCAP files of a log (https://mcap.dev): the channels, their JSON schemas and messages, the
writer's sink and the reader's table (see :mod:`mpic.logs.log` for the format)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mpic.logs.columns import _axes6, _c, _joint_columns, _xyz

__all__ = ["MCAP_CHANNELS", "MCAP_OPTIONAL_CHANNELS", "mcap_channels"]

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


def _write_all(fh, b) -> None:
    """Write all of b to a raw file (which may accept less than asked)."""
    view = memoryview(b)
    while len(view):
        k = fh.write(view)
        view = view[k:]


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


def read_mcap_table(path, new_log):
    """The log of an MCAP file written by SimLog: ``new_log(n_rows, columns)`` makes the
    (empty) log, filled here.  A file left by a killed process (no summary, maybe a chunk cut
    short) is read up to its last complete chunk."""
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
    log = new_log(n, columns)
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


def mcap_channels(columns) -> list:
    """The MCAP channels that :class:`SimLog` writes for a log with these columns, for other
    writers of the same messages (mpic.viz: Foxglove files and live streams).  Each has
    ``topic``, ``schema_name``, ``schema`` (JSON Schema, bytes; units in the field
    descriptions), ``columns`` and ``encode(block) -> [JSON bytes per row]``."""
    return _mcap_channels(list(columns))
