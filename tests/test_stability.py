"""robobs check: sigma (8) and C_M (Property 3) against dense sampling; the Christoffel C."""

import subprocess
import sys

import numpy as np
import pytest

import robobs
from robobs import stability
from robobs.arm import TwoLinkArm

from conftest import PAPER, ROOT

ARM = TwoLinkArm(m1=1.0, l1=1.0, l2=1.0, g=9.81)


@pytest.mark.parametrize("K, m2", [((5.0, 5.0), 1.5), ((3.0, 8.0), 0.7), ((20.0, 2.0), 4.0)])
def test_sigma_against_sampling(K, m2):
    sig, _ = stability.sigma(ARM, m2, K)
    rng = np.random.default_rng(0)
    Kd = np.diag(K)
    samples = []
    for q in rng.uniform(-np.pi, np.pi, (20000, 2)):
        M = ARM.inertia(q, m2)
        samples.append(np.linalg.eigvalsh(Kd @ M + M @ Kd)[0] / 2)
    samples = np.array(samples)
    assert samples.min() >= sig - 1e-9            # sigma is a lower bound over the workspace
    assert samples.min() - sig < 1e-4 * abs(sig) + 1e-9   # and attained


def test_c_m_against_sampling_and_the_christoffel_factorisation():
    m2 = 1.5
    cm = stability.c_m(ARM, m2)
    rng = np.random.default_rng(1)
    ratios = []
    for _ in range(20000):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2)
        C = stability.christoffel_c(ARM, m2, q, v)
        ratios.append(np.linalg.norm(C, 2) / np.linalg.norm(v))
        if len(ratios) <= 200:
            np.testing.assert_allclose(C @ v, ARM.coriolis(q, v, m2), atol=1e-12)  # C qdot
            # Mdot - 2C is skew (Property 4): Mdot by central differences along qdot = v
            h = 1e-6
            Mdot = (ARM.inertia(q + h * v, m2) - ARM.inertia(q - h * v, m2)) / (2 * h)
            S = Mdot - 2 * C
            np.testing.assert_allclose(S + S.T, 0, atol=1e-6)
    assert max(ratios) <= cm + 1e-12
    assert cm - max(ratios) < 1e-3 * cm


def test_check_cli_on_the_paper_scenario(tmp_path):
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "check", str(PAPER)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1                      # the sufficient conditions do not hold
    out = p.stdout
    assert "sigma (8)                   0.901474 " in out
    assert "C_M (Property 3)            2.46674 " in out
    assert "p (33)                      4 " in out
    assert "closed loop" in out and "||(z(0), e(0))|| = 2.154" in out     # z2(0) = (1, 1)
    assert "verdict: the sufficient conditions do NOT hold" in out


