"""Any MJCF arm (issue 11): the plant takes n joints and refuses misfits in one line, per-joint
fields take the model's n entries, and the observer-backstepping controller runs on its own
MuJoCo model (``model_controller``), checked against the closed form of eq. (38)."""

import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

import robobs
from robobs.controllers.observer_backstepping import closed_form_batch
from robobs import lockstep
from robobs.plant import MujocoPlant
from robobs.scenario import ScenarioError

from conftest import PAPER, ROOT

SCENARIOS = ROOT / "scenarios"
THREE = ROOT / "mjcf" / "planar_3link" / "planar_3link.xml"
PANDA = ROOT / "mjcf" / "panda" / "panda.xml"
PLANAR = SCENARIOS / "planar_3link.yaml"


def _scenario(tmp_path, raw: dict, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw))
    return path


def _planar_raw(model=THREE) -> dict:
    raw = yaml.safe_load(PLANAR.read_text())
    raw["plant"]["model"] = str(model)
    return raw


# -- the plant ---------------------------------------------------------------------------

@pytest.mark.parametrize("old, new, problem", [
    ('<worldbody>', '<worldbody><body name="ball"><joint name="ball" type="ball"/><inertial '
     'pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>', "joint 'ball' is a ball joint; the "
     "plant takes hinge and slide joints"),
    ('<worldbody>', '<worldbody><body name="float"><freejoint name="float"/><inertial '
     'pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>', "joint 'float' is a free joint"),
    ('<jointpos name="wrist_pos" joint="wrist_joint"/>', '',
     "joint 'wrist_joint' has no jointpos sensor"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>', '',
     "joint 'wrist_joint' has no motor"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',
     '<motor name="wrist" joint="wrist_joint" class="arm" gear="2"/>',
     "actuator 'wrist' has gear 2, the plant needs gear 1"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',     # unnamed: as it is listed
     '<motor joint="wrist_joint" class="arm" gear="2"/>',
     "actuator 'actuator2' has gear 2, the plant needs gear 1"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',
     '<motor name="wrist" joint="wrist_joint" class="arm" ctrllimited="true" ctrlrange="-1 1"/>',
     "actuator 'wrist' has ctrl limits"),
    ('<motor name="wrist" joint="wrist_joint" class="arm"/>',
     '<position name="wrist" joint="wrist_joint" class="arm" kp="10"/>',
     "actuator 'wrist' is not a torque motor"),
    ('<body name="payload"', '<body name="load"',
     "the model has no body named 'payload' (plant.payload_body)"),
])
def test_the_plant_refuses_an_arm_that_does_not_fit_in_one_line(tmp_path, old, new, problem):
    text = THREE.read_text()
    assert old in text
    model = tmp_path / "arm.xml"
    # without the keyframe, whose qpos would not fit a ball or free joint
    model.write_text(text.replace(old, new).replace('<key name="home" qpos="0 0 0"/>', ''))
    path = _scenario(tmp_path, _planar_raw(model))
    p = subprocess.run([sys.executable, "-m", "robobs", "run", str(path), "-o",
                        str(tmp_path / "r.rrd")], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "plant.model: arm.xml: " in lines[0] and problem in lines[0]
    assert not (tmp_path / "r.rrd").exists()


def test_payload_body_names_the_payload_and_its_inertia_scales_with_its_mass(tmp_path):
    model = tmp_path / "arm.xml"
    model.write_text(THREE.read_text().replace('<body name="payload"', '<body name="load"')
                     .replace('mass="1.5" diaginertia="0 0 0"',
                              'mass="1.5" diaginertia="0.03 0.06 0.09"'))
    raw = _planar_raw(model)
    raw["plant"]["payload_body"] = raw["controller"]["payload_body"] = "load"
    raw["plant"]["payload_mass"] = 3.0
    s = robobs.load_scenario(_scenario(tmp_path, raw))
    plant = MujocoPlant(s)
    body = plant.model.body("load").id
    assert plant.payload_mass == 3.0
    np.testing.assert_allclose(plant.model.body_inertia[body], [0.06, 0.12, 0.18], rtol=1e-15)
    plant.set_payload_mass(0.75)
    np.testing.assert_allclose(plant.model.body_inertia[body], [0.015, 0.03, 0.045], rtol=1e-15)


def test_the_plant_measures_and_drives_joints_in_the_model_order_whatever_the_mjcf_order(
        tmp_path):
    """Actuators and sensors listed in another order than the joints: tau[k] still drives
    joint k and y[k] reads it."""
    text = THREE.read_text()
    for block, a, b in (("actuator", '<motor name="shoulder" joint="shoulder_joint" class="arm"/>',
                         '<motor name="wrist" joint="wrist_joint" class="arm"/>'),
                        ("sensor", '<jointpos name="shoulder_pos" joint="shoulder_joint"/>',
                         '<jointpos name="wrist_pos" joint="wrist_joint"/>')):
        text = text.replace(a, "@").replace(b, a).replace("@", b)
    model = tmp_path / "arm.xml"
    model.write_text(text)
    runs = []
    for path in (THREE, model):
        raw = _planar_raw(path)
        raw["duration"] = 1.0
        runs.append(robobs.run(robobs.load_scenario(_scenario(tmp_path, raw, path.name + ".yaml"))))
    for key in ("truth/q", "sensor/q", "control/tau", "observer/theta_hat"):
        np.testing.assert_array_equal(runs[0][key], runs[1][key])


# -- the schema --------------------------------------------------------------------------

def test_per_joint_fields_take_the_models_joint_count(tmp_path):
    s = robobs.load_scenario(PLANAR)
    c = s.controller
    assert c.K == (5.0,) * 3 and c.d == (1.0,) * 6 and c.qdot_hat0 == (1.0,) * 3
    assert s.sensor.noise_std == (0.0,) * 3 and s.plant.joint_damping == (0.0,) * 3
    assert s.reference.offset == (0.0,) * 3 and s.plant.q0 == (0.0,) * 3
    for field, value, n in (("plant.q0", [0, 0], 3), ("controller.d", [1, 1, 1, 1], 6),
                            ("sensor.noise_std", [0.01, 0.01], 3)):
        with pytest.raises(ScenarioError) as e:
            robobs.load_scenario(PLANAR, {field: value})
        assert str(e.value) == (f"{PLANAR}: {field} (from --set): must be a list of {n} numbers "
                                f"for the 3 joints of the model planar_3link.xml, got "
                                f"{len(value)}" + (" (or one number for every joint)" if n == 3
                                                   else " (or one number for all 6)"))


def test_default_q0_is_the_models_home_keyframe(tmp_path):
    raw = _planar_raw(PANDA)
    raw["plant"]["payload_mass"] = 2.0
    raw["reference"]["amplitude"] = 0.1
    s = robobs.load_scenario(_scenario(tmp_path, raw))
    assert s.plant.q0 == (0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853)
    raw["plant"]["q0"] = q0 = [0.2, 0.2, 0.2, -0.2, 0.2, 0.2, 0.2]    # inside every range
    assert robobs.load_scenario(_scenario(tmp_path, raw)).plant.q0 == tuple(q0)


def test_the_closed_form_and_the_baselines_are_refused_on_another_arm(tmp_path):
    raw = _planar_raw()
    raw["controller"]["known"] = {"m1": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81}
    with pytest.raises(ScenarioError, match=r"controller.known: is the two-link arm of eq. "
                                            r"\(38\), the model planar_3link.xml has 3 joints"):
        robobs.load_scenario(_scenario(tmp_path, raw))
    raw = _planar_raw()
    raw["controller"] = {"type": "pd_gravity", "known": {"m1": 1.0, "l1": 1.0, "l2": 1.0,
                                                         "g": 9.81},
                         "Kp": 10, "Kd": 1, "velocity_filter": 50}
    with pytest.raises(ScenarioError, match=r"controller.known: is the two-link arm of eq. "
                                            r"\(38\), the model planar_3link.xml has 3 joints"):
        robobs.load_scenario(_scenario(tmp_path, raw))      # the closed form, not the baseline


def test_an_explicit_model_wins_over_an_inherited_known_and_known_null_removes_it(tmp_path):
    two_link = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
    paper = robobs.load_scenario(PAPER)
    assert paper.controller.model is None and paper.controller.known is not None
    for top, model in (({"model": str(two_link)}, two_link),
                       ({"known": None}, paper.plant.model)):
        path = _scenario(tmp_path, {"base": str(PAPER), "controller": top})
        c = robobs.load_scenario(path).controller
        assert c.known is None and c.model == model
        assert not closed_form_batch(robobs.load_scenario(path).controller, 2)
    # a base's relative controller.model stays relative to the base
    (tmp_path / "sub").mkdir()
    (tmp_path / "arm.xml").write_text(two_link.read_text())
    _scenario(tmp_path / "sub", {"base": str(PAPER), "controller": {"model": "../arm.xml"}},
              "base.yaml")
    top = _scenario(tmp_path, {"base": "sub/base.yaml"}, "top.yaml")
    assert robobs.load_scenario(top).controller.model == (tmp_path / "arm.xml").resolve()


def test_the_closed_form_batch_takes_only_the_two_link_closed_form():
    paper, planar = robobs.load_scenario(PAPER), robobs.load_scenario(PLANAR)
    assert closed_form_batch(paper.controller, 2)
    assert not closed_form_batch(planar.controller, 3)
    assert lockstep.batchable(paper) and lockstep.batchable(planar)   # the model's batch


# -- the controller on its MuJoCo model ----------------------------------------------------

@pytest.mark.parametrize("scenario, overrides", [
    ("paper.yaml", {}),
    ("noise_high_projection.yaml", {"duration": 8.0}),          # theta_bounds, noise
    ("payload_step.yaml", {}),                                  # a payload event
    ("paper.yaml", {"duration": 8.0, "controller.adaptation.sigma": 0.5,
                    "controller.adaptation.dead_zone": 1e-4, "controller.K": [8.0, 3.0],
                    "sensor.noise_std": [1e-3, 2e-3]}),
])
def test_the_mujoco_model_controller_equals_the_closed_form(scenario, overrides):
    """The n-joint vector controller on the two-link MJCF against eq. (38)'s closed form: tau,
    v_hat and theta_hat agree to 1e-9 of each signal's peak at every step (and V of (30))."""
    closed = robobs.load_scenario(SCENARIOS / scenario, overrides)
    model = robobs.load_scenario(SCENARIOS / scenario, {**overrides, "controller.known": None})
    assert closed.controller.model is None and model.controller.model == closed.plant.model
    a, b = robobs.run(closed), robobs.run(model)
    assert a.outcome == b.outcome and len(a.time) == len(b.time) == closed.steps
    for key in ("control/tau", "observer/qdot_hat", "observer/theta_hat", "truth/q",
                "analysis/lyapunov"):
        peak = np.abs(a[key]).max(axis=0)
        assert np.all(np.abs(a[key] - b[key]) <= 1e-9 * peak), key
    assert [e.text for e in a.events] == [e.text for e in b.events]


def test_the_model_controller_holds_its_own_model(tmp_path):
    """Its NominalModel is compiled from controller.model: the plant's payload and options
    never reach it."""
    from robobs.controllers import make_controller

    s = robobs.load_scenario(PLANAR, {"plant.joint_damping": 0.5})
    controller = make_controller(s.controller, s.control_period)
    plant = MujocoPlant(s)
    plant.set_payload_mass(9.0)
    for m, *_ in controller.model._sims:
        assert m is not plant.model and not m.dof_damping.any()
        assert m.body_mass[m.body("payload").id] in (1.0, 2.0)      # BASE_MASS points


def test_planar_3link_converges():
    """scenarios/planar_3link.yaml: theta_hat within 2 % of the 1.5 kg payload over the last
    4 s (it is from 15.2 s on), and the arm tracks its square command."""
    r = robobs.run(robobs.load_scenario(PLANAR))
    assert r.outcome.value == "completed"
    assert r["truth/q"].shape == (2001, 3)
    late = r.time >= 16.0
    theta = r["observer/theta_hat"][late, 0]
    assert np.all(np.abs(theta - 1.5) <= 0.02 * 1.5), theta
    assert abs(theta[-1] - 1.5) < 1e-3
    err = np.abs(r["truth/q"] - r["reference/q"])[late]
    assert err.max() < 0.02            # 0.0095 rad


def test_a_three_link_recording_has_three_columns_and_draws_the_arm(tmp_path):
    from robobs.world import ArmScene

    out = tmp_path / "r.rrd"
    robobs.run(robobs.load_scenario(PLANAR, {"duration": 1.0}), out)
    rec = robobs.read_recording(out)
    for key in ("truth/q", "sensor/q", "control/tau", "control/z2", "observer/qdot_hat"):
        assert rec[key].shape == (101, 3), key
    assert rec["observer/theta_hat"].shape == (101, 1)
    for model in (THREE, PANDA):
        scene = ArmScene(model)
        assert {int(scene.model.jnt_bodyid[j]) for j in range(scene.model.njnt)} <= \
            set(scene.moving)
        q = np.random.default_rng(4).uniform(-3, 3, (50, scene.model.nq))
        pos, quat = scene.poses(q)
        ref_pos, ref_quat = scene._poses_by_mj_kinematics(q)
        np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=1e-13)
        np.testing.assert_allclose(quat, ref_quat, rtol=0, atol=1e-13)


