"""The true plant: the MJCF arm advanced by MuJoCo under a zero-order-hold torque.

The plant hands out two things, deliberately apart:

* ``measure()``: the joint positions read through the model's ``jointpos`` sensors, the only
  signal that leaves the plant towards the controller (through ``sensor.PositionSensor``);
* ``truth()``: the true position, velocity and payload mass, for the recording and the metrics
  only. The runner never hands it to a controller.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Optional

import mujoco
import numpy as np

from .arm import FEW, clip
from .error_control import StepDoubling
from .schema import JOINTS, ScenarioError, Vector, setting

if TYPE_CHECKING:
    from .scenario import Scenario


@dataclass(frozen=True)
class Plant:
    """The true plant: an MJCF model run by MuJoCo."""

    model: Path = setting("path, relative to the scenario file: an MJCF arm of n hinge or slide "
                         "joints, each with one gear-1 unlimited motor and one jointpos sensor")
    payload_mass: float = setting("kg, true tip mass m2 = theta (unknown to the controller)",
                                 check="positive")
    q0: Vector = setting("rad, initial joint angles; default: the model's home keyframe if it "
                        "has one, else zeros", length=JOINTS, default=(0.0, 0.0))
    qdot0: Vector = setting("rad/s, initial joint velocities", length=JOINTS, default=(0.0, 0.0))
    integrator: Optional[Literal["Euler", "RK4", "implicit", "implicitfast", "discrete"]] = setting(
        "MuJoCo integrator; default: the one in the MJCF <option>", default=None)
    torque_limit: Optional[Vector] = setting(
        "Nm per joint, |applied torque| limit (MuJoCo actuator force range); none: unlimited",
        check="positive", length=JOINTS, default=None)
    joint_damping: Vector = setting("N m s/rad per joint, viscous friction the controller does "
                                   "not know, added to the MJCF's own", check="nonnegative",
                                   length=JOINTS, default=(0.0, 0.0))
    joint_friction: Vector = setting("N m per joint, Coulomb friction (MuJoCo frictionloss) the "
                                    "controller does not know, added to the MJCF's own",
                                    check="nonnegative", length=JOINTS, default=(0.0, 0.0))
    link_inertia: Vector = setting("kg m^2 per link about its joint axis, beyond the point "
                                  "masses of eq. (38); the controller does not know it",
                                  check="nonnegative", length=JOINTS, default=(0.0, 0.0))
    tolerance: float = setting("rad, for physics_substeps: auto: the bound on the estimated "
                              "error one control period adds (the larger of the position error "
                              "and the velocity error times the control period); see "
                              "robobs.error_control", check="positive", default=1e-14)
    payload_body: str = setting("the model's body whose mass is payload_mass (its inertia "
                               "scales with its mass)", default="payload")
    torque_motors: bool = setting("replace the model's actuators by torque motors (gear 1, no "
                                 "ctrl limits, one per joint) and add a jointpos sensor to "
                                 "each joint without one: a model as MuJoCo Menagerie ships it "
                                 "(position servos, no sensors) used as it is", default=False)
    actuation_delay_steps: int = setting("control periods: the torque computed at step i is "
                                         "applied from step i + k (computation and bus "
                                         "latency); zero torque over the first k periods, as a "
                                         "drive that has received no command yet",
                                         check="nonnegative", default=0)


@dataclass(frozen=True)
class PayloadEvent:
    """A change of the true payload, unknown to the controller."""

    time: float = setting("s, applied at the first control step with t >= time",
                         check="nonnegative")
    payload_mass: float = setting("kg, the new true payload", check="positive")


#: MuJoCo warnings that mean the state is no longer trustworthy. On a bad qpos, qvel or qacc
#: MuJoCo resets the data and only raises the counter; the plant turns that into an error.
_FATAL_WARNINGS = {
    mujoco.mjtWarning.mjWARN_BADQPOS: "MuJoCo found a bad qpos and reset the state",
    mujoco.mjtWarning.mjWARN_BADQVEL: "MuJoCo found a bad qvel and reset the state",
    mujoco.mjtWarning.mjWARN_BADQACC: "MuJoCo found a bad qacc and reset the state",
    mujoco.mjtWarning.mjWARN_BADCTRL: "MuJoCo rejected a bad control",
}

_INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE,
}


@contextlib.contextmanager
def captured_warnings():
    """Collect MuJoCo's warning texts instead of letting it print them and write
    MUJOCO_LOG.TXT into the working directory; the previous handler comes back after."""
    previous = mujoco.get_mju_user_warning()
    messages: list[str] = []
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def _file_key(path) -> tuple[str, int, int]:
    path = str(path)
    try:
        st = os.stat(path)
    except OSError:
        return path, -1, -1             # MuJoCo reports it
    return path, st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=8)
def _compiled(path: str, mtime_ns: int, size: int,
              torque_motors: bool = False) -> tuple[mujoco.MjModel, str]:
    """The MJCF compiled once per process (and again if the file changes; files it includes
    are not watched), with ``torque_motors`` converted (``_torque_motors``); plants copy it.
    (model, what the conversion did: "" without it)."""
    if not torque_motors:
        return mujoco.MjModel.from_xml_path(path), ""
    spec = mujoco.MjSpec.from_file(path)
    note = _torque_motors(spec, spec.compile())
    return spec.compile(), note


class Misfit(ValueError):
    """A model MuJoCo loads but ``plant.torque_motors`` cannot convert (its own words)."""


def _torque_motors(spec: mujoco.MjSpec, m: mujoco.MjModel) -> str:
    """``plant.torque_motors``: a model as MuJoCo Menagerie ships it (position servos, no
    sensors) made one the plant takes, in ``spec`` (``m``: it compiled as it was). Every
    actuator is deleted and each joint gets one torque motor named after it (gear 1, no ctrl
    or force limits: ``plant.torque_limit`` saturates); an actuator with armature or damping
    is refused (they are the arm's dynamics, which the motors must not change); a joint without
    a ``jointpos`` sensor gets one (``NAME_pos``). Keyframe controls (servo targets) are
    cleared. Returns the sentence the run's events carry, which names the force limits
    dropped."""
    misfit = _joint_kinds(m)             # before sensors are made for joints that take none
    if misfit is not None:
        raise Misfit(misfit)
    names = [m.joint(j).name for j in range(m.njnt)]
    if not all(names):
        j = names.index("")
        raise Misfit(f"joint {j} has no name; plant.torque_motors names each motor after its "
                     f"joint")
    kinds: dict[str, int] = {}
    for a, act in enumerate(spec.actuators):
        if act.armature or np.any(act.damping):
            raise Misfit(f"actuator '{actuator_name(m, a)}' has armature or damping, which "
                         f"plant.torque_motors would drop: put them on its joint")
        kind = _actuator_kind(m, a)
        kinds[kind] = kinds.get(kind, 0) + 1
    # the servos' force limits as joint torques (|gear| x the force range): dropped, said so
    limits = {names[m.actuator_trnid[a, 0]]: float(abs(m.actuator_gear[a, 0])
                                                   * np.abs(m.actuator_forcerange[a]).max())
              for a in range(m.nu) if m.actuator_forcelimited[a]
              and m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
    for act in list(spec.actuators):
        spec.delete(act)
    for name in names:
        motor = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor.set_to_motor()
        motor.gear = [1, 0, 0, 0, 0, 0]
        motor.ctrllimited = motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    sensed = {int(m.sensor_objid[k]) for k in range(m.nsensor)
              if m.sensor_type[k] == mujoco.mjtSensor.mjSENS_JOINTPOS}
    added = [name for j, name in enumerate(names) if j not in sensed]
    for name in added:
        spec.add_sensor(name=f"{name}_pos", type=mujoco.mjtSensor.mjSENS_JOINTPOS,
                        objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=name)
    for key in spec.keys:
        key.ctrl = []
    replaced = ", ".join(f"{c} {k} actuator{'s' * (c != 1)}" for k, c in kinds.items()) \
        or "no actuators"
    dropped = "" if not limits else (
        f"; the servos' force limits ({', '.join(f'{j} {x:g}' for j, x in limits.items())} "
        f"Nm) are dropped: the plant's torque limits are plant.torque_limit")
    return (f"plant: {replaced} replaced by torque motors, {len(added)} jointpos "
            f"sensor{'s' * (len(added) != 1)} added (plant.torque_motors){dropped}")


def _actuator_kind(m: mujoco.MjModel, a: int) -> str:
    """What actuator ``a`` of ``m`` is, in a word: motor, position, velocity or general."""
    fixed = m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
    dyn = m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
    if fixed and dyn and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE:
        return "motor"
    if fixed and dyn and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE:
        kp, kv = -m.actuator_biasprm[a, 1], -m.actuator_biasprm[a, 2]
        if kp > 0 and m.actuator_biasprm[a, 0] == 0:
            return "position"
        if kp == 0 and kv > 0 and m.actuator_biasprm[a, 0] == 0:
            return "velocity"
    return "general"


def _load(path, where: str, torque_motors: bool, key=None) -> tuple[mujoco.MjModel, str]:
    try:
        return _compiled(*(key or _file_key(path)), torque_motors)
    except Misfit as exc:
        raise ScenarioError(f"{where}: {os.path.basename(path)}: {exc}") from None
    except ValueError as exc:   # MuJoCo's lines joined: its first may be only a heading
        lines = [x.strip() for x in str(exc).splitlines() if x.strip()] or ["invalid MJCF"]
        text = " ".join(x if x.endswith(":") else x + ";" for x in lines).rstrip(";")
        raise ScenarioError(f"{where}: MuJoCo cannot load {path}: "
                            f"{text[:300] + '...' if len(text) > 300 else text}") from None


def compiled_mjcf(path, where: str, torque_motors: bool = False) -> mujoco.MjModel:
    """The compiled MJCF at ``path`` (shared: copy it before changing it), converted by
    ``plant.torque_motors`` if asked (``_torque_motors``); ``ScenarioError`` in one line,
    prefixed by ``where``, if MuJoCo cannot load it (or convert it)."""
    return _load(path, where, torque_motors)[0]


def torque_motors_note(path) -> str:
    """What ``plant.torque_motors`` did to the model at ``path`` (for the run's events)."""
    return _load(path, str(path), True)[1]


def arm_model(path, payload_body: str, where: str, torque_motors: bool = False) -> mujoco.MjModel:
    """``compiled_mjcf``, checked to be an arm the plant takes (``arm_misfit``). A misfit that
    ``torque_motors`` would mend says so."""
    key = _file_key(path)           # once: the model checked is the model returned
    m = _load(path, where, torque_motors, key)[0]
    misfit = _compiled_misfit(*key, torque_motors, payload_body)
    if misfit is not None:
        if not torque_motors and _mended(path, payload_body):
            misfit += ("; set plant.torque_motors: true to replace its actuators by torque "
                       "motors and add jointpos sensors")
        raise ScenarioError(f"{where}: {os.path.basename(path)}: {misfit}")
    return m


@functools.lru_cache(maxsize=32)
def _compiled_misfit(path: str, mtime_ns: int, size: int, torque_motors: bool,
                     payload_body: str) -> str | None:
    """``arm_misfit`` of the model ``_compiled`` holds for that file: checked once (a sweep
    builds every run's plant from it)."""
    return arm_misfit(_compiled(path, mtime_ns, size, torque_motors)[0], payload_body)


def _mended(path, payload_body: str) -> bool:
    """Whether ``plant.torque_motors`` would make the model at ``path`` an arm the plant takes."""
    try:
        return arm_misfit(compiled_mjcf(path, "", True), payload_body) is None
    except ScenarioError:
        return False


def joint_name(m: mujoco.MjModel, j) -> str:
    """Joint ``j``'s MJCF name, or ``joint<j>`` for a joint without one."""
    return m.joint(int(j)).name or f"joint{j}"


def actuator_name(m: mujoco.MjModel, a) -> str:
    """Actuator ``a``'s MJCF name, or ``actuator<a>`` for one without."""
    return m.actuator(int(a)).name or f"actuator{a}"


def tendon_name(m: mujoco.MjModel, i) -> str:
    """Tendon ``i``'s MJCF name, or ``tendon<i>`` for one without."""
    return m.tendon(int(i)).name or f"tendon{i}"


def _joint_kinds(m: mujoco.MjModel) -> str | None:
    """The first joint of ``m`` the plant cannot take (free, ball), in a few words, or None."""
    for j in range(m.njnt):
        kind = mujoco.mjtJoint(int(m.jnt_type[j])).name[6:].lower()
        if kind not in ("hinge", "slide"):
            return (f"joint '{joint_name(m, j)}' is a {kind} joint; the plant takes hinge and "
                    f"slide joints")
    return None


def arm_misfit(m: mujoco.MjModel, payload_body: str) -> str | None:
    """What keeps ``m`` from being a plant, in a few words, or None: every joint a hinge or
    slide, driven by exactly one motor (gear 1, unit gain, no bias, no ctrl limits) and read by
    exactly one ``jointpos`` sensor, and a body named ``payload_body``."""
    if m.njnt == 0:
        return "the model has no joints"
    kinds = _joint_kinds(m)
    if kinds is not None:
        return kinds
    for j in range(m.njnt):
        motors = [a for a in range(m.nu) if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                  and m.actuator_trnid[a, 0] == j]
        sensors = [k for k in range(m.nsensor)
                   if m.sensor_type[k] == mujoco.mjtSensor.mjSENS_JOINTPOS
                   and m.sensor_objid[k] == j]
        if len(motors) != 1:
            return (f"joint '{joint_name(m, j)}' has {len(motors) or 'no'} "
                    f"motor{'s' * (len(motors) > 1)}")
        if len(sensors) != 1:
            return (f"joint '{joint_name(m, j)}' has {len(sensors) or 'no'} jointpos "
                    f"sensor{'s' * (len(sensors) > 1)}")
    for a in range(m.nu):
        act = f"actuator '{actuator_name(m, a)}'"
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            return f"{act} does not drive a joint"
        if m.actuator_gear[a, 0] != 1 or m.actuator_gear[a, 1:].any():
            return f"{act} has gear {m.actuator_gear[a, 0]:g}, the plant needs gear 1"
        if (m.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE or m.actuator_gainprm[a, 0] != 1
                or m.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED
                or m.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE
                or m.actuator_biasprm[a].any()):
            return f"{act} is not a torque motor (unit gain, no bias, no dynamics)"
        if m.actuator_ctrllimited[a]:
            return f"{act} has ctrl limits; the plant needs unlimited motors"
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, payload_body)
    if b < 0:
        return f"the model has no body named '{payload_body}' (plant.payload_body)"
    if m.body_weldid[b] == 0:
        return (f"body '{payload_body}' (plant.payload_body) is fixed to the world: its mass "
                f"does not enter the dynamics")
    return None


#: what the run's events say of what acts in the plant but not in the controller's model
UNKNOWN = "unknown to the controller's model"


def no_limits(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi, margin) of n joints without a range: -inf, inf, 0 (``at_limit`` never holds)."""
    return np.full(n, -np.inf), np.full(n, np.inf), np.zeros(n)


def joint_limits(m: mujoco.MjModel, joints: list[int]):
    """(lo, hi, margin) of ``joints``' ranges, each (n,), as ``no_limits`` for a joint without
    one; None where no joint is limited or the model switches limits off."""
    off = mujoco.mjtDisableBit
    limited = m.jnt_limited[joints].astype(bool)
    if m.opt.disableflags & (off.mjDSBL_LIMIT | off.mjDSBL_CONSTRAINT) or not limited.any():
        return None
    lo, hi, margin = no_limits(len(joints))
    return (np.where(limited, m.jnt_range[joints, 0], lo),
            np.where(limited, m.jnt_range[joints, 1], hi),
            np.where(limited, m.jnt_margin[joints], margin))


def at_limit(q: np.ndarray, lo, hi, margin) -> np.ndarray:
    """Where a joint's range limit acts at positions ``q``: MuJoCo's test for a hinge or slide
    limit (mj_instantiateLimit), q - lo < margin or hi - q < margin; element-wise, on arrays
    or on floats."""
    return (q - lo < margin) | (hi - q < margin)


def can_collide(m: mujoco.MjModel) -> bool:
    """Whether contacts may act: collisions on and some geom with a contype and some with a
    conaffinity, or an explicit contact pair (a cheap, conservative test)."""
    off = mujoco.mjtDisableBit
    if m.opt.disableflags & (off.mjDSBL_CONTACT | off.mjDSBL_CONSTRAINT):
        return False
    return bool(m.npair) or bool(m.geom_contype.any() and m.geom_conaffinity.any())


def contact_rows(nefc, ne, nf, nl):
    """The constraint rows of contacts that act (MuJoCo's nefc less its equality, friction and
    limit rows): contacts inside a geom's gap, which MuJoCo finds but excludes, have none."""
    return nefc - ne - nf - nl


def colliding(m: mujoco.MjModel, d: mujoco.MjData) -> list[str]:
    """The geom pairs whose contacts act at the state of ``d`` (MuJoCo's forward dynamics
    there, run on ``d``: give a copy), those with constraint rows (not those inside a geom's
    gap), each once, as "'a' with 'b'" (a geom without a name: "geom 3 of body 'link2'"), for
    the run's messages."""
    def name(g: int) -> str:
        if m.geom(g).name:
            return f"'{m.geom(g).name}'"
        body = m.body(int(m.geom_bodyid[g])).name
        return f"geom {g} of body '{body}'" if body else f"geom {g}"

    mujoco.mj_forward(m, d)
    acting = d.contact.efc_address[:d.ncon] >= 0
    pairs = dict.fromkeys(tuple(int(g) for g in pair)
                          for pair in d.contact.geom[:d.ncon][acting])   # in MuJoCo's order
    return [f"{name(a)} with {name(b)}" for a, b in pairs]


def equality_note(m: mujoco.MjModel) -> str | None:
    """The warning that names the MJCF's active equality constraints, which act in the plant
    only; None if there are none, or the model switches them off."""
    off = mujoco.mjtDisableBit
    on = np.flatnonzero(m.eq_active0)
    if m.opt.disableflags & (off.mjDSBL_EQUALITY | off.mjDSBL_CONSTRAINT) or not len(on):
        return None
    names = ", ".join(f"'{m.eq(int(i)).name}'" if m.eq(int(i)).name else f"#{i}" for i in on)
    return (f"the MJCF's equality constraint{'s' if len(on) > 1 else ''} {names} "
            f"act{'' if len(on) > 1 else 's'} in the plant, {UNKNOWN}")


def tendon_limit_note(m: mujoco.MjModel) -> str | None:
    """The warning that names the MJCF's tendon range limits, which act in the plant only (the
    run watches joint ranges, not tendons': it does not say when they act); None if there are
    none, or the model switches limits off."""
    off = mujoco.mjtDisableBit
    on = np.flatnonzero(m.tendon_limited)
    if m.opt.disableflags & (off.mjDSBL_LIMIT | off.mjDSBL_CONSTRAINT) or not len(on):
        return None
    names = ", ".join(f"{tendon_name(m, i)} [{m.tendon_range[i, 0]:g}, "
                      f"{m.tendon_range[i, 1]:g}]" for i in on)
    return (f"the MJCF's tendon range limit{'s' * (len(on) > 1)} ({names}) act"
            f"{'' if len(on) > 1 else 's'} in the plant, {UNKNOWN} (the run does not say when)")


def passive_note(m: mujoco.MjModel) -> str | None:
    """The warning that names the MJCF's own passive forces and friction loss, which act in
    the plant only (MuJoCo's bias, the controller's model, holds none): damping (with its
    polynomial terms, written as the MJCF's attribute: linear first), stiffness and friction
    loss per joint and per tendon, motors' damping, bodies' gravity compensation, the
    medium's fluid forces (``option density`` or ``viscosity``); None if it has none (or the
    model switches them off: springs and dampers both off switch off every passive force)."""
    off, flags = mujoco.mjtDisableBit, m.opt.disableflags
    passive = (flags & off.mjDSBL_SPRING) == 0 or (flags & off.mjDSBL_DAMPER) == 0

    def each(linear, poly, name) -> str:
        rows = linear[:, None] if poly is None else np.column_stack((linear, poly))
        return ", ".join(f"{name(i)} {' '.join(f'{v:g}' for v in np.trim_zeros(row, 'b'))}"
                         for i, row in enumerate(rows) if row.any())

    joint, tendon, motor = (functools.partial(name, m)
                            for name in (joint_name, tendon_name, actuator_name))
    dof, friction = m.jnt_dofadr, off.mjDSBL_FRICTIONLOSS | off.mjDSBL_CONSTRAINT
    damper, spring = off.mjDSBL_DAMPER, off.mjDSBL_SPRING
    parts = [f"{label} ({each(linear, poly, name)})" for label, linear, poly, name, bit in (
        ("joint damping", m.dof_damping[dof], m.dof_dampingpoly[dof], joint, damper),
        ("joint stiffness", m.jnt_stiffness, m.jnt_stiffnesspoly, joint, spring),
        ("joint friction loss", m.dof_frictionloss[dof], None, joint, friction),
        ("tendon damping", m.tendon_damping, m.tendon_dampingpoly, tendon, damper),
        ("tendon stiffness", m.tendon_stiffness, m.tendon_stiffnesspoly, tendon, spring),
        ("tendon friction loss", m.tendon_frictionloss, None, tendon, friction),
        ("motor damping", m.actuator_damping, m.actuator_dampingpoly, motor, damper))
        if not flags & bit and (linear.any() or poly is not None and poly.any())]
    if (passive and not flags & off.mjDSBL_GRAVITY and m.opt.gravity.any()
            and m.body_gravcomp.any()):
        bodies = [m.body(b).name or str(b) for b in np.flatnonzero(m.body_gravcomp)]
        parts.append(f"gravity compensation of {', '.join(bodies)}")
    if passive and (m.opt.density > 0 or m.opt.viscosity > 0):
        parts.append(f"fluid forces (density {m.opt.density:g} kg/m^3, viscosity "
                     f"{m.opt.viscosity:g} Pa s)")
    if not parts:
        return None
    one = len(parts) == 1 and not parts[0].startswith("fluid forces")
    return (f"the MJCF's {'; '.join(parts)} act{'s' * one} in the plant, {UNKNOWN} (MuJoCo's "
            f"bias holds no passive forces)")


class PlantError(RuntimeError):
    """The physics can no longer be trusted (a MuJoCo warning fired)."""


@dataclass(frozen=True)
class Truth:
    """Ground truth at one instant: for the logger and the metrics, never for a controller."""

    q: np.ndarray         # rad
    qdot: np.ndarray      # rad/s
    payload_mass: float   # kg


class MujocoPlant:
    """The arm of ``scenario.plant.model`` in MuJoCo: n joints (``arm_misfit``), tau and the
    measurement in the model's joint order."""

    def __init__(self, scenario: Scenario):
        spec = scenario.plant
        where = f"{scenario.source}: plant.model"
        self.model = m = copy.copy(arm_model(spec.model, spec.payload_body, where,
                                             spec.torque_motors))       # its own
        #: (text, level) of the run's events at step 0: what the plant did to the model, and
        #: what in it the controller's model lacks
        self.notes = ((torque_motors_note(spec.model), "INFO"),) if spec.torque_motors else ()
        passive = passive_note(m)              # the MJCF's own, before the scenario adds its
        n = m.njnt
        if len(spec.q0) != n:          # a scenario built for another model (load_scenario checks)
            raise ScenarioError(f"{where}: the model {spec.model.name} has {n} joints, the "
                                f"scenario's per-joint fields {len(spec.q0)}")
        self._payload = m.body(spec.payload_body).id
        inertia, mass = m.body_inertia[self._payload], m.body_mass[self._payload]
        self._inertia_per_kg = inertia / mass if mass > 0 else np.zeros(3)   # scales with mass
        # joint k (the model's order): its sensor, and the actuator tau[k] drives
        self._sensors = [next(i for i in range(m.nsensor)
                              if m.sensor_type[i] == mujoco.mjtSensor.mjSENS_JOINTPOS
                              and m.sensor_objid[i] == j) for j in range(n)]
        self._motors = [next(a for a in range(m.nu) if m.actuator_trnid[a, 0] == j)
                        for j in range(n)]
        self._in_order = self._motors == list(range(m.nu))
        # A jointpos sensor of a hinge reads qpos at its joint's address: read it there, exactly,
        # without paying for mj_forward (after mj_step sensordata lags one substep behind).
        self._sensor_qpos = m.jnt_qposadr[m.sensor_objid[self._sensors]].copy()
        self.joint_names = tuple(joint_name(m, j) for j in range(n))
        m.opt.timestep = scenario.physics_timestep
        if spec.integrator is not None:
            m.opt.integrator = _INTEGRATORS[spec.integrator]
        self.integrator = {v: k for k, v in _INTEGRATORS.items()}[m.opt.integrator]
        auto = scenario.physics_substeps == "auto"
        if auto and self.integrator != "RK4":
            raise ScenarioError(f"{scenario.source}: physics_substeps: auto needs the RK4 "
                                f"integrator, the model {spec.model} uses {self.integrator}; "
                                f"set plant.integrator: RK4 or give a number of substeps")
        self.substeps = scenario.physics_substeps     # for auto: the current choice (below)
        self._unmodelled(spec, m)
        #: what of the MJCF acts in the plant and not in the controller's model, watched by the
        #: loop (``Plants.acting``): the joint limits (``joint_limits``, None: none) and whether
        #: geoms can touch
        self.limits, self.collides = joint_limits(m, self._joints()), can_collide(m)
        #: each joint's unit (rad for a hinge, m for a slide), for messages
        self.joint_units = tuple("m" if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE else "rad"
                                 for j in self._joints())
        self.notes += tuple((text, "WARN") for text in (passive, equality_note(m),
                                                       tendon_limit_note(m)) if text)
        self.error_control = None       # (set below, after the payload)
        self._data, self._start = None, (spec.q0, spec.qdot0)          # ``data``: at first use
        self.set_payload_mass(spec.payload_mass)
        #: the step-doubling error control of ``physics_substeps: auto`` (None for a number)
        self.error_control = None if not auto else StepDoubling(
            m, self.data, scenario.control_period, spec.tolerance, scenario.steps - 1)
        if auto:
            self.substeps = self.error_control.substeps

    @property
    def data(self) -> mujoco.MjData:
        """The plant's MjData, made at its first use: at (q0, qdot0), forwarded. A plant that a
        ``BatchPlant`` steps lives in the batch's simulation (``start_state``) and makes one
        only to step a period again after a warning (an MjData costs about 0.4 ms to make, a
        percent of a 20 s paper run's physics in a sweep)."""
        if self._data is None:        # (with it, the views that step and measure use)
            self._data = d = mujoco.MjData(self.model)
            d.qpos[:], d.qvel[:] = self._start
            mujoco.mj_forward(self.model, d)
            self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl   # views into d
            self._warning_counts = d.warning.number                       # a view, kept current
            self._warnings = self._warning_counts.tolist()
        return self._data

    def start_state(self) -> dict[str, np.ndarray]:
        """The fields of its MjData that carry it from one control step to the next (``_STATE``)
        as they stand: ``data``'s, or before ``data`` is made those it starts from (reset
        data at q0, qdot0: what ``data`` holds after its forward), without making it."""
        if self._data is not None:
            return {f: np.copy(getattr(self._data, f)) for f in _STATE}
        with _scratch(self.model) as d:
            d.qpos[:], d.qvel[:] = self._start
            return {f: np.copy(getattr(d, f)) for f in _STATE}

    def _joints(self) -> list[int]:
        """The joint of each of the n joints' sensors, in the plant's joint order."""
        return [int(j) for j in self.model.sensor_objid[self._sensors]]

    def _unmodelled(self, spec, m: mujoco.MjModel) -> None:
        """Torque limits, joint damping and friction, link inertia: the plant's, not eq. (38)'s."""
        joints = self._joints()
        self.torque_limit = None
        if spec.torque_limit is not None:
            self.torque_limit = tuple(float(x) for x in spec.torque_limit)
            m.actuator_forcelimited[self._motors] = 1
            m.actuator_forcerange[self._motors] = [[-x, x] for x in self.torque_limit]
        for k, j in enumerate(joints):
            dof = m.jnt_dofadr[j]
            m.dof_damping[dof] += spec.joint_damping[k]
            m.dof_frictionloss[dof] += spec.joint_friction[k]
            if spec.link_inertia[k] > 0:
                body = m.jnt_bodyid[j]
                m.body_inertia[body] = np.maximum(m.body_inertia[body], spec.link_inertia[k])

    def applied(self, tau) -> tuple[float, ...]:
        """The torque MuJoCo applies for the command ``tau``: clipped to the actuator force
        range (ground truth, for the logger)."""
        if self.torque_limit is None:
            return tuple(tau)
        return tuple(min(max(t, -x), x) for t, x in zip(tau, self.torque_limit))

    def set_payload_mass(self, mass: float) -> None:
        """Change the true tip mass m2 (kg); takes effect at the next step.

        The payload's inertia scales with its mass (the MJCF's per kg): a point mass stays one.
        """
        m = self.model
        m.body_mass[self._payload] = self._payload_mass = float(mass)
        m.body_inertia[self._payload] = self._payload_mass * self._inertia_per_kg
        # Refresh derived constants (subtree masses, ...) on scratch data: mj_setConst would
        # overwrite the plant's qpos with qpos0.
        with _scratch(m) as d:
            mujoco.mj_setConst(m, d)
        if self.error_control is not None:
            self.error_control.changed()   # the dynamics jump: check the next period

    def measure(self) -> tuple[float, ...]:
        """Joint positions, rad: what the position sensors see now."""
        if self._data is None:
            self.data
        return tuple(self._qpos[self._sensor_qpos].tolist())

    @property
    def payload_mass(self) -> float:
        """The true payload, kg: ground truth, for the logger only."""
        return self._payload_mass

    def truth(self) -> Truth:
        """Ground truth, for the logger and metrics only."""
        d = self.data
        return Truth(d.qpos.copy(), d.qvel.copy(), float(self.model.body_mass[self._payload]))

    def truth_state(self) -> tuple[list[float], list[float]]:
        """(q, qdot) as floats: ground truth, for the logger and the divergence check only."""
        if self._data is None:                   # not stepped yet (nor made: ``data``)
            return [float(x) for x in self._start[0]], [float(x) for x in self._start[1]]
        return self._qpos.tolist(), self._qvel.tolist()

    def physics_properties(self) -> dict:
        """What the run's recorded properties say of the physics at the end: for
        ``physics_substeps: auto`` the substeps chosen, the largest error estimate and what
        the estimates cost (``error_control.StepDoubling.properties``); nothing otherwise."""
        return {} if self.error_control is None else self.error_control.properties()

    def step(self, tau) -> None:
        """Hold ``tau`` (Nm) over one control period: ``physics_substeps`` MuJoCo steps, or
        as many as the error control chooses (``auto``)."""
        if self._data is None:
            self.data
        if self._in_order:
            self._ctrl[:] = tau
        else:
            self._ctrl[self._motors] = tau
        if self.error_control is None:
            mujoco.mj_step(self.model, self._data, self.substeps)
        else:
            self.error_control.step(tau)
            self.substeps = self.error_control.substeps
        counts = self._warning_counts.tolist()
        if counts != self._warnings:
            fired = [w for w in _FATAL_WARNINGS if counts[int(w)] > self._warnings[int(w)]]
            self._warnings = counts
            if fired:
                info = int(self.data.warning[int(fired[0])].lastinfo)
                text = mujoco.mju_warningText(fired[0], info).rstrip(".")
                raise PlantError(f"{_FATAL_WARNINGS[fired[0]]} ({text})")


class ActuationDelay:
    """The delay line of ``plant.actuation_delay_steps`` for a batch of runs, k_r control
    periods for run r: ``delayed(i, tau)`` takes the torque (joints, runs) the controllers
    computed at step i (steps 0, 1, ... in order) and returns what reaches the plants in period
    i, the torque of step i - k_r; zero before step k_r (nothing computed yet: a drive that has
    received no command). Without a delay it returns ``tau`` itself."""

    def __init__(self, steps, joints: int):
        self.k = np.asarray(steps, dtype=np.intp)
        self.on = bool(self.k.any())
        # a ring of the last max(k) + 1 steps' torques; a slot not written yet holds zeros
        self._line = np.zeros((int(self.k.max(initial=0)) + 1, joints, len(self.k)))
        self._runs = np.arange(len(self.k))

    def delayed(self, i: int, tau: np.ndarray) -> np.ndarray:
        if not self.on:
            return tau
        ring = len(self._line)
        self._line[i % ring] = tau
        return self._line[(i - self.k) % ring, :, self._runs].T


class Plants:
    """The plants of a batch of runs, stepped one by one: the loop's physics for what one
    ``Batch`` cannot take (``physics_substeps: auto``, whose error control is the plant's; a
    replaced plant such as ``ode_plant.ODEPlant``; runs of different models; a single run).

    ``q``, ``qdot``: (runs, joints) ground truth now, for the log and the divergence check only;
    ``measure()``: (runs, joints) what the position sensors see; ``step(ids, tau)`` holds tau
    (joints, runs) over a control period for the runs ``ids`` and returns [(run, why)] of those
    whose physics failed (``PlantError``)."""

    def __init__(self, plants):
        self.plants = list(plants)
        #: plain ``MujocoPlant``s are read and driven through their MjData's arrays: the
        #: numbers of ``measure``, ``step`` and ``truth_state`` without a detour through floats
        self._direct = all(type(p) is MujocoPlant for p in self.plants)
        if self._direct:                # their torque limits, for ``applied`` (inf: none)
            self._limit = np.array([p.torque_limit or [np.inf] * len(p.joint_names)
                                    for p in self.plants]).T
        self._read_state()
        #: whether a plant may apply other torques than commanded (``applied``): a torque
        #: limit, or a plant that does not say (``torque_limit`` absent)
        self.limited = any(getattr(p, "torque_limit", True) is not None for p in self.plants)
        limits = [getattr(p, "limits", None) for p in self.plants]
        self._collides = [bool(getattr(p, "collides", False)) for p in self.plants]
        #: whether the loop watches joint limits or contacts (``acting``): some plant has them
        self._any_collides = any(self._collides)
        self.watched = any(x is not None for x in limits) or self._any_collides
        self._no_contact = np.zeros((1, len(self.plants)), dtype=bool)
        if self.watched:                # (joints, runs) each
            n = len(self.plants[0].joint_names)
            self._range = tuple(np.array(x, dtype=float).T for x in zip(
                *(x if x is not None else no_limits(n) for x in limits)))
            #: the same as lists in ``measure()``'s (runs, joints) order, for a few joints
            self._listed = [x.T.ravel().tolist() for x in self._range] \
                if len(self.plants) * n <= FEW else None

    def _read_state(self) -> None:
        """q and qdot from the plants, which step here (their MjData made now: ``data``)."""
        for p in self.plants:
            if type(p) is MujocoPlant:
                p.data
        q, qdot = zip(*(p.truth_state() for p in self.plants))
        self.q, self.qdot = np.array(q, dtype=float), np.array(qdot, dtype=float)
        #: one MuJoCo plant: q and qdot are views of its MjData, current after every step
        self._views = self._direct and len(self.plants) == 1
        if self._views:
            p = self.plants[0]
            self.q, self.qdot = p._qpos[None], p._qvel[None]
            self._sensed = p._sensor_qpos[None]          # (1, joints): measure() in one index

    def payload_mass(self, k: int) -> float:
        return self.plants[k].payload_mass

    def acting(self) -> np.ndarray:
        """What of the MJCF the controller's model lacks acts now, per run: (joints + 1,
        runs) bools, row j where joint j's range limit acts at the true positions
        (``at_limit``, MuJoCo's test: it acts in the next period), the last row where
        contacts act (``contacts``); or None, nothing acts. For ``watched`` physics."""
        q = self.measure()
        contacts = self.contacts() if self._any_collides else None
        touching = contacts is not None and bool(contacts.any())
        if self._listed is not None and not touching and not any(
                map(at_limit, q.ravel().tolist(), *self._listed)):
            return None                      # the common case: at_limit on a few floats
        limits = at_limit(q.T, *self._range)
        return np.vstack((limits, contacts[None] > 0 if touching else self._no_contact))

    def contacts(self) -> np.ndarray:
        """Per run, the constraint rows of the contacts that act at its last substep
        (``contact_rows``), (runs,)."""
        return np.array([contact_rows(p.data.nefc, p.data.ne, p.data.nf, p.data.nl) if c else 0
                         for p, c in zip(self.plants, self._collides)])

    def colliding(self, k: int) -> list[str]:
        """The geom pairs whose contacts act in run k's state now (``colliding``, MuJoCo's
        forward dynamics at that state, on a copy: the plant's data is left as it is)."""
        p = self.plants[k]
        return colliding(p.model, copy.copy(p.data))

    def limit(self, k: int, j: int) -> float:
        """The bound of joint j's range that acts for run k (``acting``)."""
        lo, hi, margin = (x[j, k] for x in self._range)
        return float(lo if at_limit(float(self.measure()[k, j]), lo, np.inf, margin) else hi)

    def set_payload_mass(self, k: int, mass: float) -> None:
        self.plants[k].set_payload_mass(mass)

    def measure(self) -> np.ndarray:
        if self._views:
            return self.plants[0]._qpos[self._sensed]
        if self._direct:
            return np.array([p._qpos[p._sensor_qpos] for p in self.plants])
        return np.array([p.measure() for p in self.plants], dtype=float)

    def applied(self, tau: np.ndarray) -> np.ndarray:
        """Per run ``plant.applied``: what the plant applies for the command tau (joints, runs);
        for MuJoCo plants ``MujocoPlant.applied`` over the batch, Python's min(max(t, -x), x)
        to the bit."""
        if self._direct:
            return clip(tau, -self._limit, self._limit)
        return np.array([p.applied(tuple(t)) for p, t in zip(self.plants, tau.T.tolist())],
                        dtype=float).T

    def step(self, ids, tau: np.ndarray) -> list[tuple[int, str]]:
        failed, direct = [], self._direct
        for k in ids:
            plant = self.plants[k]
            try:
                plant.step(tau[:, k] if direct else tuple(tau[:, k].tolist()))
            except PlantError as exc:
                failed.append((k, str(exc)))
                continue
            if direct:
                if not self._views:
                    self.q[k], self.qdot[k] = plant._qpos, plant._qvel
            else:
                self.q[k], self.qdot[k] = plant.truth_state()
        return failed


def _model_bytes(m: mujoco.MjModel) -> bytes:
    """Every number of ``m`` (its MJB file, ``mj_saveModel``): equal bytes, equal physics."""
    buf = np.empty(mujoco.mj_sizeModel(m), dtype=np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf.tobytes()


#: the sizes of a model that shape its MjData, with the model's own size (``mj_sizeModel``),
#: which every size sets (those not listed too: nJmom, nbvh, the flexes' ...): one ``Batch``
#: takes models that agree in them (``mjb_setModels`` refuses the others: a ``<size memory>``
#: of its own changes narena, a kinematic tree more ntree and nB)
_LAYOUT = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "nsite", "nsensor", "nsensordata",
           "neq", "npair", "nexclude", "ntendon", "nwrap", "nmocap", "nuserdata", "nplugin",
           "nflex", "nskin", "ncam", "nlight", "ntree", "nM", "nB", "nC", "nD", "narena")

#: the MjData fields that carry a plant's state from one control step to the next
_STATE = ("time", "qpos", "qvel", "act", "qacc_warmstart", "ctrl")

#: one reset MjData per model layout (``_LAYOUT`` and the model's size), for what needs
#: data of the model but not a plant's: mj_setConst, which overwrites its data's state, and
#: the state a plant starts from (``MujocoPlant.start_state``); making an MjData costs more
#: than either. The lock: plants may be made in several threads.
_SCRATCH: dict[tuple, mujoco.MjData] = {}
_SCRATCH_LOCK = threading.Lock()


@contextlib.contextmanager
def _scratch(m: mujoco.MjModel):
    """Reset data of ``m``'s layout, the caller's alone until the block ends."""
    key = (*(getattr(m, f) for f in _LAYOUT), mujoco.mj_sizeModel(m))
    with _SCRATCH_LOCK:
        d = _SCRATCH.get(key)
        if d is None:
            if len(_SCRATCH) >= 16:                 # a long session of many models
                _SCRATCH.clear()
            d = _SCRATCH[key] = mujoco.MjData(m)
        else:
            mujoco.mj_resetData(m, d)
        yield d


class BatchPlant(Plants):
    """``MujocoPlant``s of one MJCF with a fixed number of substeps, stepped together in one
    ``mujoco.batch.Batch`` (C threads; bit-identical to each plant's own ``mj_step``). Each
    simulation runs on its plant's own model (``set_models``: per-run payload, torque limits,
    damping, friction, timestep exactly as ``MujocoPlant`` made them).

    A MuJoCo warning during a step (its text lands in ``warnings``, the list
    ``captured_warnings`` fills) may have reset a simulation or zeroed a bad control: every
    run of that step is then stepped again by its own plant from the saved state (the same
    numbers), so the plant reports what the warning means (``PlantError``), as it would alone.
    """

    def __init__(self, plants, warnings: list, threads: int = 1):
        from mujoco import batch

        super().__init__(plants)
        first = self.plants[0]
        self.batch = b = batch.Batch(first.model, nsim=len(self.plants), nthread=threads)
        self._bytes = [_model_bytes(p.model) for p in self.plants]
        self._set_models()
        self._state = {f: b.bind(f) for f in _STATE}
        for k, p in enumerate(self.plants):               # (p.data is not made: the batch
            for f, value in p.start_state().items():      # steps the plant)
                self._state[f][k] = value
        self.q, self.qdot = self._state["qpos"], self._state["qvel"]
        if self._any_collides:                                   # each simulation's
            self._rows = [b.bind(f) for f in ("nefc", "ne", "nf", "nl")]
        self._time, self._ctrl = self._state["time"], self._state["ctrl"]
        #: what a step changes, saved before it (ctrl is set from tau)
        self._saved = [f for f in _STATE if f != "ctrl" and self._state[f].size]
        self._adr = first._sensor_qpos
        self._motors = None if first._in_order else first._motors
        substeps = np.array([p.substeps for p in self.plants])
        self._groups = [(int(n), substeps == n) for n in np.unique(substeps)]
        self._warnings, self._seen = warnings, len(warnings)

    def _read_state(self) -> None:
        """(The batch's state, set in ``__init__``: the plants' MjData are not made.)"""
        self._views = False

    @staticmethod
    def takes(plants) -> bool:
        """Whether one ``Batch`` can step ``plants``: plain ``MujocoPlant``s of one MJCF (the
        same compiled layout), each with a fixed number of substeps."""
        def key(p):
            return (*(getattr(p.model, f) for f in _LAYOUT), mujoco.mj_sizeModel(p.model),
                    p._motors, p.joint_names)

        first = plants[0]
        return all(type(p) is MujocoPlant and p.error_control is None
                   and isinstance(p.substeps, int) and key(p) == key(first) for p in plants)

    def _set_models(self) -> None:
        """Each simulation on its plant's model, byte-identical models shared (the first of
        them): the same numbers, one copy in the cache instead of one per run (a sweep that
        varies no plant field steps about 5 % faster)."""
        first: dict[bytes, mujoco.MjModel] = {}
        self.batch.set_models([first.setdefault(key, p.model)
                               for key, p in zip(self._bytes, self.plants)])

    def set_payload_mass(self, k: int, mass: float) -> None:
        super().set_payload_mass(k, mass)
        self._bytes[k] = _model_bytes(self.plants[k].model)
        self._set_models()                                      # the edited model, again

    def measure(self) -> np.ndarray:
        return self.q[:, self._adr]

    def contacts(self) -> np.ndarray:
        return np.where(self._collides, contact_rows(*self._rows), 0)

    def colliding(self, k: int) -> list[str]:
        # the simulation's model (``_set_models``) and its state, in a new MjData
        return colliding(self.plants[k].model, self.batch.get_data(k))

    def step(self, ids, tau: np.ndarray) -> list[tuple[int, str]]:
        every = len(ids) == len(self.plants)
        ids = slice(None) if every else np.asarray(ids, dtype=np.intp)
        state = self._state
        saved = {f: state[f][ids].copy() for f in self._saved}
        if self._motors is None:
            self._ctrl[ids] = tau.T[ids]
        else:
            self._ctrl[np.arange(len(self.plants))[ids, None], self._motors] = tau.T[ids]
        for n, members in self._groups:
            if len(self._groups) == 1:
                self.batch.step(ids=None if every else ids, nstep=n)
            elif members[ids].any():
                self.batch.step(ids=np.arange(len(self.plants))[ids][members[ids]], nstep=n)
        if len(self._warnings) == self._seen:
            return []                         # no warning: every simulation stepped cleanly
        failed = []                           # a warning: each plant steps its period again
        for j, k in enumerate(np.arange(len(self.plants))[ids].tolist()):
            plant = self.plants[k]
            for f, rows in saved.items():
                if f == "time":
                    plant.data.time = float(rows[j])
                else:
                    getattr(plant.data, f)[...] = rows[j]
            try:
                plant.step(tuple(tau[:, k].tolist()))
            except PlantError as exc:
                failed.append((k, str(exc)))
            for f, rows in state.items():
                rows[k] = getattr(plant.data, f)
        self._seen = len(self._warnings)      # the plants' own warnings included
        return failed
