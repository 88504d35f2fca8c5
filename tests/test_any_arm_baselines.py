"""The baselines and ``robobs check`` on any arm (issue 11, item 4): the n-joint baselines on the
controller's MuJoCo model track on the three-link arm and the Panda, and equal the two-link
closed forms of eq. (38); compare-controllers and check run on planar_3link.yaml."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

import robobs
from robobs import metrics
from robobs import controllers

from conftest import PAPER, ROOT
from test_controller import ORACLE, ORACLE_FREE

PLANAR = ROOT / "scenarios" / "planar_3link.yaml"
PANDA = ROOT / "mjcf" / "panda" / "panda.xml"
PANDA_HOME = [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]
BASELINES = ("pd_gravity", "erlic_lu_pd", "computed_torque_true_velocity")


def _panda(tmp_path):
    """An inline Panda scenario: 2 kg unknown payload, the paper's observer gains, a 0.3 rad
    square about the home keyframe (q0) on every joint."""
    raw = {"name": "panda", "duration": 20.0, "control_period": 0.01, "physics_substeps": 2,
           "plant": {"model": str(PANDA), "payload_mass": 2.0},
           "controller": {"type": "observer_backstepping", "K": 5, "Gamma": 0.1, "C1": 2,
                          "C2": 2, "d": 1, "qdot_hat0": 0, "theta_hat0": 0.7},
           "reference": {"type": "square", "amplitude": 0.3, "period": 10.0,
                         "filter_pole": 2.0, "offset": PANDA_HOME, "start": PANDA_HOME}}
    path = tmp_path / "panda.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


#: measured RMS tracking error over t >= 2 s, worst joint (rad): planar_3link / Panda
#: pd_gravity 0.502 / 0.072 (its nominal 0.7 kg payload leaves a gravity offset), erlic_lu_pd
#: 0.357 / 0.030, the oracle 0.0011 / 0.0004; the bounds leave about 20 % above them
RMS_BOUND = {("planar", "pd_gravity"): 0.6, ("planar", "erlic_lu_pd"): 0.45,
             ("planar", "computed_torque_true_velocity"): 2e-3,
             ("panda", "pd_gravity"): 0.09, ("panda", "erlic_lu_pd"): 0.04,
             ("panda", "computed_torque_true_velocity"): 1e-3}


@pytest.mark.parametrize("arm", ["planar", "panda"])
@pytest.mark.parametrize("kind", BASELINES)
def test_each_baseline_tracks_on_every_arm(arm, kind, tmp_path):
    """The block compare-controllers builds (its ``Kind.compare`` defaults plus the scenario controller's
    model and estimates) runs to the end and tracks within the measured bound; erlic_lu_pd's
    observer finds the payload (within 2 % at the end), the oracle is handed it."""
    path = PLANAR if arm == "planar" else _panda(tmp_path)
    base = robobs.load_scenario(path)
    own = base.to_dict()["controller"]
    block = {"type": kind, **controllers.kind(kind).compare(own, len(base.plant.q0))}
    s = robobs.load_scenario(path, {"controller": block})
    assert s.controller.type == kind and s.controller.model == base.plant.model
    r = robobs.run(s)
    n = len(base.plant.q0)
    assert r.outcome.value == "completed" and r["control/tau"].shape == (s.steps, n)
    rms = metrics.tracking_rms(r.time, r.signals, after=2.0)
    assert np.all(rms < RMS_BOUND[arm, kind]), rms
    theta = r["observer/theta_hat"][-1, 0]
    truth = base.plant.payload_mass
    if kind == "erlic_lu_pd":
        assert abs(theta - truth) < 0.02 * truth                 # 1.49999 kg, 1.9989 kg
    elif kind == "computed_torque_true_velocity":
        assert theta == truth
        np.testing.assert_array_equal(r["observer/qdot_hat"], r["truth/qdot"])
    else:
        assert theta == own["theta_hat0"]                        # its nominal payload


@pytest.mark.parametrize("spec, overrides", [
    (ORACLE_FREE["pd_gravity"], {}),
    (ORACLE_FREE["erlic_lu_pd"], {}),
    (ORACLE, {}),
    (ORACLE_FREE["pd_gravity"], {"sensor.noise_std": [1e-3, 2e-3]}),
    (ORACLE_FREE["erlic_lu_pd"], {"sensor.noise_std": [1e-3, 2e-3],
                                  "controller.adaptation.sigma": 0.5}),
    (ORACLE, {"events": [{"time": 5.0, "payload_mass": 3.0}]}),
])
def test_the_n_joint_baselines_equal_the_closed_forms_on_the_two_link_arm(spec, overrides):
    """Without ``known`` a baseline runs on the controller's MuJoCo model of the paper's MJCF:
    tau, v_hat, theta_hat and q agree with the closed form of eq. (38) to 1e-9 of each
    signal's peak at every step (measured: 8e-15)."""
    closed = robobs.load_scenario(PAPER, {"controller": spec, **overrides})
    model = robobs.load_scenario(PAPER, {"controller": {**spec, "known": None}, **overrides})
    assert closed.controller.model is None and model.controller.known is None
    assert model.controller.model == closed.plant.model
    a, b = robobs.run(closed), robobs.run(model)
    assert a.outcome == b.outcome and len(a.time) == len(b.time) == closed.steps
    for key in ("control/tau", "observer/qdot_hat", "observer/theta_hat", "truth/q"):
        peak = np.abs(a[key]).max(axis=0)
        assert np.all(np.abs(a[key] - b[key]) <= 1e-9 * peak), key
    assert [e.text for e in a.events] == [e.text for e in b.events]


