"""The controller's model from MuJoCo (robobs.nominal) against independent witnesses: the closed
form of eq. (38), freshly compiled models, Property 2 by finite differences, the plant."""

import math

import mujoco
import numpy as np
import pytest

from robobs.arm import SINGULAR_RCOND, SingularMatrixError, TwoLinkArm, solve2
from robobs.nominal import NominalModel, solve
from robobs.plant import MujocoPlant
from robobs.scenario import ScenarioError
from robobs.stability import christoffel_c

from conftest import ROOT

TWO_LINK = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
PAPER_ARM = TwoLinkArm(m1=1.0, l1=1.0, l2=1.0, g=9.81)      # section 6
THETAS = [1.5, 0.2, 4.0, 1e-6, 0.0, -0.7]                    # kg; M_hat is singular at 0

# Three joints (hinge, hinge, slide) with armature and damping, links with full inertias, and
# two unknown bodies on the last link: a point-mass payload and a rigid tool whose inertia
# scales with its mass.
THREE_JOINTS = """
<mujoco model="three_joints">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <body name="base" pos="0 0 0.5">
      <joint name="j1" type="hinge" axis="0 0 1" armature="0.1" damping="0.7"/>
      <inertial pos="0.1 0.02 0" mass="2" diaginertia="0.01 0.02 0.025"/>
      <body name="upper" pos="0.5 0 0" euler="0.3 0 0.2">
        <joint name="j2" type="hinge" axis="0 1 0" armature="0.05"/>
        <inertial pos="0.2 0.05 0" quat="0.9 0.1 0.3 0.2" mass="1.5"
                  diaginertia="0.02 0.012 0.015"/>
        <body name="slider" pos="0.4 0 0">
          <joint name="j3" type="slide" axis="1 0.2 0" armature="0.02"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
          <body name="tool" pos="0.1 0.05 0.02" euler="0.2 0.4 0.1">
            <inertial pos="0.03 0 0.01" quat="0.8 0.2 0.1 0.5" mass="0.8"
                      diaginertia="0.004 0.003 0.002"/>
          </body>
          <body name="payload" pos="0.15 -0.05 0">
            <inertial pos="0 0 0" mass="1.2" diaginertia="0 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def two_link():
    return NominalModel(TWO_LINK)


@pytest.fixture(scope="module")
def three_joints(tmp_path_factory):
    path = tmp_path_factory.mktemp("mjcf") / "three_joints.xml"
    path.write_text(THREE_JOINTS)
    return path, NominalModel(path, ["payload", "tool"])


def _states(n, count, seed):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-np.pi, np.pi, (3, n)) * [[1], [3], [10]] for _ in range(count)]


# -- (a) the two-link arm against the closed form of eq. (38) --------------------------------

@pytest.mark.parametrize("theta", THETAS)
def test_two_link_terms_equal_eq38(two_link, theta):
    """M_hat, C_hat v + G_hat and the regressor phi equal arm.TwoLinkArm's, to 1e-12."""
    got, want = [], []
    for q, v, a in _states(2, 100, seed=1):
        dyn = two_link.dynamics(q, v)
        M, bias = dyn.at([theta])
        got.append((M, bias, dyn.regressor(a)[:, 0]))
        want.append((PAPER_ARM.inertia(q, theta),
                     PAPER_ARM.coriolis(q, v, theta) + PAPER_ARM.gravity(q, theta),
                     PAPER_ARM.regressor(q, v, a)))
    for i in range(3):                        # each term, relative to its peak over the states
        g, w = np.array([x[i] for x in got]), np.array([x[i] for x in want])
        assert np.abs(g - w).max() <= 1e-12 * np.abs(w).max()
    assert two_link.n == 2 and two_link.p == 1 and two_link.mjcf_masses.tolist() == [1.5]


def test_regressor_column_is_the_change_per_kg(two_link):
    """Property 5: M(q) a + C(q, v) v + G(q) grows by phi(q, v, a) per kg of the payload."""
    for q, v, a in _states(2, 20, seed=2):
        dyn = two_link.dynamics(q, v)
        tau = [M @ a + b for M, b in (dyn.at([1.5]), dyn.at([2.5]))]
        np.testing.assert_allclose(tau[1] - tau[0], dyn.regressor(a)[:, 0], rtol=1e-12,
                                   atol=1e-12)


# -- (b) linearity: a model recompiled with the masses ---------------------------------------

