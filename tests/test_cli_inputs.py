"""Input the CLI used to accept and should not, and its rough edges (issue 10, sections 4, 5):
--after outside the run, divergence texts, check on a diverged run, compare across control
periods, help text for every option, `python -m robobs`, and the package's own metadata."""

import argparse
import json
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import robobs
from robobs import cli, runner, stability

from conftest import PAPER, ROOT


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """A 1 s scenario (base: the paper) and its recording."""
    d = tmp_path_factory.mktemp("short")
    scenario = d / "short.yaml"
    scenario.write_text(f"base: {PAPER}\nduration: 1.0\n")
    recording = d / "short.rrd"
    robobs.run(robobs.load_scenario(scenario), recording=recording)
    return scenario, recording


# -- --after ---------------------------------------------------------------------------------

@pytest.mark.parametrize("after", ["-1", "nan", "1", "5"])
@pytest.mark.parametrize("command", ["run", "inspect", "compare", "compare-controllers"])
def test_after_outside_the_run_is_refused(command, after, short, tmp_path, capsys):
    """Negative, NaN, or not before the end of the run: every windowed metric silently became
    n/a. Now exit 2, one line, nothing written."""
    scenario, recording = short
    out = tmp_path / "out"
    argv = {"run": ["run", str(scenario), "-o", str(out / "x.rrd")],
            "inspect": ["inspect", str(recording)],
            "compare": ["compare", str(recording), str(recording)],
            "compare-controllers": ["compare-controllers", str(scenario), "--controllers",
                                    "pd_gravity", "-o", str(out)]}[command]
    assert cli.main(argv + [f"--after={after}"]) == 2
    err = capsys.readouterr()
    label = scenario if command in ("run", "compare-controllers") else recording
    assert err.out == ""
    assert err.err == (f"robobs: error: {label}: --after: must be a number >= 0 and less than "
                       f"the run's duration (1 s), got {float(after):g}\n")
    assert not out.exists()


def test_an_after_inside_the_run_and_the_default_are_accepted(short, capsys):
    scenario, recording = short
    assert cli.main(["inspect", str(recording), "--json", "--after", "0.5"]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"]["after_s"] == 0.5
    assert cli.main(["inspect", str(recording)]) == 0       # the default 2 s on a 1 s run
    assert cli.main(["inspect", str(recording), "--after", "0"]) == 0


def test_set_values_that_are_not_yaml_are_quoted_short():
    for bad, why in ((["controller.K=[" + "1," * 3000], "is not valid YAML"),
                     (["seed=1" + "0" * 5000], "is not valid YAML"),
                     (["x" * 5000], "expected KEY=VALUE")):
        with pytest.raises(robobs.ScenarioError) as err:
            cli.parse_overrides(bad, "s.yaml")
        assert why in str(err.value) and len(str(err.value)) < 200, str(err.value)


# -- divergence texts --------------------------------------------------------------------------

def test_a_divergence_says_which_stop_happened():
    nan, inf = float("nan"), float("inf")
    assert runner.torque_reason([nan, 1.0], 10.0) == "torque [nan, 1] Nm is not finite"
    assert runner.torque_reason([20.0, 1.0], 10.0) == ("torque [20, 1] Nm is beyond "
                                                       "divergence.max_torque = 10")
    assert runner.theta_reason(inf, 1e6) == "theta_hat inf kg is not finite"
    assert runner.theta_reason(-2e6, 1e6) == ("theta_hat -2e+06 kg is beyond "
                                              "divergence.max_theta_hat = 1e+06")
    assert runner.velocity_reason([1.0, nan], 1e3) == "joint velocity [1, nan] rad/s is not finite"
    assert runner.velocity_reason([1.0, 2e3], 1e3) == ("joint velocity [1, 2000] rad/s is beyond "
                                                       "divergence.max_velocity = 1000")
    assert runner.velocity_reason([1.0, 2.0], 1e3) == ("the joint angles are not finite (joint "
                                                       "velocity [1, 2] rad/s)")


def test_a_diverged_run_prints_its_time_once(tmp_path, capsys):
    """`t = 1.14 s: diverged at t = 1.14 s: ...`: the event text repeated the event's time."""
    out = tmp_path / "d.rrd"
    assert cli.main(["run", str(PAPER), "--set", "sensor.delay_steps=25", "--set",
                     "duration=3.0", "-o", str(out)]) == 1
    printed = capsys.readouterr()
    lines = [x for x in printed.out.splitlines() if x.startswith("  t = ")]
    assert len(lines) == 1 and re.fullmatch(
        r"  t = \d\.\d\d s: diverged: joint velocity \[.*\] rad/s is beyond "
        r"divergence.max_velocity = 1000", lines[0]), lines
    assert printed.err.count("t = ") == 1


# -- check on a diverged run -------------------------------------------------------------------

#: every condition of Theorem 1 holds here (tests/test_stability.py)
_HOLDS = ["controller.K=[10,10]", "control_period=0.005", "duration=10.0",
          "reference.amplitude=[0.05,0.05]", "controller.qdot_hat0=[0,0]",
          "controller.theta_hat0=1.5", "physics_substeps=1"]


def test_check_on_a_diverged_run_reports_its_condition_as_not_evaluated(capsys):
    """It printed "(2) in a run ... holds" for a run that had diverged, and "every condition
    holds". The peak torque of this run, 43.1 Nm, comes at its end: a 43 Nm bound stops it
    there, after a whole run within omega_max."""
    argv = ["check", str(PAPER)]
    for a in _HOLDS + ["divergence.max_torque=43"]:
        argv += ["--set", a]
    assert cli.main(argv) == 1
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("  (2) in a run"))
    assert "holds" not in line and "not evaluated" in line
    assert "the run diverged at t = 10.00 s (torque [43.1" in line
    assert "beyond divergence.max_torque = 43); up to then max ||qdot|| = 0.1042 rad/s" in line
    assert out.splitlines()[-1] == ("verdict: the conditions evaluated hold, but not every one "
                                    "could be evaluated ((2) in a run)")


