"""User controllers (issue 12, items 1-2): the worked example ``examples/pd_observer`` by
``module:Class``, by entry point and as an object from Python, checked against the law it
states (its observer discretised independently with scipy's matrix exponential, its gravity
term from the closed form of eq. (38)); and every kind of broken plug-in, one line each."""

import csv
import dataclasses
import importlib
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import yaml

import robobs
from robobs import cli
from robobs.arm import Trig, TwoLinkArm
from robobs.controllers import make_controller
from robobs.controllers.plugin import PluginError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.yaml"
EXAMPLE = ROOT / "examples" / "pd_observer"
TESTS = Path(__file__).resolve().parent


@pytest.fixture
def example(monkeypatch):
    """The example's module importable, as ``pip install -e examples/pd_observer`` makes it."""
    monkeypatch.syspath_prepend(str(EXAMPLE))
    yield
    sys.modules.pop("pd_observer", None)


@pytest.fixture
def entry_point(example, tmp_path, monkeypatch):
    """The example's entry point installed: the dist-info that pip writes, from the entry
    points its pyproject.toml declares."""
    declared = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())
    points = declared["project"]["entry-points"]["robobs.controllers"]
    info = tmp_path / "site" / "robobs_pd_observer-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: robobs-pd-observer\n"
                                   "Version: 0.1.0\n")
    (info / "entry_points.txt").write_text(
        "[robobs.controllers]\n" + "".join(f"{k} = {v}\n" for k, v in points.items()))
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    importlib.invalidate_caches()
    return points


def _scenario(tmp_path: Path, controller: dict, name: str = "s.yaml", **top) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"base": str(PAPER), "controller": controller, **top}))
    return path


def _law(s, r) -> tuple[np.ndarray, np.ndarray]:
    """(v_hat, tau) of the example's law recomputed from the run's measurements: the observer
    discretised with scipy's expm, gravity from the closed form of (38)."""
    p, dt = s.controller.params, s.control_period
    e = p.epsilon
    A = np.array([[-2.0 / e, 1.0], [-1.0 / e**2, 0.0]])
    B = np.array([2.0 / e, 1.0 / e**2])
    Phi = scipy.linalg.expm(A * dt)
    Gam = np.linalg.solve(A, (Phi - np.eye(2)) @ B)
    y = r["sensor/q"]
    x = np.stack([y[0], np.zeros(2)])
    v = np.empty_like(y)
    for i in range(len(y)):
        v[i] = x[1]
        x = Phi @ x + np.outer(Gam, y[i])
    known = robobs.load_scenario(PAPER).controller.known
    arm = TwoLinkArm(known.m1, known.l1, known.l2, known.g)
    g = np.array([arm.gravity_terms(Trig.of(*q), p.gravity_payload) for q in y])
    tau = np.array(p.Kp) * (r["reference/q"] - y) + np.array(p.Kd) * (r["reference/qdot"] - v) + g
    return v, tau


def _close(a, b, rel=1e-9):
    assert np.max(np.abs(a - b)) <= rel * np.max(np.abs(b)), np.max(np.abs(a - b))


def test_the_example_by_module_and_class_is_the_law_it_states(example):
    s = robobs.load_scenario(EXAMPLE / "scenario.yaml", {"duration": 5.0})
    assert s.controller.type == "pd_observer:PDHighGainObserver"
    r = robobs.run(s)
    assert r.outcome.value == "completed"
    v, tau = _law(s, r)
    _close(r["controller/qdot_hat"], v)
    _close(r["control/tau"], tau)
    # the observer follows the true velocity (measured: RMS 0.07 rad/s after 2 s), and the
    # paper's own signals are NaN: it has no such quantities
    late = r.time >= 2.0
    error = r["controller/qdot_hat"][late] - r["truth/qdot"][late]
    assert np.all(np.sqrt((error ** 2).mean(axis=0)) < 0.1)
    assert np.isnan(r["observer/qdot_hat"]).all() and np.isnan(r["analysis/lyapunov"]).all()


