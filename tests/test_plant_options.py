"""Payload events, torque limits and the unmodelled dynamics, against MuJoCo and closed forms."""

import dataclasses

import mujoco
import numpy as np
import pytest

import robobs
from robobs.arm import Trig, TwoLinkArm
from robobs.plant import MujocoPlant

from conftest import PAPER

ARM = TwoLinkArm(m1=1.0, l1=1.0, l2=1.0, g=9.81)


def _plant(**plant_fields):
    s = robobs.load_scenario(PAPER)
    return MujocoPlant(dataclasses.replace(s, plant=dataclasses.replace(s.plant, **plant_fields)))


def test_link_inertia_adds_to_the_inertia_matrix_as_rigid_links_do():
    """A link inertia I1 about joint 1 adds I1 to M11; I2 of link 2 (angular velocity
    q1' + q2') adds I2 to every entry of M."""
    p = _plant(link_inertia=(0.2, 0.05))
    d = p.data
    rng = np.random.default_rng(0)
    M = np.zeros((2, 2))
    for _ in range(20):
        d.qpos[:] = rng.uniform(-3, 3, 2)
        mujoco.mj_forward(p.model, d)
        mujoco.mj_fullM(p.model, d, M)
        expected = ARM.inertia(d.qpos, 1.5) + [[0.2 + 0.05, 0.05], [0.05, 0.05]]
        np.testing.assert_allclose(M, expected, rtol=1e-12)


def test_damping_and_friction_reach_mujoco():
    p = _plant(joint_damping=(0.3, 0.4), joint_friction=(0.5, 0.6))
    np.testing.assert_array_equal(p.model.dof_damping, [0.3, 0.4])
    np.testing.assert_array_equal(p.model.dof_frictionloss, [0.5, 0.6])
    p.data.qvel[:] = [1.0, -2.0]
    mujoco.mj_forward(p.model, p.data)
    np.testing.assert_allclose(p.data.qfrc_passive, [-0.3, 0.8])


def test_the_torque_limit_is_enforced_by_mujoco():
    p = _plant(torque_limit=(50.0, 20.0))
    assert p.applied((314.0, -129.0)) == (50.0, -20.0)
    p.step((314.0, -129.0))
    np.testing.assert_array_equal(p.data.actuator_force, [50.0, -20.0])
    p.step((10.0, -5.0))
    np.testing.assert_array_equal(p.data.actuator_force, [10.0, -5.0])


def test_saturation_is_recorded_and_logged():
    r = robobs.run(robobs.load_scenario(PAPER, {"duration": 2.0, "plant.torque_limit": [50, 50]}))
    tau, applied = r["control/tau"], r["control/tau_applied"]
    assert np.all(np.abs(applied) <= 50.0) and np.abs(tau).max() > 300
    np.testing.assert_array_equal(applied, np.clip(tau, -50, 50))
    texts = [e.text for e in r.events]
    assert "shoulder_joint torque saturated at -50 Nm (commanded -314.5)" in texts
    assert any("back within its limit" in x for x in texts)


def test_payload_events_apply_at_the_first_step_at_or_after_their_time():
    s = robobs.load_scenario(PAPER, {"duration": 3.0, "events": [
        {"time": 1.005, "payload_mass": 3.0}, {"time": 2.0, "payload_mass": 0.5}]})
    r = robobs.run(s)
    m = r["truth/payload_mass"][:, 0]
    assert np.all(m[:101] == 1.5) and np.all(m[101:200] == 3.0) and np.all(m[200:] == 0.5)
    assert [(e.step, e.text) for e in r.events if "payload" in e.text] == [
        (101, "payload 1.5 -> 3 kg"), (200, "payload 3 -> 0.5 kg")]


def test_a_singular_m_hat_is_detected_and_reported():
    r = robobs.run(robobs.load_scenario(PAPER, {"controller.theta_hat0": 0.0, "duration": 1.0}))
    assert r.outcome is robobs.Outcome.DIVERGED and r.diverged_at == 0.0
    assert r.reason.startswith("M_hat(q) is numerically singular")


@pytest.mark.parametrize("adaptation, check", [
    ({"theta_bounds": [1.0, 2.0]}, lambda th: th.min() >= 1.0 and th.max() <= 2.0),
    ({"dead_zone": 1.0}, lambda th: np.all(th == 1.0)),          # every innovation is smaller
])
def test_robust_adaptation_options(adaptation, check):
    s = robobs.load_scenario(PAPER, {"duration": 3.0, "controller.theta_hat0": 1.0,
                                     "controller.adaptation": adaptation})
    assert check(robobs.run(s)["observer/theta_hat"][:, 0])


def test_sigma_modification_leaks_towards_theta_hat0():
    """With Gamma = 0 only the leakage acts: theta_hat stays at theta_hat0; started elsewhere
    by a payload-free gradient it decays as (1 - Delta sigma)^i towards it."""
    from robobs.observer import AdaptiveObserver
    from robobs.scenario import Adaptation

    obs = AdaptiveObserver(ARM, (5, 5), 0.0, 0.01, (0, 0), 1.0, Adaptation(sigma=2.0))
    obs.update(0.0, 0.0)
    obs.theta_hat = 3.0                      # as if a gradient step had moved it
    for _ in range(100):
        obs.remember(Trig.of(0.0, 0.0), 0.0, 0.0)
        obs.update(0.0, 0.0)
    assert obs.theta_hat == pytest.approx(1.0 + 2.0 * (1 - 0.02) ** 100, rel=1e-12)