def test_planar_3link_follows_a_payload_step():
    """scenarios/planar_3link_payload_step.yaml: 1.5 -> 2.5 kg at 20 s; theta_hat within 2 % of
    the new payload over the last 5 s, a command switch included (it is from 23 s on, closest
    to the bound after the switch at 30 s: 1.96 %; after the one at 35 s: 1.67 %)."""
    r = robobs.run(robobs.load_scenario(SCENARIOS / "planar_3link_payload_step.yaml"))
    assert r.outcome.value == "completed"
    truth = r["truth/payload_mass"][:, 0]
    assert truth[0] == 1.5 and truth[-1] == 2.5
    late = r.time >= 35.0
    theta = r["observer/theta_hat"][late, 0]
    assert np.all(np.abs(theta - 2.5) <= 0.02 * 2.5)
    assert abs(theta[-1] - 2.5) < 2e-3


PANDA_HOME = [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]


def test_the_panda_runs_with_seven_joints(tmp_path):
    """The seven-joint Panda (its home keyframe as q0) under the paper's gains, a 0.3 rad
    square about home on every joint: theta_hat within 2 % of the unknown 2 kg payload over the
    last 10 s (from 8.9 s on; the feasibility run of the any-arm note found 8.8 s and 1.9989 kg);
    a recording has seven columns per joint signal."""
    raw = {"name": "panda", "duration": 20.0, "control_period": 0.01, "physics_substeps": 2,
           "plant": {"model": str(PANDA), "payload_mass": 2.0},
           "controller": {"type": "observer_backstepping", "K": 5, "Gamma": 0.1, "C1": 2,
                          "C2": 2, "d": 1, "qdot_hat0": 0, "theta_hat0": 0.7},
           "reference": {"type": "square", "amplitude": 0.3, "period": 10.0,
                         "filter_pole": 2.0, "offset": PANDA_HOME, "start": PANDA_HOME}}
    s = robobs.load_scenario(_scenario(tmp_path, raw))
    assert s.plant.q0 == tuple(PANDA_HOME)
    r = robobs.run(s)
    assert r.outcome.value == "completed" and r["control/tau"].shape == (2001, 7)
    theta = r["observer/theta_hat"][r.time >= 10.0, 0]
    assert np.all(np.abs(theta - 2.0) <= 0.02 * 2.0)
    assert abs(theta[-1] - 2.0) < 2e-3
    out = tmp_path / "panda.rrd"
    robobs.run(robobs.load_scenario(_scenario(tmp_path, raw), {"duration": 1.0}), out)
    assert robobs.read_recording(out)["truth/q"].shape == (101, 7)