def test_by_entry_point_and_as_an_object_it_gives_the_same_numbers(entry_point):
    assert entry_point == {"pd_observer": "pd_observer:PDHighGainObserver"}
    by_class = robobs.load_scenario(EXAMPLE / "scenario.yaml", {"duration": 2.0})
    by_name = robobs.load_scenario(EXAMPLE / "scenario_entry_point.yaml", {"duration": 2.0})
    assert by_name.controller.type == "pd_observer"
    assert by_name.controller.params == by_class.controller.params
    a, b = robobs.run(by_class), robobs.run(by_name)
    import pd_observer
    obj = pd_observer.PDHighGainObserver(by_class.controller.params, by_class.control_period,
                                         context=by_class.controller.context)
    paper = robobs.load_scenario(PAPER, {"duration": 2.0})
    c = robobs.run(paper, controller=obj)
    for other in (b, c):
        assert other.keys() == a.keys()
        for path in a.keys():
            assert np.array_equal(a[path], other[path], equal_nan=True), path


def test_an_object_from_python_is_recorded_as_what_ran(tmp_path):
    sys.path.insert(0, str(TESTS))
    from plugin_examples import DictPD
    out = tmp_path / "obj.rrd"
    r = robobs.run(robobs.load_scenario(PAPER, {"duration": 1.0}), out,
                   controller=DictPD({"kp": 100, "kd": 10}, 0.01))
    assert r.outcome.value == "completed"
    data = robobs.read_recording(out)
    assert data.properties["run"]["controller"] == "plugin_examples:DictPD"
    assert yaml.safe_load(data.properties["scenario"]["yaml"])["controller"] == {
        "type": "plugin_examples:DictPD"}
    with pytest.raises(robobs.ScenarioError, match="object has no step"):
        robobs.run(robobs.load_scenario(PAPER), controller=object())

    class Unreadable:
        @property
        def step(self):
            raise RuntimeError("no hardware")

    class Missing:
        @property
        def step(self):
            raise AttributeError("driver missing")      # the property is there: not "no step"

    class NoSignals:
        def step(self, t, y, ref):
            return [0.0, 0.0]

        @property
        def signals(self):
            raise RuntimeError("no hardware")

    for obj, message in ((Unreadable(), "Unreadable.step cannot be read: RuntimeError: no "
                                        "hardware"),
                         (Missing(), "Missing.step cannot be read: AttributeError: driver "
                                     "missing"),
                         (NoSignals(), "NoSignals.signals cannot be read: RuntimeError: no "
                                       "hardware"),
                         (type("Number", (), {"step": 3})(), "Number.step is not callable: 3")):
        with pytest.raises(robobs.ScenarioError, match=message) as caught:
            robobs.run(robobs.load_scenario(PAPER), tmp_path / "bad.rrd", controller=obj)
        assert "\n" not in str(caught.value)
    assert not list(tmp_path.glob("bad.rrd*"))                # refused before any writing


def test_an_object_run_twice_is_warned_of_its_carried_over_state(recwarn):
    """run(controller=obj) runs the object as it is, state included: a second run of the same
    object starts where the first left it (not from the scenario's initial estimates), which
    the run says (a RuntimeWarning at the caller and a WARN event at step 0); a new object of
    the same class is not warned of, and its run equals the first; objects are told apart by
    identity, not equality (a dataclass)."""
    sys.path.insert(0, str(TESTS))
    from plugin_examples import DictPD                  # its state: the last measurement

    scenario = robobs.load_scenario(PAPER, {"duration": 0.5})
    obj = DictPD({"kp": 100, "kd": 10}, 0.01)
    first = robobs.run(scenario, controller=obj)
    fresh = robobs.run(scenario, controller=DictPD({"kp": 100, "kd": 10}, 0.01))
    assert not [w for w in recwarn if "has run before" in str(w.message)]
    assert np.array_equal(first["control/tau"], fresh["control/tau"])
    with pytest.warns(RuntimeWarning, match=r"robobs.run: this controller object "
                      r"\(DictPD\) has run before: it starts from the state") as caught:
        again = robobs.run(scenario, controller=obj)
    assert caught[0].filename == __file__                         # at the caller's line
    assert [(e.step, e.level) for e in again.events if "has run before" in e.text] == \
        [(0, "WARN")]
    assert not np.array_equal(again["control/tau"], first["control/tau"])   # its old state

    @dataclasses.dataclass
    class Hold:                        # a dataclass: unhashable, and equal to another Hold
        tau: float = 0.0

        def step(self, t, y, ref):
            return [self.tau] * len(y)

    one = Hold()
    robobs.run(scenario, controller=one)
    robobs.run(scenario, controller=Hold())                   # equal, but not the same object
    assert not [w for w in recwarn if "has run before" in str(w.message)]
    with pytest.warns(RuntimeWarning, match=r"\(Hold\) has run before"):
        robobs.run(scenario, controller=one)


