"""The MJCF arm against the closed-form dynamics of eq. (38)."""

import mujoco
import numpy as np
import pytest

from robobs.arm import TwoLinkArm
from robobs.plant import MujocoPlant, PlantError, captured_warnings

from conftest import ROOT

MODEL = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
PAPER_ARM = TwoLinkArm(m1=1.0, l1=1.0, l2=1.0, g=9.81)  # section 6


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("payload", [1.5, 0.2, 4.0])
def test_mujoco_dynamics_equal_eq38(payload):
    m = mujoco.MjModel.from_xml_path(str(MODEL))
    m.body_mass[m.body("payload").id] = payload
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    M = np.zeros((2, 2))
    for _ in range(200):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        assert _rel(M, PAPER_ARM.inertia(q, payload)) < 1e-9
        bias = PAPER_ARM.coriolis(q, v, payload) + PAPER_ARM.gravity(q, payload)
        assert _rel(d.qfrc_bias, bias) < 1e-9


def test_model_geometry_is_the_papers():
    """Point masses m1 = 1 kg and m2 = 1.5 kg at 1 m and 2 m along +x at q = 0; gravity -z."""
    m = mujoco.MjModel.from_xml_path(str(MODEL))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.xpos[m.body("tip1").id], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(d.xpos[m.body("payload").id], [2, 0, 0], atol=1e-15)
    assert m.body_mass[m.body("tip1").id] == 1.0 and m.body_mass[m.body("payload").id] == 1.5
    assert m.body("tip1").inertia.tolist() == [0, 0, 0] == m.body("payload").inertia.tolist()
    np.testing.assert_array_equal(m.opt.gravity, [0, 0, -9.81])
    assert not m.dof_damping.any() and not m.dof_frictionloss.any() and not m.dof_armature.any()
    assert not m.jnt_limited.any()
    # a positive angle lifts the arm: q1 = pi/2 points link 1 straight up
    d.qpos[:] = [np.pi / 2, 0]
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.xpos[m.body("payload").id], [0, 0, 2], atol=1e-12)


def test_regressor_is_linear_in_the_payload():
    """Property 5: M(q) a + C(q, v) v + G(q) = phi0(q, v, a) + phi(q, v, a) m2."""
    rng = np.random.default_rng(2)
    for _ in range(100):
        q, v, a = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2), rng.uniform(-20, 20, 2)
        m2 = rng.uniform(0.1, 5)
        lhs = PAPER_ARM.inertia(q, m2) @ a + PAPER_ARM.coriolis(q, v, m2) + PAPER_ARM.gravity(q, m2)
        rhs = PAPER_ARM.regressor0(q, a) + PAPER_ARM.regressor(q, v, a) * m2
        np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-12)


def test_coriolis_vector_is_the_printed_matrix_times_v():
    """The vector C(q, v) v equals the matrix of eq. (38) times v (only the vector is used)."""
    rng = np.random.default_rng(3)
    l1, l2, m2 = 1.0, 1.0, 1.5
    for _ in range(50):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        h = m2 * l1 * l2 * np.sin(q[1])
        C = np.array([[-2 * h * v[1], -h * v[1]], [h * v[0], 0.0]])
        np.testing.assert_allclose(PAPER_ARM.coriolis(q, v, m2), C @ v, rtol=1e-13, atol=1e-13)


def test_inertia_determinant_closed_form():
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, m2 = rng.uniform(-3, 3, 2), rng.uniform(-2, 5)
        assert np.isclose(PAPER_ARM.inertia_det(q, m2), np.linalg.det(PAPER_ARM.inertia(q, m2)),
                          rtol=1e-10, atol=1e-12)


def test_payload_change_at_run_time_equals_a_recompiled_model(paper_scenario):
    plant = MujocoPlant(paper_scenario)
    plant.set_payload_mass(3.0)
    spec = mujoco.MjSpec.from_file(str(MODEL))
    spec.body("payload").mass = 3.0
    m2 = spec.compile()
    bias = []
    for m in (plant.model, m2):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = [0.4, -1.0], [0.3, 2.0]
        mujoco.mj_forward(m, d)
        bias.append(d.qfrc_bias.copy())
    np.testing.assert_allclose(bias[0], bias[1], rtol=1e-14)
    assert plant.truth().payload_mass == 3.0


def test_measure_is_the_jointpos_sensor(paper_scenario):
    plant = MujocoPlant(paper_scenario)
    plant.step(np.array([30.0, 10.0]))
    mujoco.mj_forward(plant.model, plant.data)
    np.testing.assert_array_equal(plant.measure(), plant.data.sensordata)


def test_a_mujoco_reset_does_not_pass_silently(paper_scenario, tmp_path, monkeypatch):
    """MuJoCo resets the state on a bad acceleration and only counts a warning; robobs raises,
    quotes MuJoCo, and keeps MuJoCo from printing or writing MUJOCO_LOG.TXT."""
    monkeypatch.chdir(tmp_path)
    plant = MujocoPlant(paper_scenario)
    with captured_warnings() as messages:
        with pytest.raises(PlantError, match=r"bad qacc and reset the state \(Nan, Inf or huge "
                                             r"value in QACC at DOF 0"):
            plant.step(np.array([9e9, -9e9]))
    assert messages and "QACC" in messages[0]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_the_plant_rejects_motors_it_cannot_trust(paper_scenario, tmp_path):
    from robobs.scenario import ScenarioError
    import dataclasses

    xml = MODEL.read_text().replace('<motor name="elbow" joint="elbow_joint" class="arm"/>',
                                    '<motor name="elbow" joint="elbow_joint" class="arm" gear="2"/>')
    bad = tmp_path / "arm.xml"
    bad.write_text(xml)
    spec = dataclasses.replace(paper_scenario,
                               plant=dataclasses.replace(paper_scenario.plant, model=bad))
    with pytest.raises(ScenarioError, match="actuator .elbow. has gear 2, the plant needs gear 1"):
        MujocoPlant(spec)


def test_switching_collisions_off_changes_nothing():
    """The MJCF disables contacts for speed; with them on, 1000 steps are bit-identical."""
    m_off = mujoco.MjModel.from_xml_path(str(MODEL))
    m_on = mujoco.MjModel.from_xml_path(str(MODEL))
    assert m_off.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    m_on.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    states = []
    for m in (m_off, m_on):
        d = mujoco.MjData(m)
        d.qpos[:] = [0.3, -1.2]
        for i in range(1000):
            d.ctrl[:] = [20 * np.sin(0.01 * i), 5 * np.cos(0.02 * i)]
            mujoco.mj_step(m, d)
        states.append(np.concatenate([d.qpos, d.qvel]))
    np.testing.assert_array_equal(states[0], states[1])
