"""The shipped arms (issue 11): structure the testbench relies on, and their dynamics against
independent computations.

- ``arm_problems`` is the one structural rule set, applied to every shipped MJCF (the paper's
  two-link arm included): n hinges, each driven by one gear-1 unlimited ``motor`` named after its
  joint and read by one ``jointpos`` sensor, in joint order; a ``payload`` point mass; RK4,
  collisions off, a ``home`` keyframe within the joint ranges.
- planar_3link: M(q) and the bias against point-mass Jacobians written here, and against the
  closed form in its README.
- panda: M(q) and the bias against ``rigid_body`` (composite rigid body and recursive
  Newton-Euler in numpy, from the XML file's own numbers).
"""

import mujoco
import numpy as np
import pytest

import rigid_body
from conftest import ROOT
from robobs.plant import captured_warnings

MJCF = ROOT / "mjcf"
TWO_LINK = MJCF / "two_link_arm" / "two_link_arm.xml"
PLANAR = MJCF / "planar_3link" / "planar_3link.xml"
PANDA = MJCF / "panda" / "panda.xml"
ARMS = {"two_link_arm": TWO_LINK, "planar_3link": PLANAR, "panda": PANDA}

# planar_3link as issue 11 specifies it: 1 m links, tip masses 1, 1 and a 1.5 kg payload.
PLANAR_L = np.array([1.0, 1.0, 1.0])
PLANAR_M = np.array([1.0, 1.0, 1.5])
G = 9.81
# Menagerie's panda_nohand.xml: the home keyframe, armature, the flange offset.
PANDA_HOME = [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]
PANDA_ARMATURE = 0.1
PANDA_FLANGE = 0.107  # m past joint 7 along its axis

STATES = 100
TOL = 1e-9


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def _load(path):
    return mujoco.MjModel.from_xml_path(str(path))


def arm_problems(m: mujoco.MjModel) -> list[str]:
    """Everything about ``m`` that breaks the testbench's rules for an arm MJCF (empty: fits)."""
    problems = []
    n = m.njnt
    name = lambda obj, i: mujoco.mj_id2name(m, obj, i) or f"#{i}"
    if not (m.nq == m.nv == m.nu == n):
        problems.append(f"njnt={n}, nq={m.nq}, nv={m.nv}, nu={m.nu}: expected all equal")
    for j in range(n):
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            problems.append(f"joint {name(mujoco.mjtObj.mjOBJ_JOINT, j)} is not a hinge")
    for i in range(m.nu):
        a = name(mujoco.mjtObj.mjOBJ_ACTUATOR, i)
        j = m.actuator_trnid[i, 0]
        joint = name(mujoco.mjtObj.mjOBJ_JOINT, j)
        if m.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT or j != i:
            problems.append(f"actuator {a} does not drive joint {i}")
        if (m.actuator_dyntype[i] != mujoco.mjtDyn.mjDYN_NONE
                or m.actuator_gaintype[i] != mujoco.mjtGain.mjGAIN_FIXED
                or m.actuator_gainprm[i, 0] != 1.0
                or m.actuator_biastype[i] != mujoco.mjtBias.mjBIAS_NONE):
            problems.append(f"actuator {a} is not a motor")
        if m.actuator_gear[i].tolist() != [1, 0, 0, 0, 0, 0]:
            problems.append(f"actuator {a} has gear {m.actuator_gear[i].tolist()}, not 1")
        if m.actuator_ctrllimited[i] or m.actuator_forcelimited[i]:
            problems.append(f"actuator {a} is ctrl- or force-limited")
        if a != joint.removesuffix("_joint"):
            problems.append(f"actuator {a} is not named after its joint {joint}")
    if m.nsensor != n:
        problems.append(f"{m.nsensor} sensors for {n} joints")
    for i in range(m.nsensor):
        s = name(mujoco.mjtObj.mjOBJ_SENSOR, i)
        if (m.sensor_type[i] != mujoco.mjtSensor.mjSENS_JOINTPOS
                or m.sensor_objtype[i] != mujoco.mjtObj.mjOBJ_JOINT or m.sensor_objid[i] != i):
            problems.append(f"sensor {s} is not the jointpos sensor of joint {i}")
        elif i < m.nu and s != name(mujoco.mjtObj.mjOBJ_ACTUATOR, i) + "_pos":
            problems.append(f"sensor {s} is not named after its joint")
    p = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")
    if p < 0:
        problems.append("no body named payload")
    elif (m.body_jntnum[p] or not m.body_mass[p] > 0 or m.body_inertia[p].any()
          or m.body_ipos[p].any()):
        problems.append("payload is not a jointless point mass at its body origin")
    if m.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
        problems.append("integrator is not RK4")
    if not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT or m.geom_contype.any() \
            or m.geom_conaffinity.any():
        problems.append("collisions are not off")
    if not np.any(m.opt.gravity):
        problems.append("gravity is off")
    k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    if k < 0:
        problems.append("no home keyframe")
    else:
        q, lim, (lo, hi) = m.key_qpos[k], m.jnt_limited.astype(bool), m.jnt_range.T
        if np.any(lim & ((q < lo) | (q > hi))):
            problems.append("home keyframe outside the joint ranges")
    return problems