def test_an_object_of_a_class_defined_in_a_function_runs_as_it_is(tmp_path, capsys):
    """A notebook's or a test's local class has no importable name: run(controller=obj) runs
    the object without looking its class up (it used to fail with "the module has no
    'f.<locals>.Local'"), the same numbers as the module-level class, and records its name."""
    sys.path.insert(0, str(TESTS))
    from plugin_examples import DictPD

    class LocalPD(DictPD):
        pass

    scenario = robobs.load_scenario(PAPER, {"duration": 1.0})
    out = tmp_path / "local.rrd"
    local = robobs.run(scenario, out, controller=LocalPD({"kp": 100, "kd": 10}, 0.01))
    module = robobs.run(scenario, controller=DictPD({"kp": 100, "kd": 10}, 0.01))
    assert local.outcome.value == "completed"
    assert np.array_equal(local["control/tau"], module["control/tau"])
    name = f"{__name__}:{LocalPD.__qualname__}"
    assert "<locals>" in name
    assert robobs.read_recording(out).properties["run"]["controller"] == name
    assert cli.main(["inspect", str(out)]) == 0
    assert f"controller: {name}" in capsys.readouterr().out


def test_a_plain_dict_plugin_gets_its_block_and_round_trips(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS))
    path = _scenario(tmp_path, {"type": "plugin_examples:DictPD", "kp": 100, "kd": 10,
                                "notes": {"who": "me"}}, duration=1.0)
    s = robobs.load_scenario(path)
    assert s.controller.params == {"kp": 100, "kd": 10, "notes": {"who": "me"}}
    again = tmp_path / "again.yaml"
    again.write_text(s.to_yaml())
    assert robobs.load_scenario(again).controller == s.controller
    c = make_controller(s.controller, s.control_period)
    assert c.obj.params == {"kp": 100, "kd": 10, "notes": {"who": "me"}}
    assert robobs.run(s).outcome.value == "completed"


def test_the_cli_runs_the_example_in_a_fresh_interpreter(tmp_path):
    out = tmp_path / "pd.rrd"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLE),
                                                         os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, "-m", "robobs", "run", str(EXAMPLE / "scenario.yaml"),
                        "--set", "duration=1", "-o", str(out)], capture_output=True, text=True,
                       env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "RMS tracking error" in p.stdout and "theta_hat" not in p.stdout   # it has none
    data = robobs.read_recording(out)
    assert data["controller/qdot_hat"].shape == (101, 2)


def test_the_plugin_holds_no_ground_truth(example):
    from test_controller import _reachable

    s = robobs.load_scenario(EXAMPLE / "scenario.yaml")
    c = make_controller(s.controller, s.control_period)
    c.step(0.0, (0.0, 0.0), robobs.controllers.ReferenceSample((0, 0), (0, 0), (0, 0)))
    _, found = _reachable(c, own=(c.obj.model, c.obj.data))
    assert found == []


