"""Several unknown masses (issue 11, item 2): ``controller.unknown_bodies`` makes theta a vector,
one mass per body, with ``theta_hat0``, ``Gamma`` and ``adaptation.theta_bounds`` per body.

Checked against: the scalar path (one body given as lists is today's run bit for bit), the
point-mass Jacobian dynamics of ``test_arms`` (the regressor of two tip masses, no MuJoCo), the
closed loop on the independent scipy plant of ``test_planar_reference``, and the p = 1 run (a
second mass frozen at its truth leaves the first's run as it was).
"""

import subprocess
import sys

import numpy as np
import pytest

import robobs
from robobs import metrics
from robobs.model_controller import adapted
from robobs.nominal import NominalModel
from robobs.scenario import ScenarioError

from conftest import ROOT
from test_arms import PLANAR_L, PLANAR_M, planar_point_masses
from test_planar_reference import PlanarODEPlant

PLANAR = ROOT / "scenarios" / "planar_3link.yaml"
TWO = ROOT / "scenarios" / "planar_3link_two_masses.yaml"
PLANAR_XML = ROOT / "mjcf" / "planar_3link" / "planar_3link.xml"


@pytest.fixture(scope="module")
def two_masses():
    s = robobs.load_scenario(TWO)
    return s, robobs.run(s)


def test_one_body_given_as_lists_is_the_scalar_run_bit_for_bit():
    """unknown_bodies: [payload] with theta_hat0 and Gamma as one-entry lists is the default
    scalar path of planar_3link.yaml, every signal bit for bit."""
    a = robobs.run(robobs.load_scenario(PLANAR))
    b = robobs.run(robobs.load_scenario(PLANAR, {
        "controller.unknown_bodies": ["payload"], "controller.theta_hat0": [0.7],
        "controller.Gamma": [0.1], "controller.adaptation.theta_bounds": [[-10.0, 10.0]]}))
    c = robobs.run(robobs.load_scenario(PLANAR, {"controller.adaptation.theta_bounds":
                                                 [-10.0, 10.0]}))
    assert a["observer/theta_hat"].shape == (2001, 1)
    np.testing.assert_array_equal(a["truth/theta"], a["truth/payload_mass"])
    for path in c.keys():
        np.testing.assert_array_equal(b[path], c[path], err_msg=path)
    np.testing.assert_array_equal(a["observer/theta_hat"], c["observer/theta_hat"])


def test_two_unknown_masses_both_converge(two_masses):
    s, r = two_masses
    assert s.controller.unknown_bodies == ("tip2", "payload")
    assert r.outcome is robobs.Outcome.COMPLETED
    theta, true = r["observer/theta_hat"], r["truth/theta"]
    assert theta.shape == true.shape == (2001, 2)
    np.testing.assert_array_equal(true, np.tile([1.0, 1.5], (2001, 1)))   # the plant's MJCF
    assert np.all(np.abs(theta[-1] - true[-1]) <= 0.02 * true[-1]), theta[-1]
    m = metrics.summarize(r.time, r.signals)
    assert m["theta_true_per_body_kg"] == [1.0, 1.5]
    assert all(t is not None and t < 18.0 for t in m["theta_hat_settle_per_body_s"]), m
    assert np.all(np.isfinite(r["analysis/lyapunov"]))


def test_two_masses_closed_loop_matches_the_reference_integration(two_masses):
    """The same run with the plant replaced by the point-mass dynamics integrated by scipy:
    q within 1e-6 rad and both estimates within 1e-6 kg over 20 s."""
    s, a = two_masses
    b = robobs.run(s, plant=PlanarODEPlant(s))
    assert b.outcome is robobs.Outcome.COMPLETED and len(b.time) == 2001
    assert np.max(np.abs(a["truth/q"] - b["truth/q"])) < 1e-6
    assert np.max(np.abs(a["observer/theta_hat"] - b["observer/theta_hat"])) < 1e-6


def test_the_regressor_of_two_tip_masses_is_the_point_mass_dynamics_per_kg():
    """Property 5 with theta = (m_tip2, m_payload): column k of phi is what the point mass k
    adds per kg to M(q) a + C(q, v) v + G(q) (first principles), and M_hat, the bias at theta
    are the point-mass arm's with those masses."""
    model = NominalModel(PLANAR_XML, ("tip2", "payload"))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v, a = rng.uniform(-np.pi, np.pi, (3, 3))
        theta = rng.uniform(-1.0, 3.0, 2)
        dyn = model.dynamics(q, v)
        columns = []
        for k in (1, 2):
            e = np.zeros(3)
            e[k] = 1.0
            M, bias = planar_point_masses(q, v, m=e, l=PLANAR_L)
            columns.append(M @ a + bias)
        expected = np.array(columns).T
        scale = np.abs(expected).max()
        np.testing.assert_allclose(dyn.regressor(a), expected, rtol=0, atol=1e-9 * scale)
        M, bias = planar_point_masses(q, v, m=np.array([PLANAR_M[0], *theta]), l=PLANAR_L)
        M_hat, bias_hat = dyn.at(theta)
        np.testing.assert_allclose(M_hat, M, rtol=0, atol=1e-9 * np.abs(M).max())
        np.testing.assert_allclose(bias_hat, bias, rtol=0, atol=1e-9 * np.abs(bias).max())


