"""``erlic_lu_pd``: the reduced-order adaptive observer (64)-(65) feeding a PD law with the
estimated gravity term, the combination of Erlic and Lu (IEEE T-RA 11(2), 1995), the paper's
reference [1]. Two forms: the closed form of eq. (38) (``known``) and, with ``model``, the
n-joint one on the controller's own MuJoCo model (``model_controller.ModelObserver``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from ..arm import Known, Trig
from ..model_controller import ModelObserver, definite
from ..observer import Adaptation, AdaptiveObserver
from ..schema import JOINTS, Vector, setting
from .interface import (NAN_PAIR, Kind, ReferenceSample, closed_form, gains, known_setting,
                        model_block, model_setting, nominal, payload_body_setting)
from .pd_gravity import _pd


@dataclass(frozen=True, kw_only=True)
class ErlicLuPD:
    """The reduced-order adaptive observer (64)-(65) feeding a PD law with the estimated gravity
    term (Erlic and Lu, IEEE T-RA 11(2), 1995: the paper's reference [1])."""

    type: Literal["erlic_lu_pd"] = setting("controller kind")
    known: Optional[Known] = known_setting()
    K: Vector = setting("1/s, observer gain of (64)", check="positive", length=JOINTS,
                       per_joint=True)
    Gamma: float = setting("kg s^2/m^2, adaptation gain of (65)", check="nonnegative")
    Kp: Vector = setting("Nm/rad, proportional gains", check="nonnegative", length=JOINTS,
                        per_joint=True)
    Kd: Vector = setting("Nm s/rad, derivative gains on qdot_d - v_hat", check="nonnegative",
                        length=JOINTS, per_joint=True)
    qdot_hat0: Vector = setting("rad/s, initial velocity estimate", length=JOINTS,
                               per_joint=True)
    theta_hat0: float = setting("kg, initial payload estimate")
    adaptation: Adaptation = setting("the adaptation law and its robust options",
                                    default=Adaptation())
    model: Optional[Path] = model_setting()
    payload_body: str = payload_body_setting()


class ErlicLuPDController:
    """tau = Kp (q_d - y) + Kd (qdot_d - v_hat) + G_hat(y; theta_hat), observer (64)-(65)."""

    oracle = False

    def __init__(self, spec: ErlicLuPD, dt: float):
        self.arm = closed_form(spec)
        self.Kp, self.Kd = tuple(spec.Kp), tuple(spec.Kd)
        self.observer = AdaptiveObserver(self.arm, spec.K, spec.Gamma, dt, spec.qdot_hat0,
                                         spec.theta_hat0, spec.adaptation)
        self.z1 = NAN_PAIR
        self._trig = None

    def step(self, t: float, y, ref: ReferenceSample):
        obs = self.observer
        obs.update(y[0], y[1])
        self._trig = trig = Trig.of(y[0], y[1])
        g = self.arm.gravity_terms(trig, obs.theta_hat)
        self.z1 = (y[0] - ref.q[0], y[1] - ref.q[1])
        tau = tuple(kp * (qd - yj) + kd * (vd - v) + gj for kp, kd, qd, yj, vd, v, gj in
                    zip(self.Kp, self.Kd, ref.q, y, ref.qdot, obs.qdot_hat, g))
        obs.remember(trig, tau[0], tau[1])
        return tau

    def signals(self):
        obs = self.observer
        return {"observer/qdot_hat": obs.qdot_hat, "observer/theta_hat": (obs.theta_hat,),
                "control/z1": self.z1, "control/z2": NAN_PAIR}

    def inertia_definite(self) -> bool:
        m11, m12, m22 = self.arm.mass_matrix(self._trig, self.observer.theta_hat)
        return m11 > 0 and m11 * m22 - m12 * m12 > 0


class ModelErlicLuPD:
    """``ErlicLuPDController`` for n joints: ``model_controller.ModelObserver`` ((64)-(65))
    feeding tau = Kp (q_d - y) + Kd (qdot_d - v_hat) + G_hat(y; theta_hat)."""

    oracle = False

    def __init__(self, spec: ErlicLuPD, dt: float):
        self.model = nominal(spec)
        n = self.model.n
        self.Kp, self.Kd = np.asarray(spec.Kp, dtype=float), np.asarray(spec.Kd, dtype=float)
        self.observer = ModelObserver(self.model, spec.K, spec.Gamma, dt, spec.qdot_hat0,
                                      spec.theta_hat0, spec.adaptation)
        self._zero, self._mass = np.zeros(n), np.eye(n)
        self.z1 = np.full(n, math.nan)

    def step(self, t: float, y, ref: ReferenceSample):
        y = np.asarray(y, dtype=float)
        obs = self.observer
        obs.update(y)                                                      # (64)-(65)
        dyn, self._mass, bias = obs.terms(y)                               # at (y, v_hat)
        g = self.model.dynamics(y, self._zero).bias_force(obs.theta)       # G_hat(y)
        self.z1 = y - np.asarray(ref.q)
        tau = _pd(self.Kp, self.Kd, y, ref, obs.v) + g
        obs.remember(dyn, self._mass, bias, tau)                           # psi, phi (i)
        return tuple(tau.tolist())

    def signals(self):
        obs = self.observer
        return {"observer/qdot_hat": tuple(obs.v.tolist()),
                "observer/theta_hat": tuple(obs.theta.tolist()),
                "control/z1": tuple(self.z1.tolist()), "control/z2": (math.nan,) * len(obs.v)}

    def inertia_definite(self) -> bool:
        return definite(self._mass)


def build(spec: ErlicLuPD, dt: float):
    return ModelErlicLuPD(spec, dt) if spec.model is not None else ErlicLuPDController(spec, dt)


def compare(shared: dict, joints: int) -> dict:
    """Its block in compare-controllers: the scenario controller's model and observer (K,
    Gamma, initial estimates, adaptation), PD gains of its own."""
    return {**model_block(shared),
            **gains({"Kp": [100.0, 50.0], "Kd": [20.0, 10.0]}, {"Kp": 100.0, "Kd": 20.0}, joints),
            **{k: shared[k] for k in ("K", "Gamma", "qdot_hat0", "theta_hat0", "adaptation")
               if k in shared}}


KIND = Kind("erlic_lu_pd", ErlicLuPD, build, compare=compare)
