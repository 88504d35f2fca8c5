"""Controllers: what the loop calls every control period, and the paper's controller.

A controller sees only what a real one would: the time, the measured joint positions and the
reference it is asked to track, plus its own state. It is built from the scenario's
``controller`` block and the control period alone: it never receives the plant, the true
velocity or the true payload.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from .arm import SINGULAR_RCOND, SingularMatrixError, Trig, TwoLinkArm
from .backstepping import BacksteppingGains, BacksteppingLaw
from .observer import AdaptiveObserver
from .scenario import Controller as ControllerBlock, ControllerSpec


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


# -- a batch of runs: the loop's two kinds of controller side ---------------------------------

def batchable(spec: ControllerSpec, joints: int) -> bool:
    """Whether ``BatchObserverBackstepping`` serves ``spec``: the observer-backstepping
    controller with the closed form of (38) (``known``), on a two-joint arm."""
    return (isinstance(spec, ControllerBlock) and spec.known is not None
            and spec.model is None and joints == 2)


def _column(values) -> np.ndarray:
    return np.array([float(v) for v in values])


def _clip(x, lo, hi):
    """Python's ``min(max(x, lo), hi)`` element by element, signed zeros and NaN included
    (``np.maximum`` and ``np.minimum`` differ from it on both)."""
    x = np.where(lo > x, lo, x)
    return np.where(hi < x, hi, x)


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
        if self.dead_zone.any():           # (a zero dead zone never holds back an update)
            step = np.where((np.abs(e1) < self.dead_zone) & (np.abs(e2) < self.dead_zone),
                            theta, step)
        theta = step
        if self.sigma.any():
            theta = np.where(self.sigma != 0,
                             theta - self.dt * self.sigma * (self.theta_hat - self.theta_hat0),
                             theta)
        if self.bounded.any():
            theta = np.where(self.bounded, _clip(theta, self.lo, self.hi), theta)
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

    def __init__(self, specs: list[ControllerBlock], dts: list[float]):
        self.arm = TwoLinkArm(*(_column(getattr(s.known, f) for s in specs)
                                for f in ("m1", "l1", "l2", "g")))
        self.gains = [BacksteppingGains.from_design(s.C1, s.C2, s.d, s.K) for s in specs]
        self.law = _Law(self.arm, self.gains)
        self.observer = _Observer(self.arm, specs, dts)
        self.z1 = self.z2 = (0.0, 0.0)
        self._mass = (1.0, 0.0, 1.0)

    @staticmethod
    def _trig(y1, y2) -> Trig:
        """``Trig.of`` per run, with the same ``math`` functions."""
        return Trig(*(np.array(list(map(f, x.tolist())))
                      for f, x in ((math.cos, y1), (math.cos, y2), (math.sin, y2),
                                   (math.cos, y1 + y2))))

    def inertia_definite(self) -> np.ndarray:
        m11, m12, m22 = self._mass
        return (m11 > 0) & (m11 * m22 - m12 * m12 > 0)



class InLockstep:
    """A batch controller (one lane per run, ``BatchObserverBackstepping``) as the loop drives
    it: ``step(i, y, live, active, truth)`` (``live``: the runs still going, ``active`` the
    same as a mask) gives tau (joints, runs); after it ``singular`` (run:
    ``SingularMatrixError``), ``signals`` (qdot_hat, theta_hat, z1, z2 as (width, runs)),
    ``largest`` (the largest estimate per run) and ``definite()`` (M_hat(y) positive
    definite, per run). Stopped runs' lanes hold anything."""

    def __init__(self, controller: "BatchObserverBackstepping", trajectories, steps):
        self.controller = c = controller
        runs = len(trajectories)
        self._ref = ref = np.zeros((3, 2, max(steps), runs))   # q_d, qdot_d, qddot_d; joint; step; run
        for k, t in enumerate(trajectories):
            ref[:, :, :steps[k], k] = np.stack(t).transpose(0, 2, 1)
        self.singular: dict = {}
        self._obs = c.observer

    def step(self, i: int, y, live, active, truth) -> np.ndarray:
        c, obs, ref = self.controller, self._obs, self._ref
        tau = np.array(c.step(None, tuple(y), ReferenceSample(*(tuple(ref[m, :, i])
                                                                 for m in range(3)))))
        self.singular = {k: SingularMatrixError(float(obs.det[k]), float(obs.scale[k]))
                         for k in np.flatnonzero(obs.singular & active).tolist()}
        self.largest = obs.theta_hat
        self.signals = (obs.qdot_hat, (obs.theta_hat,), c.z1, c.z2)
        return tau

    def definite(self) -> np.ndarray:
        return self.controller.inertia_definite()


