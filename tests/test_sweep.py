"""robobs sweep: end to end, deterministic across workers, interrupt-safe; the boundary search."""

import csv
import signal
import subprocess
import sys
import time

import pytest

from robobs import sweep as sw

from conftest import PAPER, ROOT


def _cli(*args, cwd, timeout=600):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture
def small_sweep(tmp_path):
    f = tmp_path / "small.yaml"
    f.write_text(f"""
base: {PAPER}
set: {{duration: 3.0}}
axes:
  sensor.delay_steps: [0, 30, 5000]      # 5000 is longer than the run: an invalid row
  sensor.noise_std: [0.0, 0.01]
  seed: [0, 1]
""")
    return f


def test_a_small_sweep_end_to_end(small_sweep, tmp_path):
    out = tmp_path / "out.csv"
    p = _cli("sweep", str(small_sweep), "-o", str(out), "--workers", "2",
             "--save-recordings", str(tmp_path / "rec"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = _rows(out)
    assert [int(r["run"]) for r in rows] == list(range(12))
    assert {r["outcome"] for r in rows} == {"completed", "diverged", "invalid"}
    invalid = [r for r in rows if r["outcome"] == "invalid"]
    assert len(invalid) == 4 and all("must be less than the run's 301 steps" in r["reason"]
                                     for r in invalid)
    assert all(r["sensor.delay_steps"] == "30" for r in rows if r["outcome"] == "diverged")
    ok = [r for r in rows if r["outcome"] == "completed"]
    assert len(ok) == 4 and all(float(r["tracking_rms_rad[0]"]) > 0 for r in ok)
    assert "12/12 runs" in p.stderr and "ETA" in p.stderr
    assert len(list((tmp_path / "rec").glob("*.rrd"))) == 8      # the invalid runs write none


def test_the_same_sweep_gives_the_same_rows_on_any_number_of_workers(small_sweep, tmp_path):
    spec = sw.load_sweep(small_sweep)
    a = sw.run_sweep(spec, tmp_path / "a.csv", workers=1)
    b = sw.run_sweep(spec, tmp_path / "b.csv", workers=2)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]
    assert strip(a) == strip(b)


def test_random_mode_draws_are_seeded(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text(f"""
base: {PAPER}
mode: random
samples: 5
seed: 3
axes:
  plant.payload_mass: {{low: 0.5, high: 5.0}}
  sensor.counts_per_rev: {{low: 256, high: 4096, integer: true}}
  reference.type: {{choices: [square, sine]}}
""")
    runs = sw.load_sweep(f).runs()
    assert runs == sw.load_sweep(f).runs() and len(runs) == 5
    assert all(0.5 <= r["plant.payload_mass"] <= 5.0 and isinstance(r["sensor.counts_per_rev"],
                                                                     int) for r in runs)


def test_an_interrupted_sweep_keeps_the_finished_rows(tmp_path):
    f = tmp_path / "long.yaml"
    f.write_text(f"base: {PAPER}\nset: {{duration: 2.0}}\naxes:\n  seed: {list(range(400))}\n")
    out = tmp_path / "long.csv"
    proc = subprocess.Popen([sys.executable, "-m", "robobs.cli", "sweep", str(f), "-o", str(out),
                             "--workers", "2"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not out.exists() or len(_rows(out)) < 5):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: the runs finished so far are in" in err
    rows = _rows(out)
    assert 5 <= len(rows) < 400 and all(r["outcome"] == "completed" for r in rows)


def test_the_boundary_search_finds_the_delay_at_which_the_paper_scenario_diverges(tmp_path):
    b = sw.find_boundary(sw.load_sweep(PAPER), "sensor.delay_steps", 0, 20, workers=2)
    assert b.found and (b.passing, b.failing) == (6, 7)
    assert len(b.probes) <= 10


def test_boundary_on_a_float_field_with_a_metric(tmp_path):
    """Noise on every joint until the RMS tracking error over t >= 2 s exceeds 0.2 rad."""
    p = _cli("sweep", str(PAPER), "--find-boundary", "sensor.noise_std", "--metric",
             "tracking_rms_rad", "--threshold", "0.2", "--range", "0", "0.05", "--tol", "0.002",
             "--set", "duration=8.0", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    last = p.stdout.strip().splitlines()[-1]
    assert last.startswith("sensor.noise_std: passes at ")
    lo, hi = (float(x) for x in last.split("passes at ")[1].split(" (")[0].split(", fails at "))
    assert 0 <= lo < hi <= 0.05 and hi - lo <= 0.002 * 1.01


def test_sweep_file_errors(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {PAPER}\naxes:\n  sensor.nope: [1, 2]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"robobs: error: {f}: axes.sensor.nope: no such scenario field")
    f.write_text(f"base: {PAPER}\nmode: random\naxes:\n  seed: [1, 2]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and "in random mode" in p.stderr


@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.yaml")), ids=lambda p: p.name)
def test_every_sweep_file_is_valid(path):
    import robobs

    spec = sw.load_sweep(path)
    runs = spec.runs()
    assert len(runs) >= 200
    for values in (runs[0], runs[-1]):
        overrides = {k: sw.broadcast(k, v) for k, v in {**spec.overrides, **values}.items()}
        robobs.load_scenario(spec.base, overrides)


def test_boundary_tolerances_are_checked_and_the_search_ends():
    spec = sw.load_sweep(PAPER)
    b = sw.find_boundary(spec, "sensor.delay_steps", 0, 20, workers=2, tol=0.5)  # ints: >= 1
    assert (b.passing, b.failing) == (6, 7)
    with pytest.raises(robobs_error()):
        sw.find_boundary(spec, "controller.Gamma", 0.1, 1000, tol=0.0)
    with pytest.raises(robobs_error()):
        sw.find_boundary(spec, "controller.Gamma", 5.0, 1.0)


def robobs_error():
    import robobs

    return robobs.ScenarioError


@pytest.mark.parametrize("runs", [4, 64])
def test_a_worker_that_dies_hard_does_not_hang_the_sweep(monkeypatch, runs):
    """A crash in native code kills a worker: the pool breaks, and every run not delivered
    by then is a row with outcome 'error' instead of a sweep that waits forever. With 64 runs
    the workers hold lockstep batches, each delivered (or lost) as a whole."""
    monkeypatch.setattr(sw, "_scenario", _crashing_scenario)   # inherited by the forked workers
    jobs = [sw.Job(k, str(PAPER), {"duration": 0.2}, {"seed": k}) for k in range(runs)]
    if runs == 64:
        assert [len(b) for b in sw._batches(jobs, 2)] == [16, 16, 16, 16]
    rows = []
    sw.run_jobs(jobs, 2, rows.append)
    assert sorted(r["run"] for r in rows) == list(range(runs))
    died = [r for r in rows if r["outcome"] == "error" and "worker process died" in r["reason"]]
    assert died and all(r["outcome"] in ("completed", "error") for r in rows)
    if runs == 64:
        assert {r["run"] for r in died} >= set(range(16))         # the dead worker's batch


_REAL_SCENARIO = sw._scenario


def _crashing_scenario(job):
    import os

    if job.index == 1:
        os._exit(1)        # like a segfault: no exception, no row
    return _REAL_SCENARIO(job)
