"""The controller against a plain transcription of the paper, and the ground-truth boundary."""

import gc
import inspect
import sys

import mujoco
import numpy as np
import pytest

from robobs import controllers as controller_mod
from robobs import plant as plant_mod
from robobs import scenario as scenario_mod
from robobs.controllers import ReferenceSample, make_controller


def plain_controller(spec, dt, ys, qd, qdot_d, qddot_d):
    """Eqs. (40)-(42), (64), (65), (17), (21), (23), (24) written out as matrices, as printed
    (with the (2,2) typo of (40) fixed), solved with numpy.linalg: no code shared with robobs."""
    m1, l1, l2, g = spec.known.m1, spec.known.l1, spec.known.l2, spec.known.g
    K, C1, C2 = np.diag(spec.K), np.diag(spec.C1), np.diag(spec.C2)
    D1 = np.diag(spec.d[:2])
    Om = C1 + D1 + K
    D2 = np.diag([spec.d[2] * Om[0] @ Om[0], spec.d[3] * Om[1] @ Om[1]])
    I = np.eye(2)

    def Mh(q, th):
        c2 = np.cos(q[1])
        return np.array([[th * l2**2 + 2 * th * l1 * l2 * c2 + (m1 + th) * l1**2,
                          th * l2**2 + th * l1 * l2 * c2],
                         [th * l2**2 + th * l1 * l2 * c2, th * l2**2]])

    def Ch(q, v, th):
        s2 = np.sin(q[1])
        return np.array([[-2 * th * l1 * l2 * s2 * v[1], -th * l1 * l2 * s2 * v[1]],
                         [th * l1 * l2 * s2 * v[0], 0.0]])

    def Gh(q, th):
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        return np.array([th * l2 * g * c12 + (m1 + th) * l1 * g * c1, th * l2 * g * c12])

    def phi(q, v, p):
        c1, c2, s2, c12 = np.cos(q[0]), np.cos(q[1]), np.sin(q[1]), np.cos(q[0] + q[1])
        return np.array([
            (l2**2 + 2 * l1 * l2 * c2 + l1**2) * p[0] + (l2**2 + l1 * l2 * c2) * p[1]
            - (2 * l1 * l2 * s2 * v[0] * v[1] + l1 * l2 * s2 * v[1]**2) + (l2 * g * c12 + l1 * g * c1),
            (l2**2 + l1 * l2 * c2) * p[0] + l2**2 * p[1] + l1 * l2 * s2 * v[0]**2 + l2 * g * c12])

    v, th = np.array(spec.qdot_hat0, float), spec.theta_hat0
    out = {"tau": [], "v": [], "th": []}
    for i, y in enumerate(ys):
        if i > 0:
            v, th = ((I - dt * K) @ v + dt * psi + K @ (y - ys[i - 1]),
                     th + spec.Gamma * ph @ (dt * v - y + ys[i - 1]))
        z1 = y - qd[i]
        z2 = v - (-(C1 + D1) @ z1 + qdot_d[i])
        A = C1 + D1
        tau = (-Mh(y, th) @ (-A @ A @ z1 + A @ z2 - qddot_d[i] + C2 @ z2 + D2 @ z2 + z1)
               + Ch(y, v, th) @ v + Gh(y, th))
        psi = np.linalg.solve(Mh(y, th), tau - Ch(y, v, th) @ v - Gh(y, th))
        ph = phi(y, v, psi)
        out["tau"].append(tau), out["v"].append(v), out["th"].append(th)
    return {k: np.array(x) for k, x in out.items()}