def _compiled_with(masses):
    """The three-joint model compiled fresh with the unknown bodies' masses in the spec (their
    inertias scaled with them), evaluated by mj_forward."""
    spec = mujoco.MjSpec.from_string(THREE_JOINTS)
    for name, mass in zip(["payload", "tool"], masses):
        body = spec.body(name)
        body.inertia = body.inertia * (mass / body.mass)
        body.mass = mass
    model = spec.compile()
    data = mujoco.MjData(model)

    def terms(q, v):
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_forward(model, data)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        return M, data.qfrc_bias.copy()
    return terms


@pytest.mark.parametrize("theta", [(1.2, 0.8), (0.3, 2.5), (4.0, 0.05), (1e-3, 1e-9), (0.0, 0.6)])
def test_assembled_terms_equal_a_recompiled_model(three_joints, theta):
    """Armature, full link inertias, a slide joint, two unknown bodies (one rigid, one a point
    mass): M_hat and the bias by linearity equal MuJoCo's on the model compiled with theta."""
    _, model = three_joints
    fresh = _compiled_with(theta)
    for q, v, _ in _states(3, 50, seed=3):
        M, bias = model.dynamics(q, v).at(theta)
        M_ref, bias_ref = fresh(q, v)
        assert np.abs(M - M_ref).max() <= 1e-12 * np.abs(M_ref).max()
        assert np.abs(bias - bias_ref).max() <= 1e-12 * np.abs(bias_ref).max()


@pytest.mark.parametrize("theta", [(-0.5, 1e-9), (0.0, 0.0), (2.0, -1.3), (-1e-4, -3.0)])
def test_assembled_terms_extend_the_line_through_two_recompiled_models(three_joints, theta):
    """Where no model can be compiled (negative or zero masses), the assembled terms lie on the
    line through two fresh compiles at positive masses, other than the model's own points."""
    _, model = three_joints
    theta = np.array(theta)
    a, b = theta + 0.8 - theta.min(), theta + 2.1 - theta.min()     # positive, on one line
    s = -(0.8 - theta.min()) / 1.3                                  # theta = a + s (b - a)
    at_a, at_b = _compiled_with(a), _compiled_with(b)
    for q, v, _ in _states(3, 50, seed=4):
        (Ma, ba), (Mb, bb) = at_a(q, v), at_b(q, v)
        M, bias = model.dynamics(q, v).at(theta)
        M_ref, bias_ref = Ma + s * (Mb - Ma), ba + s * (bb - ba)
        assert np.abs(M - M_ref).max() <= 1e-12 * np.abs(Ma).max()
        assert np.abs(bias - bias_ref).max() <= 1e-12 * np.abs(ba).max()


def test_armature_is_in_the_inertia_and_damping_is_not_in_the_bias(three_joints):
    _, model = three_joints
    q, theta = np.zeros(3), model.mjcf_masses
    spec = mujoco.MjSpec.from_string(THREE_JOINTS)
    for joint in spec.joints:
        joint.armature = 0.0
    bare = spec.compile()
    d = mujoco.MjData(bare)
    mujoco.mj_forward(bare, d)
    M_bare = np.zeros((3, 3))
    mujoco.mj_fullM(bare, d, M_bare)
    np.testing.assert_allclose(model.dynamics(q, np.zeros(3)).inertia(theta) - M_bare,
                               np.diag([0.1, 0.05, 0.02]), rtol=1e-12, atol=1e-15)
    # Joint 1 alone turning: no velocity force on it (M does not depend on q1); its damping
    # of 0.7 N m s would add -1.4 N m if it leaked into the bias.
    h = (model.dynamics(q, [2.0, 0.0, 0.0]).bias_force(theta)
         - model.dynamics(q, np.zeros(3)).bias_force(theta))
    assert abs(h[0]) < 1e-12



def test_inertias_have_the_bits_of_dynamics_at_each_state(three_joints):
    """``inertias`` (MuJoCo's position stage alone, ``runs`` states per Batch call, here 3 of
    them so that 7 states take 3 calls) gives each state's M(q) at its theta with the bits of
    ``dynamics(q, v).inertia(theta)`` at any velocity."""
    path, _ = three_joints
    model = NominalModel(path, ["payload", "tool"], runs=3)
    rng = np.random.default_rng(5)
    q, v = rng.uniform(-np.pi, np.pi, (2, 7, 3))
    theta = rng.uniform(0.1, 3.0, (7, 2))
    M = model.inertias(q, theta)
    for i in range(7):
        assert np.array_equal(M[i], model.dynamics(q[i], v[i] * 5).inertia(theta[i]))

