"""``observer_backstepping``: the paper's controller, the discrete observer (64)-(65) feeding the
backstepping law (21) (Calugi, Robertsson, Johansson, IROS 2002).

Its settings (``Controller``, the scenario's ``controller`` block of this type) and its three
forms: ``ObserverBackstepping``, the closed form of eq. (38) (two links, ``known``) and the
paper's fast path; ``BatchObserverBackstepping``, the same over a batch of runs; and, with
``model``, ``model_controller.ModelObserverBackstepping`` (n joints, the model from MuJoCo),
over a batch ``model_controller.BatchModelObserverBackstepping``. With ``Gamma: 0`` it is the
non-adaptive scheme of Lim, Dawson and Anderson (1996).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from ..arm import SINGULAR_RCOND, Known, Trig, TwoLinkArm, clip
from ..backstepping import BacksteppingGains, BacksteppingLaw
from ..observer import Adaptation, AdaptiveObserver
from ..schema import JOINTS, Vector, setting
from .interface import (Kind, ReferenceSample, closed_form, known_setting, model_setting,
                        payload_body_setting)


@dataclass(frozen=True, kw_only=True)
class Controller:
    """The discrete adaptive observer (64)-(65) with the backstepping law (21)."""

    type: Literal["observer_backstepping"] = setting("controller kind")
    known: Optional[Known] = known_setting()
    K: Vector = setting("1/s, observer gain, diagonal of K in (6) and (64)", check="positive",
                       length=JOINTS, per_joint=True)
    Gamma: float = setting("kg s^2/m^2, adaptation gain of (7) and (65); 0 freezes theta_hat; "
                          "one number, or one per unknown body (the diagonal of Gamma)",
                          check="nonnegative", per_body=True)
    C1: Vector = setting("1/s, diagonal of C1 in (17)", check="positive", length=JOINTS,
                        per_joint=True)
    C2: Vector = setting("1/s, diagonal of C2 in (21)", check="positive", length=JOINTS,
                        per_joint=True)
    d: Vector = setting("damping gains d_1..d_2n of (18) and (24); one number: all 2n",
                       check="positive", length=2 * JOINTS, per_joint=True)
    qdot_hat0: Vector = setting("rad/s, initial velocity estimate", length=JOINTS,
                               per_joint=True)
    theta_hat0: float = setting("kg, initial payload estimate; one per unknown body when there "
                               "are several", per_body=True)
    adaptation: Adaptation = setting("the adaptation law and its robust options",
                                    default=Adaptation())
    model: Optional[Path] = model_setting("M_hat, C_hat, G_hat of (40)-(42) from MuJoCo")
    payload_body: str = payload_body_setting("is theta_hat")
    unknown_bodies: Optional[tuple[str, ...]] = setting(
        "the bodies of controller.model whose masses are theta, one entry of theta_hat per "
        "body in this order (their true masses: the plant MJCF's, the payload's "
        "plant.payload_mass); default: [payload_body]", default=None)


class ObserverBackstepping:
    """The discrete observer (64)-(65) feeding the backstepping law (21).

    At step i: the observer advances to v_hat(i), theta_hat(i) from y(i) and step i-1; the law
    gives tau(i); psi(i), phi(i) are formed with theta_hat(i) for the next step. With
    ``Gamma = 0`` it is the non-adaptive scheme of Lim, Dawson and Anderson (1996).
    """

    oracle = False
    _trig = staticmethod(Trig.of)       # sines and cosines of y, once per step

    def __init__(self, spec: Controller, dt: float):
        self.arm = closed_form(spec)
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


# -- a batch of runs ------------------------------------------------------------------------

def _column(values) -> np.ndarray:
    return np.array([float(v) for v in values])


class _Observer(AdaptiveObserver):
    """``AdaptiveObserver`` with one value per run in every number; ``update`` and
    ``remember`` are inherited. The branches of (65)'s robust options become masks, and a
    singular M_hat(y) marks its run instead of raising."""

    def __init__(self, arm: TwoLinkArm, specs, dts):
        self.arm, self.dt = arm, _column(dts)
        self.Gamma = _column(s.Gamma for s in specs)
        self.K1, self.K2 = (_column(s.K[j] for s in specs) for j in range(2))
        self.v1, self.v2 = (_column(s.qdot_hat0[j] for s in specs) for j in range(2))
        self.theta_hat0 = _column(s.theta_hat0 for s in specs)
        self.theta_hat = self.theta_hat0.copy()
        bounds = [s.adaptation.theta_bounds for s in specs]
        self.bounded = np.array([b is not None for b in bounds])
        self.lo, self.hi = (_column(b[j] if b is not None else 0.0 for b in bounds)
                            for j in range(2))
        self.sigma = _column(s.adaptation.sigma for s in specs)
        self.dead_zone = _column(s.adaptation.dead_zone for s in specs)
        # which robust options any run has on: the others' masks are skipped (``_adapted``)
        self._options = tuple(bool(x.any()) for x in (self.dead_zone, self.sigma,
                                                      self.bounded))
        self._y = None
        zero = np.zeros(len(specs))
        self._psi = self._phi = (zero, zero)
        self.singular = np.zeros(len(specs), dtype=bool)
        self.det = self.scale = zero

    def _adapted(self, e1, e2):
        """``AdaptiveObserver._adapted`` with its branches as masks, expression for expression."""
        phi1, phi2 = self._phi
        theta = self.theta_hat
        step = theta + self.Gamma * (phi1 * e1 + phi2 * e2)                                # (65)
        dead_zone, sigma, bounded = self._options
        if dead_zone:                      # (a zero dead zone never holds back an update)
            step = np.where((np.abs(e1) < self.dead_zone) & (np.abs(e2) < self.dead_zone),
                            theta, step)
        theta = step
        if sigma:
            theta = np.where(self.sigma != 0,
                             theta - self.dt * self.sigma * (self.theta_hat - self.theta_hat0),
                             theta)
        if bounded:
            theta = np.where(self.bounded, clip(theta, self.lo, self.hi), theta)
        return theta

    def _solve(self, a, b, d, r1, r2):
        """``arm.solve2`` over the batch: a singular M_hat(y) marks its run instead of raising."""
        det = a * d - b * b
        scale = a * a + 2.0 * b * b + d * d
        self.singular = ~(np.abs(det) > SINGULAR_RCOND * scale)
        self.det, self.scale = det, scale
        return (d * r1 - b * r2) / det, (a * r2 - b * r1) / det


class _Law(BacksteppingLaw):
    """``BacksteppingLaw`` with one gain per run."""

    def __init__(self, arm: TwoLinkArm, gains: list[BacksteppingGains]):
        self.arm, self.gains = arm, gains
        self._a = tuple(_column(g.C1[j] + g.D1[j] for g in gains) for j in range(2))
        self._b = tuple(_column(g.C2[j] + g.D2[j] for g in gains) for j in range(2))


class BatchObserverBackstepping(ObserverBackstepping):
    """``ObserverBackstepping`` over a batch: ``step`` is inherited, every number an array.

    These classes set, in their own ``__init__``, every attribute their parents' set (as
    arrays): an attribute added there must be added here too (the lockstep tests fail
    otherwise)."""

    def __init__(self, specs: list[Controller], dts: list[float]):
        self.arm = TwoLinkArm(*(_column(getattr(s.known, f) for s in specs)
                                for f in ("m1", "l1", "l2", "g")))
        self.gains = [BacksteppingGains.from_design(s.C1, s.C2, s.d, s.K) for s in specs]
        self.law = _Law(self.arm, self.gains)
        self.observer = _Observer(self.arm, specs, dts)
        self.z1 = self.z2 = (0.0, 0.0)
        self._mass = (1.0, 0.0, 1.0)

    @staticmethod
    def _trig(y1, y2) -> Trig:
        """``Trig.of`` per run, with the same ``math`` functions (numpy's own sin and cos
        need not round as libm does)."""
        n = len(y1)
        cos = np.fromiter(map(math.cos, np.concatenate((y1, y2, y1 + y2)).tolist()), float,
                          3 * n)
        return Trig(cos[:n], cos[n:2 * n], np.fromiter(map(math.sin, y2.tolist()), float, n),
                    cos[2 * n:])

    def inertia_definite(self) -> np.ndarray:
        m11, m12, m22 = self._mass
        return (m11 > 0) & (m11 * m22 - m12 * m12 > 0)


def build(spec: Controller, dt: float):
    """One run's controller: on the closed form of (38) (``known``), or on the MuJoCo model
    (``model``)."""
    if spec.model is not None:
        from ..model_controller import ModelObserverBackstepping
        return ModelObserverBackstepping(spec, dt)
    return ObserverBackstepping(spec, dt)


def closed_form_batch(spec: Controller, joints: int) -> bool:
    """Whether ``BatchObserverBackstepping`` serves ``spec``: the closed form of (38)
    (``known``) on a two-joint arm."""
    return spec.known is not None and spec.model is None and joints == 2


def batchable(spec: Controller, joints: int) -> bool:
    """Whether a batch form serves ``spec``: ``BatchObserverBackstepping`` (the closed form)
    or ``model_controller.BatchModelObserverBackstepping`` (a ``model``)."""
    return closed_form_batch(spec, joints) or spec.model is not None


def lockstep(scenarios, dts, trajectories, steps):
    """The batch controller serving every run of ``scenarios``, or None (each run steps its
    own): the closed form's, or the MuJoCo-model controller's for runs of one model."""
    from .drive import InLockstep, ModelInLockstep

    specs = [s.controller for s in scenarios]
    if not all(isinstance(c, Controller) for c in specs):
        return None
    if all(closed_form_batch(c, len(s.plant.q0)) for c, s in zip(specs, scenarios)):
        return InLockstep(BatchObserverBackstepping(specs, dts), trajectories, steps)
    if all(c.model is not None for c in specs) and len({
            (c.model, tuple(c.unknown_bodies or (c.payload_body,))) for c in specs}) == 1:
        from ..model_controller import BatchModelObserverBackstepping
        return ModelInLockstep(BatchModelObserverBackstepping(specs, dts), trajectories, steps)
    return None


def alone(scenarios, dts, trajectories, steps):
    """The batch controller that drives a single run (``runner.run``), or None (its own
    ``build``): the MuJoCo-model controller's, whose arithmetic is on arrays either way
    (``kernels``), so that the run skips the one-run wrapper's conversions to tuples and
    back (the same numbers: a run in a batch equals the run alone); not the closed form's,
    whose Python floats are faster for one run than numpy on arrays of one."""
    specs = [s.controller for s in scenarios]
    if all(isinstance(c, Controller) and c.model is not None for c in specs):
        return lockstep(scenarios, dts, trajectories, steps)
    return None


KIND = Kind("observer_backstepping", Controller, build, lockstep=lockstep, batchable=batchable,
            alone=alone)
