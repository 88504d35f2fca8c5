"""The observer (64)-(65) and the law (21)-(24) in n-joint vector form, on a MuJoCo model.

Calugi, Robertsson, Johansson, IROS 2002, sections 5 and Appendix B, for any n joints: the
controller's model is ``controller.model`` (an MJCF file, ``nominal.NominalModel``) with the
masses of ``controller.unknown_bodies`` as theta (p unknown parameters; by default the mass of
``controller.payload_body`` alone, p = 1). Per step i:

.. math::

    \\hat x_1(i) = (I - \\Delta K)\\hat x_1(i-1) + \\Delta\\psi(i-1) + K[y(i) - y(i-1)]  \\quad (64)

    \\hat\\theta(i) = \\hat\\theta(i-1)
        + \\Gamma\\varphi^T(i-1)[\\Delta\\hat x_1(i-1) - y(i) + y(i-1)]               \\quad (65)

    z_1 = y - q_d \\ (14), \\quad \\alpha_1 = -(C_1 + D_1) z_1 + \\dot q_d \\ (17), \\quad
    z_2 = \\hat x_1 - \\alpha_1 \\ (15)

    \\tau = \\hat M(y) w + \\hat C(y, \\hat x_1)\\hat x_1 + \\hat G(y), \\quad
    w = -[-(C_1 + D_1)^2 z_1 + (C_1 + D_1) z_2 - \\ddot q_d + (C_2 + D_2) z_2 + z_1]  \\quad (21)

with D1 of (18) and D2 of (24) (``backstepping.BacksteppingGains``), psi(i) = M_hat^-1 (tau -
C_hat v_hat - G_hat) and phi(i), n x p, column k = M_k psi + b_k (the regressor of Property
5), both at step i; Gamma is diagonal, p x p. The gains are diagonal, so every product with
K, C1, C2, D1, D2 is element-wise: the arithmetic is written on arrays whose last axis is the
joint (shape (..., n)), so the same code serves a batch of runs, (runs, n). The robust options of (65) are ``observer``'s (projection,
sigma-modification, dead zone), with the same semantics, per unknown body: each theta_hat_k is
projected onto its own [lo_k, hi_k] and leaks towards its own theta_hat0_k; the dead zone is
on the innovation, shared.

``controller.ObserverBackstepping`` (the closed form of (38), two links) stays the paper's fast
path and this class's independent check (tests/test_model_controller.py).
"""

from __future__ import annotations

import numpy as np

from .backstepping import BacksteppingGains
from .nominal import NominalModel, solve
from .scenario import ControllerSpec


def errors(a, y, v_hat, qd, qdot_d):
    """(z1, z2): z1 = y - q_d (14), z2 = v_hat - alpha1 (15), alpha1 = -a z1 + qdot_d (17);
    ``a`` = diag(C1 + D1)."""
    z1 = y - qd
    return z1, v_hat - (-a * z1 + qdot_d)


def desired_acceleration(a, b, z1, z2, qddot_d):
    """w, minus the bracket of (21): what M_hat^-1 (tau - C_hat v_hat - G_hat) must equal;
    ``a`` = diag(C1 + D1), ``b`` = diag(C2 + D2)."""
    return -(-a * a * z1 + a * z2 - qddot_d + b * z2 + z1)


def adapted(theta, theta0, phi, e, Gamma, dt, sigma, dead_zone, bounds):
    """theta_hat(i) by (65) with its robust options, ``observer.AdaptiveObserver._adapted`` in
    vector form: ``phi`` (..., n, p), the innovation ``e`` (..., n), theta (..., p);
    ``Gamma`` (p,), the diagonal of Gamma; ``bounds`` None or (lo, hi), each (p,)."""
    step = Gamma * np.einsum("...jk,...j->...k", phi, e)                          # (65)
    moving = ~np.all(np.abs(e) < dead_zone, axis=-1, keepdims=True)              # dead zone
    out = theta + np.where(moving, step, 0.0)
    if sigma:
        out = out - dt * sigma * (theta - theta0)                                # sigma-mod.
    if bounds is not None:                                                       # projection
        out = np.where(bounds[0] > out, bounds[0], out)
        out = np.where(bounds[1] < out, bounds[1], out)
    return out


