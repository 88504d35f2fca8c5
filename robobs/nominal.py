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
MuJoCo's forward dynamics warns and returns accelerations near 1e41; psi is solved in numpy.

The model compiles its own MjModel (p + 1 copies, one per parameter point) and MjData from the
file: it never shares the plant's, so nothing done to the plant reaches it.
"""

from __future__ import annotations

import copy
import os
from typing import NamedTuple, Sequence

import mujoco
import numpy as np

from .arm import SINGULAR_RCOND, SingularMatrixError
from .scenario import ScenarioError

#: The masses (kg) the model is evaluated at: every unknown body at BASE_MASS, and body k at
#: BASE_MASS + 1 kg in the k-th extra evaluation. Robot-scale, positive, one unit apart.
BASE_MASS = 1.0

#: Columns of the regressor count as zero, or as dependent, below this size relative to the
#: dynamics (``_check_identifiable``); rounding leaves them near 1e-16.
IDENTIFIABLE_TOL = 1e-9


def solve(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """x = M^-1 r for an n x n M; raises ``arm.SingularMatrixError`` where M is numerically
    singular.

    The test is ``arm.solve2``'s for any n: M counts as singular unless its Frobenius condition
    number ||M||_F ||M^-1||_F is below 1 / SINGULAR_RCOND. For n = 2 that is exactly
    |det M| > SINGULAR_RCOND ||M||_F^2 (the adjugate of a 2 x 2 matrix has its Frobenius norm).
    """
    try:
        inv = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        inv = np.full_like(M, np.inf)
    scale = float(np.vdot(M, M))                                 # ||M||_F^2
    if not scale * float(np.vdot(inv, inv)) * SINGULAR_RCOND ** 2 < 1.0:   # NaN: singular
        with np.errstate(invalid="ignore"):
            det = float(np.linalg.det(M))
        raise SingularMatrixError(det, scale)
    return inv @ r


class AffineDynamics(NamedTuple):
    """The nominal dynamics at one state (q, v), affine in theta (Property 5).

    ``terms[0]`` = [M(q); C(q, v) v + G(q)] with every unknown mass at BASE_MASS, and
    ``terms[k]`` = [M_k(q); b_k(q, v)], what unknown body k adds per kg (k = 1..p): each an
    (n + 1) x n array, the n x n matrix with the bias vector as its last row. The part that
    does not scale with theta, M_0 and b_0, is terms[0] - BASE_MASS sum_k terms[k].
    """

    terms: np.ndarray       # (p + 1, n + 1, n): kg m^2 and N m (kg and N for slide joints)

    def at(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(M_hat(q), C_hat(q, v) v + G_hat(q)): M(q) and the bias at theta, [M_0; b_0] +
        sum_k theta_k [M_k; b_k]; (40) and (41) + (42) at theta_hat."""
        T = self.terms
        p, n = len(T) - 1, T.shape[2]
        dtheta = np.asarray(theta, dtype=float) - BASE_MASS
        H = T[0] + (dtheta @ T[1:].reshape(p, (n + 1) * n)).reshape(n + 1, n)
        return H[:n], H[n]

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
        """phi(q, v, a) of Property 5, n x p: column k is M_k a + b_k, what body k adds per kg
        to M(q) a + C(q, v) v + G(q); phi of (65) at a = psi."""
        # [a, 1] @ [M_k; b_k] = a^T M_k + b_k^T = (M_k a + b_k)^T: M_k is symmetric
        return (np.append(np.asarray(a, dtype=float), 1.0) @ self.terms[1:]).T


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

    Raises ``ScenarioError`` (one line) for a file MuJoCo cannot load, a joint other than hinge
    or slide, and unknown bodies that are not bodies, are listed twice, or cannot be told apart
    from the dynamics (``_check_identifiable``).
    """

    def __init__(self, mjcf: str | os.PathLike, unknown_bodies: Sequence[str] = ("payload",),
                 where: str | None = None):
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
                raise ScenarioError(f"{where}: joint '{model.joint(j).name or j}' is a {kind} "
                                    f"joint; the controller's model takes hinge and slide joints")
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
        # Only M and qfrc_bias are read: skip collision detection and constraints.
        model.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                                   | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self._sims = []
        for point in range(self.p + 1):
            m = copy.copy(model)
            for k, b in enumerate(self.bodies):
                mass = BASE_MASS + (1.0 if point == k + 1 else 0.0)
                m.body_mass[b] = mass
                m.body_inertia[b] = mass * per_kg[k]
            # dof_M0 (the inertia of "simple" bodies), subtree masses, ...: mj_setConst
            # overwrites its data's qpos, so it gets scratch data
            mujoco.mj_setConst(m, mujoco.MjData(m))
            d = mujoco.MjData(m)
            self._sims.append((m, d, d.qpos, d.qvel, d.qfrc_bias))
        _check_identifiable(self, where)

    def dynamics(self, q, v) -> AffineDynamics:
        """The terms at joint positions q and velocities v (``AffineDynamics``): everything
        (21), (64) and (65) need at one control step, from p + 1 MuJoCo evaluations."""
        n, p = self.n, self.p
        T = np.empty((p + 1, n + 1, n))
        for k, (m, d, qpos, qvel, qfrc_bias) in enumerate(self._sims):
            qpos[:] = q
            qvel[:] = v
            mujoco.mj_fwdPosition(m, d)             # M(q), armature included
            mujoco.mj_fwdVelocity(m, d)             # qfrc_bias = C(q, v) v + G(q)
            mujoco.mj_fullM(m, d, T[k, :n])
            T[k, n] = qfrc_bias
        T[1:] -= T[0]                               # per kg: point k is body k 1 kg heavier
        return AffineDynamics(T)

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
