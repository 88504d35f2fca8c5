"""plant.torque_motors: a model as MuJoCo Menagerie ships it (position servos, no sensors) used
as it is. The plant replaces its actuators by torque motors and adds a jointpos sensor per
joint (``plant._torque_motors``, with ``mujoco.MjSpec``).

The independent check is the shipped mjcf/panda/panda.xml, whose torque motors and sensors were
written by hand: the Panda rewritten here in Menagerie's style (its servos: ``general`` with
gainprm/biasprm on joints 1-4, ``position`` with kp/kv on joints 5-7, ctrl and force ranges, a
``home`` keyframe with ctrl, no sensors) and converted must run exactly as the shipped file.
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

import robobs
from robobs.plant import (MujocoPlant, _torque_motors, arm_misfit, compiled_mjcf,
                          torque_motors_note)
from robobs.scenario import ScenarioError

ROOT = Path(__file__).resolve().parent.parent
PANDA = ROOT / "mjcf" / "panda" / "panda.xml"
HOME = [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]

# Menagerie's panda_nohand.xml actuators (kp 4500 / 3500 / 2000, kv a tenth), in its two styles
SERVOS = """  <actuator>
    <general name="actuator1" joint="joint1" biastype="affine" gainprm="4500" biasprm="0 -4500 -450"
        ctrlrange="-2.8973 2.8973" forcerange="-87 87"{extra}/>
    <general name="actuator2" joint="joint2" biastype="affine" gainprm="4500" biasprm="0 -4500 -450"
        ctrlrange="-1.7628 1.7628" forcerange="-87 87"{extra}/>
    <general name="actuator3" joint="joint3" biastype="affine" gainprm="3500" biasprm="0 -3500 -350"
        ctrlrange="-2.8973 2.8973" forcerange="-87 87"{extra}/>
    <general name="actuator4" joint="joint4" biastype="affine" gainprm="3500" biasprm="0 -3500 -350"
        ctrlrange="-3.0718 -0.0698" forcerange="-87 87"{extra}/>
    <position name="actuator5" joint="joint5" kp="2000" kv="200" ctrlrange="-2.8973 2.8973"
        forcerange="-12 12"{extra}/>
    <position name="actuator6" joint="joint6" kp="2000" kv="200" ctrlrange="-0.0175 3.7525"
        forcerange="-12 12"{extra}/>
    <position name="actuator7" joint="joint7" kp="2000" kv="200" ctrlrange="-2.8973 2.8973"
        forcerange="-12 12"{extra}/>
  </actuator>
"""


def menagerie_style(tmp_path: Path, extra: str = "", armature: str | None = None) -> Path:
    """The shipped Panda in Menagerie's style: servos instead of motors, no sensors, the home
    keyframe with servo targets; ``extra``: attributes for every servo; ``armature``: the
    joints' armature instead of 0.1."""
    xml = PANDA.read_text()
    xml = re.sub(r"  <actuator>.*?</actuator>\n", SERVOS.format(extra=extra), xml, flags=re.S)
    xml = re.sub(r"  <sensor>.*?</sensor>\n", "", xml, flags=re.S)
    xml = xml.replace('qpos="0 0 0 -1.57079 0 1.57079 -0.7853"',
                      'qpos="0 0 0 -1.57079 0 1.57079 -0.7853" '
                      'ctrl="0 0 0 -1.57079 0 1.57079 -0.7853"')
    if armature is not None:
        xml = xml.replace('armature="0.1"', f'armature="{armature}"')
    assert "<sensor>" not in xml and "<motor name" not in xml and 'ctrl="0 0 0' in xml
    path = tmp_path / "panda_menagerie.xml"
    path.write_text(xml)
    return path


def load(raw: dict, tmp_path: Path):
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(raw))
    return robobs.load_scenario(path)


def raw(model: Path, duration: float = 1.0, **plant) -> dict:
    return {"name": "panda_servo", "duration": duration, "control_period": 0.01,
            "physics_substeps": 2,
            "plant": {"model": str(model), "payload_mass": 2.0, **plant},
            "controller": {"type": "observer_backstepping", "K": 5, "Gamma": 0.1, "C1": 2,
                           "C2": 2, "d": 1, "qdot_hat0": 0, "theta_hat0": 0.7},
            "reference": {"type": "square", "amplitude": 0.3, "period": 10.0,
                          "filter_pole": 2.0, "offset": HOME, "start": HOME}}


def test_a_servo_model_is_refused_in_one_line_that_names_torque_motors(tmp_path):
    model = menagerie_style(tmp_path)
    with pytest.raises(ScenarioError) as err:
        load(raw(model), tmp_path)
    text = str(err.value)
    assert "\n" not in text
    assert "panda_menagerie.xml: joint 'joint1' has no jointpos sensor" in text
    assert "set plant.torque_motors: true" in text


