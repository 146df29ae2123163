"""MCAP logs: a simulation writes a log whose path ends in .mcap as JSON messages on
channels with JSON Schemas (read back by the mcap library itself), read_log returns the
same table as the CSV of the same run, ``mpic plot`` and ``mpic identify`` work on it,
a killed run leaves a file readable up to its last flushed chunk, and bad arguments
are rejected with a message naming them."""
import json
import math
import os
import signal
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest

from mpic.logs.log import (COLUMNS, FAULT_COLUMNS, MCAP_CHANNELS, SimLog, log_format, read_csv,
                          read_log, read_mcap)

DURATION = 3.0          # [s] simulated
IMPOSED = (5.0, 77.5, 300.0)   # PAPER_IMPEDANCE, x and y
TOPICS = {c[0] for c in MCAP_CHANNELS}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """IC in free space (no table, no obstacle) following a sinusoid in x and y while a
    multi-sine force pushes the tool: rich enough to identify M, D, K.  The MCAP is the
    run's own log; the CSV holds the same rows (written from the returned log)."""
    from mpic.sim import Simulation
    from mpic.references import SinusoidReference
    from mpic.sim.scene import build_scene

    d = tmp_path_factory.mktemp("mcap")
    m = build_scene(obstacle=None, table=False)
    bid = m.body("ft_sensor").id

    def push(sim, t):
        w = 2 * np.pi
        sim.data.xfrc_applied[bid, 0] = 4.0 * np.sin(w * 0.7 * t) + 2.0 * np.sin(w * 2.3 * t + 1.0)
        sim.data.xfrc_applied[bid, 1] = 3.0 * np.sin(w * 1.1 * t + 0.5) + 2.0 * np.sin(w * 3.1 * t)

    sim = Simulation("ic", lambda s: SinusoidReference(s.p0, [0.03, 0.02, 0, 0, 0, 0],
                                                       [0.5, 0.8, 0, 0, 0, 0]),
                     model=m, duration=DURATION, disturbance=push, out=d / "run.mcap")
    log = sim.run()
    with SimLog(log.n, d / "run.csv", columns=log.columns) as csv:
        for k in range(log.n):
            csv.next_row()[:] = log.data[k]
    return d, log


def _check(value, schema, where):
    """The subset of JSON Schema the channel schemas use (object, array, number, integer)."""
    ty = schema["type"]
    if ty == "object":
        assert isinstance(value, dict), where
        assert list(value) == list(schema["properties"]) == schema["required"], where
        for k, v in value.items():
            _check(v, schema["properties"][k], f"{where}.{k}")
    elif ty == "array":
        assert isinstance(value, list) and schema["minItems"] <= len(value) <= schema["maxItems"], where
        for i, v in enumerate(value):
            _check(v, schema["items"], f"{where}[{i}]")
    elif ty == "integer":
        assert isinstance(value, int) and not isinstance(value, bool), where
    else:
        assert ty == "number" and isinstance(value, (int, float)) and math.isfinite(value), where