@pytest.mark.parametrize("arm", ARMS)
def test_every_shipped_arm_fits_the_testbench(arm):
    assert arm_problems(_load(ARMS[arm])) == []


@pytest.mark.parametrize("old, new, problem", [
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',
     '<motor name="wrist" joint="wrist_joint" class="arm" gear="2"/>',
     "actuator wrist has gear [2.0, 0.0, 0.0, 0.0, 0.0, 0.0], not 1"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',
     '<motor name="wrist" joint="wrist_joint" class="arm" ctrllimited="true" ctrlrange="-1 1"/>',
     "actuator wrist is ctrl- or force-limited"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',
     '<position name="wrist" joint="wrist_joint" class="arm" kp="10"/>',
     "actuator wrist is not a motor"),
    ('<jointpos name="wrist_pos" joint="wrist_joint"/>', '', "2 sensors for 3 joints"),
    ('<jointpos name="elbow_pos" joint="elbow_joint"/>\n'
     '    <jointpos name="wrist_pos" joint="wrist_joint"/>',
     '<jointpos name="wrist_pos" joint="wrist_joint"/>\n'
     '    <jointpos name="elbow_pos" joint="elbow_joint"/>',
     "sensor wrist_pos is not the jointpos sensor of joint 1"),
    ('<jointpos name="wrist_pos" joint="wrist_joint"/>',
     '<jointvel name="wrist_pos" joint="wrist_joint"/>',
     "sensor wrist_pos is not the jointpos sensor of joint 2"),
    ('<motor name="wrist" joint="wrist_joint"', '<motor name="hand" joint="wrist_joint"',
     "actuator hand is not named after its joint wrist_joint"),
    ('mass="1.5" diaginertia="0 0 0"', 'mass="1.5" diaginertia="1e-3 1e-3 1e-3"',
     "payload is not a jointless point mass at its body origin"),
    ('<body name="payload"', '<body name="load"', "no body named payload"),
    ('integrator="RK4"', 'integrator="Euler"', "integrator is not RK4"),
    ('<flag contact="disable"/>', '', "collisions are not off"),
    ('<key name="home" qpos="0 0 0"/>', '', "no home keyframe"),
])
def test_the_structural_rules_catch_each_break(old, new, problem):
    """Each rule of ``arm_problems`` fails on a planar_3link broken in that one way."""
    xml = PLANAR.read_text()
    assert old in xml
    assert problem in arm_problems(mujoco.MjModel.from_xml_string(xml.replace(old, new)))


def test_the_home_rule_catches_a_keyframe_outside_the_ranges():
    xml = PANDA.read_text().replace('qpos="0 0 0 -1.57079', 'qpos="0 0 0 0')
    assert "home keyframe outside the joint ranges" in arm_problems(
        mujoco.MjModel.from_xml_string(xml))


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("timestep", [0.001, 0.005])
def test_a_short_simulation_raises_no_mujoco_warning(arm, timestep):
    """Menagerie's model test: 2 s from home under gravity and random torques held 10 steps,
    at the MJCF's timestep and at the scenarios' 5 ms; no MuJoCo warning."""
    m = _load(ARMS[arm])
    m.opt.timestep = timestep
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    limit = np.array([87, 87, 87, 87, 12, 12, 12.0]) if arm == "panda" else np.full(m.nu, 20.0)
    rng = np.random.default_rng(0)
    with captured_warnings() as messages:
        for _ in range(round(2.0 / timestep / 10)):
            d.ctrl[:] = rng.uniform(-0.5, 0.5, m.nu) * limit
            mujoco.mj_step(m, d, 10)
    assert messages == [] and not d.warning.number.any()
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def _random_states(m, rng, speed):
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.pi)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.pi)
    for _ in range(STATES):
        yield rng.uniform(lo, hi), rng.uniform(-speed, speed, m.nv)


