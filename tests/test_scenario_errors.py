"""Bad scenarios: one line naming the file, the field and what is allowed; exit 2; no recording."""

import subprocess
import sys

import pytest
import yaml

import robobs
from robobs.outputs import RecordingError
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
    "wrong length": (_with("plant.q0", [0, 0, 0]), "plant.q0: must be a list of 2 numbers for the 2 joints of the model two_link_arm.xml, got 3"),
    "a pair is not per joint": (_with("controller.adaptation", {"theta_bounds": 3}),
                                "controller.adaptation.theta_bounds: must be a list of 2 numbers, "
                                "got int 3"),
    "per joint, not a number": (_with("controller.K", "fast"),
                                "controller.K: must be a list of 2 numbers (or one number for "
                                "every joint), got the string 'fast'"),
    "per joint, scalar checked": (_with("sensor.noise_std", -0.001),
                                  "sensor.noise_std: must be a number >= 0, got -0.001"),
    "d, wrong length": (_with("controller.d", [1, 1]),
                        "controller.d: must be a list of 4 numbers for the 2 joints of the model "
                        "two_link_arm.xml, got 2 (or one number for all "
                        "4)"),
    "event after the end": (_with("events", [{"time": 8.0, "payload_mass": 2.0},
                                             {"time": 25.0, "payload_mass": 3.0}]),
                            "events[1].time: must be at most the duration (20 s): the run ends "
                            "before it, got 25 s"),
    "reference period aliases": (_with("reference.period", 0.015),
                                 "reference.period: must be at least two control periods (0.02 "
                                 "s): sampled every 0.01 s a shorter one aliases (to a constant "
                                 "or slower command), got 0.015 s"),
    "sine at two samples a period": (_with("reference", {"type": "sine", "amplitude": [1, 1],
                                                         "period": 0.02, "filter_pole": 2.0}),
                                     "reference.period: must be more than two control periods "
                                     "(0.02 s) for a sine: sampled every 0.01 s one of at most "
                                     "that aliases (to a constant or slower command), got "
                                     "0.02 s"),
    "name too long": (_with("name", "n" * 101),
                      "name: must be at most 100 characters (it names the recording file), "
                      "got 101"),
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
                                "erlic_lu_pd, computed_torque_true_velocity, a user's "
                                "'package.module:ClassName' or the name of an entry point of "
                                "the group robobs.controllers, got 'pid'"),
    "unknown reference type": (_with("reference.type", "ramp"),
                               "reference.type: must be one of step, square, sine, file, got 'ramp'"),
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
    # a control period that does not divide the file's duration: the field that was set
    with pytest.raises(ScenarioError, match=r"control_period \(from --set\): must divide "
                                            r"duration \(20.0 s\) into whole control periods, "
                                            r"got 0.003 s"):
        robobs.load_scenario(PAPER, {"control_period": 0.003})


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
        "sensor.noise_std (from --set): must be a list of 2 numbers for the 2 joints of the "
        "model two_link_arm.xml, got 1 (or one number for "
        "every joint)")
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


