"""robobs run end to end: summary, exit codes, the recording and its layout, determinism."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import robobs
from robobs.recording import SIGNALS

from conftest import PAPER, ROOT

RERUN = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_robobs_run_paper_writes_a_verified_recording(tmp_path):
    p = _cli("run", str(PAPER), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "runs" / "paper.rrd"
    assert out.is_file()
    lines = p.stdout.splitlines()
    assert lines[0].startswith("paper: completed, 2001 steps, 20.00 s simulated, real-time factor")
    assert "RMS tracking error after 2 s: [0.0323" in p.stdout
    assert "final theta_hat: 1.4999" in p.stdout
    assert "peak |tau|: [314.5, 129.6] Nm at t = [0.00, 0.00] s" in p.stdout
    if RERUN:
        v = subprocess.run([RERUN, "rrd", "verify", str(out)], capture_output=True, text=True)
        assert v.returncode == 0, v.stderr


def test_a_run_that_ends_before_the_window_says_why_its_rms_is_na(tmp_path):
    """The tracking RMS is over t >= --after (2 s): a 2 s run has no sample after it, and the
    summary says so (a new user read "[n/a, n/a]" as a failure); --after 1 gives numbers."""
    short = _cli("run", str(PAPER), "--set", "duration=2", "-o", "a.rrd", cwd=tmp_path)
    assert short.returncode == 0, short.stderr
    assert "  RMS tracking error after 2 s: n/a (the run ends at 2.00 s: --after S starts the " \
           "window earlier)\n" in short.stdout
    earlier = _cli("run", str(PAPER), "--set", "duration=2", "--after", "1", "-o", "b.rrd",
                   cwd=tmp_path)
    assert re.search(r"RMS tracking error after 1 s: \[0\.\d+, 0\.\d+\] rad", earlier.stdout)


def test_recording_round_trip_is_bit_exact(tmp_path, paper_scenario):
    short = robobs.load_scenario(PAPER, {"duration": 3.05, "sensor.noise_std": [1e-3, 1e-3]})
    result = robobs.run(short, recording=tmp_path / "r.rrd")
    data = robobs.read_recording(tmp_path / "r.rrd")
    assert set(data.signals) == {path for path, _ in SIGNALS}
    np.testing.assert_array_equal(data.step, np.arange(306))
    np.testing.assert_allclose(data.time, result.time, atol=1e-9)   # stored as integer ns
    for path, _ in SIGNALS:
        assert data[path].shape == result[path].shape
        assert np.array_equal(data[path], result[path]), path
    stored = yaml.safe_load(data.properties["scenario"]["yaml"])
    assert stored == short.to_dict()
    assert stored["sensor"]["noise_std"] == [1e-3, 1e-3]
    assert data.properties["run"]["outcome"] == "completed"
    assert data.properties["run"]["integrator"] == "RK4"


def test_same_scenario_and_seed_give_identical_recordings(tmp_path):
    s = robobs.load_scenario(PAPER, {"duration": 2.0, "sensor.noise_std": [1e-3, 1e-3],
                                     "sensor.delay_steps": 1, "seed": 42})
    a = robobs.read_recording(robobs.run(s, recording=tmp_path / "a.rrd").recording)
    b = robobs.read_recording(robobs.run(s, recording=tmp_path / "b.rrd").recording)
    for path in a.signals:
        assert np.array_equal(a[path], b[path]), path
    other = robobs.run(robobs.load_scenario(PAPER, {"duration": 2.0, "seed": 43,
                                                    "sensor.noise_std": [1e-3, 1e-3]}))
    assert not np.array_equal(other["sensor/q"], a["sensor/q"])


def test_a_diverging_run_stops_cleanly_exits_1_and_leaves_a_readable_recording(tmp_path):
    out = tmp_path / "d.rrd"
    p = _cli("run", str(PAPER), "--set", "sensor.delay_steps=25", "-o", str(out), cwd=tmp_path)
    assert p.returncode == 1
    assert "Traceback" not in p.stderr
    last = p.stderr.strip().splitlines()[-1]
    m = re.fullmatch(r"robobs: run diverged at t = (\d+\.\d\d) s: joint velocity \[.*\] rad/s "
                     r"is beyond divergence.max_velocity = 1000", last)
    assert m, last
    t_div = float(m.group(1))
    assert 0.5 < t_div < 2.0
    data = robobs.read_recording(out)
    assert data.properties["run"]["outcome"] == "diverged"
    assert data.properties["run"]["diverged_at"] == pytest.approx(t_div)
    n = round(t_div / 0.01)                 # steps 0 .. n-1 are whole; step n held the runaway
    np.testing.assert_array_equal(data.step, np.arange(n))
    assert np.all(np.isfinite(data["truth/q"]))
    if RERUN:
        assert subprocess.run([RERUN, "rrd", "verify", str(out)], capture_output=True).returncode == 0


def test_runaway_bounds_are_the_scenarios(tmp_path):
    s = robobs.load_scenario(PAPER, {"duration": 1.0, "divergence.max_torque": 100.0})
    r = robobs.run(s)
    assert r.outcome is robobs.Outcome.DIVERGED and r.diverged_at == 0.0
    assert "beyond divergence.max_torque = 100" in r.reason
    assert len(r.time) == 0


def test_set_overrides_reach_the_run(tmp_path):
    out = tmp_path / "o.rrd"
    p = _cli("run", str(PAPER), "--set", "duration=1.0", "--set", "sensor.noise_std=[0.001,0.002]",
             "-o", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    data = robobs.read_recording(out)
    assert len(data.step) == 101
    assert yaml.safe_load(data.properties["scenario"]["yaml"])["sensor"]["noise_std"] == [0.001,
                                                                                           0.002]


def test_run_refuses_overrides_the_scenario_was_not_made_with(tmp_path):
    """``robobs.run(..., overrides=)`` records provenance, it does not apply it: overrides
    the scenario does not hold, or that no scenario could hold, are refused before anything
    is written; those it holds (an indexed entry, a per-joint broadcast) are recorded."""
    from robobs.schema import ScenarioError

    out = tmp_path / "o.rrd"
    plain = robobs.load_scenario(PAPER)
    with pytest.raises(ValueError, match=r"duration is 20.0 in this scenario, not 2.0 as "):
        robobs.run(plain, recording=out, overrides={"duration": 2})
    with pytest.raises(ScenarioError, match="duraton"):
        robobs.run(plain, recording=out, overrides={"duraton": 2})
    assert not list(tmp_path.iterdir())
    made = {"duration": 0.2, "controller.K[1]": 21.0, "sensor.noise_std": 0.001}
    s = robobs.load_scenario(PAPER, made)
    for key in ("controller.K[+1]", "controller.K[ 1]"):             # one index rule
        with pytest.raises(ValueError, match=r"K\[.1\] is 21.0 in this scenario, not 99.0 "):
            robobs.run(s, overrides={"duration": 0.2, key: 99.0})
    robobs.run(s, recording=out, overrides={**made, "controller.K[+1]": 21.0})
    info = robobs.read_recording(out).properties["run"]
    assert json.loads(info["overrides"]) == {**made, "controller.K[+1]": 21.0}


def test_run_says_when_overrides_cannot_be_checked(tmp_path, monkeypatch):
    """A scenario loaded by a relative path, run with overrides from another working
    directory: its file cannot be read again to check them, and the run says so."""
    monkeypatch.chdir(ROOT)
    s = robobs.load_scenario("scenarios/paper.yaml", {"duration": 0.1})
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"scenarios/paper.yaml is not found from here"):
        robobs.run(s, overrides={"duration": 0.1})
    assert robobs.run(s).outcome is robobs.Outcome.COMPLETED     # without them it runs


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_scenario_runs(path: Path):
    s = robobs.load_scenario(path, {"duration": 1.0, "events": []})   # none after the end
    r = robobs.run(s)
    assert r.outcome is robobs.Outcome.COMPLETED, r.reason
    assert r["truth/q"].shape == (101, len(s.plant.q0))
    assert s.name == path.stem
