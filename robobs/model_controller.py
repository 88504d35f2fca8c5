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
K, C1, C2, D1, D2 is element-wise. The arithmetic is ``kernels``' (compiled), on arrays whose
first axis is the run and last the joint, (runs, n): the same code serves one run and a
batch, run by run in a fixed order. The robust options of (65) are ``observer``'s (projection,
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

from .arm import SINGULAR_RCOND, SingularMatrixError
from .backstepping import BacksteppingGains
from .lazy import kernels
from .nominal import BASE_MASS, NominalModel, determinant, rows


def adapted(theta, theta0, phi, e, Gamma, dt, sigma, dead_zone, bounds):
    """theta_hat(i) by (65) with its robust options (``kernels.adapt``, what the observer
    runs), ``observer.AdaptiveObserver._adapted`` in vector form, for one run: ``phi`` (n,
    p), the innovation ``e`` (n,), theta and theta0 (p,); ``Gamma`` a number or (p,), the
    diagonal of Gamma; ``dt``, ``sigma`` and ``dead_zone`` numbers; ``bounds`` None or (lo,
    hi), numbers or (p,) each; ``sigma`` or ``dead_zone`` None: off, as 0."""
    sigma, dead_zone = sigma or 0.0, dead_zone or 0.0
    theta = np.asarray(theta, dtype=float)
    p = theta.shape[-1]
    row = (lambda x: rows(x, (1, p)))
    lo, hi = (-np.inf, np.inf) if bounds is None else bounds
    out = np.empty((1, p))
    kernels.adapt(row(theta), row(theta0), np.ascontiguousarray(phi, dtype=float).reshape(1, -1, p),
                  np.ascontiguousarray(e, dtype=float).reshape(1, -1), row(Gamma),
                  np.array([dt], float),
                  np.array([sigma], float), np.array([dead_zone], float), row(lo), row(hi),
                  np.array([dead_zone != 0, sigma != 0, bounds is not None]), out)
    return out[0]


def _per_run(values, shape) -> np.ndarray:
    """Each run's value (a number or one per entry) broadcast to ``shape``, stacked: (runs,
    *shape)."""
    return np.array([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in values])


def _run_axis(attr: str, doc: str) -> property:
    """The array ``attr`` of a ``ModelObserver``, without its run axis for one run."""
    return property(lambda self: getattr(self, attr)[0] if self._one else getattr(self, attr),
                    doc=doc)


class ModelObserver:
    """The observer (64)-(65) on a ``NominalModel``: x1_hat = v_hat and theta_hat, one mass
    per unknown body of the model (p = ``model.p``; ``Gamma``, ``theta_hat0`` and the bounds a
    number or one per body).

    One run (every argument as the scenario gives it: v_hat (n,), theta_hat (p,)), or a batch
    of runs: ``adaptation`` a sequence of one spec per run and every other argument a sequence
    of one value per run (v_hat (R, n), theta_hat (R, p)); the arithmetic is the same, run by
    run (``kernels.observe``, ``kernels.solve``, ``kernels.regressor``).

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
        self._one = not batched                         # one run: v and theta without run axis
        R = len(specs)
        self._K, self._dt = _per_run(K, (n,)), _per_run(dt, ())
        self._Gamma = _per_run(Gamma, (p,))                                 # diag, (65)
        self._sigma = _per_run([a.sigma for a in specs], ())
        self._dead_zone = _per_run([a.dead_zone for a in specs], ())
        bounds = [a.theta_bounds for a in specs]
        # lo, hi; a run without bounds: +-inf
        b = [np.reshape(x, (p, 2)) if x is not None else np.tile([-np.inf, np.inf], (p, 1))
             for x in bounds]
        self._lo, self._hi = (_per_run([x[:, c] for x in b], (p,)) for c in (0, 1))
        # which robust options any run has on (``kernels.adapt`` skips the others)
        self._options = np.array([self._dead_zone.any(), self._sigma.any(),
                                  any(x is not None for x in bounds)])
        self._v = _per_run(qdot_hat0, (n,))                                # v_hat = x1_hat
        self._theta = self._theta0 = _per_run(theta_hat0, (p,))
        self._y = None                                                     # y(i-1)
        self._psi, self._phi = np.zeros((R, n)), np.zeros((R, n, p))
        self._singular, self._scale = np.zeros(R, dtype=bool), np.zeros(R)
        self.det = np.zeros(R) if batched else 0.0

    v = qdot_hat = _run_axis("_v", "v_hat, rad/s: (n,), or (R, n) for a batch.")
    theta = theta_hat = _run_axis("_theta", "theta_hat, kg: (p,), or (R, p) for a batch.")
    singular = _run_axis("_singular", "Where M_hat(y) was numerically singular at the last "
                                      "step: (R,) bool (a batch).")
    scale = _run_axis("_scale", "||M_hat(y)||_F^2 at the last step (its message).")

    def update(self, y: np.ndarray) -> None:
        """v_hat(i) by (64) and theta_hat(i) by (65), from y(i) and step i-1's terms."""
        y = np.ascontiguousarray(y, dtype=float).reshape(self._v.shape)
        if self._y is not None:
            v, theta = np.empty_like(self._v), np.empty_like(self._theta)
            kernels.observe(y, self._y, self._v, self._theta, self._theta0, self._psi,
                            self._phi, self._K, self._dt, self._Gamma, self._sigma,
                            self._dead_zone, self._lo, self._hi, self._options, v, theta)
            self._v, self._theta = v, theta
        self._y = y

    def terms(self, y: np.ndarray):
        """(dynamics at (y, v_hat), M_hat(y), C_hat v_hat + G_hat) at theta_hat; (40)-(42)."""
        dyn = self.model.dynamics(y, self._v)
        return (dyn, *dyn.at(self.theta))

    def remember(self, dyn, mass: np.ndarray, bias: np.ndarray, tau: np.ndarray) -> None:
        """psi(i) = M_hat^-1 (tau - C_hat v_hat - G_hat) of (64), phi(i) of (65)."""
        n = self._v.shape[-1]
        psi, phi, singular, scale = self.buffers()
        kernels.remember(dyn._flat, np.ascontiguousarray(mass).reshape(-1, n, n),
                         np.subtract(tau, bias).reshape(-1, n), SINGULAR_RCOND, psi, phi,
                         singular, scale)
        self.remembered(psi, phi, singular, scale, mass)

    def buffers(self) -> tuple[np.ndarray, ...]:
        """Fresh arrays for psi(i) and phi(i), (R, n) and (R, n, p), and the arrays for
        whether M_hat is singular and its ||M_hat||_F^2, (R,) each: what ``kernels.remember``
        fills, then ``remembered``."""
        R = len(self._v)
        return (np.empty_like(self._v), np.empty_like(self._phi), np.empty(R, dtype=bool),
                np.empty(R))

    def remembered(self, psi: np.ndarray, phi: np.ndarray, singular: np.ndarray,
                   scale: np.ndarray, mass: np.ndarray) -> None:
        """Keep psi(i) and phi(i) that ``kernels.remember`` wrote for the next step, and its
        verdict (``singular``, ``scale``: this step's, new arrays); one run raises
        ``arm.SingularMatrixError`` where M_hat(y) (``mass``) is numerically singular."""
        self._psi, self._phi, self._singular, self._scale = psi, phi, singular, scale
        if self._singular.any():
            n = psi.shape[-1]
            det = np.where(self._singular, determinant(np.reshape(mass, (-1, n, n))), np.nan)
            if self._one:                                                  # one run
                self.det = float(det[0])
                raise SingularMatrixError(self.det, float(self._scale[0]))
            self.det = det


