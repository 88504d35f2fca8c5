"""No command destroys data: outputs that are inputs or have the wrong suffix are refused,
files are written beside their path and renamed into place, runs with overrides get their own
default name, Ctrl-C closes the recording; and times read back as their decimal values.
(Real killed and interrupted subprocesses: tests/test_recordings.py.)"""

import importlib.util
import csv
import json
import os
import re
import shutil
import signal
import sys
from decimal import Decimal

import numpy as np
import pytest

import robobs
import robobs.cli
from robobs.plant import MujocoPlant

from conftest import PAPER

RERUN = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")


@pytest.fixture(scope="module")
def short_rrd(tmp_path_factory):
    """A 3.05 s paper run (306 steps) and its recording."""
    out = tmp_path_factory.mktemp("out") / "short.rrd"
    result = robobs.run(robobs.load_scenario(PAPER, {"duration": 3.05}), recording=out)
    return out, result


def partial_path(out):
    """Where a file is written until it is whole (the documented name)."""
    return out.with_name(out.name + ".partial")


def _refused(capsys, argv) -> str:
    assert robobs.cli.main(argv) == 2, argv
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err.strip()


def test_export_and_plot_refuse_an_output_that_is_their_input(short_rrd, tmp_path, capsys):
    rrd = tmp_path / "p.rrd"
    shutil.copy(short_rrd[0], rrd)
    original = rrd.read_bytes()
    (tmp_path / "sym.csv").symlink_to(rrd)
    os.link(rrd, tmp_path / "hard.csv")
    (tmp_path / "sym.png").symlink_to(rrd)
    for argv, end in (
            (["export", str(rrd), "-o", str(rrd)], f"{rrd}: the CSV must be a .csv file"),
            (["export", str(rrd), "-o", str(tmp_path / "x.png")], "the CSV must be a .csv file"),
            (["export", str(rrd), "-o", str(tmp_path / "sym.csv")],
             f"sym.csv: is {rrd}, an input of this command; writing the CSV there would "
             f"destroy it"),
            (["export", str(rrd), "-o", str(tmp_path / "hard.csv")], f"is {rrd}, an input"),
            (["plot", str(rrd), "-o", str(rrd)], f"{rrd}: the figure must be a .png file"),
            (["plot", str(rrd), "-o", str(tmp_path / "x.csv")], "the figure must be a .png file"),
            (["plot", str(rrd), "-o", str(tmp_path / "sym.png")], f"is {rrd}, an input")):
        assert end in _refused(capsys, argv), argv
        assert rrd.read_bytes() == original
    assert not list(tmp_path.glob("*.partial")) and not (tmp_path / "x.png").exists()


def test_run_refuses_an_output_that_is_its_scenario(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"base: {PAPER}\nduration: 0.1\n")
    text = scenario.read_text()
    (tmp_path / "s.rrd").symlink_to(scenario)
    err = _refused(capsys, ["run", str(scenario), "-o", str(tmp_path / "s.rrd")])
    assert err.endswith(f"s.rrd: is {scenario}, an input of this command; writing the "
                        f"recording there would destroy it")
    assert scenario.read_text() == text
    assert _refused(capsys, ["run", str(scenario), "-o", str(scenario)]).endswith(
        f"{scenario}: the recording must be a .rrd file")
    assert scenario.read_text() == text


def test_inspect_a_directory_says_it_is_one(tmp_path, capsys):
    assert _refused(capsys, ["inspect", str(tmp_path)]) == \
        f"robobs: error: {tmp_path}: is a directory, not a recording"