def test_mcap_has_every_channel_with_a_json_schema_and_one_message_per_step(run):
    from mcap.reader import make_reader

    d, log = run
    n = int(round(DURATION / 0.002))
    assert log.n == n
    with open(d / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None                                  # closed: indexed file
        chans = {c.topic: c for c in summary.channels.values()}
        assert set(chans) == TOPICS
        schemas = {}
        for topic, c in chans.items():
            assert c.message_encoding == "json", topic
            s = summary.schemas[c.schema_id]
            assert s.encoding == "jsonschema" and s.name.startswith("mpic."), topic
            schemas[topic] = json.loads(s.data)
            assert schemas[topic]["type"] == "object" and schemas[topic]["properties"], topic
            assert summary.statistics.channel_message_counts[c.id] == n, topic
        assert summary.statistics.message_count == n * len(TOPICS)
        assert len(summary.chunk_indexes) == math.ceil(DURATION)    # one chunk per simulated second
        counts, first = dict.fromkeys(TOPICS, 0), {}
        ns = np.rint(log.t * 1e9).astype(np.int64)
        for schema, channel, msg in reader.iter_messages():
            k = counts[channel.topic]
            assert msg.log_time == msg.publish_time == ns[k] and msg.sequence == k
            if k == 0:
                first[channel.topic] = json.loads(msg.data)
            if k % 97 == 0:                                         # a sample of each channel
                _check(json.loads(msg.data), schemas[channel.topic], f"{channel.topic}#{k}")
            counts[channel.topic] += 1
    assert counts == dict.fromkeys(TOPICS, n)
    assert first["/ee/pose"]["position"]["x"] == log["p_x"][0]     # exact (shortest repr)
    assert first["/joints"]["tau"][6] == log["tau7"][0]
    assert first["/controller/status"]["status"] == 0


def test_read_log_returns_the_csv_table(run):
    d, log = run
    a, b = read_log(d / "run.csv"), read_log(d / "run.mcap")
    assert b.columns == a.columns == list(COLUMNS)
    assert a.n == b.n == log.n
    assert np.allclose(b.data, a.data, rtol=1e-9, atol=1e-12)       # CSV: %.10g
    assert np.array_equal(b.data[:, 1:], log.data[:, 1:])           # MCAP: exact
    assert np.allclose(b.t, log.t, rtol=0, atol=1e-12)              # t from log_time [ns]
    assert isinstance(read_mcap(d / "run.mcap"), SimLog)


def test_cli_plot_and_identify_on_mcap(run, tmp_path, capsys):
    import matplotlib.image as mpimg

    from mpic.cli import main
    from mpic.logs.figures import FIGURES

    d, _ = run
    out = tmp_path / "fig"
    assert main(["plot", str(d / "run.mcap"), "--out", str(out), "--format", "png,svg"]) == 0
    assert "12 files" in capsys.readouterr().out
    for name in FIGURES:
        png, svg = out / f"run_{name}.png", out / f"run_{name}.svg"
        img = mpimg.imread(png)
        assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 500, name
        assert np.ptp(img[..., :3]) > 0.5, name                    # not blank
        assert svg.read_text().lstrip().startswith("<?xml"), name
    # the force-rate fit (the plain eq. 5 default lets the mass absorb the force-feed delay)
    assert main(["identify", str(d / "run.mcap"), "--imposed", ",".join(map(str, IMPOSED)),
                 "--force-rate", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"x", "y"}
    for ax, r in res.items():
        assert all(math.isfinite(r[k]) for k in ("M", "D", "K", "r2")), ax
        assert r["r2"] > 0.99 and r["samples"] > 1000, ax
        assert all(abs(e) < 5.0 for e in r["err_pct"].values()), (ax, r)   # percent
    assert main(["identify", str(d / "run.csv"), "--force-rate", "--json"]) == 0   # same from CSV
    res_csv = json.loads(capsys.readouterr().out)
    assert res_csv["x"]["K"] == pytest.approx(res["x"]["K"], rel=1e-6)


def test_bad_arguments_are_named(run, tmp_path, capsys):
    from mpic.cli import main

    d, _ = run
    with pytest.raises(ValueError, match=r"unknown log extension '.txt' \(expected .csv or .mcap\)"):
        SimLog(3, tmp_path / "run.txt")
    with pytest.raises(ValueError, match=r"unknown log extension '\(none\)'"):
        log_format(tmp_path / "run")
    assert log_format("A.MCAP") == "mcap" and SimLog.check_path(None) is None
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_log(tmp_path / "missing.mcap")
    fake = tmp_path / "fake.mcap"
    fake.write_text("t,p_x\n0,1\n")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_log(fake)
    for argv, msg in (([str(tmp_path / "missing.mcap")], "no such file"),
                      ([str(tmp_path / "run.txt")], "unknown log extension '.txt'"),
                      ([str(d / "run.mcap"), "--format", "png,gif"], "--format[1]='gif'"),
                      ([str(d / "run.mcap"), "--format", ","], "--format=','")):
        with pytest.raises(SystemExit):
            main(["plot"] + argv)
        assert msg in capsys.readouterr().err, argv
    assert main(["plot", str(fake)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    txt = tmp_path / "log.txt"
    txt.write_text("t\n0\n")
    assert main(["identify", str(txt)]) == 2
    assert "unknown log extension '.txt'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["identify", str(tmp_path / "missing.mcap")])
    assert "no such file" in capsys.readouterr().err


def _fill(log, rows, start=0):
    for k in range(rows):
        r = log.next_row()
        r[:] = start + k + 0.25
        r[0] = 0.002 * (start + k)
        r[SimLog.STATUS] = (start + k) % 3         # an integer field


def test_unfinished_mcap_reads_up_to_the_last_complete_chunk(tmp_path):
    """No summary (process gone before close) and a chunk cut short: every row read back
    is complete; NaN and flag columns survive; columns outside the channels too."""
    cols = COLUMNS + list(FAULT_COLUMNS) + ["extra"]
    path = tmp_path / "open.mcap"
    log = SimLog(12, path, flush_rows=3, columns=cols)
    head = path.stat().st_size                     # magic, header, metadata
    _fill(log, 3)
    log.data[2, log.index["f_x"]] = np.nan        # a non-finite sample: null in the JSON
    _fill(log, 1, start=3)                         # flushes rows 0..2 (the first chunk)
    first = path.stat().st_size
    _fill(log, 5, start=4)                         # flushed so far: rows 0..5 in two chunks
    snapshot = path.read_bytes()
    log.close()
    closed = read_mcap(path)
    assert closed.n == 9 and closed.columns == cols and np.isnan(closed["f_x"][2])
    assert closed["flags"][5] == 5.25 and closed["extra"][8] == 8.25   # not truncated
    assert np.array_equal(closed["status"], np.arange(9) % 3)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(snapshot)
    back = read_mcap(cut)                          # unindexed file of a "killed" run
    assert back.n == 6 and np.array_equal(back.data, closed.data[:6], equal_nan=True)
    cut.write_bytes(snapshot[:-40])                # the second chunk's message index cut
    assert read_mcap(cut).n == 6
    cut.write_bytes(snapshot[: first + 30])
    assert read_mcap(cut).n == 3                   # second chunk cut short: dropped
    seen = set()
    for c in range(head, len(snapshot), 13):  # any cut: whole chunks only, no error
        cut.write_bytes(snapshot[:c])
        back = read_mcap(cut)
        assert np.array_equal(back.data, closed.data[: back.n], equal_nan=True), c
        seen.add(back.n)
    assert seen == {0, 3, 6}
    with pytest.raises(ValueError, match="not written by mpic"):
        from mcap.writer import Writer
        with open(tmp_path / "other.mcap", "wb") as fh:
            w = Writer(fh)
            w.start()
            w.finish()
        read_mcap(tmp_path / "other.mcap")


def test_mcap_writer_memory_does_not_grow_per_step(tmp_path):
    """Rows are encoded at the flush; what stays allocated grows per chunk (its index
    entry, a few hundred bytes), not per step."""
    log = SimLog(3000, tmp_path / "mem.mcap", flush_rows=250)
    _fill(log, 500)
    tracemalloc.start()
    _fill(log, 1000, start=500)
    mid = tracemalloc.get_traced_memory()[0]
    _fill(log, 1250, start=1500)
    grown = tracemalloc.get_traced_memory()[0] - mid
    tracemalloc.stop()
    log.close()
    assert grown < 10_000, grown                   # 5 chunks more, 1250 steps more
    assert read_mcap(tmp_path / "mem.mcap").n == 2750


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_sigkill_leaves_a_readable_mcap(tmp_path):
    out = tmp_path / "killed.mcap"
    cmd = [sys.executable, "-m", "mpic.cli", "simulate", "--duration", "600", "--out", str(out),
           "--quiet"]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30.0 and p.poll() is None:   # until a chunk is on disk
            if out.exists() and out.stat().st_size > 20_000:
                break
            time.sleep(0.1)
        time.sleep(0.3)
        assert p.poll() is None, p.stderr.read().decode()          # still running: a real kill
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == -signal.SIGKILL
    log = read_log(out)
    assert log.n > 0 and log.n % 500 == 0 and log.columns == list(COLUMNS)   # whole seconds
    assert np.allclose(log.t, 0.002 * np.arange(log.n))            # nothing lost in between
    assert np.all(np.isfinite(log.data[: log.n]))


def test_simulate_rejects_an_unknown_log_extension_at_setup(tmp_path, capsys):
    from mpic.cli import main
    assert main(["simulate", "--out", str(tmp_path / "run.txt"), "--duration", "0.1", "--quiet"]) == 2
    assert "unknown log extension '.txt'" in capsys.readouterr().err
    assert not (tmp_path / "run.txt").exists()