def test_controller_equals_a_plain_transcription_of_the_paper(paper_run, paper_scenario):
    r = paper_run
    plain = plain_controller(paper_scenario.controller, paper_scenario.control_period,
                             r["sensor/q"], r["reference/q"], r["reference/qdot"],
                             r["reference/qddot"])
    np.testing.assert_allclose(r["control/tau"], plain["tau"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r["observer/qdot_hat"], plain["v"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r["observer/theta_hat"][:, 0], plain["th"], rtol=1e-9, atol=1e-9)


def test_controller_output_is_a_function_of_time_measurements_and_reference(paper_run,
                                                                            paper_scenario):
    """Replaying only (t, y, reference) into a fresh controller, with no plant anywhere,
    reproduces every torque of the closed-loop run bit for bit."""
    r, dt = paper_run, paper_scenario.control_period
    c = make_controller(paper_scenario.controller, dt)
    for i, t in enumerate(r.time):
        tau = c.step(t, r["sensor/q"][i], ReferenceSample(r["reference/q"][i],
                                                          r["reference/qdot"][i],
                                                          r["reference/qddot"][i]))
        assert np.array_equal(tau, r["control/tau"][i])


def test_the_controller_is_built_without_the_plant():
    import typing

    params = list(inspect.signature(make_controller).parameters)
    assert params == ["spec", "dt"]
    assert typing.get_args(scenario_mod.ControllerSpec) == tuple(
        k.settings for k in controller_mod.built_in())          # the registry's, every one
    for spec in typing.get_args(scenario_mod.ControllerSpec):   # no true payload in any spec
        names = {f.name for f in scenario_mod.dataclasses.fields(spec)}
        assert not names & {"payload_mass", "plant", "qdot0", "q0"}, spec


ORACLE_FREE = {
    "observer_backstepping": {},
    "pd_gravity": {"type": "pd_gravity", "known": {"m1": 1, "l1": 1, "l2": 1, "g": 9.81},
                   "Kp": [100, 50], "Kd": [20, 10], "velocity_filter": 50, "gravity_payload": 0.7},
    "erlic_lu_pd": {"type": "erlic_lu_pd", "known": {"m1": 1, "l1": 1, "l2": 1, "g": 9.81},
                    "K": [5, 5], "Gamma": 0.1, "Kp": [100, 50], "Kd": [20, 10],
                    "qdot_hat0": [1, 1], "theta_hat0": 0.7},
}
ORACLE = {"type": "computed_torque_true_velocity", "known": {"m1": 1, "l1": 1, "l2": 1,
                                                             "g": 9.81},
          "Kp": [100, 100], "Kd": [20, 20]}


def _reachable(obj, own=()):
    """(ids seen, forbidden types found) walking from ``obj``; ``own``: objects it may hold
    though their type is forbidden (a controller's own compiled MuJoCo model). The walk stops
    at a module's globals (a method reaches its module's ``__dict__``, and from there the whole
    interpreter, pytest's fixtures included): what a controller holds, not what Python does."""
    seen, todo, found = {id(o) for o in own}, [obj], []
    seen |= {id(vars(m)) for m in list(sys.modules.values()) if m is not None}
    forbidden = (plant_mod.MujocoPlant, plant_mod.Truth, mujoco.MjModel, mujoco.MjData,
                 scenario_mod.Plant, scenario_mod.Scenario)
    while todo:
        o = todo.pop()
        if id(o) in seen or isinstance(o, type) or inspect.ismodule(o):
            continue
        seen.add(id(o))
        if isinstance(o, forbidden):
            found.append(type(o).__name__)
        todo.extend(gc.get_referents(o))
    return seen, found


def _driver(scenario, overrides):
    """What a run's loop stepped (``controllers.drive``): ``OneByOne`` over each run's own
    controller, or the batch form that drives the single run (``runner.alone``)."""
    import robobs
    import robobs.runner as runner_mod

    captured, original = [], runner_mod.Loop.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        captured.append(self.controller)

    runner_mod.Loop.__init__ = spy
    try:
        robobs.run(robobs.load_scenario(scenario.source, {"duration": 0.05, **overrides}))
    finally:
        runner_mod.Loop.__init__ = original
    return captured[0]


def _run_capturing(scenario, overrides):
    """The controller object a run's loop stepped, inside its driver (``_driver``)."""
    driver = _driver(scenario, overrides)
    return driver.controllers[0] if hasattr(driver, "controllers") else driver.controller


def test_the_walk_finds_what_an_object_holds_by_attribute_or_closure(paper_scenario):
    """The walk that the boundary tests rely on can fail: a scenario held in a list attribute
    or in a method's closure is found, though module globals are not walked."""
    class Holder:
        pass

    by_attribute, by_closure = Holder(), Holder()
    by_attribute.things = [{"deep": (paper_scenario,)}]
    by_closure.step = (lambda s: (lambda: s))(paper_scenario)
    assert _reachable(by_attribute)[1][:2] == ["Scenario", "Plant"]   # and its plant settings
    assert _reachable(by_closure)[1][:2] == ["Scenario", "Plant"]
    assert _reachable(Holder())[1] == []


def test_no_ground_truth_is_reachable_from_the_mujoco_model_controller(paper_scenario):
    """The controller on its own MuJoCo model (``controller.model``) reaches no plant, ground
    truth or scenario, and no MuJoCo model or data but the ones it compiled itself."""
    c = _run_capturing(paper_scenario, {"controller.known": None})
    own = [x for sim in c.model._sims for x in sim[:2]]
    assert all(isinstance(x, (mujoco.MjModel, mujoco.MjData)) for x in own)
    seen, found = _reachable(c, own)
    assert not found, f"the model controller reaches {found}"
    assert len(seen) > 20 and c.oracle is False and not hasattr(c, "observe_truth")
    driver = _driver(paper_scenario, {"controller.known": None})   # and what drives it
    own = [x for sim in driver.controller.model._sims for x in sim[:2]]
    assert type(driver).__name__ == "ModelInLockstep" and not _reachable(driver, own)[1]


@pytest.mark.parametrize("kind", list(ORACLE_FREE))
def test_no_ground_truth_is_reachable_from_a_running_controller(kind, paper_scenario):
    """Walk every object the controller holds, after a few closed-loop steps: no plant, MuJoCo
    model or data, ground-truth record or plant/scenario spec is among them, and it is not an
    oracle, so the runner never calls observe_truth on it."""
    overrides = {"controller": ORACLE_FREE[kind]} if ORACLE_FREE[kind] else {}
    c = _run_capturing(paper_scenario, overrides)
    seen, found = _reachable(c)
    assert not found, f"{kind} reaches {found}"
    assert len(seen) > 20   # the walk did go through the controller's state
    assert c.oracle is False and not hasattr(c, "observe_truth")


@pytest.mark.parametrize("kind", ["pd_gravity", "erlic_lu_pd", "computed_torque_true_velocity"])
def test_no_ground_truth_is_reachable_from_the_n_joint_baselines(kind, paper_scenario):
    """The baselines on their own MuJoCo model (``known: null``): no plant, ground truth or
    scenario, no MuJoCo model or data but those their ``NominalModel`` compiled; only the
    oracle is marked, and it holds values, not the plant."""
    spec = ORACLE if kind == "computed_torque_true_velocity" else ORACLE_FREE[kind]
    c = _run_capturing(paper_scenario, {"controller": {**spec, "known": None}})
    assert type(c).__name__.startswith("Model")                  # the n-joint form ran
    own = [x for sim in c.model._sims for x in sim[:2]]
    assert all(isinstance(x, (mujoco.MjModel, mujoco.MjData)) for x in own)
    seen, found = _reachable(c, own)
    assert not found, f"{kind} reaches {found}"
    assert len(seen) > 20
    oracle = kind == "computed_torque_true_velocity"
    assert c.oracle is oracle and hasattr(c, "observe_truth") is oracle


def test_only_the_marked_oracle_is_given_ground_truth(paper_scenario):
    import robobs

    c = _run_capturing(paper_scenario, {"controller": ORACLE})
    assert c.oracle is True and hasattr(c, "observe_truth")
    _, found = _reachable(c)
    assert not found          # it is handed values, not the plant
    r = robobs.run(robobs.load_scenario(paper_scenario.source, {"controller": ORACLE,
                                                                "duration": 1.0}))
    np.testing.assert_array_equal(r["observer/qdot_hat"], r["truth/qdot"])   # the true velocity


def test_no_ground_truth_is_reachable_from_a_running_lockstep_controller(paper_scenario):
    """The same walk for the batch controller of ``lockstep``, after a few steps of a batch:
    it is built from the controller specs and control periods only."""
    import robobs
    from robobs import lockstep

    from robobs.controllers import observer_backstepping as home

    captured, original = [], home.BatchObserverBackstepping

    class Spy(original):
        def __init__(self, specs, dts):
            super().__init__(specs, dts)
            captured.append(self)

    scenarios = [robobs.load_scenario(paper_scenario.source, {"duration": 0.05, "seed": k})
                 for k in range(3)]
    home.BatchObserverBackstepping = Spy
    try:
        lockstep.run_batch(scenarios)
    finally:
        home.BatchObserverBackstepping = original
    seen, found = _reachable(captured[0])
    assert not found, f"the batch controller reaches {found}"
    assert len(seen) > 20
    assert captured[0].oracle is False and not hasattr(captured[0], "observe_truth")
