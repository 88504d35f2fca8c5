"""Step-response and effort metrics (robobs.metrics.step_response, torque_rms,
torque_total_variation) in inspect, compare and the sweep CSV, checked against an independent
numpy computation on the CSV that `robobs export` writes."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

import robobs
from robobs import metrics

from conftest import PAPER

#: a square of period 6 s (flips every 3 s), offset, a fast filter: both joints step and
#: settle, joint 2 overshoots; the flip at t = 12 s ends the run and is left out
SQUARE = ["duration=12", "reference.period=6", "reference.filter_pole=5",
          "reference.offset=[0.2, -0.1]", "reference.amplitude=[1.0, 0.8]",
          "controller.theta_hat0=1.5", "controller.qdot_hat0=[0, 0]"]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def _sets(items):
    return [a for item in items for a in ("--set", item)]


def _csv_columns(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _independent_step_response(t, q, half_period, offset, amplitude, start, band=0.02):
    """Overshoot (%) and settling time (s) per joint, the worst over the flips t_k = k P/2 that
    the run holds a whole half period after, from the definition written out in loops."""
    dt = t[1] - t[0]
    per = int(round(half_period / dt))
    flips = [k for k in range(len(t)) if (k + 1) * per <= len(t)]    # a whole half period
    over, settle = [], []
    for j in range(q.shape[1]):
        worst_o, worst_s = 0.0, 0.0
        previous = start[j]
        for k in flips:
            target = offset[j] + amplitude[j] * (1 if k % 2 == 0 else -1)
            jump = target - previous
            previous = target
            seg = range(k * per, (k + 1) * per)
            o = max(max(np.sign(jump) * (q[i, j] - target) for i in seg), 0.0) / abs(jump) * 100
            first_in = None
            for i in seg:                       # the first sample from which all stay inside
                if all(abs(q[m, j] - target) <= band * abs(jump) for m in range(i, seg.stop)):
                    first_in = i
                    break
            assert first_in is not None, "the test scenario must settle"
            worst_o = max(worst_o, o)
            worst_s = max(worst_s, t[first_in] - t[k * per])
        over.append(worst_o)
        settle.append(worst_s)
    return over, settle, len(flips)


def test_step_and_effort_metrics_match_numpy_on_the_exported_csv(tmp_path):
    assert _cli("run", str(PAPER), "-o", "r.rrd", *_sets(SQUARE), cwd=tmp_path).returncode == 0
    assert _cli("export", "r.rrd", "-o", "r.csv", cwd=tmp_path).returncode == 0
    out = _cli("inspect", "r.rrd", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    m = json.loads(out.stdout)["metrics"]
    c = _csv_columns(tmp_path / "r.csv")
    t = c["time"]
    q = np.column_stack([c["truth/q[0]"], c["truth/q[1]"]])
    tau = np.column_stack([c["control/tau[0]"], c["control/tau[1]"]])
    over, settle, flips = _independent_step_response(t, q, 3.0, [0.2, -0.1], [1.0, 0.8],
                                                     [0.0, 0.0])
    assert flips == 4 and m["step_flips"] == 4             # t = 0, 3, 6, 9 s (not 12 s)
    assert m["step_overshoot_pct"] == pytest.approx(over, rel=1e-12, abs=1e-12)
    assert over[1] > 0.5 and over[0] == 0.0                # the scenario tests both cases
    assert m["step_settling_s"] == pytest.approx(settle, abs=1e-9)
    assert m["tau_rms_nm"] == pytest.approx(np.sqrt(np.mean(tau ** 2, axis=0)), rel=1e-12)
    assert m["tau_total_variation_nm"] == pytest.approx(
        np.sum(np.abs(tau[1:] - tau[:-1]), axis=0), rel=1e-12)
    text = _cli("inspect", "r.rrd", cwd=tmp_path).stdout
    assert "step response (worst of 4 command steps): overshoot" in text
    compare = _cli("compare", "r.rrd", "r.rrd", "--json", cwd=tmp_path)
    assert json.loads(compare.stdout)["a"]["metrics"]["step_overshoot_pct"] == \
        m["step_overshoot_pct"]


def _synthetic(q_columns, half=10, segments=4):
    """A square of amplitude 1 from start 0 sampled at 0.1 s, flips every ``half`` samples."""
    n = half * segments
    t = np.arange(n) * 0.1
    r = np.where((np.arange(n) // half) % 2 == 0, 1.0, -1.0)[:, None]
    q = np.asarray(q_columns, dtype=float).reshape(n, 1)
    return t, {"truth/q": q, "reference/q": np.zeros((n, 1))}, r


def test_the_worst_over_flips_a_flip_that_never_settles_and_a_cut_last_flip():
    half = 10
    seg0 = [0.5, 1.1, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]        # J = 1: 10 %, in at 0.2 s
    seg1 = [0.0, -1.5, -1.2, -1.05, -1.03, -1.0, -1.0, -1.0, -1.0, -1.0]   # J = -2: 25 %, 0.4 s
    seg2 = [1.0] * 9 + [0.9]                                          # out at its end: never
    t, s, r = _synthetic(seg0 + seg1 + seg2 + [-1.0] * half, half)
    res = metrics.step_response(t, s, r)
    assert res["step_flips"] == 4
    assert res["step_overshoot_pct"] == [pytest.approx(25.0)]
    assert res["step_settling_s"] == [None]                           # flip 2 never settled
    t, s, r = _synthetic(seg0 + seg1, half, 2)
    assert metrics.step_response(t, s, r)["step_settling_s"] == [pytest.approx(0.4)]
    # a run that ends 3 samples after a flip: that flip is not measured
    t, s, r = _synthetic(seg0 + seg1 + [1.0] * half, half, 3)
    t, s, r = t[:23], {k: v[:23] for k, v in s.items()}, r[:23]
    res = metrics.step_response(t, s, r)
    assert res["step_flips"] == 2 and res["step_settling_s"] == [pytest.approx(0.4)]


def test_sine_has_no_step_response_and_the_sweep_csv_has_the_new_columns(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"base: {PAPER}\nset: {{duration: 4.0, reference.period: 4.0}}\n"
                     f"axes:\n  reference.type: [square, sine]\n"
                     f"  plant.payload_mass: [1.0, 2.5]\n")
    out = _cli("sweep", str(sweep), "-o", "s.csv", "--workers", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "s.csv") as f:
        rows = list(csv.DictReader(f))
    for key in ("payload_true_kg", "step_flips", "step_overshoot_pct[0]", "step_settling_s[1]",
                "tau_rms_nm[0]", "tau_total_variation_nm[1]"):
        assert key in rows[0]
    for row in rows:
        assert float(row["payload_true_kg"]) == float(row["plant.payload_mass"])
        scenario = robobs.load_scenario(PAPER, {"duration": 4.0, "reference.period": 4.0,
                                                "reference.type": row["reference.type"],
                                                "plant.payload_mass":
                                                    float(row["plant.payload_mass"])})
        result = robobs.run(scenario)
        m = metrics.summarize(result.time, result.signals, reference=scenario.reference)
        assert float(row["tau_rms_nm[1]"]) == m["tau_rms_nm"][1]
        if row["reference.type"] == "sine":
            assert row["step_flips"] == "0"
            assert row["step_overshoot_pct[0]"] == row["step_settling_s[1]"] == ""
            assert m["step_overshoot_pct"] == [None, None]
        else:
            assert row["step_flips"] == "2"                          # t = 0 and 2 s
            assert float(row["step_overshoot_pct[0]"]) == m["step_overshoot_pct"][0]


@pytest.mark.parametrize("end, expect", [(2.0, None), (2.01, 0.5), (1.5, None)])
def test_a_window_of_one_instant_is_none(end, expect):
    """The windowed metrics over t >= after: n/a for a run that ends at ``after`` (one
    sample, a single instant), as for one that ends before; from two samples on, the RMS of
    what the window holds (here a constant error of 0.5 rad)."""
    time = np.round(np.arange(0.0, end + 5e-4, 0.01), 9)
    q = np.full((len(time), 2), 0.5)
    signals = {"truth/q": q, "reference/q": np.zeros_like(q)}
    rms = metrics.tracking_rms(time, signals, after=2.0)
    if expect is None:
        assert np.isnan(rms).all()
    else:
        np.testing.assert_array_equal(rms, [expect, expect])