BROKEN_AT_LOAD = {
    "no such module": ({"type": "no_such_module:X"},
                       "controller.type: cannot import the module 'no_such_module' of "
                       "'no_such_module:X' (ModuleNotFoundError: No module named "
                       "'no_such_module'); robobs imports it from Python's path: is its "
                       "directory on PYTHONPATH, or the package installed?"),
    "the module fails": ({"type": "plugin_broken_import:X"},
                         "cannot import the module 'plugin_broken_import' of "
                         "'plugin_broken_import:X' (ImportError: this module needs"),
    "signals raise": ({"type": "plugin_examples:BadSignals"},   # named with its file too
                      "controller.type plugin_examples:BadSignals: BadSignals.signals() before "
                      "the first step: ValueError: no signal yet"),
    "no such class": ({"type": "plugin_examples:Missing"},
                      "the module plugin_examples has no 'Missing'"),
    "not a class": ({"type": "plugin_examples:not_a_class"}, "must name a class, got int"),
    "no step": ({"type": "plugin_examples:NoStep"},
                "the class NoStep of plugin_examples:NoStep has no step(t, y, ref) method"),
    "step without ref": ({"type": "plugin_examples:TwoArgumentStep"},
                         "TwoArgumentStep.step(t, y) cannot be called as step(t, y, ref)"),
    "no such entry point": ({"type": "nobody_registered_this"},
                            "must be one of observer_backstepping, pd_gravity, erlic_lu_pd, "
                            "computed_torque_true_velocity, a user's 'package.module:ClassName' "
                            "or the name of an entry point of the group robobs.controllers, "
                            "got 'nobody_registered_this'"),
    "constructor raises": ({"type": "plugin_examples:RaisesInInit"},
                           "controller.type plugin_examples:RaisesInInit: RaisesInInit(params, "
                           "dt) raised RuntimeError: no gains given"),
    "type a list": ({"type": ["plugin_examples:DictPD"]},
                    "controller.type: must be one of observer_backstepping, pd_gravity, "),
    "type a mapping": ({"type": {"plugin_examples": None}},      # YAML's reading of 'pkg:'
                       "controller.type: must be one of observer_backstepping, pd_gravity, "),
    "settings typo": ({"type": "pd_observer:PDHighGainObserver", "Kp": 1, "Kd": 1,
                       "epsilon": 0.02, "gravity_paylod": 0.7},
                      "controller.gravity_paylod: unknown field; allowed: Kp, Kd, epsilon, "
                      "gravity_payload, payload_body"),
    "settings check": ({"type": "pd_observer:PDHighGainObserver", "Kp": 1, "Kd": 1,
                        "epsilon": -1}, "controller.epsilon: must be a number > 0, got -1"),
}


