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

``BatchModelObserverBackstepping`` advances R runs at once on (R, n) arrays, the nominal model's
evaluations of all of them in one ``mujoco.batch.Batch``; each run's numbers equal that run
alone bit for bit, and ``ModelObserverBackstepping`` (one run) is it with R = 1.

``controllers.observer_backstepping.ObserverBackstepping`` (the closed form of (38), two links) stays the paper's fast
path and this class's independent check (tests/test_model_controller.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .arm import SingularMatrixError, clip
from .backstepping import BacksteppingGains
from .nominal import NominalModel, determinant, matvec, per_matrix, solve_many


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
    ``Gamma`` (..., p), the diagonal of Gamma; ``dt``, ``sigma`` and ``dead_zone`` numbers or
    (..., 1) (one per run), ``sigma`` and ``dead_zone`` None where every run has it off (the
    same numbers as zeros, without their arithmetic); ``bounds`` None or (lo, hi), each
    (..., p) (+-inf: unbounded)."""
    step = Gamma * matvec(np.swapaxes(phi, -1, -2), e)                           # (65)
    if dead_zone is None:
        out = theta + step
    else:                                                                        # dead zone
        moving = ~np.all(np.abs(e) < dead_zone, axis=-1, keepdims=True)
        out = theta + np.where(moving, step, 0.0)
    if sigma is not None and np.any(sigma):                                      # sigma-mod.
        out = np.where(np.asarray(sigma) != 0, out - dt * sigma * (theta - theta0), out)
    if bounds is not None:                                                       # projection
        out = clip(out, bounds[0], bounds[1])
    return out


def _per_run(values, shape) -> np.ndarray:
    """Each run's value (a number or one per entry) broadcast to ``shape``, stacked: (runs,
    *shape)."""
    return np.array([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in values])


class ModelObserver:
    """The observer (64)-(65) on a ``NominalModel``: x1_hat = v_hat and theta_hat, one mass
    per unknown body of the model (p = ``model.p``; ``Gamma``, ``theta_hat0`` and the bounds a
    number or one per body).

    One run (every argument as the scenario gives it: v_hat (n,), theta_hat (p,)), or a batch
    of runs: ``adaptation`` a sequence of one spec per run and every other argument a sequence
    of one value per run (v_hat (R, n), theta_hat (R, p)); the arithmetic is the same,
    element-wise per run.

    Shared by ``ModelObserverBackstepping`` and ``controllers.erlic_lu_pd.ModelErlicLuPD``: per step,
    ``update(y)`` applies (64)-(65) with psi(i-1) and phi(i-1), then the law computes tau from
    ``terms(y)`` and ``remember`` stores psi(i) and phi(i) for the next step. One run raises
    ``arm.SingularMatrixError`` where M_hat(y) is numerically singular; a batch marks those
    runs in ``singular`` (with ``det`` and ``scale`` for the message, meaningful where
    ``singular`` holds) and goes on.
    """

    def __init__(self, model: NominalModel, K, Gamma, dt, qdot_hat0, theta_hat0, adaptation):
        n, p = model.n, model.p
        self.model = model
        batched = isinstance(adaptation, Sequence)
        specs = adaptation if batched else [adaptation]
        if not batched:
            K, Gamma, dt, qdot_hat0, theta_hat0 = ([x] for x in (K, Gamma, dt, qdot_hat0,
                                                                 theta_hat0))
        one = (lambda x: x) if batched else (lambda x: x[0])    # one run: no run axis
        self.K, self.dt = one(_per_run(K, (n,))), one(_per_run(dt, (1,)))
        self.Gamma = one(_per_run(Gamma, (p,)))                             # diag, (65)
        # None: off in every run (``adapted`` skips it)
        self.sigma, self.dead_zone = (
            one(_per_run(x, (1,))) if any(x) else None
            for x in ([a.sigma for a in specs], [a.dead_zone for a in specs]))
        if all(a.theta_bounds is None for a in specs):
            self.bounds = None
        else:                                   # lo, hi; a run without bounds: +-inf
            b = [np.reshape(a.theta_bounds, (p, 2)) if a.theta_bounds is not None else
                 np.tile([-np.inf, np.inf], (p, 1)) for a in specs]
            self.bounds = (one(_per_run([x[:, 0] for x in b], (p,))),
                           one(_per_run([x[:, 1] for x in b], (p,))))
        self.v = one(_per_run(qdot_hat0, (n,)))                            # v_hat = x1_hat
        self.theta = self.theta0 = one(_per_run(theta_hat0, (p,)))
        self._y = None                                                     # y(i-1)
        self._psi, self._phi = np.zeros(self.v.shape), np.zeros(self.v.shape + (p,))
        self.singular = np.zeros(self.v.shape[:-1], dtype=bool)
        self.det = self.scale = np.zeros(self.v.shape[:-1])

    @property
    def qdot_hat(self) -> np.ndarray:
        """v_hat, rad/s: (n,), or (R, n) for a batch."""
        return self.v

    @property
    def theta_hat(self) -> np.ndarray:
        """theta_hat, kg: (p,), or (R, p) for a batch."""
        return self.theta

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
        self._psi, self.singular, self.scale = solve_many(mass, tau - bias)
        if self.singular.any():
            self.det = np.where(self.singular, determinant(mass), np.nan)
            if not self.singular.shape:                                    # one run
                raise SingularMatrixError(float(self.det), float(self.scale))
        self._phi = dyn.regressor(self._psi)


def definite(mass: np.ndarray):
    """Whether the symmetric matrix ``mass`` is positive definite: LAPACK's Cholesky of it
    succeeds with a finite diagonal (a matrix with NaN on it is not); a bool, or (...) bools
    for a stack (..., n, n), each matrix factorised alone.

    The last diagonal entry of the factor tells: where LAPACK fails, numpy fills the whole
    factor with NaN, and a NaN on the diagonal at column j reaches every later column of the
    factor (divided by L[j, j]) and with it every later diagonal entry."""
    L = per_matrix("cholesky", np.asarray(mass, dtype=float))
    ok = ~np.isnan(L[..., -1, -1])
    return bool(ok) if ok.ndim == 0 else ok


class BatchModelObserverBackstepping:
    """The observer (64)-(65) feeding the law (21) for R runs at once, the controller's model
    from MuJoCo: ``ModelObserverBackstepping`` over a batch, each run's numbers bit-identical to
    that run alone (the single-run controller IS this class with R = 1).

    Interface (every array has the run axis first; n joints, p unknown masses):

    - ``BatchModelObserverBackstepping(specs, dts, nthread=1)``: ``specs`` the runs'
      ``controller`` blocks (observer-backstepping with a ``model``), ``dts`` their control
      periods. Every field may differ per run (gains C1, C2, d, K per joint, Gamma,
      qdot_hat0, theta_hat0, adaptation: theta_bounds, sigma, dead_zone) but the model: all
      runs share ``model`` and ``unknown_bodies`` (``payload_body``), else ValueError (group
      runs by model). ``nthread``: threads of the nominal model's ``mujoco.batch.Batch`` (the
      numbers do not depend on it).
    - ``step(t, y, ref) -> tau``: y (R, n) measured positions at this step; ``ref`` a
      ``ReferenceSample`` whose q, qdot, qddot are (R, n) (or (n,), the same for every run);
      tau (R, n), N m. ``t`` is unused. Every run steps at every call; a run that has ended
      may be fed anything finite or not (its lane fills with NaN; other lanes never mix;
      MuJoCo warns of a non-finite lane through its warning handler, which
      ``plant.captured_warnings`` takes over, as the loop does).
    - ``singular`` (R,) bool, after ``step``: M_hat(y) was numerically singular for that run
      (``nominal.solve``'s test), its tau stands but its next psi, phi, v_hat and theta_hat
      are meaningless: stop the run. ``observer.det`` and ``observer.scale`` (R,) give
      ``arm.SingularMatrixError(det, scale)`` for its message. (The single run raises it.)
    - ``observer.theta_hat`` (R, p) kg, ``observer.qdot_hat`` (R, n) rad/s, ``z1``, ``z2``
      (R, n) rad and rad/s: this step's, as ``signals()`` of the single run.
    - ``inertia_definite()`` (R,) bool: M_hat(y) at this step's y and theta_hat positive
      definite (Cholesky).

    For ``lockstep._run_batch``'s convention (a tuple of per-joint (R,) arrays), pass
    ``np.stack(y, axis=-1)`` and ``np.stack(ref.q, axis=-1)``..., and read tau.T.
    Per step: one ``Batch.forward`` of R (p + 1) simulations, then numpy on (R, n) and
    (R, n, n) stacks whose sums run in a fixed order (``nominal.matvec``) and whose inverses
    are LAPACK's per matrix.
    """

    oracle = False

    def __init__(self, specs: Sequence, dts: Sequence[float],
                 nthread: int = 1):
        spec = specs[0]
        bodies = spec.unknown_bodies or (spec.payload_body,)
        for s in specs[1:]:
            if (s.model, s.unknown_bodies or (s.payload_body,)) != (spec.model, bodies):
                raise ValueError(f"one batch takes one controller model: {s.model} "
                                 f"{s.unknown_bodies or (s.payload_body,)} is not {spec.model} "
                                 f"{bodies}")
        self.model = NominalModel(spec.model, bodies, where=f"controller.model {spec.model}",
                                  runs=len(specs), nthread=nthread)
        n = self.model.n
        gains = [BacksteppingGains.from_design(s.C1, s.C2, s.d, s.K) for s in specs]
        self._a = _per_run([g.C1 + g.D1 for g in gains], (n,))
        self._b = _per_run([g.C2 + g.D2 for g in gains], (n,))
        self.observer = ModelObserver(self.model, [s.K for s in specs],
                                      [s.Gamma for s in specs], list(dts),
                                      [s.qdot_hat0 for s in specs],
                                      [s.theta_hat0 for s in specs],
                                      [s.adaptation for s in specs])
        self.z1 = self.z2 = np.zeros((len(specs), n))
        self._mass = np.broadcast_to(np.eye(n), (len(specs), n, n))

    def step(self, t, y, ref) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        obs = self.observer
        obs.update(y)                                                      # (64)-(65)
        qd, qdot_d, qddot_d = (np.asarray(x, dtype=float) for x in ref)
        self.z1, self.z2 = errors(self._a, y, obs.v, qd, qdot_d)
        w = desired_acceleration(self._a, self._b, self.z1, self.z2, qddot_d)
        dyn, self._mass, bias = obs.terms(y)                               # (40)-(42)
        tau = matvec(self._mass, w) + bias                                 # (21)
        obs.remember(dyn, self._mass, bias, tau)                           # psi, phi (i)
        return tau

    @property
    def singular(self) -> np.ndarray:
        return self.observer.singular

    def inertia_definite(self) -> np.ndarray:
        """Whether M_hat(y) at this step's y and theta_hat is positive definite, per run."""
        return definite(self._mass)


class ModelObserverBackstepping(BatchModelObserverBackstepping):
    """The observer (64)-(65) feeding the law (21), the controller's model from MuJoCo: one run,
    ``BatchModelObserverBackstepping`` with R = 1 (one code path).

    Built from the scenario's ``controller`` block and the control period only, like
    ``controllers.observer_backstepping.ObserverBackstepping``; its ``NominalModel`` is compiled from
    ``spec.model`` here, its own copy. ``step`` raises ``arm.SingularMatrixError`` where
    M_hat(y) is numerically singular.
    """

    def __init__(self, spec, dt: float):
        super().__init__([spec], [dt])

    def step(self, t: float, y, ref) -> tuple[float, ...]:
        tau = super().step(t, np.asarray(y, dtype=float)[None],
                           [np.asarray(x, dtype=float)[None] for x in ref])
        obs = self.observer
        if obs.singular[0]:
            raise SingularMatrixError(float(obs.det[0]), float(obs.scale[0]))
        return tuple(tau[0].tolist())

    def signals(self) -> dict[str, tuple[float, ...]]:
        obs = self.observer
        return {"observer/qdot_hat": tuple(obs.v[0].tolist()),
                "observer/theta_hat": tuple(obs.theta[0].tolist()),
                "control/z1": tuple(self.z1[0].tolist()),
                "control/z2": tuple(self.z2[0].tolist())}

    def inertia_definite(self) -> bool:
        """Whether M_hat(y) at this step's y and theta_hat is positive definite."""
        return bool(super().inertia_definite()[0])