def test_a_failed_csv_or_png_write_leaves_the_old_file_and_no_partial(short_rrd, tmp_path,
                                                                      monkeypatch):
    """The file is written beside its path and renamed when whole: a write that fails half way
    leaves what was at the path untouched."""
    data = robobs.read_recording(short_rrd[0])
    out = tmp_path / "old.csv"
    out.write_text("the user's earlier export\n")
    real_writer = csv.writer

    def failing_writer(f):
        w, rows = real_writer(f), [0]

        class Writer:
            def writerow(self, row):
                rows[0] += 1
                if rows[0] == 10:
                    raise OSError(28, "No space left on device")
                w.writerow(row)
        return Writer()

    monkeypatch.setattr(csv, "writer", failing_writer)
    with pytest.raises(OSError):
        robobs.export.write_csv(data, out)
    monkeypatch.undo()
    assert out.read_text() == "the user's earlier export\n"
    assert not partial_path(out).exists()
    assert robobs.export.write_csv(data, out) == 306 and not partial_path(out).exists()

    pytest.importorskip("matplotlib")
    import matplotlib.figure

    from robobs.plot import plot_run

    png = tmp_path / "old.png"
    png.write_bytes(b"earlier figure")

    def half_written(fig, path, **kw):
        with open(path, "wb") as f:
            f.write(b"\x89PNG half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half_written)
    with pytest.raises(OSError):
        plot_run(data, png)
    assert png.read_bytes() == b"earlier figure" and not partial_path(png).exists()


def test_times_are_the_floats_nearest_their_decimal_values(short_rrd, tmp_path):
    """t_i = i * 10 ms as the float nearest i/100 (``float(Decimal)``, exact decimal arithmetic),
    not i * 0.01 (``35 * 0.01 == 0.35000000000000003``) nor, read back, ns * 1e-9
    (``30_000_000 * 1e-9 == 0.030000000000000002``): in the Result, read back, in the CSV and
    in the metrics."""
    path, result = short_rrd
    exact = np.array([float(Decimal(i) / 100) for i in range(306)])
    assert 35 * 0.01 != 0.35 and 30_000_000 * 1e-9 != 0.03
    assert exact[35] == 0.35 and exact[3] == 0.03
    assert np.array_equal(result.time, exact)
    data = robobs.read_recording(path)
    assert np.array_equal(data.time, exact)
    out = tmp_path / "t.csv"
    robobs.export.write_csv(data, out)
    with open(out) as f:
        times = [row[1] for row in list(csv.reader(f))[1:]]
    assert [float(t) for t in times] == list(exact) and times[3] == "0.03"
    m = robobs.cli.describe(data, 2.0)["metrics"]
    tau = np.abs(data["control/tau"])
    assert m["tau_peak_time_s"] == [exact[k] for k in np.argmax(tau, axis=0)]
    assert data.run_info["control_period"] == 0.01


def test_a_completed_run_records_no_nan_so_identical_runs_compare_equal(tmp_path):
    s = robobs.load_scenario(PAPER, {"duration": 0.5})
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    robobs.run(s, recording=a)
    robobs.run(s, recording=b)
    info = robobs.read_recording(a).run_info
    assert info["outcome"] == "completed" and "diverged_at" not in info
    if RERUN:
        import subprocess

        p = subprocess.run([RERUN, "rrd", "compare", str(a), str(b)], capture_output=True,
                           text=True)
        assert p.returncode == 0, p.stderr[-500:]


def test_a_run_with_overrides_gets_its_own_default_recording(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    baseline = tmp_path / "runs" / "paper.rrd"
    baseline.parent.mkdir()
    baseline.write_bytes(b"the baseline recording")
    assert robobs.cli.main(["run", str(PAPER), "--set", "duration=0.2", "--set",
                            "sensor.noise_std=[0.001,0.002]"]) == 0
    out = tmp_path / "runs" / "paper@duration=0.2@sensor.noise_std=[0.001,0.002].rrd"
    assert f"recording: {out.relative_to(tmp_path)}" in capsys.readouterr().out
    assert baseline.read_bytes() == b"the baseline recording"
    assert json.loads(robobs.read_recording(out).run_info["overrides"]) == {
        "duration": 0.2, "sensor.noise_std": [0.001, 0.002]}
    assert robobs.cli.main(["inspect", str(out)]) == 0
    assert "  overrides: --set duration=0.2 --set sensor.noise_std=[0.001, 0.002]\n" in \
        capsys.readouterr().out
    assert robobs.cli.main(["inspect", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["overrides"] == {
        "duration": 0.2, "sensor.noise_std": [0.001, 0.002]}


def test_compare_controllers_names_its_recordings_after_the_overrides(tmp_path, capsys):
    assert robobs.cli.main(["compare-controllers", str(PAPER), "--controllers", "pd_gravity",
                            "--set", "duration=0.2", "-o", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [     # the overlay beside them
        "paper_controllers@duration=0.2.png", "paper_pd_gravity@duration=0.2.rrd"]


def test_default_names_are_safe_bounded_deterministic_and_distinct(tmp_path):
    from robobs.outputs import MAX_TAIL, default_output

    assert default_output(tmp_path, "paper", {}, ".rrd") == tmp_path / "paper.rrd"
    assert default_output(tmp_path, "paper", {"sensor.delay_steps": 7}, ".rrd").name == \
        "paper@sensor.delay_steps=7.rrd"
    odd = {"plant.model": "../x/arm.xml", "controller": {"type": "pd_gravity", "Kp": [1, 2]}}
    names = set()
    for overrides in (odd, {**odd, "plant.model": "../y/arm.xml"},
                      {f"controller.K[{k}]": 1e-3 * k for k in range(40)},
                      {f"controller.K[{k}]": 1e-3 * k for k in range(41)}):
        name = default_output(tmp_path, "paper", overrides, ".rrd").name
        assert name == default_output(tmp_path, "paper", dict(overrides), ".rrd").name
        assert re.fullmatch(r"paper@[A-Za-z0-9._=,@+\-\[\]]+~[0-9a-f]{8}\.rrd", name), name
        assert len(name) <= len("paper") + MAX_TAIL + len("~12345678.rrd")
        names.add(name)
    assert len(names) == 4


class _CtrlCAtStep50(MujocoPlant):
    """The MuJoCo plant, sending this process a real SIGINT during the plant step of step 50."""

    def step(self, tau):
        super().step(tau)
        self.steps = getattr(self, "steps", 0) + 1
        if self.steps == 51:
            signal.raise_signal(signal.SIGINT)


def test_ctrl_c_in_python_closes_the_recording_and_raises_run_interrupted(tmp_path):
    from robobs.runner import RunInterrupted

    scenario = robobs.load_scenario(PAPER, {"duration": 2.0})
    out = tmp_path / "i.rrd"
    with pytest.raises(RunInterrupted) as caught:
        robobs.run(scenario, recording=out, plant=_CtrlCAtStep50(scenario))
    exc = caught.value
    assert isinstance(exc, KeyboardInterrupt)
    assert exc.steps == 51 and exc.time == 0.5 and exc.recording == partial_path(out)
    assert not out.exists()
    data = robobs.read_recording(exc.recording)
    assert data.complete and data.run_info["outcome"] == "interrupted"
    full = robobs.run(scenario)                   # the same steps as an uninterrupted run
    np.testing.assert_array_equal(data.step, np.arange(51))
    for path in data.signals:
        assert np.array_equal(data[path], full[path][:51]), path
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_event_times_and_diverged_at_are_the_floats_nearest_their_decimal_values():
    """Events and ``diverged_at`` carry the step's time as ``Result.time`` does (35 * 0.01 is
    0.35000000000000003): a payload event at step 35, and a run that diverges."""
    s = robobs.load_scenario(PAPER, {"duration": 1.0, "events": [{"time": 0.35,
                                                                  "payload_mass": 2.0}]})
    result = robobs.run(s)
    change = next(e for e in result.events if "payload" in e.text)
    assert change.step == 35 and change.time == 0.35 == result.time[35]
    diverged = robobs.run(robobs.load_scenario(PAPER, {"sensor.delay_steps": 7, "physics_substeps": 2,
                                                       "duration": 2.0}))
    step = diverged.events[-1].step
    assert diverged.outcome is robobs.Outcome.DIVERGED and step * 0.01 != step / 100   # 114
    assert diverged.diverged_at == float(Decimal(step) / 100) == diverged.events[-1].time


def test_every_writer_creates_the_missing_directories_of_its_output(short_rrd, tmp_path):
    """run made runs/ and any -o directory; export and plot refused a missing one: the same
    rule for every writer."""
    path, _ = short_rrd
    csv_out = tmp_path / "new" / "deeper" / "out.csv"
    assert robobs.cli.main(["export", str(path), "-o", str(csv_out)]) == 0
    assert csv_out.is_file()
    if importlib.util.find_spec("matplotlib"):
        png = tmp_path / "figs" / "out.png"
        assert robobs.cli.main(["plot", str(path), "-o", str(png)]) == 0 and png.is_file()