def test_a_recording_onto_a_directory_is_refused_before_the_run_from_python_too(tmp_path):
    """The CLI refuses an output that is a directory before it runs; robobs.run did only at
    the end (IsADirectoryError from the rename, after the whole run, its partial file left
    behind): now the same RecordingError first, and nothing written."""
    out = tmp_path / "runs.rrd"
    out.mkdir()
    scenario = robobs.load_scenario(PAPER, {"duration": 0.1})
    with pytest.raises(RecordingError, match=r"runs.rrd: is a directory; the recording must "
                                             r"be a file$"):
        robobs.run(scenario, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.rrd"]
    assert not list(out.iterdir())


# -- one number for a per-joint list --------------------------------------------------------

def _per_joint_fields(cls, prefix=""):
    """Every dotted field of ``cls`` (a schema dataclass) marked per joint, and its length;
    for the controller, those of the paper's type."""
    import dataclasses
    import typing

    from robobs.scenario import Controller, ControllerSpec

    out = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = Controller if hints[f.name] == ControllerSpec else hints[f.name]
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        inner = options[0] if typing.get_origin(hint) is typing.Union else hint
        if dataclasses.is_dataclass(inner):
            out.update(_per_joint_fields(inner, f"{prefix}{f.name}."))
        elif f.metadata.get("per_joint"):
            out[prefix + f.name] = f.metadata["length"]
    return out


def test_the_schema_marks_exactly_the_per_joint_fields():
    from robobs import scenario as sc

    assert set(_per_joint_fields(sc.Scenario)) == {
        "plant.q0", "plant.qdot0", "plant.torque_limit", "plant.joint_damping",
        "plant.joint_friction", "plant.link_inertia", "sensor.bias", "sensor.noise_std",
        "reference.amplitude", "reference.offset", "reference.start", "controller.K",
        "controller.C1", "controller.C2", "controller.d", "controller.qdot_hat0"}
    baselines = {cls.__name__: set(_per_joint_fields(cls))
                 for cls in (sc.PDGravity, sc.ErlicLuPD, sc.ComputedTorqueOracle)}
    assert baselines == {"PDGravity": {"Kp", "Kd"}, "ErlicLuPD": {"K", "Kp", "Kd", "qdot_hat0"},
                         "ComputedTorqueOracle": {"Kp", "Kd"}}
    _, meta = sc.field_info("controller.adaptation.theta_bounds")
    assert meta["per_joint"] is False and meta["length"] == 2
    assert sc.field_info("controller.d")[1]["length"] == 2 * sc.JOINTS


@pytest.mark.parametrize("how", ["python", "set", "yaml"])
def test_one_number_means_every_joint_for_every_per_joint_field(how, tmp_path):
    """``run`` accepted ``noise_std: [a, b]`` only; sweeps broadcast a number. Now the schema
    does, for every per-joint field, from a file, ``--set`` and Python overrides alike."""
    from robobs.cli import parse_overrides
    from robobs.scenario import Scenario

    fields = _per_joint_fields(Scenario)
    assert len(fields) == 16 and fields["controller.d"] == 4
    value = 0.25
    if how == "python":
        s = robobs.load_scenario(PAPER, {k: value for k in fields})
    elif how == "set":
        s = robobs.load_scenario(PAPER, parse_overrides([f"{k}={value}" for k in fields], "x"))
    else:
        raw = _paper_dict()
        for k in fields:
            *parents, leaf = k.split(".")
            node = raw
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        f = tmp_path / "s.yaml"
        f.write_text(yaml.safe_dump(raw))
        s = robobs.load_scenario(f)
    for k, length in fields.items():
        node = s
        for part in k.split("."):
            node = getattr(node, part)
        assert node == (value,) * length, k
    pd = robobs.load_scenario(PAPER, {"controller": {
        "type": "pd_gravity", "known": {"m1": 1, "l1": 1, "l2": 1, "g": 9.81}, "Kp": 100,
        "Kd": 20, "velocity_filter": 50}})
    assert pd.controller.Kp == (100.0, 100.0) and pd.controller.Kd == (20.0, 20.0)


def test_the_sweep_broadcast_is_the_schema_rule():
    """``broadcast`` (sweeps) and the schema agree: a pair that is not per joint stays as it
    is (the sweep used to turn ``theta_bounds: 3`` into [3, 3] and accept it)."""
    from robobs.scenario import broadcast

    assert broadcast("sensor.noise_std", 0.003) == [0.003, 0.003]
    assert broadcast("controller.d", 2) == [2, 2, 2, 2]
    assert broadcast("controller.adaptation.theta_bounds", 3) == 3
    assert broadcast("sensor.delay_steps", 3) == 3
    with pytest.raises(ScenarioError, match="theta_bounds \\(from --set\\): must be a list of 2 "
                                            "numbers, got int 3$"):
        robobs.load_scenario(PAPER, {"controller.adaptation.theta_bounds":
                                     broadcast("controller.adaptation.theta_bounds", 3)})


def test_boundary_values_of_the_new_checks_are_accepted():
    s = robobs.load_scenario(PAPER, {"reference.period": 0.02, "events": [
        {"time": 20.0, "payload_mass": 2.0}]})
    assert s.reference.period == 0.02 and s.events[0].time == 20.0
    r = robobs.run(robobs.load_scenario(PAPER, {"duration": 0.05, "events": [
        {"time": 0.05, "payload_mass": 2.0}]}))
    assert r["truth/payload_mass"][-1, 0] == 2.0          # applied at the last step
    # a step command has no period to alias: its period is not checked
    robobs.load_scenario(PAPER, {"reference.type": "step", "reference.period": 0.001})
    # a sine just over two samples a period is a (fast) command, not a constant one
    r = robobs.run(robobs.load_scenario(PAPER, {"duration": 0.5, "reference.type": "sine",
                                                "reference.period": 0.025}))
    assert abs(r["reference/q"]).max() > 1e-3
    assert robobs.load_scenario(PAPER, {"name": "n" * 100}).name == "n" * 100


# -- messages: the including file, no file echoed, a changed controller type -----------------

def test_a_missing_base_names_the_including_file_and_its_field(tmp_path):
    f = tmp_path / "top.yaml"
    f.write_text("base: nope.yaml\nname: x\n")
    with pytest.raises(ScenarioError) as err:
        robobs.load_scenario(f)
    assert str(err.value) == f"{f}: base: no such file: {tmp_path / 'nope.yaml'}"
    (tmp_path / "dir.yaml").mkdir()
    f.write_text("base: dir.yaml\n")
    with pytest.raises(ScenarioError, match=r"top.yaml: base: must be a scenario file, got the "
                                            r"directory .*dir.yaml$"):
        robobs.load_scenario(f)


def _big_text():
    return "".join(f"user{i}:x:{i}:{i}:User number {i}:/home/user{i}:/bin/bash\n"
                   for i in range(300))


@pytest.mark.parametrize("case", ["base is a big text file", "the file is a big string",
                                  "a long YAML tag", "a long unknown key", "a long type",
                                  "a long string for a number", "an int of 5000 digits",
                                  "a long name", "a long duplicate key"])
def test_no_message_echoes_more_than_an_excerpt(case, tmp_path):
    """``base: /etc/passwd`` put the whole file into the error; so did other values."""
    big = tmp_path / "passwd"
    big.write_text(_big_text())
    long = "x" * 5000
    text = {
        "base is a big text file": f"base: {big}\n",
        "the file is a big string": _big_text(),
        "a long YAML tag": f"name: !{long} a\n",
        "a long unknown key": _with(long, 1),
        "a long type": _with("reference.type", long),
        "a long string for a number": _with("controller.Gamma", long),
        "an int of 5000 digits": _with("duration", 1).replace("duration: 1",
                                                              "duration: 1" + "0" * 5000),
        "a long name": _with("name", "../" + long),
        "a long duplicate key": f"{long[:1000]}: 1\n{long[:1000]}: 2\n",   # YAML: <= 1024
    }[case]
    f = tmp_path / "s.yaml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as err:
        robobs.load_scenario(f)
    message = str(err.value)
    assert "\n" not in message and len(message) < len(str(f)) + 300, message
    if case == "base is a big text file":
        assert message.startswith(f"{f}: base: {big}: the file must be a mapping")
        assert "user0:x:0:0" in message and "user9:" not in message
        assert message.endswith(" characters)")


def test_setting_the_controller_type_alone_says_to_give_the_whole_block():
    with pytest.raises(ScenarioError) as err:
        robobs.load_scenario(PAPER, {"controller.type": "pd_gravity"})
    assert str(err.value) == (
        f"{PAPER}: controller.type (from --set): a pd_gravity controller has other fields than "
        f"the block it replaces (controller.K is not one of them); set the whole block "
        f"instead, e.g. --set 'controller={{type: pd_gravity, Kp: ..., Kd: ..., "
        f"velocity_filter: ...}}'")
    # what it advises works (known is optional: without it, the model is the plant's MJCF)
    from robobs.cli import parse_overrides
    s = robobs.load_scenario(PAPER, parse_overrides([
        "controller={type: pd_gravity, Kp: 100, Kd: 20, velocity_filter: 50}"], "x"))
    assert s.controller.type == "pd_gravity" and s.controller.model == s.plant.model
    s = robobs.load_scenario(PAPER, parse_overrides([
        "controller={type: pd_gravity, known: {m1: 1, l1: 1, l2: 1, g: 9.81}, Kp: 100, Kd: 20, "
        "velocity_filter: 50}"], "x"))
    assert s.controller.type == "pd_gravity" and s.controller.model is None
    # a field of the new type set on its own is still an ordinary unknown-field error
    with pytest.raises(ScenarioError, match=r"controller.Kp \(from --set\): unknown field"):
        robobs.load_scenario(PAPER, {"controller.Kp": 1})


def test_a_broken_xml_gives_the_whole_first_line_of_mujocos_message(tmp_path):
    """MuJoCo says "XML parse error 14:" on one line and what the error is on the next; the
    message used to stop after the first."""
    bad = tmp_path / "arm.xml"
    bad.write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    f = tmp_path / "s.yaml"
    f.write_text(_with("plant.model", str(bad)))
    with pytest.raises(ScenarioError) as err:
        robobs.run(robobs.load_scenario(f))
    message = str(err.value)
    assert "\n" not in message
    assert message.endswith(f"plant.model: MuJoCo cannot load {bad}: XML parse error 14: "
                            f"Error=XML_ERROR_MISMATCHED_ELEMENT ErrorID=14 (0xe) Line number=1: "
                            f"XMLElement name=body"), message



def test_an_override_may_set_one_joint_of_a_per_joint_field():
    """``FIELD[i]`` sets entry i and keeps the others as the base gives them (one number:
    every joint of the model, expanded first); Python overrides too, numpy included."""
    import numpy as np

    s = robobs.load_scenario(PAPER, {"controller.K[1]": np.float64(3), "controller.d[3]": 7})
    assert s.controller.K == (5.0, 3.0) and s.controller.d == (1.0, 1.0, 1.0, 7.0)
    three = ROOT / "scenarios" / "planar_3link.yaml"                  # K: 5, every joint
    assert robobs.load_scenario(three, {"controller.K[2]": 2}).controller.K == (5.0, 5.0, 2.0)
    assert robobs.load_scenario(three, {"controller.K[2]": 2}) == \
        robobs.load_scenario(three, {"controller.K": [5, 5, 2]})
    with pytest.raises(ScenarioError, match=r"controller.K\[1\] \(from --set\): must be a "
                                            r"number > 0, got -1.0$"):
        robobs.load_scenario(PAPER, {"controller.K[1]": -1})


@pytest.mark.parametrize("key, message", [
    ("controller.K[2]", "controller.K[2] (from --set): the index must be an integer from 0 to "
                        "1 (the list holds 2 entries for the n = 2 joints of the model "
                        "two_link_arm.xml), got '2'"),
    ("controller.K[-1]", "controller.K[-1] (from --set): the index must be an integer from 0 "
                         "to 1 (the list holds 2 entries for the n = 2 joints of the model "
                         "two_link_arm.xml), got '-1'"),
    ("controller.K[0.5]", "controller.K[0.5] (from --set): the index must be an integer from 0 "
                          "to 1 (the list holds 2 entries for the n = 2 joints of the model "
                          "two_link_arm.xml), got '0.5'"),
    ("sensor.delay_steps[0]", "sensor.delay_steps[0] (from --set): sensor.delay_steps is not a "
                              "per-joint list, so it takes no index (a per-joint list takes "
                              "one per joint, 0 to 1 for the n = 2 joints of the model "
                              "two_link_arm.xml)"),
    ("controller.Kx[0]", "controller.Kx[0] (from --set): no such scenario field"),
    ("plant.torque_limit[0]", "plant.torque_limit[0] (from --set): plant.torque_limit is not "
                              "given, so there are no other entries to keep; give the whole "
                              "list"),
])
def test_a_bad_index_is_refused_in_one_line_with_exit_2(tmp_path, key, message):
    p = _cli("run", str(PAPER), "--set", f"{key}=2", cwd=tmp_path)
    assert p.returncode == 2 and p.stdout == "" and p.stderr == \
        f"robobs: error: {PAPER}: {message}\n"
    assert not (tmp_path / "runs").exists()


def test_the_index_range_is_the_plant_models_joint_count():
    three = ROOT / "scenarios" / "planar_3link.yaml"
    with pytest.raises(ScenarioError, match=r"controller.K\[3\] \(from --set\): the index "
                                            r"must be an integer from 0 to 2 \(the list holds 3 "
                                            r"entries for the n = 3 joints of the model "
                                            r"planar_3link.xml\)"):
        robobs.load_scenario(three, {"controller.K[3]": 2})