def test_the_scene_draws_boxes_cylinders_and_ellipsoids(tmp_path):
    import rerun as rr
    from robobs.world import ArmScene

    model = tmp_path / "shapes.xml"
    model.write_text("""<mujoco><worldbody><body name="a">
      <joint type="hinge" axis="0 1 0"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <geom type="box" size="0.1 0.2 0.3" pos="1 0 0" quat="0 1 0 0"/>
      <geom type="cylinder" size="0.05 0.4" pos="0 1 0"/>
      <geom type="ellipsoid" size="0.1 0.2 0.3" pos="0 0 1"/>
      <body name="payload" pos="1 0 0"><geom type="sphere" size="0.05"/></body>
    </body></worldbody></mujoco>""")
    scene = ArmScene(model)
    box, cylinder, ellipsoid = (scene._shape(g, None) for g in range(3))
    assert isinstance(box, rr.Boxes3D) and isinstance(cylinder, rr.Cylinders3D)
    assert isinstance(ellipsoid, rr.Ellipsoids3D)
    np.testing.assert_allclose(box.half_sizes.as_arrow_array().to_pylist(), [[0.1, 0.2, 0.3]],
                               rtol=1e-6)
    np.testing.assert_allclose(box.centers.as_arrow_array().to_pylist(), [[1, 0, 0]])
    np.testing.assert_allclose(cylinder.lengths.as_arrow_array().to_pylist(), [0.8], rtol=1e-6)
    np.testing.assert_allclose(cylinder.radii.as_arrow_array().to_pylist(), [0.05], rtol=1e-6)
    np.testing.assert_allclose(ellipsoid.half_sizes.as_arrow_array().to_pylist(),
                               [[0.1, 0.2, 0.3]], rtol=1e-6)


