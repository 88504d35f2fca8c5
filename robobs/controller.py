"""Controllers: what the loop calls every control period, and the paper's controller.

A controller sees only what a real one would: the time, the measured joint positions and the
reference it is asked to track, plus its own state. It is built from the scenario's
``controller`` block and the control period alone: it never receives the plant, the true
velocity or the true payload.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from . import backstepping
from .arm import TwoLinkArm
from .observer import AdaptiveObserver
from .scenario import Controller as ControllerSpec


class ReferenceSample(NamedTuple):
    """The reference at one control step: q_d (rad), qdot_d (rad/s), qddot_d (rad/s^2)."""

    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray


class Controller(Protocol):
    """One control step: measurement in, torque out; ``signals`` for the recording."""

    def step(self, t: float, y: np.ndarray, ref: ReferenceSample) -> np.ndarray: ...

    def signals(self) -> dict[str, np.ndarray]: ...


class ObserverBackstepping:
    """The discrete observer (64)-(65) feeding the backstepping law (21).

    At step i: the observer advances to v_hat(i), theta_hat(i) from y(i) and step i-1; the law
    gives tau(i); psi(i), phi(i) are formed with theta_hat(i) for the next step.
    """

    def __init__(self, spec: ControllerSpec, dt: float):
        k = spec.known
        self.arm = TwoLinkArm(m1=k.m1, l1=k.l1, l2=k.l2, g=k.g)
        self.gains = backstepping.BacksteppingGains.from_design(spec.C1, spec.C2, spec.d, spec.K)
        self.observer = AdaptiveObserver(self.arm, spec.K, spec.Gamma, dt,
                                         np.asarray(spec.qdot_hat0), spec.theta_hat0)
        self._z1 = self._z2 = np.zeros(2)

    def step(self, t: float, y: np.ndarray, ref: ReferenceSample) -> np.ndarray:
        obs = self.observer
        obs.update(y)
        tau, self._z1, self._z2 = backstepping.torque(
            self.arm, self.gains, y, obs.qdot_hat, obs.theta_hat, ref.q, ref.qdot, ref.qddot)
        obs.remember(tau)
        return tau

    def signals(self) -> dict[str, np.ndarray]:
        obs = self.observer
        return {"observer/qdot_hat": obs.qdot_hat, "observer/theta_hat": obs.theta_hat,
                "control/z1": self._z1, "control/z2": self._z2}

    def inertia_definite(self, y: np.ndarray) -> bool:
        """Whether M_hat(y) is positive definite at the current theta_hat (det > 0, m11 > 0)."""
        th = self.observer.theta_hat
        return self.arm.inertia_det(y, th) > 0 and self.arm.inertia(y, th)[0, 0] > 0


def make_controller(spec: ControllerSpec, dt: float) -> Controller:
    """The controller named by ``spec.type``, from its spec and the control period only."""
    if spec.type == "observer_backstepping":
        return ObserverBackstepping(spec, dt)
    raise ValueError(f"unknown controller type {spec.type!r}")