@pytest.mark.parametrize("case", BROKEN_AT_LOAD)
def test_a_plugin_broken_at_load_is_one_line_and_exit_2(case, example, tmp_path, monkeypatch,
                                                         capsys):
    monkeypatch.syspath_prepend(str(TESTS))
    block, message = BROKEN_AT_LOAD[case]
    path = _scenario(tmp_path, block)
    out = tmp_path / "out.rrd"
    assert cli.main(["run", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"robobs: error: {path}: "), err
    assert message in err and "Traceback" not in err
    assert not out.exists() and not Path(str(out) + ".partial").exists()


@pytest.mark.parametrize("name", ["StaticStep", "PartialStep", "DispatchStep"])
def test_a_step_that_can_be_called_as_step_t_y_ref_runs(tmp_path, monkeypatch, name):
    """The check of step's signature binds the loop's call to the built object's step: a
    static step with defaulted extras, a functools.partialmethod, a singledispatchmethod are
    accepted (and run); a step without ref is refused above."""
    monkeypatch.syspath_prepend(str(TESTS))
    result = robobs.run(robobs.load_scenario(_scenario(tmp_path, {
        "type": f"plugin_examples:{name}"}), {"duration": 0.05}))
    assert result.outcome.value == "completed"
    assert (result["control/tau"] == 0).all()


def test_an_object_whose_step_the_loop_cannot_call_is_refused_before_the_run(tmp_path,
                                                                           monkeypatch):
    """robobs.run(controller=obj) checks the object's step as the loader checks a class's."""
    monkeypatch.syspath_prepend(str(TESTS))
    import plugin_examples

    scenario = robobs.load_scenario(PAPER, {"duration": 0.05})
    with pytest.raises(PluginError, match=r"TwoArgumentStep.step\(t, y\) cannot be called as "
                                          r"step\(t, y, ref\)$"):
        robobs.run(scenario, controller=plugin_examples.TwoArgumentStep({}, 0.01),
                   recording=tmp_path / "x.rrd")
    assert not list(tmp_path.iterdir())                       # nothing written


#: where RaisesInStep raises: the message names the plug-in's own file and line
_RAISE_LINE = next(k for k, line in enumerate(
    (TESTS / "plugin_examples.py").read_text().splitlines(), 1) if "lost the bus" in line)

BROKEN_AT_RUN = {
    "wrong count": ("WrongCount", "controller.type plugin_examples:WrongCount: WrongCount.step "
                                  "returned 3 torques, the arm has 2 joints", 0.0),
    "raises": ("RaisesInStep", "RaisesInStep.step raised ValueError: lost the bus at t = 0.5 s "
                               f"(at {TESTS / 'plugin_examples.py'}:{_RAISE_LINE})", 0.5),
    "not numbers": ("NotNumbers", "NotNumbers.step must return 2 torques (numbers), got zero",
                    0.0),
    "signals change": ("GrowingSignals", "GrowingSignals.signals() changed its names or sizes: "
                                         "{x: 1} before the first step, now {x: 2}", 0.09),
}


@pytest.mark.parametrize("case", BROKEN_AT_RUN)
def test_a_plugin_failing_at_run_time_diverges_with_its_message(case, tmp_path, monkeypatch,
                                                                capsys):
    monkeypatch.syspath_prepend(str(TESTS))
    cls, message, at = BROKEN_AT_RUN[case]
    path = _scenario(tmp_path, {"type": f"plugin_examples:{cls}"}, duration=1.0)
    out = tmp_path / "out.rrd"
    assert cli.main(["run", str(path), "-o", str(out)]) == cli.EXIT_DIVERGED
    assert message in capsys.readouterr().out
    data = robobs.read_recording(out)                       # kept, readable, says why
    assert data.run_info["outcome"] == "diverged" and message in data.run_info["reason"]
    assert abs(data.run_info["diverged_at"] - at) < 1e-9


@pytest.mark.parametrize("runs", [1, 3, 14])
def test_a_nan_torque_stops_the_run_at_its_step_alone_and_in_a_batch(runs, tmp_path,
                                                                      monkeypatch):
    """The loop's torque test fails on NaN, before the torque reaches the plant: the run stops
    at the step the plug-in returned it, saying so, whether its batch has few numbers (the
    test's Python path) or many (numpy's: 14 runs of 2 joints)."""
    from robobs import lockstep

    monkeypatch.syspath_prepend(str(TESTS))
    path = _scenario(tmp_path, {"type": "plugin_examples:BadTorqueFrom"}, duration=1.0)
    results = lockstep.run_batch([robobs.load_scenario(path) for _ in range(runs)]) \
        if runs > 1 else [robobs.run(robobs.load_scenario(path))]
    for r in results:
        assert r.outcome.value == "diverged" and abs(r.diverged_at - 0.5) < 1e-9
        assert r.reason == "torque [nan, 50] Nm is not finite", r.reason
        assert len(r.time) == 50 and np.isfinite(r["control/tau"]).all()


def test_a_sweep_of_a_plugin_gives_the_same_rows_on_one_and_two_workers(example, tmp_path):
    from robobs import sweep as sw

    spec = tmp_path / "sweep.yaml"
    spec.write_text(yaml.safe_dump({
        "base": str(EXAMPLE / "scenario.yaml"), "set": {"duration": 1.0},
        "axes": {"controller.Kp": [[100.0, 50.0], [60.0, 30.0]], "seed": [0, 1]}}))
    rows = [sw.run_sweep(sw.load_sweep(spec), tmp_path / f"w{w}.csv", workers=w)
            for w in (1, 2)]
    for a, b in zip(*rows):
        assert {k: v for k, v in a.items() if k != "wall_s"} == \
            {k: v for k, v in b.items() if k != "wall_s"}
    assert [r["outcome"] for r in rows[0]] == ["completed"] * 4


def test_a_sweep_axis_may_be_a_field_of_the_plugins_own_settings(example, tmp_path):
    """controller.epsilon is no built-in controller's field: on a plug-in's base it is an axis,
    its values checked against the plug-in's settings; on a built-in's base it is no field."""
    from robobs import sweep as sw

    def sweep(base, values, name="sweep.yaml"):
        spec = tmp_path / name
        spec.write_text(yaml.safe_dump({"base": str(base), "set": {"duration": 0.5},
                                        "axes": {"controller.epsilon": values}}))
        return spec

    rows = sw.run_sweep(sw.load_sweep(sweep(EXAMPLE / "scenario.yaml", [0.02, 0.05])),
                        str(tmp_path / "eps.csv"), workers=1)        # (a str path will do)
    alone = [robobs.run(robobs.load_scenario(EXAMPLE / "scenario.yaml",
                                             {"duration": 0.5, "controller.epsilon": e}))
             for e in (0.02, 0.05)]
    assert [r["controller.epsilon"] for r in rows] == [0.02, 0.05], rows
    assert [[r["tau_peak_nm[0]"], r["tau_peak_nm[1]"]] for r in rows] == \
        [robobs.metrics.summarize(r.time, r.signals)["tau_peak_nm"] for r in alone]
    assert rows[0]["tau_peak_nm[0]"] != rows[1]["tau_peak_nm[0]"]
    with pytest.raises(robobs.ScenarioError, match=r"axes\.controller\.epsilon: -1 is invalid "
                                                   r"\(must be a number > 0, got -1\.0\)$"):
        sw.load_sweep(sweep(EXAMPLE / "scenario.yaml", [0.02, -1], "bad.yaml"))
    with pytest.raises(robobs.ScenarioError, match=r"axes\.controller\.epsilon: no such "
                                                   r"scenario field"):
        sw.load_sweep(sweep(PAPER, [0.02], "paper.yaml"))


def test_a_plugin_block_made_by_hand_without_context_is_refused_in_one_line(monkeypatch):
    """A ``Plugin`` put into a scenario by hand has no ``Context`` (n, joint names): the run
    says how to give one instead of failing on the torques' width later."""
    import dataclasses

    from robobs.controllers.plugin import Plugin, PluginError

    monkeypatch.syspath_prepend(str(TESTS))
    s = robobs.load_scenario(PAPER, {"duration": 0.1})
    bare = dataclasses.replace(s, controller=Plugin("plugin_examples:DictPD", {"kp": 1, "kd": 1}))
    with pytest.raises(PluginError, match=r"^controller.type plugin_examples:DictPD: no "
                                          r"Context \(the joints it drives\): give the block"):
        robobs.run(bare)


def test_compare_controllers_says_when_pd_gravity_has_no_gravity_payload(tmp_path, capsys):
    """Beside a plug-in that estimates nothing, pd_gravity has no theta_hat0 to borrow as its
    gravity payload: it runs as plain PD, and the output says so; inspect of the plug-in's run
    says its estimate's settling time is n/a, not never."""
    path = _scenario(tmp_path, {"type": "plugin_examples:DictPD", "kp": 100.0, "kd": 20.0})
    code = cli.main(["compare-controllers", str(path), "--controllers",
                     "plugin_examples:DictPD,pd_gravity", "--set", "duration=0.5",
                     "-o", str(tmp_path / "out"), "--plot", str(tmp_path / "o.png")])
    out = capsys.readouterr().out
    assert code == 0
    assert "note: pd_gravity ran without gravity compensation" in out
    own = next((tmp_path / "out").glob("*_plugin_examples*DictPD@duration=0.5.rrd"))
    assert cli.main(["inspect", str(own)]) == 0
    out = capsys.readouterr().out
    assert "final theta_hat: n/a kg" in out
    assert "of the true payload from: n/a (no final estimate)" in out


def test_compare_controllers_refuses_in_one_line_what_cannot_sit_beside_a_plugin(
        tmp_path, capsys, monkeypatch):
    """erlic_lu_pd borrows the paper controller's K, which a plug-in's block lacks: one line
    saying so (it said 'controller.K (from --set): required field is missing', though nothing
    was set), exit 2, nothing written."""
    monkeypatch.syspath_prepend(str(TESTS))
    path = _scenario(tmp_path, {"type": "plugin_examples:DictPD", "kp": 100.0, "kd": 20.0})
    code = cli.main(["compare-controllers", str(path), "--controllers",
                     "plugin_examples:DictPD,erlic_lu_pd", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err == ("robobs: error: --controllers erlic_lu_pd: cannot borrow its settings from "
                   "the scenario's plugin_examples:DictPD controller (controller.K: required "
                   "field is missing (1/s, observer gain of (64))); use a scenario whose "
                   "controller is observer_backstepping\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_sweep_whose_plugin_fails_gives_error_rows_and_exits_1(tmp_path, monkeypatch, capsys,
                                                                 workers):
    """A plug-in whose step raises, or returns the wrong number of torques, gave no result:
    its row is ``error`` with the failure's message and time, and the sweep exits 1 (it
    exited 0, "2 diverged": a CI run over a sweep passed on a controller that never ran). A
    plug-in's NaN torque is the closed loop's divergence, a result, as the run says; and a
    single run of the failing plug-in is diverged, as the plug-in contract says."""
    monkeypatch.syspath_prepend(str(TESTS))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH",
                                                                                  "")]))
    base = _scenario(tmp_path, {"type": "plugin_examples:RaisesInStep"}, duration=1.0)
    spec = tmp_path / "sweep.yaml"
    types = ["plugin_examples:RaisesInStep", "plugin_examples:WrongCount",
             "plugin_examples:BadTorqueFrom"]
    spec.write_text(yaml.safe_dump({"base": str(base), "axes": {"controller.type": types}}))
    out = tmp_path / "s.csv"
    assert cli.main(["sweep", str(spec), "-o", str(out), "--workers", str(workers)]) == 1
    printed = capsys.readouterr()
    assert "2 of 3 runs gave no result" in printed.err
    with open(out) as f:
        rows = list(csv.DictReader(f))
    alone = [robobs.run(robobs.load_scenario(base, {"controller.type": t})) for t in types]
    assert [r.outcome.value for r in alone] == ["diverged"] * 3
    assert [r.controller_failed for r in alone] == [True, True, False]
    assert [r["outcome"] for r in rows] == ["error", "error", "diverged"]
    for row, result in zip(rows, alone):
        assert row["reason"] == result.reason and \
            float(row["diverged_at_s"]) == result.diverged_at
    assert "lost the bus at t = 0.5 s" in rows[0]["reason"]
    from robobs import lockstep
    batch = lockstep.run_batch([robobs.load_scenario(base, {"controller.type": t})
                                for t in types])
    assert [r.controller_failed for r in batch] == [True, True, False]
    assert [r.reason for r in batch] == [r.reason for r in alone]


