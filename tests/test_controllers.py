"""Each controller on the paper scenario has the property it must have; V of (30) decreases."""

import subprocess
import sys

import numpy as np
import pytest

import robobs
from robobs import metrics

from conftest import PAPER
from test_controller import ORACLE, ORACLE_FREE


def _run(controller=None, **overrides):
    if controller is not None:
        overrides["controller"] = controller
    return robobs.run(robobs.load_scenario(PAPER, overrides))


@pytest.fixture(scope="module")
def runs():
    return {"paper": _run(), "oracle": _run(ORACLE), "pd": _run(ORACLE_FREE["pd_gravity"]),
            "erlic_lu": _run(ORACLE_FREE["erlic_lu_pd"]),
            "nonadaptive": _run(**{"controller.Gamma": 0.0})}


def test_the_oracle_tracks_best_without_noise(runs):
    rms = {k: metrics.tracking_rms(r.time, r.signals) for k, r in runs.items()}
    for k in runs:
        if k != "oracle":
            assert np.all(rms["oracle"] < 0.1 * rms[k]), k          # 0.0003/0.0008 rad
    assert np.all(rms["oracle"] < 1e-3)


def test_the_non_adaptive_scheme_keeps_theta_hat_fixed(runs):
    th = runs["nonadaptive"]["observer/theta_hat"][:, 0]
    assert np.all(th == 0.7)
    rms = metrics.tracking_rms(runs["nonadaptive"].time, runs["nonadaptive"].signals)
    assert np.all(rms > 5 * metrics.tracking_rms(runs["paper"].time, runs["paper"].signals))


def test_erlic_lu_pd_adapts_the_payload_too(runs):
    assert abs(runs["erlic_lu"]["observer/theta_hat"][-1, 0] - 1.5) < 0.01        # 1.4995


def test_the_pd_baseline_degrades_with_noise(runs):
    """As docs/baselines.md says: its tracking error hardly moves, but its velocity estimate and its
    torque chatter (RMS step-to-step change) grow with the noise, in proportion."""
    clean = runs["pd"]
    noisy = _run(ORACLE_FREE["pd_gravity"], **{"sensor.noise_std": [0.01, 0.01]})
    chatter = [np.sqrt(np.mean(np.diff(r["control/tau"][r.time >= 2], axis=0) ** 2, axis=0))
               for r in (clean, noisy)]
    assert np.all(chatter[1] > 20 * chatter[0])                     # 15.2/0.50, 7.6/0.22 Nm
    v = [metrics.velocity_estimate_rms(r.time, r.signals) for r in (clean, noisy)]
    assert np.all(v[1] > 10 * v[0])                                  # 0.43/0.031 rad/s
    rms = [metrics.tracking_rms(r.time, r.signals) for r in (clean, noisy)]
    assert np.all(np.abs(rms[1] - rms[0]) < 0.01)                   # 0.1225 -> 0.1230 rad


def test_v_of_30_decreases_along_the_paper_run(runs):
    """V falls monotonically from the first step to the command flip at 10 s (by 8 orders);
    each later flip kicks it up (see docs/stability.md; at most 4.1e-3) but it stays below 1e-3 of its
    start (11.45)."""
    r = runs["paper"]
    V, t = r["analysis/lyapunov"][:, 0], r.time
    window = (t >= 0.01) & (t < 10.0)
    assert np.all(np.diff(V[window]) <= 0)
    assert V[int(9.99 * 100)] < 1e-6 * V[1]
    assert V[t >= 10.0].max() < 1e-3 * V[0]
    assert np.all(np.isnan(runs["pd"]["analysis/lyapunov"]))       # defined for (21) only


def test_compare_controllers_cli(tmp_path):
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "compare-controllers", str(PAPER),
                        "--controllers", "observer_backstepping,pd_gravity,"
                        "computed_torque_true_velocity", "--set", "duration=4.0", "-o",
                        str(tmp_path)], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[2].split()[0] == "computed_torque_true_velocity" and "(ORACLE)" in lines[2]
    assert "ORACLE: given the true velocity and payload" in p.stdout
    assert len(list(tmp_path.glob("paper_*.rrd"))) == 3
    oracle_rrd = tmp_path / "paper_computed_torque_true_velocity@duration=4.0.rrd"  # --set
    d = robobs.read_recording(oracle_rrd)
    assert d.run_info["oracle"] is True and d.run_info["controller"] == ORACLE["type"]
    inspect = subprocess.run([sys.executable, "-m", "robobs.cli", "inspect",
                              str(oracle_rrd)],
                             capture_output=True, text=True, timeout=120)
    assert "ORACLE baseline" in inspect.stdout


def test_compare_controllers_checks_every_controller_before_writing(tmp_path):
    pd_scenario = tmp_path / "pd.yaml"
    pd_scenario.write_text(f"base: {PAPER}\nname: pdscen\ncontroller:\n"
                           "  type: pd_gravity\n  known: {m1: 1, l1: 1, l2: 1, g: 9.81}\n"
                           "  Kp: [100, 50]\n  Kd: [20, 10]\n  velocity_filter: 50\n")
    assert robobs.load_scenario(pd_scenario).controller.type == "pd_gravity"  # base: replaced
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "compare-controllers",
                        str(pd_scenario), "--controllers",
                        "computed_torque_true_velocity,observer_backstepping_nonadaptive",
                        "-o", str(tmp_path / "out")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "needs an observer_backstepping controller" in p.stderr
    assert not (tmp_path / "out").exists()


def test_pd_without_gravity_compensation_runs(paper_scenario):
    """pd_gravity with no gravity_payload records theta_hat as NaN (it has no estimate): that
    is not a divergence."""
    import robobs

    spec = {"type": "pd_gravity", "known": {"m1": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81},
            "Kp": [100.0, 50.0], "Kd": [20.0, 10.0], "velocity_filter": 50.0}
    result = robobs.run(robobs.load_scenario(paper_scenario.source,
                                             {"duration": 2.0, "controller": spec}))
    assert result.outcome.value == "completed", result.reason
    assert np.isnan(result["observer/theta_hat"]).all()
    summary = metrics.summarize(result.time, result.signals)     # no estimate: no figures
    assert summary["theta_hat_final_kg"] is None and summary["theta_hat_error_kg"] is None
    assert summary["theta_hat_settle_s"] is None


def test_compare_controllers_says_when_and_why_each_diverged_run_stopped(tmp_path, capsys):
    """A run that diverges is a row of the table (``diverged``, its metrics n/a) and a line
    with its time and reason, those of its recording; the command still exits 0 (a
    divergence is a result)."""
    from robobs.cli import main

    assert main(["compare-controllers", str(PAPER), "--controllers",
                 "observer_backstepping,pd_gravity", "--set", "duration=1.0", "--set",
                 "divergence.max_torque=60", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    diverged = 0
    for rrd in sorted(tmp_path.glob("paper_*.rrd")):
        info = robobs.read_recording(rrd).run_info
        kind = info["controller"]
        if info["outcome"] == "diverged":
            diverged += 1
            assert (f"  {kind} diverged at t = {info['diverged_at']:.2f} s: {info['reason']}\n"
                    in out), out
        else:
            assert f"{kind} diverged" not in out
    assert diverged == 1