def test_a_second_mass_frozen_at_its_truth_leaves_the_one_mass_run():
    """Gamma = [0, 0.1] with tip2's estimate at its true 1 kg: theta_hat of tip2 never moves
    and the run is planar_3link.yaml's (p = 1) up to rounding, 1e-9 of each signal's peak."""
    one = robobs.run(robobs.load_scenario(PLANAR))
    two = robobs.run(robobs.load_scenario(PLANAR, {
        "controller.unknown_bodies": ["tip2", "payload"], "controller.theta_hat0": [1.0, 0.7],
        "controller.Gamma": [0.0, 0.1]}))
    assert np.all(two["observer/theta_hat"][:, 0] == 1.0)
    pairs = [("observer/theta_hat", two["observer/theta_hat"][:, 1:]),
             ("control/tau", two["control/tau"]), ("observer/qdot_hat", two["observer/qdot_hat"]),
             ("truth/q", two["truth/q"])]
    for path, values in pairs:
        peak = np.abs(one[path]).max()
        assert np.max(np.abs(values - one[path])) <= 1e-9 * peak, path


def test_the_robust_options_act_per_body():
    """(65) with p = 2: each theta_hat_k is projected onto its own bounds and leaks towards its
    own theta_hat0_k, the same as two one-body updates sharing the innovation (dead zone)."""
    rng = np.random.default_rng(0)
    theta, theta0 = np.array([1.2, 0.4]), np.array([0.5, 0.7])
    gamma, lo, hi = np.array([0.3, 2.0]), np.array([0.0, 0.5]), np.array([1.25, 0.6])
    for dead_zone in (0.0, 0.05, 10.0):
        for _ in range(10):
            phi, e = rng.normal(size=(3, 2)), rng.normal(scale=0.1, size=3)
            both = adapted(theta, theta0, phi, e, gamma, 0.01, 0.2, dead_zone, (lo, hi))
            each = [adapted(theta[k:k + 1], theta0[k:k + 1], phi[:, k:k + 1], e, gamma[k],
                            0.01, 0.2, dead_zone, (lo[k], hi[k]))[0] for k in (0, 1)]
            assert both.tolist() == each
            assert np.all(lo <= both) and np.all(both <= hi)


def test_per_body_bounds_in_a_run():
    r = robobs.run(robobs.load_scenario(TWO, {
        "duration": 10.0, "controller.adaptation.theta_bounds": [[0.4, 1.05], [0.6, 1.45]]}))
    theta = r["observer/theta_hat"]
    assert theta[:, 0].min() >= 0.4 and theta[:, 0].max() <= 1.05
    assert theta[:, 1].min() >= 0.6 and theta[:, 1].max() == 1.45   # the payload is 1.5 kg


def _with_body(tmp_path, xml: str, name: str) -> str:
    """The planar MJCF with ``xml`` inserted before the first ``anchor``'s closing tag."""
    text = PLANAR_XML.read_text()
    anchor, body = xml.split("|", 1)
    i = text.index(anchor) + len(anchor)
    path = tmp_path / name
    path.write_text(text[:i] + body + text[i:])
    return str(path)


def _world_fixed(tmp_path):
    return _with_body(tmp_path, '<light pos="0 -4 4" dir="0 1 -1"/>|<body name="base" '
                      'pos="0 0 0.2"><inertial pos="0 0 0" mass="2" diaginertia="0 0 0"/></body>',
                      "fixed.xml")


def _same_point(tmp_path):
    return _with_body(tmp_path, '<geom name="payload_geom"/>\n          </body>|<body name="extra" '
                      'pos="1 0 0"><inertial pos="0 0 0" mass="0.5" diaginertia="0 0 0"/></body>',
                      "same_point.xml")


def _mid_link(tmp_path):
    return _with_body(tmp_path, '<geom name="link2_geom" fromto="0 0 0 1 0 0"/>|<body name="mid" '
                      'pos="0.5 0 0"><inertial pos="0 0 0" mass="0.3" diaginertia="0 0 0"/></body>',
                      "mid.xml")