def _mujoco_dynamics(m, d, q, v):
    d.qpos[:], d.qvel[:] = q, v
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M, d.qfrc_bias.copy()


def planar_point_masses(q, v, m=PLANAR_M, l=PLANAR_L, g=G):
    """M = sum m_k J_k^T J_k and bias = sum m_k J_k^T (J_k' q' - g) for point masses at the
    tips of a planar chain with relative angles q from the horizontal, in the x-z plane."""
    n = len(q)
    phi, phid = np.cumsum(q), np.cumsum(v)  # absolute link angles and rates
    M, bias = np.zeros((n, n)), np.zeros(n)
    for k in range(n):
        J = np.zeros((2, n))  # d p_k / d q: link a (<= k) turns with every joint i <= a
        Jdv = np.zeros(2)     # J_k' q' = d/dt (J_k) q', the centripetal part of tip k's acceleration
        for a in range(k + 1):
            J[:, : a + 1] += (l[a] * np.array([-np.sin(phi[a]), np.cos(phi[a])]))[:, None]
            Jdv += -l[a] * phid[a] ** 2 * np.array([np.cos(phi[a]), np.sin(phi[a])])
        M += m[k] * J.T @ J
        bias += m[k] * J.T @ (Jdv - np.array([0.0, -g]))
    return M, bias


def planar_readme_closed_form(q, v, m=PLANAR_M, l=PLANAR_L, g=G):
    """The closed form of mjcf/planar_3link/README.md, transcribed."""
    phi, phid = np.cumsum(q), np.cumsum(v)
    mu = np.cumsum(m[::-1])[::-1]                 # mu_a = sum_{k >= a} m_k
    mab = mu[np.maximum.outer(range(3), range(3))]
    A = mab * np.outer(l, l) * np.cos(np.subtract.outer(phi, phi))
    T = np.tril(np.ones((3, 3)))
    h = (mab * np.outer(l, l) * np.sin(np.subtract.outer(phi, phi))) @ phid ** 2
    Gabs = g * mu * l * np.cos(phi)
    return T.T @ A @ T, T.T @ (h + Gabs)


def test_planar_3link_dynamics_equal_point_mass_jacobians():
    m = _load(PLANAR)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(11)
    worst = [0.0, 0.0]
    for q, v in _random_states(m, rng, speed=5.0):
        M, bias = _mujoco_dynamics(m, d, q, v)
        M_ref, bias_ref = planar_point_masses(q, v)
        worst = [max(worst[0], _rel(M, M_ref)), max(worst[1], _rel(bias, bias_ref))]
    assert max(worst) < TOL, worst


def test_planar_3link_readme_closed_form_equals_point_mass_jacobians():
    rng = np.random.default_rng(12)
    for _ in range(STATES):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5, 5, 3)
        for got, want in zip(planar_readme_closed_form(q, v), planar_point_masses(q, v)):
            assert _rel(got, want) < 1e-12


def test_planar_3link_geometry_and_masses_are_the_issues():
    m = _load(PLANAR)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    tips = ["tip1", "tip2", "payload"]
    np.testing.assert_allclose([d.xpos[m.body(b).id] for b in tips],
                               [[1, 0, 0], [2, 0, 0], [3, 0, 0]], atol=1e-15)
    assert [m.body(b).mass[0] for b in tips] == PLANAR_M.tolist()
    assert not m.dof_damping.any() and not m.dof_frictionloss.any() and not m.dof_armature.any()
    assert not m.jnt_limited.any()
    d.qpos[:] = [np.pi / 2, 0, 0]  # a positive angle lifts the arm
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.xpos[m.body("payload").id], [0, 0, 3], atol=1e-12)