GANTRY = """
<mujoco model="gantry">
  <compiler inertiafromgeom="false"/>
  <worldbody>
    <body name="cart">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.1 0.1 0.1"/>
    </body>
    <body name="lift" pos="0 0 0.3">
      <joint name="z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="3" diaginertia="0.1 0.1 0.1"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_simple_bodies_take_their_mass_from_the_model(tmp_path):
    """MuJoCo gives bodies it calls simple (here the cart on two slides) their inertia from
    dof_M0, a constant of the compiled model: the parameter points must refresh it."""
    path = tmp_path / "gantry.xml"
    path.write_text(GANTRY)
    model = NominalModel(path, ["cart"])
    assert mujoco.MjModel.from_xml_string(GANTRY).body_simple[1]
    spec = mujoco.MjSpec.from_string(GANTRY)
    spec.body("cart").mass = 5.0
    fresh = spec.compile()
    d = mujoco.MjData(fresh)
    mujoco.mj_forward(fresh, d)
    M = np.zeros((3, 3))
    mujoco.mj_fullM(fresh, d, M)
    np.testing.assert_allclose(model.dynamics(np.zeros(3), np.zeros(3)).inertia([5.0]), M,
                               rtol=1e-12)


def test_contacts_and_constraints_are_not_computed(tmp_path):
    """Only M and the bias are read: a model whose geoms overlap and whose joint is beyond its
    limit makes no contacts and no constraint rows in the model's own data."""
    path = tmp_path / "arm.xml"
    path.write_text(_arm(joint='type="hinge" axis="0 1 0" range="-0.1 0.1"',
                         world_bodies='<geom type="sphere" size="2"/>').replace(
        '<inertial pos="0.5 0 0"', '<geom type="sphere" size="0.5"/><inertial pos="0.5 0 0"'))
    reference = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(reference)
    d.qpos[:] = 1.0
    mujoco.mj_forward(reference, d)
    assert d.ncon > 0 and d.nefc > 0                    # the file alone would make both
    model = NominalModel(path)
    model.dynamics([1.0], [0.0])
    assert all(d.ncon == 0 and d.nefc == 0 for _, d, *_ in model._sims)


# -- (c) psi of (64): the forward dynamics -----------------------------------------------------

@pytest.mark.parametrize("theta", [1.5, 0.2, 4.0, 1e-3, -0.3])
def test_psi_equals_the_closed_form_forward_dynamics(two_link, theta):
    for q, v, tau in _states(2, 100, seed=5):
        got = two_link.dynamics(q, v).acceleration([theta], tau)
        want = PAPER_ARM.forward(q, v, tau, theta)
        # rounding in tau - C v - G and in M, amplified by M_hat^-1 (|M_hat^-1| ~ 1 / theta)
        M = PAPER_ARM.inertia(q, theta)
        bias = PAPER_ARM.coriolis(q, v, theta) + PAPER_ARM.gravity(q, theta)
        norm = np.linalg.norm
        bound = 1e-14 * norm(np.linalg.inv(M), 2) * (norm(tau) + norm(bias)
                                                      + norm(M, 2) * norm(want))
        assert np.linalg.norm(got - want) <= bound


@pytest.mark.parametrize("theta, singular", [(0.0, True), (1e-13, True), (-1e-13, True),
                                             (1e-11, False), (-1e-11, False)])
def test_singular_inertia_is_refused_where_the_closed_form_refuses_it(two_link, theta, singular):
    q, v, tau = np.array([0.3, 0.4]), np.array([0.5, -0.2]), np.array([1.0, 2.0])
    for refuses in (lambda: two_link.dynamics(q, v).acceleration([theta], tau),
                    lambda: PAPER_ARM.forward(q, v, tau, theta)):
        if singular:
            with pytest.raises(SingularMatrixError):
                refuses()
        else:
            refuses()