@pytest.mark.parametrize("model, bodies, message", [
    (_world_fixed, ["base", "payload"],
     "controller.unknown_bodies: unknown body 'base' is fixed to the world: its mass does not "
     "enter the dynamics"),
    (_same_point, ["extra", "payload"],
     "controller.unknown_bodies: unknown bodies 'extra', 'payload' cannot be told apart: their "
     "regressor columns are linearly dependent"),
    (None, ["tip2", "tip2"], "controller.unknown_bodies: unknown body 'tip2' is listed twice"),
    (None, ["tip2", "elbow"], "controller.unknown_bodies: unknown body 'elbow' is not a body of "
                              "the model (its bodies: link1, tip1, link2"),
    (_mid_link, ["mid", "payload"], "controller.unknown_bodies: the plant model planar_3link.xml "
                                    "has no body named 'mid' (the unknown body's true mass)"),
])
def test_unknown_bodies_that_cannot_be_told_apart_are_refused(tmp_path, model, bodies, message):
    over = {"controller.unknown_bodies": bodies, "controller.theta_hat0": [1.0, 1.0]}
    if model is not None:
        over["controller.model"] = model(tmp_path)
    with pytest.raises(ScenarioError, match=None) as exc:
        robobs.load_scenario(PLANAR, over)
    text = str(exc.value).replace(" (from --set)", "")   # the fields come from overrides
    assert message in text and "\n" not in text, text


def test_a_refused_body_is_one_line_and_exit_2(tmp_path):
    p = subprocess.run([sys.executable, "-m", "robobs", "run", str(PLANAR), "-o",
                        str(tmp_path / "x.rrd"), "--set",
                        f"controller.model={_same_point(tmp_path)}", "--set",
                        "controller.unknown_bodies=[extra, payload]", "--set",
                        "controller.theta_hat0=[1, 1]"], capture_output=True, text=True)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "controller.unknown_bodies: unknown bodies 'extra', 'payload' cannot be told " \
           "apart" in p.stderr
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize("over, message", [
    ({"controller.theta_hat0": 0.7},
     "controller.theta_hat0: must be a list of 2 numbers, one per unknown body (tip2, payload), "
     "got one"),
    ({"controller.theta_hat0": [0.5, 0.7, 1.0]},
     "controller.theta_hat0: must be a list of 2 numbers, one per unknown body (tip2, payload), "
     "got 3"),
    ({"controller.Gamma": [0.1, 0.1, 0.1]},
     "controller.Gamma: must be a list of 2 numbers, one per unknown body (tip2, payload), "
     "got 3"),
    ({"controller.Gamma": [0.1, -0.1]}, "controller.Gamma[1]: must be a number >= 0, got -0.1"),
    ({"controller.adaptation.theta_bounds": [0.0, 3.0]},
     "controller.adaptation.theta_bounds: must be a list of 2 [lo, hi] pairs, one per unknown "
     "body (tip2, payload), got 1"),
    ({"controller.adaptation.theta_bounds": [[0, 3], [0, 3], [0, 3]]},
     "controller.adaptation.theta_bounds: must be a list of 2 [lo, hi] pairs, one per unknown "
     "body (tip2, payload), got 3"),
    ({"controller.adaptation.theta_bounds": [[0, 3], [3, 0]]},
     "controller.adaptation.theta_bounds[1]: must be [lo, hi] with lo < hi, got [3.0, 0.0]"),
    ({"controller.adaptation.theta_bounds": [[0, 3], [1, 2]]},
     "controller.theta_hat0[1]: must lie within controller.adaptation.theta_bounds[1] [1.0, 2.0],"
     " got 0.7"),
    ({"controller.adaptation.theta_bounds": [[0, 3], [0, 1, 2]]},
     "controller.adaptation.theta_bounds[1]: must be a list of 2 numbers, got 3"),
    ({"controller.unknown_bodies": []},
     "controller.unknown_bodies: must be a non-empty list of names, got a list"),
    ({"controller.unknown_bodies": "tip2"},
     "controller.unknown_bodies: must be a non-empty list of names, got the string 'tip2'"),
])
def test_per_body_lists_of_the_wrong_length_are_one_line_errors(over, message):
    with pytest.raises(ScenarioError) as exc:
        robobs.load_scenario(TWO, over)
    if message.split(":")[0].split("[")[0] in over:              # the field is an override
        message = message.replace(": ", " (from --set): ", 1)
    assert message in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


