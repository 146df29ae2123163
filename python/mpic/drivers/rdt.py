"""ATI Net F/T (NETrs, Axia80 Ethernet) client over RDT (Raw Data Transfer, UDP port 49152).

Request (host -> box, 8 bytes, big-endian): u16 0x1234, u16 command (0x0002 start real-time
streaming, 0x0000 stop), u32 sample count (0 = infinite).  Record (box -> host, 36 bytes,
big-endian): u32 rdt_sequence, u32 ft_sequence, u32 status, 6 x i32 counts (Fx Fy Fz Tx Ty Tz,
sensor frame).  Force [N] = counts / counts_per_force, torque [N m] = counts / counts_per_torque
(the box's calibration, ``cfgcpf`` / ``cfgcpt`` of netftapi2.xml: given, never assumed).

:class:`RdtClient` reads the newest record each tick (older ones are discarded), accepts records
from the F/T host only (others are counted, ``foreign``), re-sends the start request when no
record arrived for ``restart_after`` s, and raises no exception in :meth:`read`: it returns the
last good wrench and sets :attr:`flags`:

* ``STATUS``: the record's status word is nonzero (saturation, threshold, errors);
* ``STALE``: no new rdt_sequence for ``stale_ticks`` reads;
* ``GAP``: rdt_sequence jumped (lost datagrams), counted in ``gaps``.  Continuity is checked
  record to record as they are received (every record of every datagram, also the ones a read
  discards), so a box streaming faster than the host reads is no gap;
* ``NO_DATA``: no record yet.

``tare(samples, rest)``: at rest, the mean of ``samples`` records becomes the bias, so that the
reading at rest equals ``rest`` (e.g. the tool's modelled weight in the sensor frame; default 0).
The wrench returned is the box's reading minus the bias, in the sensor frame.
"""
from __future__ import annotations

import socket
import struct
import time

import numpy as np

__all__ = ["RdtClient", "RDT_PORT", "STATUS", "STALE", "GAP", "NO_DATA", "request", "parse_record"]

RDT_PORT = 49152
HEADER = 0x1234
CMD_STOP, CMD_START = 0x0000, 0x0002
RECORD = struct.Struct(">III6i")
STATUS, STALE, GAP, NO_DATA = 1, 2, 4, 8


def request(command: int, count: int = 0) -> bytes:
    """An 8-byte RDT request."""
    return struct.pack(">HHI", HEADER, command, count)


def parse_record(data: bytes, offset: int = 0):
    """(rdt_sequence, ft_sequence, status, counts (6,)) of the 36-byte record at offset."""
    r = RECORD.unpack_from(data, offset)
    return r[0], r[1], r[2], r[3:]


class RdtClient:
    def __init__(self, host: str, port: int = RDT_PORT, *, counts_per_force: float, counts_per_torque: float,
                 stale_ticks: int = 10, restart_after: float = 0.05, bind: str = "0.0.0.0"):
        if not (counts_per_force > 0 and counts_per_torque > 0):
            raise ValueError("counts_per_force and counts_per_torque must be > 0 (the box's calibration)")
        self.host_ip = socket.gethostbyname(host)
        self.addr = (self.host_ip, int(port))
        self.scale = np.r_[np.full(3, 1.0 / counts_per_force), np.full(3, 1.0 / counts_per_torque)]
        self.stale_ticks, self.restart_after = int(stale_ticks), float(restart_after)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((bind, 0))
        self.sock.setblocking(False)
        self.bias = np.zeros(6)
        self.wrench = np.zeros(6)
        self.flags = NO_DATA
        self.seq = None
        self.status = 0
        self.records = self.gaps = self.stale = self.foreign = self.status_records = 0
        self._same = 0
        self._rx_seq = None             # rdt_sequence of the last record received (read or not)
        self._last_rx = time.monotonic()
        self._start_sent = 0.0
        self.start()

    def start(self):
        self.sock.sendto(request(CMD_START, 0), self.addr)
        self._start_sent = time.monotonic()

    def close(self):
        if self.sock is not None:
            try:
                self.sock.sendto(request(CMD_STOP, 0), self.addr)
            except OSError:
                pass
            self.sock.close()
            self.sock = None

    def _drain(self):
        """(the newest record, whether rdt_sequence jumped among the records received)."""
        newest, gap = None, False
        while True:
            try:
                data, src = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if src[0] != self.host_ip:
                self.foreign += 1
                continue
            n = len(data) // RECORD.size
            for i in range(n):                  # buffered mode: several records per datagram
                rs = RECORD.unpack_from(data, i * RECORD.size)[0]
                if self._rx_seq is not None:
                    step = (rs - self._rx_seq) & 0xFFFFFFFF
                    if step >= 0x80000000:      # older than one received (reordered): not newer
                        continue
                    if step > 1:
                        self.gaps += 1
                        gap = True
                self._rx_seq = rs
                newest = data[i * RECORD.size: (i + 1) * RECORD.size]
        return newest, gap

    def read(self) -> np.ndarray:
        """The newest wrench [N; N m] (sensor frame, bias removed); flags say its health."""
        rec, gap = self._drain()
        now = time.monotonic()
        flags = GAP if gap else 0
        if rec is None:
            self._same += 1
            if self.seq is None:
                flags |= NO_DATA
            if self._same >= self.stale_ticks:
                flags |= STALE
            if now - self._last_rx > self.restart_after and now - self._start_sent > self.restart_after:
                try:
                    self.start()
                except OSError:
                    pass
        else:
            rs, _, status, counts = parse_record(rec)
            if self.seq is not None and rs == self.seq:    # the same record again
                self._same += 1
                if self._same >= self.stale_ticks:
                    flags |= STALE
            if self.seq is None or rs != self.seq:
                self._same = 0
                self._last_rx = now
            self.seq = rs
            self.records += 1
            self.status = status
            if status:
                flags |= STATUS
                self.status_records += 1
            else:
                self.wrench = np.asarray(counts, float) * self.scale - self.bias
        if flags & STALE:
            self.stale += 1
        self.flags = flags
        return self.wrench

    def tare(self, samples: int = 100, rest=None, timeout: float = 2.0) -> np.ndarray:
        """Bias from ``samples`` records at rest (the reading then equals ``rest``)."""
        acc, got = np.zeros(6), 0
        end = time.monotonic() + timeout
        seq = self.seq
        self.bias[:] = 0.0
        while got < samples and time.monotonic() < end:
            w = self.read()
            if self.seq is not None and self.seq != seq and not self.flags & STATUS:
                acc += w
                got += 1
                seq = self.seq
            else:
                time.sleep(2e-4)
        if got == 0:
            raise RuntimeError(f"F/T {self.addr[0]}:{self.addr[1]}: no RDT record within {timeout:g} s")
        self.bias = acc / got - (np.zeros(6) if rest is None else np.asarray(rest, float).reshape(6))
        return self.bias.copy()

    def summary(self) -> str:
        return (f"{self.records} RDT records, {self.gaps} sequence gaps, {self.stale} stale reads, "
                f"{self.status_records} with a nonzero status, {self.foreign} from other sources")