def test_the_plot_has_a_row_per_joint(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib.figure

    from robobs.plot import plot_run

    out = tmp_path / "r.rrd"
    robobs.run(robobs.load_scenario(PLANAR, {"duration": 0.5}), out)
    figures = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda self, path, **kw: (figures.append(self), open(path, "wb").close()))
    plot_run(robobs.read_recording(out), tmp_path / "r.png")
    axes = figures[0].axes
    names = [t.get_text() for ax in axes for t in ax.texts]
    assert names == ["link 1 (shoulder_joint)", "link 2 (elbow_joint)",
                     "link 3 (wrist_joint)"] and len(axes) == 3 * 4 + 1
    assert {ax.get_subplotspec().rowspan.start for ax in axes} == {0, 1, 2, 3}


def test_a_controller_model_that_does_not_match_the_plant_is_refused_in_one_line(tmp_path):
    two_link = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
    with pytest.raises(ScenarioError) as e:
        robobs.load_scenario(PLANAR, {"controller.model": str(two_link)})
    assert str(e.value) == (f"{PLANAR}: controller.model (from --set): two_link_arm.xml has 2 "
                            f"joints, the plant model planar_3link.xml has 3")
    with pytest.raises(ScenarioError, match=r"controller.payload_body \(from --set\): the "
                                            r"controller's model planar_3link.xml has no body "
                                            r"named 'load'$"):
        robobs.load_scenario(PLANAR, {"controller.payload_body": "load"})
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    with pytest.raises(ScenarioError, match=r"controller.model: MuJoCo cannot load .*bad.xml: "
                                            r"XML parse error"):
        robobs.load_scenario(PLANAR, {"controller.model": str(bad)})