def test_the_cli_refuses_a_servo_model_with_exit_2_and_one_line(tmp_path, capsys):
    from robobs import cli

    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(raw(menagerie_style(tmp_path))))
    assert cli.main(["run", str(path), "-o", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "set plant.torque_motors: true" in err
    assert not (tmp_path / "x.rrd").exists()


def test_a_misfit_torque_motors_cannot_mend_gets_no_hint(tmp_path):
    model = menagerie_style(tmp_path)
    with pytest.raises(ScenarioError) as err:
        load(raw(model, payload_body="nothing"), tmp_path)
    assert "\n" not in str(err.value)
    assert "set plant.torque_motors" not in str(err.value)      # it would not be enough
    with pytest.raises(ScenarioError, match="no body named 'nothing'"):
        load(raw(model, payload_body="nothing", torque_motors=True), tmp_path)


def test_torque_motors_must_be_a_boolean(tmp_path):
    with pytest.raises(ScenarioError, match=r"plant\.torque_motors: must be true or false"):
        load(raw(PANDA, torque_motors="yes"), tmp_path)


def test_the_conversion_gives_one_torque_motor_and_one_sensor_per_joint(tmp_path):
    model = menagerie_style(tmp_path)
    m = compiled_mjcf(model, "test", torque_motors=True)
    assert arm_misfit(m, "payload") is None
    assert m.nu == m.njnt == 7 and m.nsensor == 7
    assert [m.actuator(a).name for a in range(m.nu)] == [f"joint{j}" for j in range(1, 8)]
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], np.arange(7))
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    assert not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    assert not m.actuator_biasprm.any()
    np.testing.assert_array_equal(m.key_ctrl, 0.0)        # the servo targets are gone
    np.testing.assert_array_equal(m.key_qpos[0], HOME)
    assert torque_motors_note(model) == ("plant: 7 position actuators replaced by torque "
                                         "motors, 7 jointpos sensors added "
                                         "(plant.torque_motors); the servos' force limits "
                                         "(joint1 87, joint2 87, joint3 87, joint4 87, "
                                         "joint5 12, joint6 12, joint7 12 Nm) are dropped"
                                         ": the plant's torque limits are plant.torque_limit")   # SERVOS'


def test_the_converted_panda_runs_exactly_as_the_hand_written_one(tmp_path):
    """The Menagerie-style file with torque_motors against the shipped torque-motor file: the
    same numbers at every step. The controller's model is each plant's MJCF as written: the
    servos do not enter M(q) or the bias, so the NominalModel needs no conversion."""
    model = menagerie_style(tmp_path)
    servo = load(raw(model, torque_motors=True), tmp_path)
    assert servo.controller.model == model            # the file as written, servos and all
    shipped = load(raw(PANDA), tmp_path)
    plant = MujocoPlant(servo)
    assert plant.notes == ((torque_motors_note(model), "INFO"),)
    assert MujocoPlant(shipped).notes == ()
    a, b = robobs.run(servo), robobs.run(shipped)
    assert [e.text for e in a.events if e.step == 0][1:] == [torque_motors_note(model)]
    assert not any("torque motors" in e.text for e in b.events)     # the run's events say so
    assert len(a.time) == 101 and a.signals.keys() == b.signals.keys()
    assert a["truth/q"].shape == (101, 7) and np.ptp(a["truth/q"], axis=0).min() > 0.01
    for path in a.signals:
        np.testing.assert_array_equal(a[path], b[path], err_msg=path)


def test_servo_armature_is_refused_not_dropped(tmp_path):
    """Armature or damping on a servo (MjSpec's actuator fields) is part of the arm's dynamics:
    the conversion refuses it rather than run another arm than the file's."""
    spec = mujoco.MjSpec.from_file(str(menagerie_style(tmp_path)))
    spec.actuators[2].armature = 0.1
    with pytest.raises(ValueError, match="actuator 'actuator3' has armature or damping"):
        _torque_motors(spec, spec.compile())


FLOATING = '<worldbody><body name="ball" pos="0 1 1">{}<geom size="0.05" mass="1"/></body>'


@pytest.mark.parametrize("old, new, message", [
    ('<joint name="elbow"/>', '<joint name="elbow" type="ball" range="0 1"/>',
     "joint 'elbow' is a ball joint"),
    ("<worldbody>", FLOATING.format('<freejoint name="float"/>'), "joint 'float' is a free joint"),
    ("<worldbody>", FLOATING.format("<freejoint/>"), "joint 'joint0' is a free joint"),   # unnamed
])
def test_a_joint_the_plant_cannot_take_is_named_before_the_conversion(tmp_path, old, new,
                                                                      message):
    """A ball or free joint in a model converted by torque_motors is refused as the plant
    refuses it, not by MuJoCo over the jointpos sensor the conversion would add to it, nor for
    the name it lacks."""
    example = ROOT / "examples" / "own_arm"
    for name in ("servo_arm.yaml", "servo_arm.xml"):
        (tmp_path / name).write_text((example / name).read_text())
    xml = tmp_path / "servo_arm.xml"
    text = xml.read_text()
    assert old in text
    xml.write_text(text.replace(old, new, 1))
    with pytest.raises(ScenarioError) as err:
        robobs.load_scenario(tmp_path / "servo_arm.yaml")
    assert str(err.value).endswith(f"plant.model: servo_arm.xml: {message}; the plant takes "
                                   f"hinge and slide joints")