def test_solve_rule_is_arm_solve2s_for_2x2():
    """solve's conditioning test is exactly |det| > SINGULAR_RCOND ||M||_F^2 for n = 2."""
    rng = np.random.default_rng(6)
    checked = 0
    for _ in range(400):
        a, d = rng.uniform(0.1, 10, 2)
        ratio = 10.0 ** rng.uniform(-15, -9)                  # |det| / ||M||_F^2 wanted
        if abs(math.log10(ratio / SINGULAR_RCOND)) < 0.05:    # rounding decides at the edge
            continue
        # det = a d - b^2 = ratio (a^2 + 2 b^2 + d^2) solved for b
        b = math.sqrt((a * d - ratio * (a * a + d * d)) / (1 + 2 * ratio))
        M, r = np.array([[a, b], [b, d]]), np.array([1.0, -1.0])
        try:
            want = solve2(a, b, d, *r)
        except SingularMatrixError:
            want = None
        if want is None:
            with pytest.raises(SingularMatrixError):
                solve(M, r)
        else:
            np.testing.assert_allclose(solve(M, r), want, rtol=1e-13 / ratio)
        checked += want is None
    assert 50 < checked < 350            # both sides of the threshold were exercised


def test_solve_refuses_a_non_finite_or_rank_deficient_matrix():
    for M in (np.array([[np.nan, 0.0], [0.0, 1.0]]), np.array([[1.0, np.inf], [np.inf, 1.0]]),
              np.diag([1.0, 1.0, 0.0]), np.ones((4, 4))):
        with pytest.raises(SingularMatrixError):
            solve(M, np.ones(len(M)))
    M = np.diag([1.0, 1e-6, 2.0])                 # condition 2e6: solved
    np.testing.assert_allclose(solve(M, np.ones(3)), [1.0, 1e6, 0.5], rtol=1e-12)


# -- (d) the Christoffel operator -------------------------------------------------------------

@pytest.mark.parametrize("theta", [1.5, -0.4])
def test_christoffel_equals_the_closed_form(two_link, theta):
    for q, v, w in _states(2, 50, seed=7):
        C = christoffel_c(PAPER_ARM, theta, q, v)
        np.testing.assert_allclose(two_link.christoffel(q, v, np.eye(2), [theta]), C,
                                   rtol=1e-12, atol=1e-12 * np.abs(C).max())
        np.testing.assert_allclose(two_link.christoffel(q, v, w, [theta]), C @ w,
                                   rtol=1e-12, atol=1e-12 * np.abs(C @ w).max())
        h = (two_link.dynamics(q, v).bias_force([theta])
             - two_link.dynamics(q, np.zeros(2)).bias_force([theta]))
        np.testing.assert_allclose(two_link.christoffel(q, v, v, [theta]), h,
                                   rtol=1e-12, atol=1e-12 * np.abs(h).max())


def test_christoffel_makes_mdot_minus_2c_skew(three_joints):
    """Property 2 on three joints: Mdot(q) - 2 C(q, v) is skew-symmetric, with Mdot by central
    differences of M along v."""
    _, model = three_joints
    theta = [0.9, 0.4]
    for q, v, _ in _states(3, 20, seed=8):
        eps = 1e-5
        Mdot = (model.dynamics(q + eps * v, v).inertia(theta)
                - model.dynamics(q - eps * v, v).inertia(theta)) / (2 * eps)
        N = Mdot - 2 * model.christoffel(q, v, np.eye(3), theta)
        assert np.abs(N + N.T).max() <= 1e-7 * np.abs(Mdot).max()
        np.testing.assert_allclose(model.christoffel(q, v, v, theta),
                                   model.dynamics(q, v).bias_force(theta)
                                   - model.dynamics(q, 0 * v).bias_force(theta),
                                   rtol=1e-10, atol=1e-12)


# -- (e) the model is its own copy --------------------------------------------------------------

def test_changing_the_plant_does_not_change_the_model(paper_scenario):
    model = NominalModel(paper_scenario.plant.model)
    states = _states(2, 5, seed=9)
    before = [model.dynamics(q, v).terms.copy() for q, v, _ in states]
    plant = MujocoPlant(paper_scenario)
    plant.set_payload_mass(7.0)
    m = plant.model
    m.body_pos[m.body("link2").id] = [3.0, 0.0, 0.0]
    m.dof_armature[:] = 5.0
    m.opt.gravity[:] = [0.0, 0.0, 3.0]
    after = [model.dynamics(q, v).terms for q, v, _ in states]
    for x, y in zip(before, after):
        np.testing.assert_array_equal(x, y)
    assert plant.model.body_mass[plant.model.body("payload").id] == 7.0   # the plant did change


# -- (f) unknown bodies that cannot be identified, models that do not fit ------------------------