class ModelObserver:
    """The observer (64)-(65) on a ``NominalModel``: x1_hat = v_hat and theta_hat, one mass
    per unknown body of the model (p = ``model.p``; ``Gamma``, ``theta_hat0`` and the bounds a
    number or one per body).

    Shared by ``ModelObserverBackstepping`` and ``baselines.ModelErlicLuPD``: per step,
    ``update(y)`` applies (64)-(65) with psi(i-1) and phi(i-1), then the law computes tau from
    ``terms(y)`` and ``remember`` stores psi(i) and phi(i) for the next step.
    """

    def __init__(self, model: NominalModel, K, Gamma, dt: float, qdot_hat0, theta_hat0,
                 adaptation):
        n, p = model.n, model.p
        self.model = model
        self.K, self.dt = np.asarray(K, dtype=float), float(dt)
        self.Gamma = np.broadcast_to(np.asarray(Gamma, dtype=float), (p,))      # diag, (65)
        self.sigma, self.dead_zone = adaptation.sigma, adaptation.dead_zone
        self.bounds = None if adaptation.theta_bounds is None else \
            tuple(np.asarray(adaptation.theta_bounds, dtype=float).reshape(p, 2).T)  # lo, hi
        self.v = np.array(qdot_hat0, dtype=float)                          # v_hat = x1_hat
        self.theta = self.theta0 = np.array(theta_hat0, dtype=float).reshape(p)
        self._y = None                                                     # y(i-1)
        self._psi, self._phi = np.zeros(n), np.zeros((n, p))               # psi, phi (i-1)

    def update(self, y: np.ndarray) -> None:
        """v_hat(i) by (64) and theta_hat(i) by (65), from y(i) and step i-1's terms."""
        if self._y is not None:
            dy = y - self._y
            e = self.dt * self.v - dy                                      # innovation of (65)
            self.theta = adapted(self.theta, self.theta0, self._phi, e, self.Gamma, self.dt,
                                 self.sigma, self.dead_zone, self.bounds)              # (65)
            self.v = (1.0 - self.dt * self.K) * self.v + self.dt * self._psi + self.K * dy  # (64)
        self._y = y

    def terms(self, y: np.ndarray):
        """(dynamics at (y, v_hat), M_hat(y), C_hat v_hat + G_hat) at theta_hat; (40)-(42)."""
        dyn = self.model.dynamics(y, self.v)
        return (dyn, *dyn.at(self.theta))

    def remember(self, dyn, mass: np.ndarray, bias: np.ndarray, tau: np.ndarray) -> None:
        """psi(i) = M_hat^-1 (tau - C_hat v_hat - G_hat) of (64), phi(i) of (65)."""
        self._psi = solve(mass, tau - bias)
        self._phi = dyn.regressor(self._psi)


def definite(mass: np.ndarray) -> bool:
    """Whether the symmetric matrix ``mass`` is positive definite (Cholesky)."""
    try:
        np.linalg.cholesky(mass)
    except np.linalg.LinAlgError:
        return False
    return True


class ModelObserverBackstepping:
    """The observer (64)-(65) feeding the law (21), the controller's model from MuJoCo.

    Built from the scenario's ``controller`` block and the control period only, like
    ``controller.ObserverBackstepping``; its ``NominalModel`` is compiled from
    ``spec.model`` here, its own copy.
    """

    oracle = False

    def __init__(self, spec: ControllerSpec, dt: float):
        self.model = NominalModel(spec.model, spec.unknown_bodies or (spec.payload_body,),
                                  where=f"controller.model {spec.model}")
        n, p = self.model.n, self.model.p
        g = BacksteppingGains.from_design(spec.C1, spec.C2, spec.d, spec.K)
        self._a, self._b = g.C1 + g.D1, g.C2 + g.D2
        self.observer = ModelObserver(self.model, spec.K, spec.Gamma, dt, spec.qdot_hat0,
                                      spec.theta_hat0, spec.adaptation)
        self.z1 = self.z2 = np.zeros(n)
        self._mass = np.eye(n)

    def step(self, t: float, y, ref) -> tuple[float, ...]:
        y = np.asarray(y, dtype=float)
        obs = self.observer
        obs.update(y)                                                      # (64)-(65)
        qd, qdot_d, qddot_d = (np.asarray(x, dtype=float) for x in ref)
        self.z1, self.z2 = errors(self._a, y, obs.v, qd, qdot_d)
        w = desired_acceleration(self._a, self._b, self.z1, self.z2, qddot_d)
        dyn, self._mass, bias = obs.terms(y)                               # (40)-(42)
        tau = self._mass @ w + bias                                        # (21)
        obs.remember(dyn, self._mass, bias, tau)                           # psi, phi (i)
        return tuple(tau.tolist())

    def signals(self) -> dict[str, tuple[float, ...]]:
        obs = self.observer
        return {"observer/qdot_hat": tuple(obs.v.tolist()),
                "observer/theta_hat": tuple(obs.theta.tolist()),
                "control/z1": tuple(self.z1.tolist()), "control/z2": tuple(self.z2.tolist())}

    def inertia_definite(self) -> bool:
        """Whether M_hat(y) at this step's y and theta_hat is positive definite."""
        return definite(self._mass)
