"""Baseline controllers to compare the paper's against.

- ``PDGravityController`` (``pd_gravity``): what practitioners do: PD on a low-pass-filtered
  finite difference of the measured positions, plus gravity compensation with a nominal
  payload;
- ``ErlicLuPDController`` (``erlic_lu_pd``): the reduced-order adaptive observer (64)-(65)
  feeding a PD law with the estimated gravity term, the combination of Erlic and Lu (IEEE T-RA
  11(2), 1995), the paper's reference [1];
- ``ComputedTorqueOracle`` (``computed_torque_true_velocity``): computed torque given the TRUE
  velocity and payload. It is an oracle, the only controller the runner hands ground truth
  (``oracle = True``, through ``observe_truth``); it bounds what any output-feedback scheme
  could do.

Each has two forms: the two-link closed form of eq. (38) (``controller.known``) and the n-joint
form on the controller's own MuJoCo model (``model``, a ``nominal.NominalModel``: ``ModelPDGravity``,
``ModelErlicLuPD``, ``ModelComputedTorqueOracle``; ``MODEL_KINDS``), which the tests check
against the closed form on the two-link arm.

The non-adaptive observer-backstepping scheme of Lim, Dawson and Anderson (1996), which the
paper extends, is ``observer_backstepping`` with ``Gamma: 0``. ``DEFAULTS`` holds the gains
``robobs compare-controllers`` uses for a type the scenario does not configure.
"""

from __future__ import annotations

import math

import numpy as np

from .arm import Trig, TwoLinkArm
from .controller import ReferenceSample
from .observer import AdaptiveObserver
from .scenario import ComputedTorqueOracle as OracleSpec
from .scenario import ErlicLuPD as ErlicLuSpec
from .scenario import PDGravity as PDSpec
from .model_controller import ModelObserver, definite
from .nominal import NominalModel

_NAN = (math.nan, math.nan)

#: gains for compare-controllers when the scenario names a type without configuring it; the
#: rest (known, K, Gamma, qdot_hat0, theta_hat0) comes from the scenario's own controller
DEFAULTS = {
    "pd_gravity": {"Kp": [100.0, 50.0], "Kd": [20.0, 10.0], "velocity_filter": 50.0},
    "erlic_lu_pd": {"Kp": [100.0, 50.0], "Kd": [20.0, 10.0]},
    "computed_torque_true_velocity": {"Kp": [100.0, 100.0], "Kd": [20.0, 20.0]},
}

#: the gains for an arm of n != 2 joints, one number for every joint; pd_gravity's Kd and
#: filter suit the Panda's light wrist too (Kd 20 with a 50 1/s filter makes its joint 7 unstable)
DEFAULTS_N = {
    "pd_gravity": {"Kp": 100.0, "Kd": 10.0, "velocity_filter": 100.0},
    "erlic_lu_pd": {"Kp": 100.0, "Kd": 20.0},
    "computed_torque_true_velocity": {"Kp": 100.0, "Kd": 20.0},
}


def _arm(spec) -> TwoLinkArm:
    k = spec.known
    return TwoLinkArm(m1=k.m1, l1=k.l1, l2=k.l2, g=k.g)


class PDGravityController:
    """tau = Kp (q_d - y) + Kd (qdot_d - v_f) + G(y; m_nominal), v_f the filtered difference."""

    oracle = False

    def __init__(self, spec: PDSpec, dt: float):
        self.arm, self.dt = _arm(spec), dt
        self.Kp, self.Kd = tuple(spec.Kp), tuple(spec.Kd)
        self.alpha = 1.0 - math.exp(-spec.velocity_filter * dt)   # exact first-order hold
        self.payload = spec.gravity_payload
        self.v = (0.0, 0.0)
        self._y = None
        self.z1 = _NAN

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
                "control/z2": _NAN}

    def inertia_definite(self) -> bool:
        return True


class ErlicLuPDController:
    """tau = Kp (q_d - y) + Kd (qdot_d - v_hat) + G_hat(y; theta_hat), observer (64)-(65)."""

    oracle = False

    def __init__(self, spec: ErlicLuSpec, dt: float):
        self.arm = _arm(spec)
        self.Kp, self.Kd = tuple(spec.Kp), tuple(spec.Kd)
        self.observer = AdaptiveObserver(self.arm, spec.K, spec.Gamma, dt, spec.qdot_hat0,
                                         spec.theta_hat0, spec.adaptation)
        self.z1 = _NAN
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
                "control/z1": self.z1, "control/z2": _NAN}

    def inertia_definite(self) -> bool:
        m11, m12, m22 = self.arm.mass_matrix(self._trig, self.observer.theta_hat)
        return m11 > 0 and m11 * m22 - m12 * m12 > 0


class ComputedTorqueOracle:
    """tau = M(y)(qddot_d + Kd (qdot_d - qdot) + Kp (q_d - y)) + C(y, qdot) qdot + G(y), with
    the TRUE velocity qdot and payload m2 (ground truth, given by the runner)."""

    oracle = True

    def __init__(self, spec: OracleSpec, dt: float):
        self.arm = _arm(spec)
        self.Kp, self.Kd = tuple(spec.Kp), tuple(spec.Kd)
        self._qdot, self._m2 = (0.0, 0.0), math.nan
        self.z1 = _NAN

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
                "control/z1": self.z1, "control/z2": _NAN}

    def inertia_definite(self) -> bool:
        return True


# -- n joints, on the controller's own MuJoCo model ------------------------------------------

def _nominal(spec) -> NominalModel:
    """The controller's model of ``spec.model``, the mass of ``spec.payload_body`` its one
    parameter; compiled here, its own copy."""
    return NominalModel(spec.model, (spec.payload_body,), where=f"controller.model {spec.model}")


def _pd(Kp, Kd, y, ref, v) -> np.ndarray:
    """Kp (q_d - y) + Kd (qdot_d - v), the gains diagonal."""
    return Kp * (np.asarray(ref.q) - y) + Kd * (np.asarray(ref.qdot) - v)


class ModelPDGravity:
    """``PDGravityController`` for n joints: G_hat(y) = C_hat(y, 0) 0 + G_hat(y), the nominal
    model's bias at zero velocity with the payload ``gravity_payload``."""

    oracle = False

    def __init__(self, spec: PDSpec, dt: float):
        self.model = _nominal(spec)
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


class ModelErlicLuPD:
    """``ErlicLuPDController`` for n joints: ``model_controller.ModelObserver`` ((64)-(65))
    feeding tau = Kp (q_d - y) + Kd (qdot_d - v_hat) + G_hat(y; theta_hat)."""

    oracle = False

    def __init__(self, spec: ErlicLuSpec, dt: float):
        self.model = _nominal(spec)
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


class ModelComputedTorqueOracle:
    """``ComputedTorqueOracle`` for n joints: tau = M(y) w + C(y, qdot) qdot + G(y), w =
    qddot_d + Kd (qdot_d - qdot) + Kp (q_d - y), from the controller's model with its payload
    body at the TRUE mass and the TRUE velocity (ground truth, given by the runner)."""

    oracle = True

    def __init__(self, spec: OracleSpec, dt: float):
        self.model = _nominal(spec)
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


#: the n-joint baselines by type, for a spec with ``model``
MODEL_KINDS = {"pd_gravity": ModelPDGravity, "erlic_lu_pd": ModelErlicLuPD,
               "computed_torque_true_velocity": ModelComputedTorqueOracle}