def _arm(extra_bodies="", joint='type="hinge" axis="0 1 0"', world_bodies=""):
    return f"""
<mujoco>
  <compiler inertiafromgeom="false"/>
  <worldbody>
    {world_bodies}
    <body name="link">
      <joint name="j" {joint}/>
      <inertial pos="0.5 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
      <body name="payload" pos="1 0 0">
        <inertial pos="0 0 0" mass="1.5" diaginertia="0 0 0"/>
        {extra_bodies}
      </body>
    </body>
  </worldbody>
</mujoco>"""


REFUSED = {
    "not a body": (_arm(), ["payloda"],
                   "unknown body 'payloda' is not a body of the model (its bodies: link, payload)"),
    "fixed to the world": (_arm(world_bodies='<body name="shelf" pos="0 0 1"><inertial pos="0 0 0" '
                                             'mass="2" diaginertia="0 0 0"/></body>'),
                           ["payload", "shelf"],
                           "unknown body 'shelf' is fixed to the world: its mass does not enter "
                           "the dynamics"),
    "the world": (_arm(), ["world"],
                  "unknown body 'world' is fixed to the world: its mass does not enter the "
                  "dynamics"),
    "on the axis": (_arm(extra_bodies='<body name="hub" pos="-1 0 0"><inertial pos="0 0 0" '
                                      'mass="1" diaginertia="0 0 0"/></body>',
                         joint='type="hinge" axis="0 0 1"'),
                    ["payload", "hub"],
                    "unknown body 'hub' does not move any joint's dynamics: its regressor column "
                    "is zero"),
    "one point": (_arm(extra_bodies='<body name="bolt" pos="0 0 0"><inertial pos="0 0 0" '
                                    'mass="0.1" diaginertia="0 0 0"/></body>'),
                  ["payload", "bolt"],
                  "unknown bodies 'payload', 'bolt' cannot be told apart: their regressor columns "
                  "are linearly dependent (e.g. at one point of one rigid group)"),
    # one hinge feels two numbers of what it carries, sum m r^2 and sum m r: three point masses
    # on the link are dependent although no two are
    "three on one hinge": (_arm(extra_bodies="".join(
        f'<body name="p{k}" pos="0.{k} 0 0"><inertial pos="0 0 0" mass="0.1" '
        f'diaginertia="0 0 0"/></body>' for k in range(1, 3))),
        ["p1", "payload", "p2"],
        "unknown bodies 'p1', 'payload', 'p2' cannot be told apart: their regressor columns are "
        "linearly dependent (e.g. at one point of one rigid group)"),
    "listed twice": (_arm(), ["payload", "payload"], "unknown body 'payload' is listed twice"),
    "massless with inertia": (_arm(extra_bodies='<body name="disc" pos="0 0 0"><inertial '
                                                'pos="0 0 0" mass="0" diaginertia="1 1 1"/>'
                                                '</body>'),
                              ["disc"],
                              "unknown body 'disc' has zero mass but an inertia: its inertia "
                              "cannot scale with its mass"),
    "ball joint": (_arm(joint='type="ball"'), ["payload"],
                   "joint 'j' is a ball joint; the controller's model takes hinge and slide "
                   "joints"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_unidentifiable_or_unfit_models_are_refused_in_one_line(tmp_path, case):
    xml, bodies, message = REFUSED[case]
    path = tmp_path / "arm.xml"
    path.write_text(xml)
    with pytest.raises(ScenarioError) as exc:
        NominalModel(path, bodies)
    assert str(exc.value) == f"{path}: {message}"
    assert isinstance(exc.value, ValueError)


def test_distinguishable_bodies_on_one_link_are_accepted(tmp_path):
    """Two point masses at different points of one rigid group, and a link with its inertia
    and a point mass, can be told apart (three point masses on one hinge cannot: above)."""
    path = tmp_path / "arm.xml"
    path.write_text(_arm(extra_bodies='<body name="p1" pos="0.1 0 0"><inertial pos="0 0 0" '
                                      'mass="0.1" diaginertia="0 0 0"/></body>'))
    assert NominalModel(path, ["payload", "p1"]).p == 2
    assert NominalModel(path, ["link", "payload"]).p == 2
    assert NominalModel(path, []).dynamics([0.1], [0.2]).regressor([0.3]).shape == (1, 0)


def test_unloadable_file_is_refused_in_one_line(tmp_path):
    path = tmp_path / "missing.xml"
    with pytest.raises(ScenarioError, match=r"^.*missing\.xml: MuJoCo cannot load .*missing\.xml: "
                                            r"[^\n]*$"):
        NominalModel(path, where=str(path))