def test_panda_dynamics_equal_an_independent_crba_and_rnea():
    """M(q) (armature included) and qfrc_bias = RNEA(q, q', 0) from the XML's own numbers."""
    m = _load(PANDA)
    d = mujoco.MjData(m)
    arm = rigid_body.load(PANDA)
    assert [arm.bodies[b].joint for b in arm.dofs] == [m.joint(j).name for j in range(m.njnt)]
    rng = np.random.default_rng(7)
    worst = [0.0, 0.0]
    for q, v in _random_states(m, rng, speed=2.5):
        M, bias = _mujoco_dynamics(m, d, q, v)
        worst = [max(worst[0], _rel(M, rigid_body.mass_matrix(arm, q))),
                 max(worst[1], _rel(bias, rigid_body.bias(arm, q, v)))]
    assert max(worst) < TOL, worst


@pytest.mark.parametrize("old, new", [
    ('armature="0.1"', 'armature="0.3"'),                                   # default class
    ("7.796e-3 -1.332e-3 8.641e-3", "7.796e-3 1.332e-3 8.641e-3"),  # off-diagonal
    ('<body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">',
     '<body name="link5" pos="-0.0825 0.384 0" quat="1 -0.8 0.1 0">'),      # a body frame
    ('mass="3.587895" pos="-5.317e-2', 'mass="3.587895" pos="-9.317e-2'),   # a centre of mass
    ('<joint name="joint6" range="-0.0175 3.7525"/>',
     '<joint name="joint6" range="-0.0175 3.7525" axis="0 0.6 0.8" pos="0.01 0 0.02"/>'),
])
def test_the_panda_witness_reads_each_number_it_needs(old, new, tmp_path):
    """The witness is not blind: after one change to the file, it still equals MuJoCo on the
    changed file, and no longer equals MuJoCo on the original."""
    xml = PANDA.read_text()
    assert xml.count(old) >= 1
    changed = tmp_path / "panda.xml"
    changed.write_text(xml.replace(old, new))
    arm, arm_changed = rigid_body.load(PANDA), rigid_body.load(changed)
    m = _load(changed)
    d = mujoco.MjData(m)
    moved = 0.0
    for q, v in list(_random_states(m, np.random.default_rng(3), speed=2.5))[:10]:
        M, bias = _mujoco_dynamics(m, d, q, v)
        assert _rel(M, rigid_body.mass_matrix(arm_changed, q)) < TOL
        assert _rel(bias, rigid_body.bias(arm_changed, q, v)) < TOL
        moved = max(moved, _rel(M, rigid_body.mass_matrix(arm, q)),
                    _rel(bias, rigid_body.bias(arm, q, v)))
    assert moved > 1e-4


def test_the_witness_reproduces_the_two_link_closed_form():
    """rigid_body on the paper's two-link MJCF equals the point-mass formulas (n = 2)."""
    arm = rigid_body.load(TWO_LINK)
    rng = np.random.default_rng(5)
    for _ in range(STATES):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
        M_ref, bias_ref = planar_point_masses(q, v, m=[1.0, 1.5], l=[1.0, 1.0])
        assert _rel(rigid_body.mass_matrix(arm, q), M_ref) < TOL
        assert _rel(rigid_body.bias(arm, q, v), bias_ref) < TOL


def test_panda_numbers_are_menageries():
    m = _load(PANDA)
    home = m.key("home").qpos
    np.testing.assert_array_equal(home, PANDA_HOME)
    lo, hi = m.jnt_range.T
    assert m.jnt_limited.all() and np.all((lo <= home) & (home <= hi))
    assert hi[3] < 0  # joint 4's range excludes 0: the arm cannot start stretched out
    np.testing.assert_array_equal(m.dof_armature, PANDA_ARMATURE)
    assert not m.dof_damping.any() and not m.dof_frictionloss.any()  # damping: a plant option
    assert m.body("payload").mass[0] == 2.0 and m.body("payload").parentid[0] == m.body("link7").id
    d = mujoco.MjData(m)
    rng = np.random.default_rng(9)
    for q, _ in list(_random_states(m, rng, speed=0))[:20]:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        j7 = m.joint("joint7").id
        np.testing.assert_allclose(d.xpos[m.body("payload").id],
                                   d.xanchor[j7] + PANDA_FLANGE * d.xaxis[j7], atol=1e-14)
