"""Logs that lose nothing: a ``mpic simulate`` run killed with SIGKILL leaves a CSV whose
rows are all complete, with the right header, contiguous in time from t = 0."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mpic.logs.log import COLUMNS, SimLog, read_csv


def _data_lines(path):
    with open(path, "rb") as fh:
        raw = fh.read()
    return raw


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_sigkill_leaves_a_valid_csv(tmp_path):
    out = tmp_path / "killed.csv"
    cmd = [sys.executable, "-m", "mpic.cli", "simulate", "--duration", "600", "--out", str(out),
           "--quiet"]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        time.sleep(3.0)                                    # ~3 s of wall time
        # on a slow machine wait (up to 30 s) until at least one block is on disk
        while time.monotonic() - t0 < 30.0 and p.poll() is None:
            if out.exists() and out.stat().st_size > 0 and _data_lines(out).count(b"\n") > 1:
                break
            time.sleep(0.1)
        assert p.poll() is None, p.stderr.read().decode()  # still running: a real kill
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == -signal.SIGKILL
    raw = _data_lines(out)
    lines = raw.split(b"\n")
    assert lines[0].decode().split(",") == list(COLUMNS)              # header correct
    complete = lines[1:-1]
    assert len(complete) > 0                                          # rows > 0
    for i, ln in enumerate(complete):                                 # every row complete
        vals = ln.decode().split(",")
        assert len(vals) == len(COLUMNS), i
        assert np.all(np.isfinite(np.array(vals, float))), i
    log = read_csv(out)
    assert log.n == len(complete)
    assert np.allclose(log.t, 0.002 * np.arange(log.n))              # nothing lost in between
    assert np.all(np.isfinite(log.data[: log.n]))


def test_read_csv_drops_an_incomplete_last_line(tmp_path):
    out = tmp_path / "cut.csv"
    log = SimLog(10, out, flush_rows=3)
    for k in range(10):
        row = log.next_row()
        row[:] = k
    log.close()
    raw = out.read_bytes()
    out.write_bytes(raw[:-7])                          # cut the last row short
    back = read_csv(out)
    assert back.n == 9 and np.all(back.t == np.arange(9))
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n3\n")
    with pytest.raises(ValueError, match=r"row 1: 1 values, 2 columns"):
        read_csv(bad)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match="no header line"):
        read_csv(empty)