def test_check_passes_where_the_conditions_hold():
    """K = 10 I, Delta = 5 ms, a small command and exact initial estimates: sigma = 1.80 >
    C_M omega_max + p/4 = 1.31, and the discrete step gains stay below 1 (0.855)."""
    args = ["controller.K=[10,10]", "control_period=0.005", "duration=10.0",
            "reference.amplitude=[0.05,0.05]", "controller.qdot_hat0=[0,0]",
            "controller.theta_hat0=1.5", "physics_substeps=1"]
    cmd = [sys.executable, "-m", "robobs.cli", "check", str(PAPER)]
    for a in args:
        cmd += ["--set", a]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout
    assert "FAILS" not in p.stdout and "verdict: every condition holds\n" in p.stdout
    # the same with a quantizing sensor: every condition holds, for a scenario without it
    p = subprocess.run(cmd + ["--set", "sensor.resolution=1e-9"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stdout
    assert "  not checked: the sensor's quantization (sensor)\n" in p.stdout
    assert p.stdout.endswith("verdict: every condition holds (for the scenario without what is "
                             "not checked)\n")


def test_check_takes_payload_events_into_account():
    base = stability.evaluate(robobs.load_scenario(PAPER))
    heavy = stability.evaluate(robobs.load_scenario(PAPER, {"events": [
        {"time": 5.0, "payload_mass": 3.0}]}))
    cm = lambda checks: float(next(c.value for c in checks if c.name.startswith("C_M")))
    assert cm(heavy) == pytest.approx(2 * cm(base), rel=1e-5)   # C_M is proportional to m2
    # (the printed values carry 6 digits)


def test_check_rejects_nonsense_bounds():
    s = robobs.load_scenario(PAPER)
    for kwargs in ({"omega_max": -1.0}, {"omega_max": float("nan")}, {"margin": -2.0}):
        with pytest.raises(robobs.ScenarioError):
            stability.evaluate(s, **kwargs)


def test_the_paper_values_by_hand():
    """sigma = k lambda_min(M) for K = k I; lambda_min(M) is smallest at q2 = 0 for this arm."""
    s = robobs.load_scenario(PAPER)
    sig, q2 = stability.sigma(ARM, 1.5, (5.0, 5.0))
    M0 = ARM.inertia([0.0, 0.0], 1.5)
    assert sig == pytest.approx(5 * np.linalg.eigvalsh(M0)[0], rel=1e-9)
    assert abs(q2) < 1e-6
    assert float(np.sum(1 / np.asarray(s.controller.d))) == 4.0


@pytest.mark.parametrize("gamma", [0.1, [0.1, 0.0]])
def test_check_with_several_unknown_masses(gamma):
    """Several unknown bodies (theta a vector, Gamma diagonal): e(0) of (9) holds every
    estimate's error whose Gamma_k > 0, against the true masses (the plant MJCF's, the
    payload's plant.payload_mass), and P holds each 1/Gamma_k; computed here by hand."""
    import mujoco

    path = PAPER.parent / "planar_3link_two_masses.yaml"
    s = robobs.load_scenario(path, {"controller.Gamma": gamma})
    checks = {c.name: c for c in stability.evaluate(s)}
    model = mujoco.MjModel.from_xml_path(str(s.plant.model))
    true = [s.plant.payload_mass if b == s.plant.payload_body else model.body(b).mass[0]
            for b in s.controller.unknown_bodies]
    gammas = np.broadcast_to(gamma, (2,))
    tilde = (np.array(true) - np.array(s.controller.theta_hat0))[gammas > 0]
    x = np.asarray(s.plant.qdot0) - np.asarray(s.controller.qdot_hat0)
    assert float(checks["||e(0)|| (9)"].value) == pytest.approx(
        np.sqrt(x @ x + tilde @ tilde), rel=1e-5)
    p_l, p_u = (float(v) for v in checks["p_l, p_u (10)"].value.split(","))
    assert p_u >= 1 / 0.1 and p_l <= 1 / 0.1


@pytest.mark.parametrize("limited", [False, True])
def test_check_says_a_slide_joint_without_a_range_was_sampled_over_an_arbitrary_span(
        tmp_path, limited):
    """A hinge without a range is sampled over every angle; a slide without one over [-pi,
    pi] m, which nothing in the MJCF justifies: sigma's line says so and names the joint. With
    a range given, it says nothing."""
    import yaml

    three = PAPER.parent / "planar_3link.yaml"
    xml = (ROOT / "mjcf" / "planar_3link" / "planar_3link.xml").read_text().replace(
        '<joint name="wrist_joint"/>', '<joint name="wrist_joint" type="slide" axis="1 0 0"'
        + (' range="-0.5 0.5"' if limited else "") + "/>")
    assert "wrist_joint" in xml and 'type="slide"' in xml
    (tmp_path / "slide.xml").write_text(xml)
    raw = yaml.safe_load(three.read_text())
    raw["plant"]["model"] = str(tmp_path / "slide.xml")
    raw["duration"] = 1.0
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(raw))
    s = robobs.load_scenario(tmp_path / "s.yaml")
    sigma = next(c for c in stability.evaluate(s) if c.name == "sigma (8)")
    note = "the slide joint wrist_joint without a range sampled over [-pi, pi] m"
    assert (note in sigma.meaning) is not limited, sigma.meaning
