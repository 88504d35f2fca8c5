"""Bad scenarios: one line naming the file, the field and what is allowed; exit 2; no recording."""

import subprocess
import sys

import pytest
import yaml

import robobs
from robobs.scenario import ScenarioError

from conftest import PAPER, ROOT

MODEL = str(ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml")


def _paper_dict():
    raw = yaml.safe_load(PAPER.read_text())
    raw["plant"]["model"] = MODEL
    return raw


def _with(path: str, value):
    raw = _paper_dict()
    *parents, leaf = path.split(".")
    node = raw
    for p in parents:
        node = node[p]
    if value is _DELETE:
        del node[leaf]
    else:
        node[leaf] = value
    return yaml.safe_dump(raw)


_DELETE = object()

CASES = {
    "unknown key": (_with("sensor.noise", 0.1),
                    "sensor.noise: unknown field; allowed: bias, noise_std, outlier_probability, "
                    "outlier_magnitude, resolution, counts_per_rev, dropout_probability, "
                    "delay_steps"),
    "unknown top-level key": (_with("durration", 1.0),
                              "durration: unknown field; allowed: name, duration, control_period,"
                              " physics_substeps, plant, controller, reference, seed, sensor, "
                              "divergence, events"),
    "wrong type": (_with("controller.Gamma", "fast"),
                   "controller.Gamma: must be a number, got the string 'fast'"),
    "boolean is not a number": (_with("duration", True),
                                "duration: must be a number, got a boolean (True)"),
    "wrong length": (_with("plant.q0", [0, 0, 0]), "plant.q0: must be a list of 2 numbers, got 3"),
    "not a list": (_with("controller.K", 5), "controller.K: must be a list of 2 numbers, got int 5"),
    "non-positive period": (_with("control_period", 0),
                            "control_period: must be a number > 0, got 0.0"),
    "non-positive reference period": (_with("reference.period", -10),
                                      "reference.period: must be a number > 0, got -10.0"),
    "non-finite number": (_with("plant.payload_mass", float("nan")),
                          "plant.payload_mass: must be a finite number, got nan"),
    "non-finite entry": (_with("controller.qdot_hat0", [1, float("inf")]),
                         "controller.qdot_hat0[1]: must be a finite number, got inf"),
    "negative delay": (_with("sensor.delay_steps", -1),
                       "sensor.delay_steps: must be an integer >= 0, got -1"),
    "fractional delay": (_with("sensor.delay_steps", 1.5),
                         "sensor.delay_steps: must be an integer, got float 1.5"),
    "substeps < 1": (_with("physics_substeps", 0), "physics_substeps: must be an integer >= 1, got 0"),
    "negative noise": (_with("sensor.noise_std", [0.001, -0.001]),
                       "sensor.noise_std[1]: must be a number >= 0, got -0.001"),
    "missing model file": (_with("plant.model", "no/such/arm.xml"), "plant.model: no such file: "),
    "missing required field": (_with("controller.K", _DELETE),
                               "controller.K: required field is missing (1/s, observer gain, "
                               "diagonal of K in (6) and (64))"),
    "unknown controller type": (_with("controller.type", "pid"),
                                "controller.type: must be one of observer_backstepping, pd_gravity, "
                                "erlic_lu_pd, computed_torque_true_velocity, got 'pid'"),
    "unknown reference type": (_with("reference.type", "ramp"),
                               "reference.type: must be one of step, square, sine, got 'ramp'"),
    "unknown integrator": (_with("plant.integrator", "rk4"),
                           "plant.integrator: must be one of Euler, RK4, implicit, implicitfast, discrete, "
                           "got 'rk4'"),
    "duration not a multiple": (_with("duration", 1.005),
                                "duration: must be a whole number of control periods (0.01 s), "
                                "got 1.005 s"),
    "section not a mapping": (_with("sensor", [1, 2]), "sensor: must be a mapping of fields, "
                                                       "got a list"),
    "yaml syntax error": ("name: paper\nplant: {model: x\n",
                          "YAML syntax error at line 3, column 1: expected ',' or '}', but got "
                          "'<stream end>'"),
    "not a mapping": ("- 1\n- 2\n", "the file must be a mapping of scenario fields, got a list"),
    "empty file": ("", "the file must be a mapping of scenario fields, got nothing"),
    "duplicate key": ("name: a\nname: b\n", "YAML error at line 2, column 1: the key 'name' "
                                             "appears twice"),
    "integer too large": (_with("plant.payload_mass", 10**400),
                          "plant.payload_mass: must be a finite number, got an integer too "
                          "large for a float"),
    "delay longer than the run": (_with("sensor.delay_steps", 5000),
                                  "sensor.delay_steps: must be less than the run's 2001 steps, "
                                  "got 5000"),
    "substeps too many": (_with("physics_substeps", 2**31),
                          "physics_substeps: must be at most 100000, got 2147483648"),
    "too many steps": (_with("control_period", 1e-300),
                       "duration: must be at most 10000000 control periods"),
    "unsafe name": (_with("name", "../escape"), "name: must be a file-name-safe word"),
    "probability above 1": (_with("sensor.dropout_probability", 1.5),
                            "sensor.dropout_probability: must be a number in [0, 1], got 1.5"),
    "both resolutions": (_with("sensor.resolution", 0.001) .replace("delay_steps: 0",
                                                                    "delay_steps: 0\n  "
                                                                    "counts_per_rev: 4096"),
                         "sensor.counts_per_rev: give either sensor.resolution or "
                         "sensor.counts_per_rev, not both"),
    "bad event": (_with("events", [{"time": 1.0, "mass": 2.0}]),
                  "events[0].mass: unknown field; allowed: time, payload_mass"),
    "events not a list": (_with("events", {"time": 1.0}), "events: must be a list of mappings, "
                                                          "got a mapping"),
    "inverted bounds": (_with("controller.adaptation", {"theta_bounds": [3, 1]}),
                        "controller.adaptation.theta_bounds: must be [lo, hi] with lo < hi, "
                        "got [3.0, 1.0]"),
    "torque limit zero": (_with("plant.torque_limit", [0, 10]),
                          "plant.torque_limit[0]: must be a number > 0, got 0.0"),
    "model is a directory": (_with("plant.model", str(ROOT / "mjcf")),
                             "plant.model: must be a file, got the directory"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_scenario_message(case, tmp_path):
    text, expected = CASES[case]
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as err:
        robobs.load_scenario(f)
    message = str(err.value)
    assert message.startswith(f"{f}: {expected}"), message
    assert "\n" not in message


def test_override_errors_say_they_came_from_set():
    with pytest.raises(ScenarioError, match=r"sensor.delay_steps \(from --set\): must be an "
                                            r"integer >= 0, got -2"):
        robobs.load_scenario(PAPER, {"sensor.delay_steps": -2})
    with pytest.raises(ScenarioError, match=r"sensor.gain \(from --set\): unknown field"):
        robobs.load_scenario(PAPER, {"sensor.gain": 1})
    with pytest.raises(ScenarioError, match=r"duration: is not a section"):
        robobs.load_scenario(PAPER, {"duration.x": 1})


def test_yaml_12_floats_are_numbers(tmp_path):
    """PyYAML alone reads 1e-3 and 1.0e6 as strings (YAML 1.1); scenarios and --set do not."""
    s = robobs.load_scenario(PAPER, {"divergence.max_torque": 1.0e6})
    f = tmp_path / "s.yaml"
    f.write_text(_with("sensor.noise_std", [0, 0]).replace("noise_std:\n  - 0\n  - 0",
                                                           "noise_std: [1e-3, 2.0e-3]"))
    assert robobs.load_scenario(f).sensor.noise_std == (1e-3, 2e-3)
    from robobs.cli import parse_overrides
    assert parse_overrides(["divergence.max_torque=1.0e6", "sensor.noise_std=[1e-3,1e-3]"],
                           "x") == {"divergence.max_torque": 1e6, "sensor.noise_std": [1e-3, 1e-3]}
    assert s.divergence.max_torque == 1e6


def test_python_overrides_take_tuples_and_numpy():
    import numpy as np

    s = robobs.load_scenario(PAPER, {"sensor.noise_std": np.array([1e-3, 2e-3]),
                                     "sensor.delay_steps": np.int64(2), "plant.q0": (0.1, 0.2)})
    assert s.sensor.noise_std == (1e-3, 2e-3) and s.sensor.delay_steps == 2
    assert s.plant.q0 == (0.1, 0.2)
    with pytest.raises(ScenarioError, match="override key 3"):
        robobs.load_scenario(PAPER, {3: 1})


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"nope.yaml: no such file$"):
        robobs.load_scenario(tmp_path / "nope.yaml")


def test_a_model_mujoco_rejects(tmp_path):
    bad = tmp_path / "arm.xml"
    bad.write_text("<mujoco><worldbody><body><joint/></body></worldbody></mujoco>")
    f = tmp_path / "s.yaml"
    f.write_text(_with("plant.model", str(bad)))
    with pytest.raises(ScenarioError, match=r"plant.model: MuJoCo cannot load .*mass and "
                                            r"inertia of moving bodies"):
        robobs.run(robobs.load_scenario(f))


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("case", ["wrong length", "yaml syntax error", "missing model file",
                                  "negative delay"])
def test_cli_exits_2_with_one_line_and_writes_nothing(case, tmp_path):
    text, expected = CASES[case]
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    p = _cli("run", str(f), "-o", str(tmp_path / "out" / "x.rrd"), cwd=tmp_path)
    assert p.returncode == 2
    assert p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"robobs: error: {f}: {expected}"), p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_cli_bad_set_syntax_and_value(tmp_path):
    p = _cli("run", str(PAPER), "--set", "sensor.delay_steps", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip().endswith(
        "--set 'sensor.delay_steps': expected KEY=VALUE, e.g. sensor.delay_steps=2")
    p = _cli("run", str(PAPER), "--set", "sensor.noise_std=[0.001", cwd=tmp_path)
    assert p.returncode == 2 and "is not valid YAML" in p.stderr
    p = _cli("run", str(PAPER), "--set", "sensor.noise_std=[0.001]", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip().endswith(
        "sensor.noise_std (from --set): must be a list of 2 numbers, got 1")
    assert not (tmp_path / "runs").exists()
    p = _cli("run", cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1


@pytest.mark.parametrize("out, reason", [("/proc/x.rrd", "No such file or directory"),
                                         ("{scenario}/x.rrd", "a parent is not a directory"),
                                         ("{tmp}/x.csv", "the recording must be a .rrd file")])
def test_cli_unwritable_recording_exits_2(out, reason, tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(_with("duration", 0.1))
    out = out.format(scenario=scenario, tmp=tmp_path)
    p = _cli("run", str(scenario), "-o", out, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert p.stderr.splitlines() == [p.stderr.strip()] and reason in p.stderr
    assert not (tmp_path / "x.csv").exists()