def test_compare_controllers_runs_all_four_on_planar_3link(tmp_path):
    kinds = ["observer_backstepping", *BASELINES]
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "compare-controllers", str(PLANAR),
                        "--controllers", ",".join(kinds), "--set", "duration=4.0", "-o",
                        str(tmp_path)], capture_output=True, text=True, cwd=tmp_path,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith("planar_3link: 4 controllers")
    rows = {line.split()[0]: line for line in lines[2:6]}
    assert sorted(rows) == sorted(kinds)
    assert rows["computed_torque_true_velocity"].split()[1:3] == ["(ORACLE)", "completed"]
    recordings = lines[6].removeprefix("  recordings: ").split(", ")
    for kind in kinds:
        assert "completed" in rows[kind]
        out = next(r for r in recordings if f"planar_3link_{kind}" in r)
        data = robobs.read_recording(out)
        assert data["truth/q"].shape == (401, 3)
        # its provenance: the --set fields it holds (its controller is the recorded scenario's)
        assert json.loads(data.properties["run"]["overrides"]) == {"duration": 4.0}
        assert yaml.safe_load(data.properties["scenario"]["yaml"])["controller"]["type"] == kind
    # three joints: three RMS errors per row (the oracle's, first: it sorts best)
    assert lines[2].split()[0] == "computed_torque_true_velocity"
    assert len(lines[2].split("completed")[1].split(",")) >= 3
    # the columns line up at any number of joints: every row's cells start where the header's do
    header = lines[1]
    starts = [header.index(h) for h in ("outcome", "RMS error", "max error", "theta_hat end",
                                        "peak |tau|")]
    for line in lines[2:6]:
        for a in starts:
            assert line[a - 2:a] == "  " and line[a] != " ", (line, a)


# -- robobs check for n joints -------------------------------------------------------------

TWO_LINK = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
B = np.array([[2.0, 1.0], [1.0, 0.0]])      # dM/dq2 = -m2 l1 l2 sin(q2) B for eq. (38)


def _nominal(path):
    from robobs.nominal import NominalModel
    from robobs.plant import compiled_mjcf
    from robobs import workspace

    model = NominalModel(path, ("payload",))
    return model, workspace.workspace(model, compiled_mjcf(path, "test"))