def test_check_when_the_run_diverges_at_its_first_step():
    overrides = cli.parse_overrides(_HOLDS + ["divergence.max_torque=10"], "x")
    checks = stability.evaluate(robobs.load_scenario(PAPER, overrides))
    c = next(c for c in checks if c.name == "(2) in a run")
    assert (c.holds, c.evaluated, c.value) == (None, False, "not evaluated")
    assert c.meaning.startswith("the run diverged at t = 0.00 s (torque [41.24, 15.615] Nm is "
                                "beyond divergence.max_torque = 10)")
    assert c.meaning.endswith("no step before it")


def test_check_on_a_run_that_breaks_the_bound_before_diverging_reports_it_failing():
    s = robobs.load_scenario(PAPER, {"sensor.delay_steps": 25})
    c = next(c for c in stability.evaluate(s) if c.name == "(2) in a run")
    assert c.holds is False and c.evaluated and "(diverged)" in c.meaning


# -- compare across control periods ------------------------------------------------------------

def test_compare_lines_runs_up_by_time(tmp_path, capsys):
    """Step i of a run every 10 ms is t = 10 i ms; of one every 5 ms, t = 5 i ms: they were
    compared step by step. The filtered reference of a constant command is the same exact
    (zero-order-hold) solution at every common time, whatever the period."""
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    robobs.run(robobs.load_scenario(PAPER, {"duration": 1.0}), recording=a)
    robobs.run(robobs.load_scenario(PAPER, {"duration": 1.0, "control_period": 0.005,
                                            "physics_substeps": 1}), recording=b)
    assert cli.main(["compare", str(a), str(b), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["common_times"] == 101
    diffs = d["largest_differences"]
    assert diffs["reference/q"] < 1e-12
    ra, rb = robobs.read_recording(a), robobs.read_recording(b)
    for path in ("truth/q", "control/tau", "observer/theta_hat"):    # B's every other sample
        assert diffs[path] == float(np.max(np.abs(ra[path] - rb[path][::2]))), path
    assert diffs["truth/q"] > 0
    assert cli.main(["compare", str(a), str(b)]) == 0
    assert ("largest |A - B| at the 101 times both hold (control periods 0.01 s and 0.005 s: "
            "compared by time, not by step):") in capsys.readouterr().out


# -- help, usage, python -m, the package --------------------------------------------------------

def _actions(parser, path=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                yield path + (choice.dest,), choice
            for name, sub in action.choices.items():
                yield from _actions(sub, path + (name,))
        else:
            yield path + (action.dest,), action


def test_every_option_has_help():
    # sweep's options are written by the sweep's own change (issue 10, the sweep bullets)
    missing = [" ".join(path) for path, action in _actions(cli._parser())
               if path[0] != "sweep" and not action.help]
    assert missing == []


def test_controllers_help_lists_what_the_validation_allows(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")   # argparse wraps at the terminal's width: below
    # about 60 columns it cut names in two, and the test failed in a narrow terminal
    sub = next(a for a in cli._parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = " ".join(sub.choices["compare-controllers"].format_help().split())
    assert "among: " + ", ".join(cli.controller_choices()) in text
    assert "observer_backstepping_nonadaptive" in cli.controller_choices()


def test_robobs_alone_prints_the_usage(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main([])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: robobs")
    for command in ("run", "inspect", "export", "compare", "plot", "sweep",
                    "compare-controllers", "check"):
        assert f"    {command}" in err


def test_python_m_robobs_and_the_documented_api_after_import_robobs_alone():
    p = subprocess.run([sys.executable, "-m", "robobs", "--version"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == f"robobs {robobs.__version__}", p.stderr
    p = subprocess.run([sys.executable, "-c", "import robobs; robobs.lockstep.run_batch; "
                        "robobs.run_batch; robobs.ode_plant.ODEPlant"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr


def test_the_license_is_an_spdx_string():
    """A TOML table is deprecated (setuptools warns); the string needs setuptools >= 77."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["license"] == "MIT"
    [setuptools] = [r for r in meta["build-system"]["requires"] if r.startswith("setuptools")]
    assert int(re.fullmatch(r"setuptools>=(\d+)", setuptools).group(1)) >= 77


def test_file_system_refusals_and_deep_nesting_are_bad_input_not_bugs(tmp_path):
    """A file name the OS refuses (too long) and a --set value nested a thousand deep: exit 2
    with one line, never an internal error (exit 3) with a traceback."""
    long_out = "x" * 300 + ".rrd"
    for args in (["run", str(PAPER), "-o", long_out],
                 ["run", str(PAPER), "--set", "sensor.delay_steps=" + "[" * 1000]):
        p = subprocess.run([sys.executable, "-m", "robobs", *args], cwd=tmp_path,
                           capture_output=True, text=True)
        assert p.returncode == 2, (args[-1][:20], p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("robobs: error: ") and len(lines[0]) < 200
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_in_any_command_is_one_line_and_exit_130(monkeypatch, capsys):
    """Ctrl-C inside a run of compare-controllers or check (``RunInterrupted``), or anywhere
    else (a plain ``KeyboardInterrupt``): one line and 130, as for ``run``."""
    from robobs import cli
    from robobs.runner import RunInterrupted

    def interrupted_run(*args, **kwargs):
        raise RunInterrupted(7, 0.06, None)

    monkeypatch.setattr(cli, "run", interrupted_run)
    assert cli.main(["compare-controllers", str(PAPER), "--controllers", "pd_gravity",
                     "--set", "duration=0.1"]) == 130
    assert capsys.readouterr().err == "robobs: interrupted at t = 0.06 s\n"

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "read_recording", interrupt)
    assert cli.main(["inspect", "whatever.rrd"]) == 130
    assert capsys.readouterr().err == "robobs: interrupted\n"


def test_ctrl_c_before_the_command_starts_is_one_line_and_exit_130(monkeypatch, capsys):
    """Ctrl-C while the arguments are parsed (before ``_command``'s handling) used to end in a
    KeyboardInterrupt traceback."""
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_parser", interrupted)
    assert cli.main(["check", str(PAPER)]) == 130
    assert capsys.readouterr().err == "robobs: interrupted\n"


#: Ctrl-C as it lands during the command's heavy imports: a real SIGINT raised as numpy is
#: first imported, then the command started as its console script starts it (ENTRY, from
#: pyproject.toml) or as ``python -m robobs``.
_CTRL_C_DURING_IMPORTS = """
import importlib, runpy, signal, sys

class CtrlCAtNumpy:
    @staticmethod
    def find_spec(name, path=None, target=None):
        if name == "numpy":
            sys.meta_path.remove(CtrlCAtNumpy)
            signal.raise_signal(signal.SIGINT)
        return None

sys.meta_path.insert(0, CtrlCAtNumpy)
if sys.argv[1] == "-m":
    sys.argv[1:2] = []
    runpy.run_module("robobs", run_name="__main__", alter_sys=True)
module, function = sys.argv.pop(1).split(":")
sys.exit(getattr(importlib.import_module(module), function)())
"""


@pytest.mark.parametrize("how", ["console script", "python -m robobs"])
def test_ctrl_c_during_the_imports_of_the_command_is_one_line_and_exit_130(tmp_path, how):
    """The ``robobs`` command imports numpy, MuJoCo and Rerun for about a second: a Ctrl-C
    then used to print a KeyboardInterrupt traceback and kill the interpreter by SIGINT."""
    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["robobs"]
    p = subprocess.run([sys.executable, "-c", _CTRL_C_DURING_IMPORTS,
                        "-m" if how == "python -m robobs" else entry, "check", str(PAPER)],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert (p.returncode, p.stderr, p.stdout) == (130, "robobs: interrupted\n", "")