def test_compare_controllers_and_a_boundary_search_exit_1_where_the_plugin_failed(
        tmp_path, monkeypatch, capsys):
    """A plug-in that raises at t = 0.5 s: compare-controllers lists it as error, says it
    failed and when, and exits 1; a boundary search over the duration "finds" 0.5 s, where
    the controller broke, and exits 1 saying so; the recording says the controller failed."""
    monkeypatch.syspath_prepend(str(TESTS))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH",
                                                                                  "")]))
    base = _scenario(tmp_path, {"type": "plugin_examples:RaisesInStep"}, duration=1.0)
    assert cli.main(["compare-controllers", str(base), "--controllers",
                     "plugin_examples:RaisesInStep,computed_torque_true_velocity", "-o",
                     str(tmp_path / "cc"), "--plot", str(tmp_path / "cc.png")]) == 1
    printed = capsys.readouterr()
    row = next(x for x in printed.out.splitlines() if "plugin_examples:RaisesInStep  " in x)
    assert row.split()[1] == "error"
    assert "  plugin_examples:RaisesInStep failed at t = 0.50 s: " in printed.out
    assert "plugin_examples:RaisesInStep: the controller failed; no result" in printed.err
    rrd = next((tmp_path / "cc").glob("*RaisesInStep*.rrd"))
    assert cli.main(["inspect", str(rrd), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["outcome"], d["controller_failed"]) == ("diverged", True)
    assert cli.main(["sweep", str(base), "--find-boundary", "duration", "--range", "0.2",
                     "1.0", "--tol", "0.05", "--workers", "1"]) == 1
    printed = capsys.readouterr()
    assert printed.out.strip().splitlines()[-1].startswith("duration: passes at 0.4")
    assert "runs gave no result (outcome error: " in printed.err
    assert "lost the bus at t = 0.5 s" in printed.err
    # no boundary within the range (every probe's controller failed): it says why as well
    assert cli.main(["sweep", str(base), "--find-boundary", "duration", "--range", "0.6",
                     "1.0", "--workers", "1"]) == 1
    printed = capsys.readouterr()
    assert "runs gave no result (outcome error: " in printed.err
