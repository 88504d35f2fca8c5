"""robobs show: the recorded scenario as YAML that re-runs to the same numbers, and the sha256
of every MJCF file the run used, with a warning per file changed or missing since."""

import hashlib
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from robobs import provenance
from robobs.readback import read_recording

from conftest import PAPER, ROOT

MODEL = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def _same_numbers(a, b):
    ra, rb = read_recording(a), read_recording(b)
    assert len(ra.step) == len(rb.step) > 1
    assert np.array_equal(ra.time, rb.time)
    for path, values in ra.signals.items():
        assert np.array_equal(values, rb.signals[path]), path


@pytest.mark.parametrize("base, sets", [
    (PAPER, ["duration=2", "sensor.noise_std=0.002", "sensor.delay_steps=2", "seed=7",
             "plant.torque_limit=[60, 60]", "controller.adaptation.theta_bounds=[0.5, 4]"]),
    (ROOT / "scenarios" / "panda.yaml", ["duration=0.5"]),
])
def test_the_shown_scenario_reruns_to_the_same_numbers(tmp_path, base, sets):
    run = _cli("run", str(base), "-o", "a.rrd", *[x for s in sets for x in ("--set", s)],
               cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    shown = _cli("show", "a.rrd", cwd=tmp_path)
    assert shown.returncode == 0 and shown.stderr == ""
    assert shown.stdout.startswith("# the resolved scenario of a.rrd")
    if len(sets) > 1:
        assert "--set sensor.delay_steps=2" in shown.stdout.splitlines()[1]
    (tmp_path / "again.yaml").write_text(shown.stdout)
    again = _cli("run", "again.yaml", "-o", "b.rrd", cwd=tmp_path)       # no --set
    assert again.returncode == 0, again.stderr
    _same_numbers(tmp_path / "a.rrd", tmp_path / "b.rrd")


def test_the_recording_keeps_the_sha256_of_its_mjcf(tmp_path):
    assert _cli("run", str(PAPER), "-o", "a.rrd", "--set", "duration=0.1",
                cwd=tmp_path).returncode == 0
    info = read_recording(tmp_path / "a.rrd").run_info
    assert json.loads(info["mjcf_sha256"]) == {
        str(MODEL): hashlib.sha256(MODEL.read_bytes()).hexdigest()}


def test_show_warns_once_per_file_changed_or_missing(tmp_path):
    model = tmp_path / "arm" / "two_link_arm.xml"
    model.parent.mkdir()
    shutil.copy(MODEL, model)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(PAPER.read_text().replace("../mjcf/two_link_arm/two_link_arm.xml",
                                                  str(model)))
    assert _cli("run", "s.yaml", "-o", "a.rrd", "--set", "duration=0.1",
                cwd=tmp_path).returncode == 0
    before = hashlib.sha256(model.read_bytes()).hexdigest()
    model.write_text(model.read_text() + "<!-- edited -->\n")
    now = hashlib.sha256(model.read_bytes()).hexdigest()
    shown = _cli("show", "a.rrd", cwd=tmp_path)
    assert shown.returncode == 0 and "name: paper" in shown.stdout
    assert shown.stderr == (f"robobs: warning: {model}: changed since the run (sha256 "
                            f"{before[:12]}... then, {now[:12]}... now): a re-run may not give "
                            f"the same numbers\n")
    model.unlink()
    shown = _cli("show", "a.rrd", cwd=tmp_path)
    assert shown.stderr == (f"robobs: warning: {model}: missing or unreadable now (the run "
                            f"used it)\n")


def test_mjcf_files_follow_includes_once(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "main.xml").write_text('<mujoco><include file="parts/a.xml"/>'
                                       '<include file="parts/a.xml"/></mujoco>')
    (tmp_path / "parts" / "a.xml").write_text('<mujoco><include file="b.xml"/></mujoco>')
    (tmp_path / "parts" / "b.xml").write_text("<mujoco/>")
    files = provenance.mjcf_files({"plant": {"model": str(tmp_path / "main.xml")},
                                   "controller": {"model": str(tmp_path / "main.xml")}})
    assert files == [tmp_path / "main.xml", tmp_path / "parts" / "a.xml",
                     tmp_path / "parts" / "b.xml"]


def test_show_of_a_file_that_is_not_a_recording(tmp_path):
    (tmp_path / "x.rrd").write_text("not a recording")
    out = _cli("show", "x.rrd", cwd=tmp_path)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.startswith("robobs: error: x.rrd: ") and out.stderr.count("\n") == 1


def test_show_warns_that_a_scripts_own_controller_cannot_be_rerun(tmp_path):
    """A run with a controller object defined in the script (``__main__``) records its type as
    ``__main__:Class``; the shown scenario says it cannot be re-run as it is."""
    script = tmp_path / "make.py"
    script.write_text(
        "import robobs\n"
        "class Hold:\n"
        "    def step(self, t, y, ref):\n"
        "        return [0.0] * len(y)\n"
        f"s = robobs.load_scenario({str(PAPER)!r}, {{'duration': 0.1}})\n"
        "robobs.run(s, 'a.rrd', controller=Hold())\n")
    made = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert made.returncode == 0, made.stderr
    assert _warned(tmp_path, "a.rrd", "__main__:Hold") == (
        "robobs: warning: a.rrd: controller.type __main__:Hold is a class of the script that "
        "made the run (robobs.run(controller=...)): robobs run cannot import it; move the class "
        "to an importable module and name it there\n")


def _warned(tmp_path, rrd: str, kind: str) -> str:
    """What ``robobs show RRD`` warns, having printed the scenario with its controller type."""
    shown = _cli("show", rrd, cwd=tmp_path)
    assert shown.returncode == 0 and f"type: {kind}" in shown.stdout
    return shown.stderr


def test_show_warns_that_a_handed_controller_object_may_not_be_rebuilt_as_it_was(
        tmp_path, monkeypatch):
    """An object of an importable class handed to robobs.run: robobs run can build one, but
    from the YAML's settings, which need not be how the object was made: show says so. A run
    that built its controller from the scenario gets no such line."""
    import robobs
    from conftest import ROOT

    monkeypatch.syspath_prepend(str(ROOT / "tests"))
    from plugin_examples import DictPD

    s = robobs.load_scenario(PAPER, {"duration": 0.1})
    robobs.run(s, tmp_path / "a.rrd", controller=DictPD({"kp": 50.0, "kd": 5.0}, 0.01))
    robobs.run(s, tmp_path / "b.rrd")
    assert _warned(tmp_path, "a.rrd", "plugin_examples:DictPD") == (
        "robobs: warning: a.rrd: the controller was an object handed to "
        "robobs.run(controller=...): robobs run builds a new plugin_examples:DictPD from the "
        "settings in this YAML, which need not be how that object was made\n")
    assert _warned(tmp_path, "b.rrd", "observer_backstepping") == ""
