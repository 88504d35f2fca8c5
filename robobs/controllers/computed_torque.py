"""``computed_torque_true_velocity``: computed torque given the TRUE velocity and payload. An
oracle, the only controller the loop hands ground truth (``oracle = True``, through
``observe_truth``); it bounds what any output-feedback scheme could do, and is marked as an
oracle everywhere it is shown. Two forms: the closed form of eq. (38) (``known``) and, with
``model``, the n-joint one on the controller's own MuJoCo model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from ..arm import Known, Trig
from ..schema import JOINTS, Vector, setting
from .interface import (NAN_PAIR, Kind, ReferenceSample, closed_form, gains, known_setting,
                        model_block, model_setting, nominal, payload_body_setting)
from .pd_gravity import _pd


@dataclass(frozen=True, kw_only=True)
class ComputedTorqueOracle:
    """The ideal reference: computed torque given the TRUE velocity and payload (an oracle
    baseline; the only controller allowed ground truth)."""

    type: Literal["computed_torque_true_velocity"] = setting("controller kind")
    known: Optional[Known] = known_setting("the parameters of eq. (38) besides the payload")
    Kp: Vector = setting("1/s^2, position gains of the error dynamics", check="nonnegative",
                        length=JOINTS, per_joint=True)
    Kd: Vector = setting("1/s, velocity gains of the error dynamics", check="nonnegative",
                        length=JOINTS, per_joint=True)
    model: Optional[Path] = model_setting()
    payload_body: str = payload_body_setting("is set to the true payload")


class ComputedTorque:
    """tau = M(y)(qddot_d + Kd (qdot_d - qdot) + Kp (q_d - y)) + C(y, qdot) qdot + G(y), with
    the TRUE velocity qdot and payload m2 (ground truth, given by the runner)."""

    oracle = True

    def __init__(self, spec: ComputedTorqueOracle, dt: float):
        self.arm = closed_form(spec)
        self.Kp, self.Kd = tuple(spec.Kp), tuple(spec.Kd)
        self._qdot, self._m2 = (0.0, 0.0), math.nan
        self.z1 = NAN_PAIR

    def observe_truth(self, qdot, payload_mass: float) -> None:
        """Ground truth, for this oracle only: the true velocity (rad/s) and payload (kg)."""
        self._qdot, self._m2 = tuple(qdot), float(payload_mass)

    def step(self, t: float, y, ref: ReferenceSample):
        v1, v2 = self._qdot
        trig = Trig.of(y[0], y[1])
        w = [qdd + kd * (vd - v) + kp * (qd - yj) for qdd, kd, vd, v, kp, qd, yj in
             zip(ref.qddot, self.Kd, ref.qdot, self._qdot, self.Kp, ref.q, y)]
        m11, m12, m22 = self.arm.mass_matrix(trig, self._m2)
        b1, b2 = self.arm.bias(trig, v1, v2, self._m2)
        self.z1 = (y[0] - ref.q[0], y[1] - ref.q[1])
        return m11 * w[0] + m12 * w[1] + b1, m12 * w[0] + m22 * w[1] + b2

    def signals(self):
        return {"observer/qdot_hat": self._qdot, "observer/theta_hat": (self._m2,),
                "control/z1": self.z1, "control/z2": NAN_PAIR}

    def inertia_definite(self) -> bool:
        return True


class ModelComputedTorque:
    """``ComputedTorque`` for n joints: tau = M(y) w + C(y, qdot) qdot + G(y), w =
    qddot_d + Kd (qdot_d - qdot) + Kp (q_d - y), from the controller's model with its payload
    body at the TRUE mass and the TRUE velocity (ground truth, given by the runner)."""

    oracle = True

    def __init__(self, spec: ComputedTorqueOracle, dt: float):
        self.model = nominal(spec)
        n = self.model.n
        self.Kp, self.Kd = np.asarray(spec.Kp, dtype=float), np.asarray(spec.Kd, dtype=float)
        self._qdot, self._m2 = np.zeros(n), math.nan
        self.z1 = np.full(n, math.nan)

    def observe_truth(self, qdot, payload_mass: float) -> None:
        """Ground truth, for this oracle only: the true velocity (rad/s) and payload (kg)."""
        self._qdot, self._m2 = np.array(qdot, dtype=float), float(payload_mass)

    def step(self, t: float, y, ref: ReferenceSample):
        y = np.asarray(y, dtype=float)
        w = np.asarray(ref.qddot) + _pd(self.Kp, self.Kd, y, ref, self._qdot)
        mass, bias = self.model.dynamics(y, self._qdot).at([self._m2])
        self.z1 = y - np.asarray(ref.q)
        return tuple((mass @ w + bias).tolist())

    def signals(self):
        return {"observer/qdot_hat": tuple(self._qdot.tolist()), "observer/theta_hat": (self._m2,),
                "control/z1": tuple(self.z1.tolist()), "control/z2": (math.nan,) * len(self._qdot)}

    def inertia_definite(self) -> bool:
        return True


def build(spec: ComputedTorqueOracle, dt: float):
    return ModelComputedTorque(spec, dt) if spec.model is not None else ComputedTorque(spec, dt)


def compare(shared: dict, joints: int) -> dict:
    """Its block in compare-controllers: the scenario controller's model, gains of its own."""
    return {**model_block(shared), **gains({"Kp": [100.0, 100.0], "Kd": [20.0, 20.0]},
                                           {"Kp": 100.0, "Kd": 20.0}, joints)}


KIND = Kind("computed_torque_true_velocity", ComputedTorqueOracle, build, oracle=True,
            compare=compare)