@pytest.mark.parametrize("bodies", [["link2", "payload"], ["link2"]])
def test_the_closed_form_of_38_estimates_the_payload_alone(bodies):
    with pytest.raises(ScenarioError, match=r"controller.unknown_bodies \(from --set\): the closed "
                                            r"form of eq. \(38\) \(controller.known\) estimates "
                                            r"the payload alone, got \['link2"):
        robobs.load_scenario(ROOT / "scenarios" / "paper.yaml", {
            "controller.unknown_bodies": bodies, "controller.theta_hat0": [1.0] * len(bodies)})


def test_an_explicit_model_wins_over_an_inherited_known(tmp_path):
    """paper.yaml's closed form, with controller.model given: two unknown bodies are the
    MuJoCo model's (the explicit model drops the inherited known)."""
    f = tmp_path / "two_link_two.yaml"
    f.write_text(f"base: {ROOT / 'scenarios' / 'paper.yaml'}\ncontroller:\n  model: "
                 f"{ROOT / 'mjcf' / 'two_link_arm' / 'two_link_arm.xml'}\n  unknown_bodies: "
                 f"[link2, payload]\n  theta_hat0: [0.5, 0.7]\n")
    s = robobs.load_scenario(f)
    assert s.controller.known is None and s.controller.unknown_bodies == ("link2", "payload")


def test_the_recording_holds_a_column_per_body(tmp_path):
    s = robobs.load_scenario(TWO, {"duration": 1.0})
    r = robobs.run(s, tmp_path / "two.rrd")
    data = robobs.read_recording(tmp_path / "two.rrd")
    for path in ("observer/theta_hat", "truth/theta"):
        assert data.signals[path].shape == (101, 2)
        np.testing.assert_array_equal(data.signals[path], r[path])
    np.testing.assert_array_equal(data.signals["truth/payload_mass"][:, 0], 1.5)


def test_run_and_inspect_print_every_body(tmp_path):
    out = tmp_path / "two.rrd"
    p = subprocess.run([sys.executable, "-m", "robobs", "run", str(TWO), "-o", str(out),
                        "--set", "duration=1.0"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "  final theta_hat: [" in p.stdout and "kg (true [1, 1.5] kg)" in p.stdout
    p = subprocess.run([sys.executable, "-m", "robobs", "inspect", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "per unknown body: final theta_hat [" in p.stdout and "(true [1, 1.5] kg)" in p.stdout


def test_the_estimate_and_truth_series_are_named_per_body():
    from robobs.blueprint import series_style

    joints = ("shoulder", "elbow", "wrist")
    style = series_style("observer/theta_hat", joints, 1, ("tip2", "payload"))
    assert style.names.as_arrow_array().to_pylist() == ["theta_hat tip2", "theta_hat payload"]
    style = series_style("truth/theta", joints, 1, ("tip2", "payload"))
    assert style.names.as_arrow_array().to_pylist() == ["theta tip2", "theta payload"]
    one = series_style("observer/theta_hat", joints, 1, ("payload",))
    assert one.names.as_arrow_array().to_pylist() == ["theta_hat"]


def test_truth_theta_follows_a_payload_event_and_keeps_the_other_masses():
    r = robobs.run(robobs.load_scenario(TWO, {
        "duration": 1.0, "events": [{"time": 0.5, "payload_mass": 2.0}]}))
    np.testing.assert_array_equal(r["truth/theta"][:, 1], r["truth/payload_mass"][:, 0])
    assert r["truth/theta"][0, 1] == 1.5 and r["truth/theta"][-1, 1] == 2.0
    assert np.all(r["truth/theta"][:, 0] == 1.0)


def test_an_indefinite_m_hat_is_reported_with_every_estimate_and_its_end(tmp_path):
    """With two unknown masses started at -2 kg, M_hat(q) is indefinite from step 0: the
    warning names both estimates (they are the run's own at that step), and ``robobs run``'s
    summary says when M_hat is positive definite again (the INFO event after the warning)."""
    out = tmp_path / "two.rrd"
    args = ["--set", "duration=1", "--set", "controller.theta_hat0=[-2, -1.5]"]
    r = robobs.run(robobs.load_scenario(TWO, {"duration": 1,
                                              "controller.theta_hat0": [-2, -1.5]}))
    warn = [e for e in r.events if e.text.startswith("M_hat(q) is not positive definite")]
    again = [e for e in r.events if e.text == "M_hat(q) is positive definite again"]
    assert warn and warn[0].step == 0 and again and again[0].step > 0
    assert warn[0].text.endswith("(theta_hat = [-2, -1.5] kg)")
    done = subprocess.run([sys.executable, "-m", "robobs", "run", str(TWO), *args, "-o",
                           str(out)], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (f"t = 0.00 s: {warn[0].text}, until t = {again[0].time:.2f} s"
            in done.stdout), done.stdout