class OneByOne:
    """Controllers that step one run at a time (the baselines, plug-ins, a batch of one: each
    run's own ``Controller``) under ``InLockstep``'s interface. An oracle baseline gets ground
    truth through ``truth(k)`` = (qdot, payload_mass) before its step."""

    def __init__(self, controllers, dts, trajectories, joints: int, estimates: int):
        self.controllers, self.dts = list(controllers), list(dts)
        self.refs = [list(map(ReferenceSample, *(map(tuple, x.tolist()) for x in t)))
                     for t in trajectories]
        self.oracle = [bool(getattr(c, "oracle", False)) for c in self.controllers]
        runs = len(self.controllers)
        self._tau = np.full((joints, runs), np.nan)
        self._sig = np.full((3 * joints + estimates, runs), np.nan)
        self._definite = np.ones(runs, dtype=bool)
        self._largest = np.full(runs, np.nan)
        s = self._sig
        n, p = joints, estimates
        self.signals = (s[:n], s[n:n + p], s[n + p:2 * n + p], s[2 * n + p:])   # views

    def step(self, i: int, y, live, active, truth) -> np.ndarray:
        self.singular = {}
        for k in live:
            c = self.controllers[k]
            if self.oracle[k]:                         # ... and to a marked oracle baseline
                c.observe_truth(*truth(k))
            try:
                self._tau[:, k] = c.step(i * self.dts[k], tuple(y[:, k].tolist()),
                                         self.refs[k][i])
            except SingularMatrixError as exc:
                self.singular[k] = exc
                self._largest[k] = max(c.signals()["observer/theta_hat"], key=abs)
                continue
            sig = c.signals()
            theta = sig["observer/theta_hat"]
            self._largest[k] = max(theta, key=abs)     # the largest estimate
            self._sig[:, k] = (*sig["observer/qdot_hat"], *theta, *sig["control/z1"],
                               *sig["control/z2"])
            self._definite[k] = c.inertia_definite()
        self.largest = self._largest
        return self._tau

    def definite(self) -> np.ndarray:
        return self._definite


class ModelInLockstep(InLockstep):
    """``model_controller.BatchModelObserverBackstepping`` (the MuJoCo-model controller over
    a batch, the run axis first) under ``InLockstep``'s interface."""

    def __init__(self, controller, trajectories, steps):
        self.controller = controller
        joints = trajectories[0][0].shape[1]
        self._ref = ref = np.zeros((3, max(steps), len(trajectories), joints))  # step, run
        for k, t in enumerate(trajectories):
            ref[:, :steps[k], k] = np.stack(t)
        self.singular = {}

    def step(self, i: int, y, live, active, truth) -> np.ndarray:
        c, ref = self.controller, self._ref
        tau = c.step(None, y.T, ReferenceSample(ref[0, i], ref[1, i], ref[2, i]))
        obs = c.observer
        self.singular = {k: SingularMatrixError(float(obs.det[k]), float(obs.scale[k]))
                         for k in np.flatnonzero(c.singular & active).tolist()}
        theta = obs.theta_hat
        self.largest = theta[:, 0] if theta.shape[1] == 1 else \
            np.array([max(row, key=abs) for row in theta.tolist()])     # as one run does
        self.signals = (obs.qdot_hat.T, theta.T, c.z1.T, c.z2.T)
        return tau.T