MESH_ARM = """<mujoco model="mesh_arm">
  <compiler angle="radian" autolimits="true" meshdir="assets"/>
  <asset><mesh name="tet" file="tet.obj"/></asset>
  <default><default class="arm"><joint axis="0 1 0" damping="1" armature="0.1"/>
    <general dyntype="none" biastype="affine" ctrlrange="-2.9 2.9" forcerange="-87 87"/>
  </default></default>
  <worldbody>
    <body name="link1">
      <joint name="j1" class="arm"/>
      <geom type="mesh" mesh="tet" mass="1"/>
      <body name="link2" pos="1 0 0">
        <joint name="j2" class="arm"/>
        <geom type="mesh" mesh="tet" mass="1"/>
        <body name="payload" pos="1 0 0">
          <inertial pos="0 0 0" mass="1.5" diaginertia="0 0 0"/></body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general class="arm" name="a1" joint="j1" gainprm="4500" biasprm="0 -4500 -450"/>
    <position name="a2" joint="j2" kp="2000" kv="200" ctrlrange="-1 1"/>
  </actuator>
  <keyframe><key name="home" qpos="0.1 0.2" ctrl="0.1 0.2"/></keyframe>
</mujoco>
"""


def test_a_model_with_meshes_in_its_meshdir_converts_and_runs(tmp_path, monkeypatch):
    """Meshes resolved beside the model file (its meshdir), whatever the working directory;
    the run starts at the home keyframe and completes."""
    (tmp_path / "arm" / "assets").mkdir(parents=True)
    (tmp_path / "arm" / "assets" / "tet.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    model = tmp_path / "arm" / "mesh_arm.xml"
    model.write_text(MESH_ARM)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    m = compiled_mjcf(model, "test", torque_motors=True)
    assert m.nmesh == 1 and arm_misfit(m, "payload") is None
    r = raw(model, torque_motors=True)
    r["reference"] = {"type": "square", "amplitude": 0.3, "period": 10.0, "filter_pole": 2.0}
    s = load(r, tmp_path)
    assert s.plant.q0 == (0.1, 0.2)
    result = robobs.run(s)
    assert result.outcome.value == "completed" and result["truth/q"].shape == (101, 2)
    assert torque_motors_note(model) == ("plant: 2 position actuators replaced by torque "
                                         "motors, 2 jointpos sensors added "
                                         "(plant.torque_motors); the servos' force limits "
                                         "(j1 87 Nm) are dropped: the plant's torque limits "
                                         "are plant.torque_limit")       # a1's, from its default class


def test_existing_jointpos_sensors_are_kept_and_unnamed_joints_refused(tmp_path):
    assert torque_motors_note(PANDA) == ("plant: 7 motor actuators replaced by torque motors, "
                                         "0 jointpos sensors added (plant.torque_motors)")
    m = compiled_mjcf(PANDA, "test", torque_motors=True)
    assert m.nsensor == 7 and arm_misfit(m, "payload") is None
    spec = mujoco.MjSpec.from_string(MESH_ARM.replace(' name="j2"', "").replace(
        'joint="j2"', 'joint="j1"').replace('meshdir="assets"', "").replace(
        '<asset><mesh name="tet" file="tet.obj"/></asset>', "").replace(
        'type="mesh" mesh="tet"', 'type="sphere" size="0.05"'))
    with pytest.raises(ValueError, match="joint 1 has no name"):
        _torque_motors(spec, spec.compile())


def test_the_note_names_each_servos_force_limit_as_a_joint_torque():
    """A servo's force limit, times its gear, is the joint torque it capped: the note names it,
    since the torque motors drop it (a servo without a force limit is not named)."""
    xml = MESH_ARM.replace('meshdir="assets"', "").replace(
        '<asset><mesh name="tet" file="tet.obj"/></asset>', "").replace(
        'type="mesh" mesh="tet"', 'type="sphere" size="0.05"').replace(
        '<position name="a2" joint="j2"', '<position name="a2" joint="j2" gear="2" '
        'forcelimited="true" forcerange="-10 7"')
    spec = mujoco.MjSpec.from_string(xml)
    note = _torque_motors(spec, spec.compile())
    assert note.endswith("; the servos' force limits (j1 87, j2 20 Nm) are dropped"
                         ": the plant's torque limits are plant.torque_limit"), note
    m = spec.compile()
    assert not m.actuator_forcelimited.any()