SHAPES = """<mujoco>
  <asset>
    <mesh name="tetra" vertex="0 0 0  0.3 0 0  0 0.2 0  0 0 0.1"/>
    <material name="red" rgba="0.8 0.2 0 1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" rgba="0 1 0 1"/>
    <body name="base" pos="0 0 -1">
      <geom name="plate" type="plane" size="0.3 0.4 0.1" rgba="1 0.4 0 1"/>
    </body>
    <body name="a">
      <joint type="hinge" axis="0 1 0"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <geom name="box" type="box" size="0.1 0.2 0.3" pos="1 0 0" rgba="0.2 0.4 0.6 1"/>
      <geom name="capsule" type="capsule" size="0.05 0.4" material="red"/>
      <geom name="cylinder" type="cylinder" size="0.06 0.5" pos="0 1 0" material="red"
            rgba="0.4 0.6 0.8 1"/>
      <geom name="ellipsoid" type="ellipsoid" size="0.1 0.2 0.3" pos="0 0 1" rgba="1 1 0 0.6"/>
      <geom name="sphere" type="sphere" size="0.07" pos="0 0 2" rgba="0 1 1 1"/>
      <geom name="mesh" type="mesh" mesh="tetra" pos="0.5 0.5 0" quat="0.9 0.3 0.2 0.1"
            rgba="0.6 0 0.6 1"/>
      <body name="payload" pos="1 0 0">
        <geom name="mass" type="sphere" size="0.05" rgba="0.8 0.4 0.2 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def _static_geoms(path):
    """{entity: {column: value}} of the recording's static geometry below world/arm and
    world/ghost (colours as 0-255 r, g, b, a)."""
    import rerun as rr

    out = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if ":" in n and not n.startswith("Transform3D")]
        if not chunk.entity_path.startswith(("/world/arm/", "/world/ghost/")) or not names:
            continue
        if "step" in batch.schema.names:
            continue                                    # the payload, logged per step
        row = {n: batch.column(n).to_pylist()[-1] for n in names}
        for n in names:
            if n.endswith((":colors", ":albedo_factor")):
                packed = np.ravel(row[n])[0]
                row[n] = [(int(packed) >> s) & 255 for s in (24, 16, 8, 0)]
        out[chunk.entity_path] = row
    return out


def test_the_scene_draws_every_geom_type_in_its_mjcf_colour(tmp_path):
    """One archetype per geom of the right kind, size and MJCF colour (a material's when the
    geom has no rgba of its own), for the arm and, faint, its ghost; the tetrahedron's
    vertices are the MJCF's, placed by the geom's pos and quat (scipy's rotation)."""
    import rerun as rr
    from scipy.spatial.transform import Rotation

    from robobs.world import _GHOST_RGBA, ArmScene

    model = tmp_path / "shapes.xml"
    model.write_text(SHAPES)
    out = tmp_path / "s.rrd"
    rec = rr.RecordingStream("test")
    rec.save(out)
    ArmScene(model).log_static(rec)
    rec.flush()
    del rec
    geoms = _static_geoms(out)
    arm = {k[len("/world/arm/"):]: v for k, v in geoms.items() if k.startswith("/world/arm/")}
    ghost = {k[len("/world/ghost/"):]: v for k, v in geoms.items()
             if k.startswith("/world/ghost/")}
    # the world body's floor is not drawn; the arm's payload is drawn per step, at its mass
    assert set(arm) == {"base/plate", "a/box", "a/capsule", "a/cylinder", "a/ellipsoid",
                        "a/sphere", "a/mesh"}
    assert set(ghost) == set(arm) | {"a/payload/mass"}
    kinds = {"base/plate": "Boxes3D", "a/box": "Boxes3D", "a/capsule": "Capsules3D",
             "a/cylinder": "Cylinders3D", "a/ellipsoid": "Ellipsoids3D",
             "a/sphere": "Ellipsoids3D", "a/mesh": "Mesh3D"}
    colours = {"base/plate": [255, 102, 0, 255], "a/box": [51, 102, 153, 255],
               "a/capsule": [204, 51, 0, 255], "a/cylinder": [102, 153, 204, 255],
               "a/ellipsoid": [255, 255, 0, 153], "a/sphere": [0, 255, 255, 255],
               "a/mesh": [153, 0, 153, 255]}
    for name, kind in kinds.items():
        assert {n.split(":")[0] for n in arm[name]} == {kind}, name
        colour = "Mesh3D:albedo_factor" if kind == "Mesh3D" else f"{kind}:colors"
        assert arm[name][colour] == colours[name], name
        assert ghost[name][colour] == _GHOST_RGBA, name
    sizes = {("base/plate", "Boxes3D:half_sizes"): [[0.3, 0.4, 0]],
             ("a/box", "Boxes3D:half_sizes"): [[0.1, 0.2, 0.3]],
             ("a/capsule", "Capsules3D:radii"): [0.05],
             ("a/capsule", "Capsules3D:lengths"): [0.8],
             ("a/cylinder", "Cylinders3D:radii"): [0.06],
             ("a/cylinder", "Cylinders3D:lengths"): [1.0],
             ("a/ellipsoid", "Ellipsoids3D:half_sizes"): [[0.1, 0.2, 0.3]],
             ("a/sphere", "Ellipsoids3D:half_sizes"): [[0.07] * 3]}
    for (name, column), size in sizes.items():
        np.testing.assert_allclose(arm[name][column], size, rtol=1e-6, err_msg=name)
    tetra = np.array([[0, 0, 0], [0.3, 0, 0], [0, 0.2, 0], [0, 0, 0.1]])
    quat = np.array([0.9, 0.3, 0.2, 0.1])
    expected = Rotation.from_quat(quat[[1, 2, 3, 0]]).apply(tetra) + [0.5, 0.5, 0]
    vertices = np.array(arm["a/mesh"]["Mesh3D:vertex_positions"])
    assert len(vertices) == 4
    np.testing.assert_allclose(vertices[np.lexsort(vertices.T)],
                               expected[np.lexsort(expected.T)], atol=1e-6)
    triangles = np.array(arm["a/mesh"]["Mesh3D:triangle_indices"])
    assert triangles.shape == (4, 3) and set(np.ravel(triangles)) == {0, 1, 2, 3}


def test_a_payload_fixed_to_the_world_is_the_plants_misfit(tmp_path):
    """A payload body welded to the world is refused as plant.payload_body's (its mass does
    not enter the dynamics), in one line naming the scenario, before the controller's model
    is compiled."""
    panda = ROOT / "scenarios" / "panda.yaml"
    p = subprocess.run([sys.executable, "-m", "robobs", "run", str(panda), "--set",
                        "plant.payload_body=link0", "-o", str(tmp_path / "r.rrd")],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2
    assert p.stderr == (f"robobs: error: {panda}: plant.model: panda.xml: body 'link0' "
                        f"(plant.payload_body) is fixed to the world: its mass does not "
                        f"enter the dynamics\n")


# -- docs/arms.md, "Bring your own arm" ----------------------------------------------------

OWN = ROOT / "examples" / "own_arm" / "servo_arm.yaml"


def test_the_bring_your_own_arm_walkthrough_holds(tmp_path):
    """The numbers docs/arms.md quotes for examples/own_arm: a Menagerie-style model (servos,
    no sensors, implicitfast) runs with torque_motors and converges despite its unmodelled
    damping; check fails (11) and (37) at K = 5, needs K > 34.9 for (37), and at K = 40 the
    discrete step gain of (22) is 18.5 and the run diverges after 4 steps."""
    from robobs import metrics, stability

    s = robobs.load_scenario(OWN)
    assert s.plant.q0 == (0.3, 0.6) and s.plant.torque_motors
    r = robobs.run(s)
    assert r.outcome.value == "completed"
    theta, true = r["observer/theta_hat"][:, 0], r["truth/payload_mass"][:, 0]
    assert abs(theta[-1] - 1.0) < 1e-4
    assert round(metrics.settle_time(r.time, theta, true), 1) == 10.8
    assert "the servos' force limits (shoulder 80, elbow 40 Nm) are dropped" in r.events[1].text
    checks = {c.name: c for c in stability.evaluate(s)}
    sig, rhs = (float(x) for x in checks["(11) sigma > C_M omega_max"].value.split(" vs "))
    assert (round(sig, 3), round(rhs, 3)) == (0.219, 0.526)
    assert checks["(11) sigma > C_M omega_max"].holds is False
    assert checks["K = k I needed for (37)"].value == "k > 34.91 1/s"
    stiff = {c.name: c
             for c in stability.evaluate(robobs.load_scenario(OWN, {"controller.K": 40}))}
    assert stiff["(11) sigma > C_M omega_max"].holds and stiff["(37) at t = 0"].holds
    assert stiff["Delta (C2 + D2) < 1"].value == "[18.51, 18.51]"
    assert stiff["Delta (C2 + D2) < 1"].holds is False
    assert not any(stiff[k].holds for k in ("B_e radius, Theorem 1", "B_e radius, closed loop",
                                            "(2) in a run"))
    diverged = robobs.run(robobs.load_scenario(OWN, {"controller.K": 40}))
    assert diverged.outcome.value == "diverged" and len(diverged.time) == 4
    p = subprocess.run([sys.executable, "-m", "robobs", "check", str(OWN)], capture_output=True,
                       text=True, cwd=tmp_path)
    assert p.returncode == 1, p.stderr


def test_a_q0_outside_a_joints_range_is_refused_in_one_line(tmp_path):
    """The plant's joint limits act on q from the start: a q0 outside a limited joint's MJCF
    range is refused (a Panda at q4 = 0, a slide past its end); an unlimited joint takes any."""
    with pytest.raises(ScenarioError, match=r"panda.yaml: plant.q0 \(from --set\): 0 for joint "
                                            r"joint4 is outside its range \[-3.0718, -0.0698\] "
                                            r"in panda.xml$"):
        robobs.load_scenario(SCENARIOS / "panda.yaml", {"plant.q0": [0, 0, 0, 0, 0, 1.57, 0]})
    robobs.load_scenario(OWN, {"plant.q0": [3.0, -3.0]})            # on the range's ends
    robobs.load_scenario(PLANAR, {"plant.q0": [10.0, -10.0, 4.0]})   # unlimited hinges
    with pytest.raises(ScenarioError, match=r"3.01 for joint shoulder is outside its range "
                                            r"\[-3, 3\] in servo_arm.xml$"):
        robobs.load_scenario(OWN, {"plant.q0": [3.01, 0.0]})


def test_a_home_keyframe_outside_a_range_is_named_as_the_keyframe(tmp_path):
    """q0 not given: the model's home keyframe is the q0 checked, and the message says so (the
    user never wrote a q0); without a keyframe, the default zeros."""
    xml = tmp_path / "servo_arm.xml"
    text = (OWN.parent / "servo_arm.xml").read_text()
    assert '<key name="home" qpos="' in text
    xml.write_text(re.sub(r'<key name="home" qpos="[^"]*"', '<key name="home" qpos="3.5 0"',
                          text))
    raw = yaml.safe_load(OWN.read_text())
    raw["plant"]["model"] = str(xml)
    raw["plant"].pop("q0", None)
    with pytest.raises(ScenarioError, match=r"plant.q0: 3.5 \(the model's home keyframe\) for "
                                            r"joint shoulder is outside its range"):
        robobs.load_scenario(_scenario(tmp_path, raw))
    xml.write_text(re.sub(r'<key name="home"[^/]*/>', '', text))
    narrow = xml.read_text().replace('range="-3 3"', 'range="0.5 3"')
    xml.write_text(narrow)
    with pytest.raises(ScenarioError, match=r"plant.q0: 0 \(the default\) for joint shoulder"):
        robobs.load_scenario(_scenario(tmp_path, raw))


def test_check_names_what_acts_in_the_plant_that_it_does_not_evaluate(capsys):
    """The proof assumes a plant with nothing the controller's model lacks: ``check`` names
    what the plant has besides (the plant's start warnings, the MJCF's ranges and contacts,
    the scenario's damping, friction and torque limits), and nothing for the paper's arm."""
    from robobs.cli import main

    main(["check", str(ROOT / "scenarios" / "paper.yaml")])
    assert "not checked:" not in capsys.readouterr().out
    main(["check", str(OWN)])
    assert [x for x in capsys.readouterr().out.splitlines() if "not checked:" in x] == [
        "  not checked: the MJCF's joint damping (shoulder 0.1, elbow 0.1) acts in the plant, "
        "unknown to the controller's model (MuJoCo's bias holds no passive forces)",
        "  not checked: the MJCF's joint ranges act in the plant (a run says when a joint "
        "reaches one)",
        "  not checked: plant.torque_limit = [80.0, 40.0]"]
    for name, line in (("payload_step", "2 payload changes (events): the proof takes the "
                                        "unknown mass constant (the bounds above are the "
                                        "heaviest's)"),
                       ("quantization", "the sensor's quantization (sensor)"),
                       ("noise_high", "the sensor's noise (sensor)")):
        main(["check", str(ROOT / "scenarios" / f"{name}.yaml")])
        assert [x for x in capsys.readouterr().out.splitlines() if "not checked:" in x] == [
            f"  not checked: {line}"], name
    main(["check", str(ROOT / "scenarios" / "planar_3link.yaml"), "--set", "controller.K=60",
          "--set", "sensor.bias=0.001", "--set", "sensor.dropout_probability=0.1"])
    out = capsys.readouterr().out
    assert "  not checked: the sensor's bias, dropouts (sensor)\n" in out
    main(["check", str(ROOT / "scenarios" / "friction.yaml")])
    assert [x for x in capsys.readouterr().out.splitlines() if "not checked:" in x] == [
        "  not checked: plant.joint_damping = [0.2, 0.2]",
        "  not checked: plant.joint_friction = [0.5, 0.5]"]


def test_a_slide_joint_is_given_in_metres_and_newtons(tmp_path, capsys):
    """The planar arm with its wrist a slide: robobs run's summary, inspect and the plot give
    the wrist's tracking error in m and its force in N, the hinges' in rad and Nm; an arm of
    hinges prints as before (one unit after the list)."""
    from robobs.cli import main

    xml = (ROOT / "mjcf" / "planar_3link" / "planar_3link.xml").read_text().replace(
        '<joint name="wrist_joint"/>', '<joint name="wrist_joint" type="slide" axis="1 0 0" '
        'range="-0.5 0.5"/>')
    assert 'type="slide"' in xml
    (tmp_path / "slide.xml").write_text(xml)
    out = tmp_path / "s.rrd"
    assert main(["run", str(PLANAR), "--set", f"plant.model={tmp_path / 'slide.xml'}",
                 "--set", "duration=1.0", "--set", "reference.amplitude=[0.2,0.2,0.05]",
                 "--after", "0.5", "-o", str(out)]) in (0, 1)
    printed = capsys.readouterr().out
    assert re.search(r"RMS tracking error after 0.5 s: \[\S+ rad, \S+ rad, \S+ m\]",
                     printed), printed
    assert re.search(r"peak \|tau\|: \[\S+ Nm, \S+ Nm, \S+ N\] at t", printed), printed
    data = robobs.read_recording(out)
    assert data.joint_units == ["rad", "rad", "m"]
    assert data.joint_names == ["shoulder_joint", "elbow_joint", "wrist_joint"]
    assert main(["inspect", str(out)]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"peak \|tau\|: \[\S+ Nm, \S+ Nm, \S+ N\] at t", printed), printed
    assert re.search(r"RMS velocity-estimate error \(t >= 2 s\): \[\S+ rad/s, \S+ rad/s, "
                     r"\S+ m/s\]", printed), printed
    pytest.importorskip("matplotlib")
    from robobs import plot
    fig = plot.figure([data])
    assert [ax.get_ylabel() for ax in fig.axes[8:12]] == ["q (m)", "q - q_d (m)",
                                                          "qdot (m/s)", "tau (N)"]
    assert fig.axes[0].get_ylabel() == "q (rad)" and fig.axes[3].get_ylabel() == "tau (Nm)"
    main(["run", str(PLANAR), "--set", "duration=0.5", "-o", str(tmp_path / "h.rrd")])
    assert re.search(r"peak \|tau\|: \[\S+, \S+, \S+\] Nm at t", capsys.readouterr().out)
    # compare gives each recording its own units; an overlay of the two arms (their joints
    # named alike) gives the wrist's row both units, the hinges' rad
    assert main(["compare", str(out), str(tmp_path / "h.rrd")]) in (0, 1)
    lines = capsys.readouterr().out.splitlines()
    at = lines.index("  peak |tau|:")
    assert re.fullmatch(r"    A \[\S+ Nm, \S+ Nm, \S+ N\] at t = .*", lines[at + 1])
    assert re.fullmatch(r"    B \[\S+, \S+, \S+\] Nm at t = .*", lines[at + 2])
    both = plot.figure([data, robobs.read_recording(tmp_path / "h.rrd")])
    assert [ax.get_ylabel() for ax in both.axes[8:12]] == [
        "q (rad or m)", "q - q_d (rad or m)", "qdot (rad/s or m/s)", "tau (Nm or N)"]
    assert both.axes[0].get_ylabel() == "q (rad)"
    assert [t.get_text() for t in both.axes[0].texts] == ["link 1 (shoulder_joint)"]
    # a slide's force limit: its saturation is said in N
    limited = robobs.run(robobs.load_scenario(PLANAR, {
        "plant.model": str(tmp_path / "slide.xml"), "duration": 0.3,
        "plant.torque_limit": [500.0, 500.0, 1.0]}))
    assert any(re.fullmatch(r"wrist_joint torque saturated at -?1 N \(commanded .*\)", e.text)
               for e in limited.events), limited.events
