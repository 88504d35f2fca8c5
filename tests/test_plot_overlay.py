"""robobs plot: the layout of one run (a row per joint, the tracking error, the measured
positions, theta_hat's bounds, events, divergence in the title, the legend outside the axes)
and runs overlaid (one line per run per panel), read from the matplotlib figure objects."""

import subprocess
import sys

import pytest

import robobs
from robobs import plot
from robobs.readback import read_recording

from conftest import ROOT

pytest.importorskip("matplotlib")

PAYLOAD_STEP = ROOT / "scenarios" / "payload_step.yaml"
PLANAR3 = ROOT / "scenarios" / "planar_3link.yaml"
PAPER = ROOT / "scenarios" / "paper.yaml"
#: payload_step cut to 7 s, with its first payload change (at 6 s) only
SHORT = {"duration": 7.0, "events": [{"time": 6.0, "payload_mass": 3.0}]}


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def _recording(tmp_path, name, base, overrides):
    out = tmp_path / f"{name}.rrd"
    robobs.run(robobs.load_scenario(base, overrides), recording=out, overrides=overrides)
    return read_recording(out)


def _labels(ax):
    return [line.get_label() for line in ax.get_lines()]


@pytest.fixture(scope="module")
def busy_run(tmp_path_factory):
    """A payload change at 6 s, a torque limit reached, a noisy sensor, projection on."""
    return _recording(tmp_path_factory.mktemp("busy"), "busy", PAYLOAD_STEP, {
        **SHORT, "plant.torque_limit": [50.0, 50.0], "sensor.noise_std": [0.002, 0.002],
        "controller.adaptation": {"theta_bounds": [0.5, 5.0]}})


def test_one_run_has_every_panel_and_its_legend_outside_the_axes(busy_run):
    fig = plot.figure([busy_run])
    rows = [ax for ax in fig.axes if ax.get_subplotspec().rowspan.start < 2]
    assert len(fig.axes) == 2 * 4 + 1                     # two joints x four panels + theta
    q, err, qdot, tau = rows[:4]
    assert {"q (true)", "q (measured)", "q_d"} <= set(_labels(q))
    assert "tracking error q - q_d" in _labels(err)
    line = err.get_lines()[0]
    s = busy_run.signals
    assert list(line.get_ydata()) == list(s["truth/q"][:, 0] - s["reference/q"][:, 0])
    assert _labels(qdot).count("payload change") == 1    # one change, at t = 6 s
    change = [ln for ln in qdot.get_lines() if ln.get_label() == "payload change"][0]
    assert change.get_xdata()[0] == pytest.approx(6.0)
    assert "tau (applied)" in _labels(tau)
    spans = [p for p in tau.patches if p.get_label() == "torque saturated"]
    cut = s["control/tau_applied"][:, 0] != s["control/tau"][:, 0]
    first = busy_run.time[cut.argmax()]
    assert spans and min(p.get_x() for p in spans) == pytest.approx(first)
    assert plot.saturated_spans(busy_run, 0)[0][0] == first
    theta = fig.axes[-1]
    bounds = sorted(ln.get_ydata()[0] for ln in theta.get_lines()
                    if ln.get_label() == "theta_hat bounds (projection)")
    assert bounds == [0.5, 5.0]
    assert all(ax.get_legend() is None for ax in fig.axes)
    assert len(fig.legends) == 1
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)
    assert "diverged" not in fig._suptitle.get_text()


def test_a_row_per_joint_and_divergence_in_the_title(tmp_path):
    data = _recording(tmp_path, "three", PLANAR3, {"duration": 2.0,
                                                  "divergence.max_velocity": 0.05})
    assert data.run_info["outcome"] == "diverged"
    fig = plot.figure([data])
    assert len(fig.axes) == 3 * 4 + 1
    assert {ax.get_subplotspec().rowspan.start for ax in fig.axes} == {0, 1, 2, 3}
    assert f"diverged at t = {data.run_info['diverged_at']:.2f} s" in fig._suptitle.get_text()
    assert "q (measured)" not in _labels(fig.axes[0])     # a perfect sensor: no second curve


def test_an_overlay_has_one_line_per_run_per_panel_and_q_d_once(tmp_path, busy_run):
    runs = [busy_run, *(_recording(tmp_path, f"d{d}", PAYLOAD_STEP,
                                   {**SHORT, "sensor.delay_steps": d}) for d in (1, 3))]
    fig = plot.figure(runs)
    labels = [plot.run_label(d) for d in runs]
    assert labels[1] == ('payload_step duration=7.0 events=[{"time": 6.0, "payload_mass": 3.0}] '
                         'sensor.delay_steps=1')
    assert len(set(labels)) == 3
    assert len(fig.axes) == 2 * 4 + 1
    q_axes = [fig.axes[4 * j] for j in range(2)]
    for ax in fig.axes:
        # the q panels add each distinct q_d once, dashed: here the three runs share one
        assert _labels(ax) == labels + (["q_d"] if ax in q_axes else [])
    for j, ax in enumerate(q_axes):
        qd = ax.get_lines()[-1]
        assert qd.get_linestyle() == "--"
        assert (qd.get_ydata() == runs[0].signals["reference/q"][:, j]).all()
    colours = [ln.get_color() for ln in fig.axes[0].get_lines()[:3]]
    assert len(set(colours)) == 3


def test_an_overlay_of_runs_with_different_commands_draws_each_q_d(tmp_path, busy_run):
    """One q_d per distinct command, in every joint's row alike; a run that stopped early
    (its q_d the start of another's) shares the longer run's."""
    other = _recording(tmp_path, "amp", PAYLOAD_STEP, {**SHORT, "reference.amplitude": 0.5})
    short = _recording(tmp_path, "short", PAYLOAD_STEP, {**SHORT, "duration": 3.0,
                                                         "events": []})
    assert len(short.time) < len(busy_run.time)
    assert (short.signals["reference/q"] == busy_run.signals["reference/q"][:len(short.time)]).all()
    runs = [short, busy_run, other]
    assert plot.references(runs) == [1, 2]
    fig = plot.figure(runs)
    names = [plot.run_label(d) for d in runs]
    for j in range(2):
        ax = fig.axes[4 * j]
        assert _labels(ax)[3:] == [f"q_d ({names[1]})", f"q_d ({names[2]})"]
        assert (ax.get_lines()[4].get_ydata() == other.signals["reference/q"][:, j]).all()
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1


def test_plot_cli_overlays_and_refuses_runs_of_different_arms(tmp_path, busy_run):
    three = _recording(tmp_path, "three", PLANAR3, {"duration": 1.0})
    out = _cli("plot", str(busy_run.path), str(busy_run.path), "-o", "o.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "o.png").stat().st_size > 0 and "2 runs overlaid" in out.stdout
    bad = _cli("plot", str(busy_run.path), str(three.path), "-o", "x.png", cwd=tmp_path)
    assert bad.returncode == 2
    assert bad.stderr == (f"robobs: error: {three.path}: has 3 joints, {busy_run.path} has 2: "
                          f"runs overlaid must have the same number of joints\n")
    assert not (tmp_path / "x.png").exists()


def test_compare_controllers_writes_an_overlay(tmp_path):
    out = _cli("compare-controllers", str(PAPER), "--controllers",
               "observer_backstepping,pd_gravity", "--set", "duration=1.0", "-o", "cc",
               cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    fig_path = tmp_path / "cc" / "paper_controllers@duration=1.0.png"
    assert f"overlay: {fig_path.relative_to(tmp_path)}" in out.stdout
    assert fig_path.stat().st_size > 0
