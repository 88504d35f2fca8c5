"""``pd_gravity``: what practitioners do, a baseline to compare the paper's controller against:
PD on a low-pass-filtered finite difference of the measured positions, plus gravity
compensation with a nominal payload. Two forms: the closed form of eq. (38) (``known``) and, with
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


@dataclass(frozen=True, kw_only=True)
class PDGravity:
    """A practitioner's baseline: PD on a low-pass-filtered finite difference of the measured
    positions, plus gravity compensation with a nominal payload."""

    type: Literal["pd_gravity"] = setting("controller kind")
    known: Optional[Known] = known_setting()
    Kp: Vector = setting("Nm/rad, proportional gains", check="nonnegative", length=JOINTS,
                        per_joint=True)
    Kd: Vector = setting("Nm s/rad, derivative gains", check="nonnegative", length=JOINTS,
                        per_joint=True)
    velocity_filter: float = setting("1/s, cutoff of the first-order low-pass on the finite "
                                    "difference (y(i) - y(i-1)) / Delta", check="positive")
    gravity_payload: Optional[float] = setting("kg, the payload assumed in the gravity term G(q); "
                                              "none: no gravity compensation", default=None)
    model: Optional[Path] = model_setting()
    payload_body: str = payload_body_setting()


class PDGravityController:
    """tau = Kp (q_d - y) + Kd (qdot_d - v_f) + G(y; m_nominal), v_f the filtered difference."""

    oracle = False

    def __init__(self, spec: PDGravity, dt: float):
        self.arm, self.dt = closed_form(spec), dt
        self.Kp, self.Kd = tuple(spec.Kp), tuple(spec.Kd)
        self.alpha = 1.0 - math.exp(-spec.velocity_filter * dt)   # exact first-order hold
        self.payload = spec.gravity_payload
        self.v = (0.0, 0.0)
        self._y = None
        self.z1 = NAN_PAIR

    def step(self, t: float, y, ref: ReferenceSample):
        if self._y is not None:
            a, dt = self.alpha, self.dt
            self.v = tuple(v + a * ((yj - pj) / dt - v) for v, yj, pj in zip(self.v, y, self._y))
        self._y = y
        g = (self.arm.gravity_terms(Trig.of(*y), self.payload) if self.payload is not None
             else (0.0, 0.0))
        self.z1 = (y[0] - ref.q[0], y[1] - ref.q[1])
        return tuple(kp * (qd - yj) + kd * (vd - v) + gj for kp, kd, qd, yj, vd, v, gj in
                     zip(self.Kp, self.Kd, ref.q, y, ref.qdot, self.v, g))

    def signals(self):
        m = self.payload if self.payload is not None else math.nan
        return {"observer/qdot_hat": self.v, "observer/theta_hat": (m,), "control/z1": self.z1,
                "control/z2": NAN_PAIR}

    def inertia_definite(self) -> bool:
        return True


def _pd(Kp, Kd, y, ref, v) -> np.ndarray:
    """Kp (q_d - y) + Kd (qdot_d - v), the gains diagonal."""
    return Kp * (np.asarray(ref.q) - y) + Kd * (np.asarray(ref.qdot) - v)


class ModelPDGravity:
    """``PDGravityController`` for n joints: G_hat(y) = C_hat(y, 0) 0 + G_hat(y), the nominal
    model's bias at zero velocity with the payload ``gravity_payload``."""

    oracle = False

    def __init__(self, spec: PDGravity, dt: float):
        self.model = nominal(spec)
        n = self.model.n
        self.Kp, self.Kd = np.asarray(spec.Kp, dtype=float), np.asarray(spec.Kd, dtype=float)
        self.dt, self.alpha = dt, 1.0 - math.exp(-spec.velocity_filter * dt)
        self.payload = spec.gravity_payload
        self.v, self._y, self._zero = np.zeros(n), None, np.zeros(n)
        self.z1 = np.full(n, math.nan)

    def step(self, t: float, y, ref: ReferenceSample):
        y = np.asarray(y, dtype=float)
        if self._y is not None:
            self.v = self.v + self.alpha * ((y - self._y) / self.dt - self.v)
        self._y = y
        g = (self.model.dynamics(y, self._zero).bias_force([self.payload])
             if self.payload is not None else self._zero)
        self.z1 = y - np.asarray(ref.q)
        return tuple((_pd(self.Kp, self.Kd, y, ref, self.v) + g).tolist())

    def signals(self):
        m = self.payload if self.payload is not None else math.nan
        nan = (math.nan,) * len(self.v)
        return {"observer/qdot_hat": tuple(self.v.tolist()), "observer/theta_hat": (m,),
                "control/z1": tuple(self.z1.tolist()), "control/z2": nan}

    def inertia_definite(self) -> bool:
        return True


def build(spec: PDGravity, dt: float):
    return ModelPDGravity(spec, dt) if spec.model is not None else PDGravityController(spec, dt)


def compare(shared: dict, joints: int) -> dict:
    """Its block in compare-controllers: the scenario controller's model, its theta_hat0 as the
    gravity payload; pd_gravity's Kd and filter on n != 2 joints suit the Panda's light wrist
    too (Kd 20 with a 50 1/s filter makes its joint 7 unstable)."""
    return {**model_block(shared),
            **gains({"Kp": [100.0, 50.0], "Kd": [20.0, 10.0], "velocity_filter": 50.0},
                    {"Kp": 100.0, "Kd": 10.0, "velocity_filter": 100.0}, joints),
            "gravity_payload": shared.get("theta_hat0")}


KIND = Kind("pd_gravity", PDGravity, build, compare=compare)
