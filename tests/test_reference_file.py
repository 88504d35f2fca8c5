"""reference.type: file, a command given as CSV samples held between them, through (44)."""

import subprocess
import sys

import numpy as np
import pytest

import robobs
from robobs import reference

from conftest import PAPER, ROOT

PLANAR = ROOT / "scenarios" / "planar_3link.yaml"


def _scenario(tmp_path, rows, base=PAPER, extra=""):
    (tmp_path / "command.csv").write_text(rows)
    f = tmp_path / "s.yaml"
    f.write_text(f"base: {base}\nreference: {{type: file, path: command.csv, amplitude: null, "
                 f"period: null{extra}}}\n")
    return f


def test_a_file_of_the_square_commands_flips_gives_the_square_reference_bit_for_bit(tmp_path):
    """The paper's square (+-1 rad, period 10 s) written as its five flips (the last at t = 20 s, the final step): the same command
    at every step, so the same filter output and the same run."""
    f = _scenario(tmp_path, "t,shoulder,elbow\n0,1,1\n5,-1,-1\n10,1,1\n15,-1,-1\n20,1,1\n")
    square, from_file = robobs.load_scenario(PAPER), robobs.load_scenario(f)
    dt, n = square.control_period, square.steps
    for a, b in zip(reference.trajectory(square.reference, dt, n),
                    reference.trajectory(from_file.reference, dt, n)):
        assert np.array_equal(a, b)
    ra, rb = robobs.run(robobs.load_scenario(PAPER, {"duration": 6.0})), \
        robobs.run(robobs.load_scenario(f, {"duration": 6.0}))
    assert np.array_equal(ra["control/tau"], rb["control/tau"])


def test_samples_are_held_the_first_before_it_and_the_last_after_it(tmp_path):
    times = np.array([0.5, 1.0, 1.234])
    t = np.array([0.0, 0.49, 0.5, 0.7, 1.0, 1.23, 1.24, 9.0, 3 * 0.1 + 0.2])   # 0.5000000000000001
    assert reference.held(times, t).tolist() == [0, 0, 0, 0, 1, 1, 2, 2, 0]
    f = _scenario(tmp_path, "0.5,0.2,-0.1\n1.0,0.4,0.3\n", extra=", offset: [1, 0]")
    s = robobs.load_scenario(f)
    r = reference.command(s.reference, np.array([0.0, 0.5, 0.99, 1.0, 7.0]))
    assert r.tolist() == [[1.2, -0.1], [1.2, -0.1], [1.2, -0.1], [1.4, 0.3], [1.4, 0.3]]


def test_a_file_command_runs_on_three_joints(tmp_path):
    f = _scenario(tmp_path, "t,q1,q2,q3\n0,0.1,0.2,0.3\n1,0.0,0.0,0.0\n", base=PLANAR)
    r = robobs.run(robobs.load_scenario(f, {"duration": 2.0}))
    assert r.outcome is robobs.Outcome.COMPLETED and r["reference/q"].shape == (201, 3)
    # the filter (44) from rest at 0 towards 0.1, 0.2, 0.3 over the first second
    assert np.all(np.diff(r["reference/q"][:100], axis=0) > 0)


@pytest.mark.parametrize("rows, error", [
    ("t,a,b\n0,1,1\n2,0,0\n1,1,1\n", "command.csv line 4: t = 1 s is not after the previous "
                                     "row's 2 s (times must increase)"),
    ("0,1,1\n0,0,0\n", "command.csv line 2: t = 0 s is not after the previous row's 0 s"),
    ("0,1,1\n1,0\n", "command.csv line 2: 2 columns; expected 3 (t, then one command per joint)"),
    ("0,1,1\n1,nan,0\n", "command.csv line 2: values must be finite numbers, got 1,nan,0"),
    ("0,1,1\n1,x,0\n", "command.csv line 2: not a row of numbers: '1,x,0'"),
    ("t,a,b\n", "command.csv: no samples"),
    ("0,1,1x\n1,2,2\n", "command.csv line 1: not a row of numbers: '0,1,1x'"),   # not a header
    ("0;1;1\n", "command.csv line 1: not a row of numbers: '0;1;1'"),
])
def test_a_bad_command_file_is_one_line_naming_the_line_and_exit_2(tmp_path, rows, error):
    f = _scenario(tmp_path, rows)
    with pytest.raises(robobs.ScenarioError) as exc:
        robobs.load_scenario(f)
    assert str(exc.value).startswith(f"{f}: reference.path: {error}")
    p = subprocess.run([sys.executable, "-m", "robobs", "run", str(f)], capture_output=True,
                       text=True, cwd=tmp_path) if rows.startswith("t,a,b\n0") else None
    if p is not None:
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and error in p.stderr
        assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("block, error", [
    ("{type: file, path: c.csv, period: null}", "reference.amplitude: not used by a file command"),
    ("{type: file, amplitude: null, period: null}", "reference.path: required for a file command"),
    ("{type: square, path: c.csv}", "reference.path: only for a file command, not square"),
    ("{type: file, path: nothere.csv, amplitude: null, period: null}", "reference.path: no such file"),
])
def test_the_fields_of_a_file_command_and_only_those(tmp_path, block, error):
    (tmp_path / "c.csv").write_text("0,1,1\n")
    f = tmp_path / "s.yaml"
    f.write_text(f"base: {PAPER}\nreference: {block}\n")
    with pytest.raises(robobs.ScenarioError, match=error.replace("(", r"\(")):
        robobs.load_scenario(f)


def test_a_step_without_amplitude_is_still_refused(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(f"base: {PAPER}\nreference: {{type: step, amplitude: null}}\n")
    with pytest.raises(robobs.ScenarioError, match="reference.amplitude: required for a step"):
        robobs.load_scenario(f)