def _half_gap(x) -> float:
    """Half the largest gap between the angles x on the circle: every angle is within it of
    a sample (the covering radius)."""
    x = np.sort(np.mod(x, 2 * np.pi))
    return float(np.max(np.diff(np.append(x, x[0] + 2 * np.pi)))) / 2


@pytest.mark.parametrize("K, m2", [((5.0, 5.0), 1.5), ((3.0, 8.0), 0.7), ((20.0, 2.0), 4.0)])
def test_the_sampled_estimates_agree_with_the_closed_forms_on_the_two_link_arm(K, m2):
    """On the paper's MJCF, ``workspace``'s sampled sigma, p_l, p_u and C_M against the closed
    forms of ``stability`` (eq. (38)), within the sampling error, bounded so: M depends on q2
    only, so every q2 is within r (half the largest gap of the sampled q2) of a sample; by
    Weyl's inequality lambda_min((KM + MK)/2) is Lipschitz in q2 with L = m2 l1 l2
    ||(KB + BK)/2||_2 (B above), so the best sample lies within L r of the true minimum, and
    the refinement only improves on it; sampling errs one way (sigma, p_l high; C_M, p_u low).
    For C_M = m2 l1 l2 max |sin q2| max_v ||A(v)||, the best sample gives at least C_M times
    max |sin q2| over the sampled q2 (the direction search at a state being exact). Measured:
    sigma, p_l, p_u within 4e-12 relative of their closed forms (4096 states), C_M
    within 7e-11 (128 states); asserted to 1e-8."""
    from robobs import stability, workspace

    model, box = _nominal(TWO_LINK)
    arm = stability.TwoLinkArm(m1=1.0, l1=1.0, l2=1.0, g=9.81)
    rounding = 1e-12
    sig = workspace.sigma(model, [m2], K, box)
    exact = stability.sigma(arm, m2, K)[0]
    r = _half_gap(workspace.samples(box, workspace.SIGMA_SAMPLES)[:, 1])
    Kd = np.diag(K)
    L = m2 * np.linalg.norm((Kd @ B + B @ Kd) / 2, 2)
    assert exact - rounding <= sig.value <= exact + L * r, (sig.value, exact, L * r)
    assert abs(sig.value - exact) <= 1e-8 * abs(exact)           # measured: 3e-12
    low, high = workspace.inertia_bounds(model, [m2], box)
    lo, hi = stability.inertia_bounds(arm, m2)
    L = m2 * np.linalg.norm(B, 2)
    assert lo - rounding <= low.value <= lo + L * r
    assert hi - L * r <= high.value <= hi + rounding
    assert abs(low.value - lo) <= 1e-8 * lo and abs(high.value - hi) <= 1e-8 * hi
    cm = workspace.c_m(model, [m2], box)
    exact = stability.c_m(arm, m2)
    best_sin = np.abs(np.sin(workspace.samples(box, workspace.CM_SAMPLES)[:, 1])).max()
    assert exact * best_sin - 1e-9 <= cm.value <= exact + rounding, (cm.value, exact, best_sin)
    assert abs(cm.value - exact) <= 1e-8 * exact                 # measured: 7e-11


