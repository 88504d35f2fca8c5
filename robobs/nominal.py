"""The controller's model of the arm taken from MuJoCo: n joints, p unknown body masses.

Calugi, Robertsson, Johansson, IROS 2002. Property 5: the dynamics are linear in the unknown
parameters theta,

.. math::

    M(q)a + C(q, v)v + G(q) = \\varphi_0(q, v, a) + \\varphi(q, v, a)\\,\\theta ,

which section 6 writes out for two links as eq. (38) (``arm.TwoLinkArm``). Here the arm is an
MJCF file and theta holds the masses of p of its bodies (by default the ``payload``). When an
unknown body's inertia scales with its mass (a point mass stays a point mass), MuJoCo's M(q) and
``qfrc_bias`` = C(q, v)v + G(q) are affine in each such mass, so p + 1 evaluations at fixed
positive masses (1 kg, and 2 kg for body k) give every term exactly, up to rounding:

.. math::

    \\hat M(q) = M_0(q) + \\textstyle\\sum_k \\hat\\theta_k M_k(q), \\qquad
    \\hat C\\hat v + \\hat G = b_0(q, \\hat v) + \\textstyle\\sum_k \\hat\\theta_k b_k(q, \\hat v),

    \\psi = \\hat M^{-1}(\\tau - \\hat C\\hat v - \\hat G) \\quad (64), \\qquad
    \\varphi_{:,k}(q, \\hat v, \\psi) = M_k(q)\\psi + b_k(q, \\hat v) \\quad (65),

the hat-quantities of (40)-(42) and what the law (21) needs. MuJoCo is never evaluated at
theta_hat itself: theta_hat passes through zero in the paper scenario, where M is singular and
MuJoCo's forward dynamics warns and returns accelerations near 1e41; psi is solved here
(``kernels.solve``).

The model compiles its own MjModel (p + 1 copies, one per parameter point) from the file and
evaluates them in its own ``mujoco.batch.Batch`` (p + 1 simulations per state, several states at
once for a batch of runs): it never shares the plant's, so nothing done to the plant reaches it.
"""

from __future__ import annotations

import copy
import functools
import os
from typing import NamedTuple, Sequence

import mujoco
import numpy as np
from mujoco import batch

from .arm import SINGULAR_RCOND, SingularMatrixError
from .lazy import kernels
from .schema import ScenarioError

#: The masses (kg) the model is evaluated at: every unknown body at BASE_MASS, and body k at
#: BASE_MASS + 1 kg in the k-th extra evaluation. Robot-scale, positive, one unit apart.
BASE_MASS = 1.0

#: Columns of the regressor count as zero, or as dependent, below this size relative to the
#: dynamics (``_check_identifiable``); rounding leaves them near 1e-16.
IDENTIFIABLE_TOL = 1e-9


def rows(x, shape: tuple) -> np.ndarray:
    """``x`` as a C-contiguous float array of ``shape`` (broadcast into a copy if it is not
    that shape), for ``kernels``."""
    x = np.asarray(x, dtype=float)
    if x.shape != shape:
        return np.broadcast_to(x, shape).copy()
    return np.ascontiguousarray(x)


def solve_many(M: np.ndarray, r: np.ndarray):
    """x = M^-1 r for a stack, M (..., n, n) and r (..., n): (x, singular, scale), ``singular``
    (...) marking where M is numerically singular (``solve``'s test; x is meaningless there)
    and ``scale`` = ||M||_F^2 (``kernels.solve``: each matrix alone, so each run's numbers do
    not depend on the others)."""
    M, r = np.asarray(M, dtype=float), np.asarray(r, dtype=float)
    n, lead = M.shape[-1], M.shape[:-2]
    flat = np.ascontiguousarray(M.reshape(-1, n, n))
    x = np.empty((len(flat), n))
    singular, scale = np.empty(len(flat), dtype=bool), np.empty(len(flat))
    kernels.solve(flat, rows(r, lead + (n,)).reshape(-1, n), SINGULAR_RCOND, x, singular,
                  scale)
    return x.reshape(lead + (n,)), singular.reshape(lead), scale.reshape(lead)


