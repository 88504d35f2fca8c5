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
from dataclasses import dataclass

import mujoco
import numpy as np

from .error_control import StepDoubling
from .scenario import Scenario, ScenarioError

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
def _compiled(path: str, mtime_ns: int, size: int) -> mujoco.MjModel:
    """The MJCF compiled once per process (and again if the file changes; files it includes
    are not watched); plants copy it."""
    return mujoco.MjModel.from_xml_path(path)


class PlantError(RuntimeError):
    """The physics can no longer be trusted (a MuJoCo warning fired)."""


@dataclass(frozen=True)
class Truth:
    """Ground truth at one instant: for the logger and the metrics, never for a controller."""

    q: np.ndarray         # rad
    qdot: np.ndarray      # rad/s
    payload_mass: float   # kg


class MujocoPlant:
    """The two-link arm of ``scenario.plant.model`` in MuJoCo."""

    def __init__(self, scenario: Scenario):
        spec = scenario.plant
        where = f"{scenario.source}: plant.model"
        try:
            self.model = copy.copy(_compiled(*_file_key(spec.model)))   # the plant's own copy
        except ValueError as exc:   # MuJoCo's lines joined: its first may be only a heading
            lines = [x.strip() for x in str(exc).splitlines() if x.strip()] or ["invalid MJCF"]
            text = " ".join(x if x.endswith(":") else x + ";" for x in lines).rstrip(";")
            raise ScenarioError(f"{where}: MuJoCo cannot load {spec.model}: "
                                f"{text[:300] + '...' if len(text) > 300 else text}") from None
        m = self.model
        if m.nq != 2 or m.nv != 2 or m.nu != 2:
            raise ScenarioError(f"{where}: expected a two-joint arm with two actuators, got "
                                f"nq={m.nq}, nu={m.nu}")
        try:
            self._payload = m.body("payload").id
        except KeyError:
            raise ScenarioError(f"{where}: the model has no body named 'payload'") from None
        sensors = [i for i in range(m.nsensor)
                   if m.sensor_type[i] == mujoco.mjtSensor.mjSENS_JOINTPOS]
        if len(sensors) != 2:
            raise ScenarioError(f"{where}: expected two jointpos sensors, got {len(sensors)}")
        # tau[k] must be the torque on the joint that position sensor k reads
        motors_ok = (list(m.actuator_trntype) == [mujoco.mjtTrn.mjTRN_JOINT] * 2
                     and list(m.actuator_trnid[:, 0]) == list(m.sensor_objid[sensors])
                     and np.all(m.actuator_gear[:, 0] == 1) and not m.actuator_gear[:, 1:].any()
                     and np.all(m.actuator_gainprm[:, 0] == 1)
                     and not m.actuator_biasprm.any() and not m.actuator_ctrllimited.any())
        if not motors_ok:
            raise ScenarioError(f"{where}: expected two unlimited motors with gear 1 on the "
                                f"sensed joints, in sensor order")
        # A jointpos sensor of a hinge reads qpos at its joint's address: read it there, exactly,
        # without paying for mj_forward (after mj_step sensordata lags one substep behind).
        self._sensors = sensors
        self._sensor_qpos = m.jnt_qposadr[m.sensor_objid[sensors]].copy()
        self.joint_names = tuple(m.joint(int(j)).name for j in m.sensor_objid[sensors])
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
        self.error_control = None       # (set below, after the payload)
        self.data = d = mujoco.MjData(m)
        self._scratch = d               # mj_setConst may overwrite it: qpos is set below
        self.set_payload_mass(spec.payload_mass)
        self._scratch = None
        d.qpos[:] = spec.q0
        d.qvel[:] = spec.qdot0
        mujoco.mj_forward(m, d)
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl   # views into d
        self._a1, self._a2 = (int(a) for a in self._sensor_qpos)
        self._warning_counts = d.warning.number                       # a view, kept current
        self._warnings = self._warning_counts.tolist()
        #: the step-doubling error control of ``physics_substeps: auto`` (None for a number)
        self.error_control = None if not auto else StepDoubling(
            m, d, scenario.control_period, spec.tolerance, scenario.steps - 1)
        if auto:
            self.substeps = self.error_control.substeps

    def _unmodelled(self, spec, m: mujoco.MjModel) -> None:
        """Torque limits, joint damping and friction, link inertia: the plant's, not eq. (38)'s."""
        joints = [int(j) for j in m.sensor_objid[self._sensors]]
        self.torque_limit = None
        if spec.torque_limit is not None:
            self.torque_limit = tuple(float(x) for x in spec.torque_limit)
            m.actuator_forcelimited[:] = 1
            m.actuator_forcerange[:] = [[-x, x] for x in self.torque_limit]
        for k, j in enumerate(joints):
            dof = m.jnt_dofadr[j]
            m.dof_damping[dof] += spec.joint_damping[k]
            m.dof_frictionloss[dof] += spec.joint_friction[k]
            if spec.link_inertia[k] > 0:
                body = m.jnt_bodyid[j]
                m.body_inertia[body] = np.maximum(m.body_inertia[body], spec.link_inertia[k])

    def applied(self, tau) -> tuple[float, float]:
        """The torque MuJoCo applies for the command ``tau``: clipped to the actuator force
        range (ground truth, for the logger)."""
        if self.torque_limit is None:
            return tuple(tau)
        return tuple(min(max(t, -x), x) for t, x in zip(tau, self.torque_limit))

    def set_payload_mass(self, mass: float) -> None:
        """Change the true tip mass m2 (kg); takes effect at the next step.

        The payload stays a point mass: its inertia about its centre is set to zero.
        """
        m = self.model
        m.body_mass[self._payload] = self._payload_mass = float(mass)
        m.body_inertia[self._payload] = 0.0
        # Refresh derived constants (subtree masses, ...) on scratch data: mj_setConst would
        # overwrite the plant's qpos with qpos0.
        mujoco.mj_setConst(m, self._scratch if self._scratch is not None else mujoco.MjData(m))
        if self.error_control is not None:
            self.error_control.changed()   # the dynamics jump: check the next period

    def measure(self) -> tuple[float, float]:
        """Joint positions, rad: what the position sensors see now."""
        qpos = self._qpos.tolist()
        return qpos[self._a1], qpos[self._a2]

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
        return self._qpos.tolist(), self._qvel.tolist()

    def physics_properties(self) -> dict:
        """What the run's recorded properties say of the physics at the end: for
        ``physics_substeps: auto`` the substeps chosen, the largest error estimate and what
        the estimates cost (``error_control.StepDoubling.properties``); nothing otherwise."""
        return {} if self.error_control is None else self.error_control.properties()

    def step(self, tau) -> None:
        """Hold ``tau`` (Nm) over one control period: ``physics_substeps`` MuJoCo steps, or
        as many as the error control chooses (``auto``)."""
        ctrl = self._ctrl
        ctrl[0], ctrl[1] = tau
        if self.error_control is None:
            mujoco.mj_step(self.model, self.data, self.substeps)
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