def test_the_christoffel_tensor_is_the_closed_form_and_mdot_minus_2c_is_skew():
    """C(q, v) = T @ v from polarisation equals the two-link closed form (README) at random
    states, and on the three-link arm and the Panda Mdot - 2C is skew (Property 4), Mdot by
    central differences of the model's M along v: the factorisation is the Christoffel one."""
    from robobs import stability, workspace

    rng = np.random.default_rng(5)
    model, _ = _nominal(TWO_LINK)
    arm = stability.TwoLinkArm(m1=1.0, l1=1.0, l2=1.0, g=9.81)
    for _ in range(20):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2)
        T = workspace.christoffel_tensor(model, q, 1.5)
        np.testing.assert_allclose(T @ v, stability.christoffel_c(arm, 1.5, q, v), atol=1e-12)
    for path in (ROOT / "mjcf" / "planar_3link" / "planar_3link.xml", PANDA):
        model, _ = _nominal(path)
        zero = np.zeros(model.n)
        for _ in range(5):
            q, v = rng.uniform(-1.5, 1.5, model.n), rng.normal(size=model.n)
            C = workspace.christoffel_tensor(model, q, 2.0) @ v
            np.testing.assert_allclose(C @ v, model.dynamics(q, v).bias_force([2.0])
                                       - model.dynamics(q, zero).bias_force([2.0]), atol=1e-10)
            h = 1e-6
            Mdot = (model.dynamics(q + h * v, zero).inertia([2.0])
                    - model.dynamics(q - h * v, zero).inertia([2.0])) / (2 * h)
            S = Mdot - 2 * C
            np.testing.assert_allclose(S + S.T, 0, atol=1e-6 * np.abs(Mdot).max())


CONDITIONS = ["sigma (8)", "C_M (Property 3)", "omega_max (2)", "(2) in a run", "p (33)",
              "p_l, p_u (10)", "||e(0)|| (9)", "(11) sigma > C_M omega_max",
              "B_e radius, Theorem 1", "(37) at t = 0", "B_e radius, closed loop",
              "K = k I needed for (37)", "Delta K < 1", "Delta (C1 + D1) < 1",
              "Delta (C2 + D2) < 1", "measurement delay", "actuation delay"]


def test_check_on_planar_3link_prints_every_condition_with_the_estimates_said(tmp_path):
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "check", str(PLANAR)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 1, p.stderr                  # the sufficient conditions fail
    lines = p.stdout.splitlines()
    assert [line[2:].split("  ")[0] for line in lines[1:-1]] == CONDITIONS
    row = {name: line for name, line in zip(CONDITIONS, lines[1:-1])}
    assert "an estimate, sampling overestimates it (best of 4096 states" in row["sigma (8)"]
    assert "an estimate, sampling underestimates it (best of 128 states" in row[
        "C_M (Property 3)"]
    for name in ("(11) sigma > C_M omega_max", "(37) at t = 0"):
        assert "FAILS" in row[name] and "fails for the true values too" in row[name]
    assert lines[-1].startswith("verdict: the sufficient conditions do NOT hold")
    assert not any(tmp_path.iterdir())


def test_check_on_n_joints_states_the_margin_a_holding_verdict_needs(tmp_path):
    """K = 60 I, exact initial estimates and a small command on the three-link arm: (11)
    holds on the estimates; its margin is (sigma - C_M omega_max) / sigma of the values
    printed. With K = k I, sigma = k min lambda_min(M) = k p_l (an identity of (8)), on the
    three-link arm and on the Panda at its home keyframe."""
    from robobs import stability

    s = robobs.load_scenario(PLANAR, {"controller.K": 60.0, "reference.amplitude": 0.05,
                                      "controller.qdot_hat0": 0.0, "controller.theta_hat0": 1.5,
                                      "duration": 1.0})
    checks = {c.name: c for c in stability.evaluate(s)}
    c = checks["(11) sigma > C_M omega_max"]
    lhs, rhs = map(float, c.value.split(" vs "))
    assert c.holds is True
    assert f"holds by a margin of {100 * (lhs - rhs) / lhs:.3g} % of its left side" in c.meaning
    for scenario, k in ((s, 60.0), (robobs.load_scenario(_panda(tmp_path),
                                                         {"duration": 1.0}), 5.0)):
        checks = {c.name: c for c in stability.evaluate(scenario)}
        sig = float(checks["sigma (8)"].value)
        p_l = float(checks["p_l, p_u (10)"].value.split(", ")[0])
        assert sig == pytest.approx(k * p_l, rel=1e-5)            # 6 printed digits
        assert all(c.holds is None or isinstance(c.holds, bool) for c in checks.values())