def determinant(M: np.ndarray) -> np.ndarray:
    """det M for a stack (..., n, n), NaN-tolerant (LAPACK per matrix); for messages."""
    with np.errstate(invalid="ignore"):
        return np.linalg.det(M)


def solve(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """x = M^-1 r for an n x n M (or a stack, ``solve_many``); raises
    ``arm.SingularMatrixError`` where M is numerically singular.

    The test is ``arm.solve2``'s for any n: M counts as singular unless its Frobenius condition
    number ||M||_F ||M^-1||_F is below 1 / SINGULAR_RCOND. For n = 2 that is exactly
    |det M| > SINGULAR_RCOND ||M||_F^2 (the adjugate of a 2 x 2 matrix has its Frobenius norm).
    """
    M, r = np.asarray(M, dtype=float), np.asarray(r, dtype=float)
    x, singular, scale = solve_many(M, r)
    if singular.any():
        k = np.unravel_index(np.argmax(singular), singular.shape)
        raise SingularMatrixError(float(determinant(M[k])), float(scale[k]))
    return x


class AffineDynamics(NamedTuple):
    """The nominal dynamics at one state (q, v), or at one state per run, affine in theta
    (Property 5).

    ``terms[..., 0, :, :]`` = [M(q); C(q, v) v + G(q)] with every unknown mass at BASE_MASS,
    and ``terms[..., k, :, :]`` = [M_k(q); b_k(q, v)], what unknown body k adds per kg (k =
    1..p): each an (n + 1) x n array, the n x n matrix with the bias vector as its last row.
    The part that does not scale with theta, M_0 and b_0, is terms[0] - BASE_MASS sum_k
    terms[k]. Leading axes (``...``) are runs; every method takes and returns them, and its
    arithmetic (``kernels``) is run by run, its sums in a fixed order, so each run's numbers
    are the same whatever the number of runs.
    """

    terms: np.ndarray       # (..., p + 1, n + 1, n): kg m^2 and N m (kg and N for slide joints)

    def at(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(M_hat(q), C_hat(q, v) v + G_hat(q)): M(q) and the bias at theta (..., p), [M_0; b_0]
        + sum_k theta_k [M_k; b_k]; (40) and (41) + (42) at theta_hat."""
        T = self._flat
        r, n, p = T.shape[0], T.shape[-1], T.shape[1] - 1
        lead = self.terms.shape[:-3]
        theta = rows(theta, lead + (p,)).reshape(r, p)
        M, b = np.empty((r, n, n)), np.empty((r, n))
        kernels.at(T, theta, BASE_MASS, M, b)
        return M.reshape(lead + (n, n)), b.reshape(lead + (n,))

    @property
    def _flat(self) -> np.ndarray:
        """terms with one run axis, C-contiguous: (r, p + 1, n + 1, n)."""
        T = self.terms
        return np.ascontiguousarray(T.reshape((-1,) + T.shape[-3:]))

    def inertia(self, theta) -> np.ndarray:
        """M_hat(q) at theta."""
        return self.at(theta)[0]

    def bias_force(self, theta) -> np.ndarray:
        """C_hat(q, v) v + G_hat(q) at theta."""
        return self.at(theta)[1]

    def acceleration(self, theta, tau) -> np.ndarray:
        """psi of (64): M_hat^-1 (tau - C_hat v - G_hat), the forward dynamics (4) at theta.

        Raises ``arm.SingularMatrixError`` where M_hat is numerically singular.
        """
        M, bias = self.at(theta)
        return solve(M, np.asarray(tau, dtype=float) - bias)

    def regressor(self, a) -> np.ndarray:
        """phi(q, v, a) of Property 5, (..., n, p): column k is M_k a + b_k, what body k adds
        per kg to M(q) a + C(q, v) v + G(q); phi of (65) at a = psi."""
        T = self._flat
        r, n, p = T.shape[0], T.shape[-1], T.shape[1] - 1
        lead = self.terms.shape[:-3]
        a = rows(a, lead + (n,)).reshape(r, n)
        phi = np.empty((r, n, p))
        kernels.regressor(T, a, phi)
        return phi.reshape(lead + (n, p))


class NominalModel:
    """What the controller believes the arm is: an MJCF whose ``unknown_bodies`` have masses
    theta (kg), p of them; every other parameter is the file's.

    Parameters
    ----------
    mjcf : path of the MJCF file; compiled here, into this object's own MjModel and MjData.
    unknown_bodies : names of the bodies whose masses are theta, in theta's order. Each one's
        inertia scales with its mass (its inertia per kg is the file's; a body of zero mass in
        the file is a point mass).
    where : prefix of error messages (default: the file's path).
    runs : the most states ``dynamics`` evaluates at once (one per run of a batch); the p + 1
        parameter points of each are simulations of one ``mujoco.batch.Batch``.
    nthread : the Batch's threads (its results are bit-identical at any count).

    Raises ``ScenarioError`` (one line) for a file MuJoCo cannot load, a joint other than hinge
    or slide, and unknown bodies that are not bodies, are listed twice, or cannot be told apart
    from the dynamics (``_check_identifiable``).
    """

    def __init__(self, mjcf: str | os.PathLike, unknown_bodies: Sequence[str] = ("payload",),
                 where: str | None = None, runs: int = 1, nthread: int = 1):
        self.path = str(mjcf)
        where = self.path if where is None else where
        try:
            model = mujoco.MjModel.from_xml_path(self.path)      # compiled here: its own copy
        except ValueError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid MJCF"
            raise ScenarioError(f"{where}: MuJoCo cannot load {self.path}: {first}") from None
        for j in range(model.njnt):
            kind = mujoco.mjtJoint(int(model.jnt_type[j])).name[6:].lower()
            if kind not in ("hinge", "slide"):
                name = model.joint(j).name or f"joint{j}"     # as the plant names it
                raise ScenarioError(f"{where}: joint '{name}' is a {kind} joint; the "
                                    f"controller's model takes hinge and slide joints")
        self.unknown_bodies = tuple(unknown_bodies)
        self.bodies = tuple(_body_id(model, name, where) for name in self.unknown_bodies)
        for k, name in enumerate(self.unknown_bodies):
            if name in self.unknown_bodies[:k]:
                raise ScenarioError(f"{where}: unknown body '{name}' is listed twice")
        self.n, self.p = model.nv, len(self.bodies)
        #: the file's masses of the unknown bodies, kg
        self.mjcf_masses = model.body_mass[list(self.bodies)].copy()
        # Per-kg inertia of each unknown body, then the p + 1 parameter points.
        per_kg = []
        for name, b in zip(self.unknown_bodies, self.bodies):
            mass, inertia = float(model.body_mass[b]), model.body_inertia[b].copy()
            if mass <= 0 and inertia.any():
                raise ScenarioError(f"{where}: unknown body '{name}' has zero mass but an "
                                    f"inertia: its inertia cannot scale with its mass")
            per_kg.append(inertia / mass if mass > 0 else inertia)
        # Only M and qfrc_bias are read: skip collision detection, constraints, sensors,
        # actuation and passive forces (none of which enters M or qfrc_bias).
        off = mujoco.mjtDisableBit
        model.opt.disableflags |= (off.mjDSBL_CONTACT | off.mjDSBL_CONSTRAINT
                                   | off.mjDSBL_SENSOR | off.mjDSBL_ACTUATION
                                   | off.mjDSBL_SPRING | off.mjDSBL_DAMPER)
        models = []
        for point in range(self.p + 1):
            m = copy.copy(model)
            for k, b in enumerate(self.bodies):
                mass = BASE_MASS + (1.0 if point == k + 1 else 0.0)
                m.body_mass[b] = mass
                m.body_inertia[b] = mass * per_kg[k]
            # dof_M0 (the inertia of "simple" bodies), subtree masses, ...: mj_setConst
            # overwrites its data's qpos, so it gets scratch data
            mujoco.mj_setConst(m, mujoco.MjData(m))
            models.append(m)
        # Simulation r (p + 1) + k evaluates run r at parameter point k, on models[k]; bit-
        # identical to one MjData per simulation (mj_fwdPosition + mj_fwdVelocity, as
        # ``forward(stage=mjSTAGE_VEL)``), at any thread count.
        self.runs = int(runs)
        self._batch = batch.Batch(models[0], nsim=self.runs * (self.p + 1), nthread=nthread)
        self._batch.set_models(models * self.runs)
        P = self.p + 1
        qpos, qvel, self._M, self._bias_rows = (self._batch.bind(f)
                                                for f in ("qpos", "qvel", "M", "qfrc_bias"))
        # (runs, p + 1, n) views: run r's state written once to its p + 1 simulations
        self._qpos, self._qvel = (x.reshape(self.runs, P, self.n) for x in (qpos, qvel))
        #: the MuJoCo objects this model holds: each point's MjModel and the batch's data
        self._sims = [(m, self._batch._data) for m in models]
        # dense M from the batch's sparse M (CSR, nC entries: d.M), as mj_fullM: each dense
        # element's index + 1 in M's values (0 where M has a structural zero)
        where_in = np.zeros((self.n, self.n))
        mujoco.mju_sym2dense(where_in, np.arange(1.0, model.nC + 1.0), model.M_rownnz,
                             model.M_rowadr, model.M_colind)
        self._dense = where_in.astype(np.int64)
        #: the Batch's M (sparse values), qfrc_bias and the dense index, as ``load`` left them
        self.evaluated = (self._M, self._bias_rows, self._dense)
        self._ids = [None] * self.runs                 # the simulations of r states, per r
        _check_identifiable(self, where)

    def dynamics(self, q, v) -> AffineDynamics:
        """The terms at joint positions q and velocities v (``AffineDynamics``): everything
        (21), (64) and (65) need at one control step, from p + 1 MuJoCo evaluations per state.
        ``q`` and ``v``: (n,), or (r, n) for r <= ``runs`` states at once (one per run); the
        terms are then (r, p + 1, n + 1, n)."""
        return self._evaluate(q, v, mujoco.mjtStage.mjSTAGE_VEL)

    def _evaluate(self, q, v, stage) -> AffineDynamics:
        """``dynamics``, MuJoCo's stages up to ``stage``: mjSTAGE_VEL, or mjSTAGE_POS for M
        alone (``inertias``: the bias rows are then not computed and hold anything)."""
        n, P = self.n, self.p + 1
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        states = q.reshape(-1, n)
        r = len(states)
        self.load(states, v, stage)
        T = np.empty((r, P, n + 1, n))
        kernels.terms(*self.evaluated, P, T)                    # per kg: T[k] - T[0]
        return AffineDynamics(T.reshape(q.shape[:-1] + (P, n + 1, n)))

    def load(self, q: np.ndarray, v, stage=mujoco.mjtStage.mjSTAGE_VEL) -> None:
        """Evaluate the model at r states (q (r, n), v (r, n) or (n,): one for all), MuJoCo's stages up to
        ``stage``, into ``evaluated``: (M, qfrc_bias, index) of the Batch's simulations, what
        ``kernels.terms`` reads (simulation s (p + 1) + k: state s at parameter point k)."""
        n, P = self.n, self.p + 1
        r = len(q)
        if r > self.runs:
            raise ValueError(f"{r} states at once; this model evaluates at most {self.runs}")
        v = np.ascontiguousarray(v, dtype=float).reshape(-1, n)
        if len(v) not in (1, r):
            raise ValueError(f"{len(v)} velocities for {r} positions")
        kernels.spread(np.ascontiguousarray(q, dtype=float), v, self._qpos, self._qvel)
        if r < self.runs and self._ids[r] is None:
            self._ids[r] = np.arange(r * P)
        self._batch.forward(None if r == self.runs else self._ids[r],
                            stage=stage)                 # M(q), armature in; C v + G (VEL)

    def inertias(self, q, theta) -> np.ndarray:
        """M(q_i) at theta_i for any number r of states, ``runs`` of them per ``Batch``
        evaluation: q (r, n), theta (r, p); (r, n, n). Each matrix has the bits of
        ``dynamics(q_i, 0).inertia(theta_i)`` (the simulations are independent, ``at`` is
        element-wise; M is computed by MuJoCo's position stage, which the velocity stage does
        not touch); for a trajectory, e.g. V of (30), at one evaluation per ``runs`` steps."""
        q, theta = np.asarray(q, dtype=float), np.asarray(theta, dtype=float)
        out = np.empty((len(q), self.n, self.n))
        for a in range(0, len(q), self.runs):
            part = q[a:a + self.runs]
            dyn = self._evaluate(part, np.zeros_like(part), mujoco.mjtStage.mjSTAGE_POS)
            out[a:a + len(part)] = dyn.inertia(theta[a:a + len(part)])
        return out

    def christoffel(self, q, v, w, theta) -> np.ndarray:
        """C(q, v) w for the Christoffel factorisation (Property 3's C, with C(q, v) v the
        vector of (38)), by polarisation of the quadratic form h(v) = C(q, v) v:
        C(q, v) w = (h(v + w) - h(v - w)) / 4, h the velocity part of ``qfrc_bias`` (the
        gravity part cancels in the difference). ``w``: a vector, or an n x m array whose
        columns are vectors (``np.eye(n)`` gives the matrix C(q, v))."""
        q, v, w = (np.asarray(x, dtype=float) for x in (q, v, w))
        cols = w.reshape(self.n, -1)
        out = np.empty_like(cols)
        for j in range(cols.shape[1]):
            up = self.dynamics(q, v + cols[:, j]).bias_force(theta)
            down = self.dynamics(q, v - cols[:, j]).bias_force(theta)
            out[:, j] = (up - down) / 4.0
        return out.reshape(w.shape)


#: states a ``shared`` model evaluates at once (``inertias``): (p + 1) x 64 small simulations
SHARED_RUNS = 64


def shared(mjcf: str | os.PathLike, unknown_bodies: Sequence[str]) -> NominalModel:
    """A ``NominalModel`` of ``mjcf`` for reading (``inertias``, ``dynamics``) shared within
    the process, compiled again if the file changes: for the analysis, never a controller
    (each controller holds its own)."""
    st = os.stat(mjcf)
    return _shared(str(mjcf), st.st_mtime_ns, st.st_size, tuple(unknown_bodies))


@functools.lru_cache(maxsize=8)
def _shared(path: str, mtime_ns: int, size: int, bodies: tuple) -> NominalModel:
    return NominalModel(path, bodies, runs=SHARED_RUNS)


def _body_id(model: mujoco.MjModel, name: str, where: str) -> int:
    """The id of body ``name``; refuses a name that is no body, and a body fixed to the world
    (its mass does not enter M or the bias: a zero regressor column)."""
    try:
        b = model.body(name).id
    except KeyError:
        names = ", ".join(model.body(i).name or str(i) for i in range(1, model.nbody))
        raise ScenarioError(f"{where}: unknown body '{name}' is not a body of the model "
                            f"(its bodies: {names})") from None
    if model.body_weldid[b] == 0:
        raise ScenarioError(f"{where}: unknown body '{name}' is fixed to the world: its mass "
                            f"does not enter the dynamics")
    return b


def _check_identifiable(model: NominalModel, where: str, samples: int = 8) -> None:
    """Refuse unknown bodies whose masses the dynamics cannot tell apart: a regressor column
    that is zero (a body whose mass no joint feels) or columns that are linearly dependent
    (two bodies at one point of one rigid group), over random states (q, v, a)."""
    rng = np.random.default_rng(0)
    Y, scale = [], 0.0
    for _ in range(samples):
        q, v, a = rng.uniform(-np.pi, np.pi, (3, model.n))
        dyn = model.dynamics(q, v)
        Y.append(dyn.regressor(a))
        M, bias = dyn.at(model.mjcf_masses)             # the whole arm as the file has it
        scale = max(scale, float(np.abs(M @ a + bias).max()))
    Y = np.concatenate(Y)                               # (samples n, p)
    names = model.unknown_bodies
    norms = np.linalg.norm(Y, axis=0)
    for k in np.flatnonzero(norms <= IDENTIFIABLE_TOL * scale):
        raise ScenarioError(f"{where}: unknown body '{names[k]}' does not move any joint's "
                            f"dynamics: its regressor column is zero")
    if model.p < 2:
        return
    s, vt = np.linalg.svd(Y / norms, full_matrices=False)[1:]
    if s[-1] <= IDENTIFIABLE_TOL * s[0]:
        involved = [names[k] for k in np.flatnonzero(np.abs(vt[-1]) > 1e-6)]
        raise ScenarioError(f"{where}: unknown bodies {', '.join(repr(x) for x in involved)} "
                            f"cannot be told apart: their regressor columns are linearly "
                            f"dependent (e.g. at one point of one rigid group)")