def definite(mass: np.ndarray):
    """Whether the symmetric matrix ``mass`` is positive definite (``kernels.definite``: its
    Cholesky factorisation finds every pivot positive; a NaN one is not); a bool, or (...)
    bools for a stack (..., n, n), each matrix factorised alone."""
    mass = np.asarray(mass, dtype=float)
    n = mass.shape[-1]
    out = np.empty(mass.shape[:-2], dtype=bool)
    kernels.definite(np.ascontiguousarray(mass).reshape(-1, n, n), out.reshape(-1))
    return bool(out) if out.ndim == 0 else out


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
    Per step: one ``Batch.forward`` of R (p + 1) simulations between two compiled calls,
    ``kernels.observe`` and ``kernels.law``, each a loop over the runs in a fixed order.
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
        self._T = np.empty((len(specs), self.model.p + 1, n + 1, n))    # kernels.terms'
        self._definite = np.ones(len(specs), dtype=bool)                # M_hat(y) > 0

    def step(self, t, y, ref) -> np.ndarray:
        y = np.ascontiguousarray(y, dtype=float)
        obs, model = self.observer, self.model
        obs.update(y)                                                      # (64)-(65)
        R, n = y.shape
        qd, qdot_d, qddot_d = (rows(x, (R, n)) for x in ref)
        model.load(y, obs.v)                                   # p + 1 evaluations per run
        psi, phi, singular, scale = obs.buffers()
        self._mass, bias = np.empty((R, n, n)), np.empty((R, n))
        self.z1, self.z2, tau = np.empty((R, n)), np.empty((R, n)), np.empty((R, n))
        # (40)-(42) at theta_hat, the law (14)-(21), psi of (64) and phi of (65) at step i
        kernels.law(*model.evaluated, model.p + 1, obs.theta, BASE_MASS, self._a, self._b, y,
                    obs.v, qd, qdot_d, qddot_d, SINGULAR_RCOND, self._T, self._mass, bias,
                    self.z1, self.z2, tau, psi, phi, singular, scale, self._definite)
        obs.remembered(psi, phi, singular, scale, self._mass)
        return tau

    @property
    def singular(self) -> np.ndarray:
        return self.observer.singular

    def inertia_definite(self) -> np.ndarray:
        """Whether M_hat(y) at this step's y and theta_hat is positive definite, per run
        (``kernels.definite``, in the step)."""
        return self._definite.copy()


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
        return bool(self._definite[0])
