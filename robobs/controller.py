"""Controllers: what the loop calls every control period, and the paper's controller.

A controller sees only what a real one would: the time, the measured joint positions and the
reference it is asked to track, plus its own state. It is built from the scenario's
``controller`` block and the control period alone: it never receives the plant, the true
velocity or the true payload.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from .arm import Trig, TwoLinkArm
from .backstepping import BacksteppingGains, BacksteppingLaw
from .observer import AdaptiveObserver
from .scenario import ControllerSpec


class ReferenceSample(NamedTuple):
    """The reference at one control step, per joint: q_d (rad), qdot_d (rad/s), qddot_d
    (rad/s^2)."""

    q: tuple[float, float]
    qdot: tuple[float, float]
    qddot: tuple[float, float]


class Controller(Protocol):
    """One control step: measurement in, torque out; ``signals`` for the recording
    (``observer/qdot_hat``, ``observer/theta_hat``, ``control/z1``, ``control/z2``; NaN where a
    controller has no such quantity). ``oracle`` is True only for a baseline that the runner
    hands ground truth through ``observe_truth(qdot, payload_mass)`` before each step."""

    oracle: bool

    def step(self, t: float, y: tuple[float, float], ref: ReferenceSample
             ) -> tuple[float, float]: ...

    def signals(self) -> dict[str, tuple[float, ...]]: ...

    def inertia_definite(self) -> bool: ...


class ObserverBackstepping:
    """The discrete observer (64)-(65) feeding the backstepping law (21).

    At step i: the observer advances to v_hat(i), theta_hat(i) from y(i) and step i-1; the law
    gives tau(i); psi(i), phi(i) are formed with theta_hat(i) for the next step. With
    ``Gamma = 0`` it is the non-adaptive scheme of Lim, Dawson and Anderson (1996).
    """

    oracle = False
    _trig = staticmethod(Trig.of)       # sines and cosines of y, once per step

    def __init__(self, spec: ControllerSpec, dt: float):
        k = spec.known
        self.arm = TwoLinkArm(m1=k.m1, l1=k.l1, l2=k.l2, g=k.g)
        self.gains = BacksteppingGains.from_design(spec.C1, spec.C2, spec.d, spec.K)
        self.law = BacksteppingLaw(self.arm, self.gains)
        self.observer = AdaptiveObserver(self.arm, spec.K, spec.Gamma, dt, spec.qdot_hat0,
                                         spec.theta_hat0, spec.adaptation)
        self.z1 = self.z2 = (0.0, 0.0)
        self._mass = (1.0, 0.0, 1.0)

    def step(self, t: float, y: tuple[float, float], ref: ReferenceSample
             ) -> tuple[float, float]:
        obs, law = self.observer, self.law
        y1, y2 = y
        obs.update(y1, y2)
        v1, v2 = obs.v1, obs.v2
        z11, z21 = law.errors(0, y1, v1, ref.q[0], ref.qdot[0])
        z12, z22 = law.errors(1, y2, v2, ref.q[1], ref.qdot[1])
        self.z1, self.z2 = (z11, z12), (z21, z22)
        trig = self._trig(y1, y2)
        self._mass = mass = self.arm.mass_matrix(trig, obs.theta_hat)      # M_hat(y), once
        bias = self.arm.bias(trig, v1, v2, obs.theta_hat)
        tau = law.torque(mass, bias, law.desired_acceleration(0, z11, z21, ref.qddot[0]),
                         law.desired_acceleration(1, z12, z22, ref.qddot[1]))
        obs.remember(trig, tau[0], tau[1], mass, bias)
        return tau

    def signals(self) -> dict[str, tuple[float, ...]]:
        obs = self.observer
        return {"observer/qdot_hat": obs.qdot_hat, "observer/theta_hat": (obs.theta_hat,),
                "control/z1": self.z1, "control/z2": self.z2}

    def inertia_definite(self) -> bool:
        """Whether M_hat(y) at this step's y and theta_hat is positive definite."""
        m11, m12, m22 = self._mass
        return m11 > 0 and m11 * m22 - m12 * m12 > 0


def make_controller(spec: ControllerSpec, dt: float) -> Controller:
    """The controller named by ``spec.type``, from its spec and the control period only; the
    observer-backstepping controller with a ``model`` is ``model_controller``'s n-joint one."""
    from . import baselines

    if getattr(spec, "model", None) is not None:     # the controller's model from MuJoCo
        from .model_controller import ModelObserverBackstepping
        if spec.type in baselines.MODEL_KINDS:
            return baselines.MODEL_KINDS[spec.type](spec, dt)
        return ModelObserverBackstepping(spec, dt)
    kinds = {"observer_backstepping": ObserverBackstepping,
             "pd_gravity": baselines.PDGravityController,
             "erlic_lu_pd": baselines.ErlicLuPDController,
             "computed_torque_true_velocity": baselines.ComputedTorqueOracle}
    return kinds[spec.type](spec, dt)
