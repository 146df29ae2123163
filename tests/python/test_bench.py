"""`mpic bench` runs and its backends agree with qpOASES (accuracy only: timings are not asserted)."""
import json
import subprocess
import sys


def test_bench_quick_json():
    run = subprocess.run([sys.executable, "-m", "mpic.cli", "bench", "--quick", "--json", "--peers", "daqp"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    assert {"machine", "cpp", "growth_exponent", "python"} <= set(doc)
    backends = {r["backend"] for r in doc["cpp"]}
    assert {"dual_active_set_split", "dual_active_set", "qpoases"} <= backends
    for r in doc["cpp"]:
        assert r["active_fraction"] > 0.9  # the scenario keeps constraints active
        assert r["repeatable"] and r["repeat"] == 3  # the replays solved the same problems
        # the per-step fastest replay cannot be slower than all samples
        assert r["median_us"] <= r["single_pass"]["median_us"] + 1e-9
        assert r["max_us"] <= r["single_pass"]["max_us"] + 1e-9
        if r["H"] <= 20:
            assert 0 <= r["max_abs_du_vs_qpoases"] <= 1e-8, r
    daqp = [r for r in doc["python"] if r["solver"] == "daqp"]
    assert daqp and "error" not in daqp[0] and daqp[0]["max_abs_u_vs_ours"] <= 1e-8


def test_bench_rejects_bad_flags():
    run = subprocess.run([sys.executable, "-m", "mpic.cli", "bench", "--horizons", "5,0"], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode != 0 and "--horizons[1]: must be >= 1, got 0" in run.stderr
    run = subprocess.run([sys.executable, "-m", "mpic.cli", "bench", "--peers", "daqp,qpswift"], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode != 0 and "--peers[1]: unknown peer 'qpswift'" in run.stderr


def test_bench_safety_scenario_quick_json():
    """The safety scenario: polytope rows in every stage, qpOASES and the Python peers on the
    same QPs agree with ours; with a budget the cut steps are counted."""
    run = subprocess.run([sys.executable, "-m", "mpic.cli", "bench", "--scenario", "safety", "--quick", "--json",
                          "--peers", "daqp,piqp", "--dts", "0.002"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    assert doc["scenario"] == "safety" and doc["budget_us"] is None
    for r in doc["cpp"]:
        assert r["scenario"] == "safety" and r["rows"] >= 12 * r["H"]   # 12 faces per stage at least
        assert r["active_fraction"] > 0.9 and r["time_limit_steps"] == 0
        if r["backend"] == "dual_active_set":
            assert r["max_abs_du_vs_qpoases"] <= 1e-6, r           # qpOASES' own accuracy
    py = {(r["H"], r["solver"]): r for r in doc["python"]}
    assert py[(5, "daqp")]["max_abs_u_vs_ours"] <= 1e-8
    assert py[(5, "piqp")]["max_abs_u_vs_ours"] <= 1e-5            # PIQP's 1e-9 tolerance
    run = subprocess.run([sys.executable, "-m", "mpic.cli", "bench", "--scenario", "safety", "--quick", "--json",
                          "--peers", "none", "--budget", "5", "--horizons", "20"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    ours = [r for r in doc["cpp"] if r["backend"] == "dual_active_set"]
    assert ours and all(r["time_limit_steps"] > 0 for r in ours)
    # the closed loops of the time-budget issue, one per controller and budget (plus the
    # unbudgeted ones and the cut path): the cut never leaves the polytope's bound by more than
    # the unbudgeted loop does, whatever the machine's timing (the budget is 5 us: most steps cut)
    assert doc["budget_us"] == [5.0]
    loops = {(r["impedance"], r["backend"], r["budget_us"]): r for r in doc["budget_loop"]}
    for imp in ("diagonal", "coupled"):
        none, cut = loops[(imp, "dual_active_set", 0)], loops[(imp, "dual_active_set", 5.0)]
        assert none["cut_max"] == 0 and cut["cut_min"] > 1000 and cut["fallback"] == 0
        assert cut["peak_max"] <= max(1.05 * none["peak_min"], 0.25 * 1.05)
        assert loops[(imp, "dual_active_set_cut_path", 1e-3)]["cut_min"] == 3000
