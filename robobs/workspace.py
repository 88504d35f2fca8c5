"""Workspace extremes of the stability analysis for n joints, estimated by sampling.

Calugi, Robertsson, Johansson, IROS 2002, sections 4-5, on the controller's MuJoCo model
(``nominal.NominalModel``, the payload body at the scenario's true masses):

- sigma of (8): min over q of lambda_min(K M(q) + M(q) K) / 2;
- p_l, p_u: min over q of lambda_min(M(q)), max over q of lambda_max(M(q));
- C_M of Property 3: max over q and unit v of ||C(q, v)||_2, with C the Christoffel
  factorisation, exact from MuJoCo by polarisation (``NominalModel.christoffel``):
  C(q, v) w = (h(v + w) - h(v - w)) / 4, h the velocity part of ``qfrc_bias``.

M and C are affine in the payload mass m, so lambda_min is concave and the norms convex in m:
over a range of payloads the worst case is at its lightest or heaviest end (both are
evaluated). The workspace is the box of the joint ranges (a joint without a range: [-pi, pi]).
Each extreme is the best of ``samples`` random states (seeded: deterministic), refined by a
golden-section search along each coordinate from the best one; for C_M the direction v at a
state is refined by alternating v with the singular vectors of C(q, v) (each step raises the
norm). A sampled minimum can only lie above the true one and a sampled maximum below it:
**sigma and p_l are overestimated, C_M and p_u underestimated**; the values are estimates.
The two-link closed forms of ``stability`` (eq. (38)) are the tests of these estimates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .nominal import NominalModel

SIGMA_SAMPLES = 4096      # states for sigma, p_l and p_u (one MuJoCo evaluation each)
CM_SAMPLES = 128          # states for C_M (n (n + 1) evaluations each)
DIRECTIONS = 32           # unit velocities per C_M state, before the refinement
GOLDEN_ITERS = 20         # golden-section steps per coordinate
SEED = 0


@dataclass(frozen=True)
class Extreme:
    """A sampled workspace extreme: its value and the joint positions where it was found."""

    value: float
    q: np.ndarray
    samples: int


def workspace(model: NominalModel, mjmodel) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi): the box of joint ranges of the compiled ``mjmodel`` (n joints), [-pi, pi]
    for a joint without a range (every angle of a hinge; for a slide, ``unranged_slides``)."""
    lo, hi = np.full(model.n, -math.pi), np.full(model.n, math.pi)
    for j in range(model.n):
        if mjmodel.jnt_limited[j]:
            lo[j], hi[j] = mjmodel.jnt_range[j]
    return lo, hi


def unranged_slides(mjmodel) -> list[str]:
    """The slide joints of ``mjmodel`` without a range: ``workspace`` samples them over
    [-pi, pi] m, a span nothing in the MJCF says (``robobs check`` names them)."""
    return [mjmodel.joint(j).name or f"joint{j}" for j in range(mjmodel.njnt)
            if not mjmodel.jnt_limited[j] and mjmodel.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE]


def samples(box, count: int, seed: int = SEED) -> np.ndarray:
    """``count`` joint positions uniform in the box (count, n), seeded."""
    lo, hi = box
    return np.random.default_rng(seed).uniform(lo, hi, (count, len(lo)))


def _golden(f, a: float, b: float, iters: int) -> tuple[float, float]:
    """(x, f(x)) minimising f on [a, b] by golden section."""
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return (c, fc) if fc < fd else (d, fd)


def _refine(f, q: np.ndarray, value: float, box, step: np.ndarray) -> tuple[np.ndarray, float]:
    """Coordinate-wise golden-section descent of f from q, within +-step of q per coordinate;
    never worse than (q, value)."""
    lo, hi = box
    q = q.copy()
    for j in range(len(q)):
        def along(x, j=j):
            trial = q.copy()
            trial[j] = x
            return f(trial)
        x, fx = _golden(along, max(lo[j], q[j] - step[j]), min(hi[j], q[j] + step[j]),
                        GOLDEN_ITERS)
        if fx < value:
            q[j], value = x, fx
    return q, value


def _minimise(f, box, count: int) -> Extreme:
    qs = samples(box, count)
    values = np.array([f(q) for q in qs])
    k = int(np.argmin(values))
    step = (box[1] - box[0]) / count ** (1 / len(box[0]))    # about the samples' spacing
    q, value = _refine(f, qs[k], float(values[k]), box, step)
    return Extreme(value, q, count)


def sigma(model: NominalModel, masses, K, box, count: int = SIGMA_SAMPLES) -> Extreme:
    """sigma of (8), worst over ``masses`` (their extremes), estimated (an overestimate)."""
    K = np.asarray(K, dtype=float)
    ends = (min(masses), max(masses))

    def f(q):
        dyn = model.dynamics(q, np.zeros(model.n))
        return min(np.linalg.eigvalsh(K[:, None] * M + M * K[None, :])[0] / 2
                   for M in (dyn.inertia([m]) for m in ends))
    return _minimise(f, box, count)


def inertia_bounds(model: NominalModel, masses, box,
                   count: int = SIGMA_SAMPLES) -> tuple[Extreme, Extreme]:
    """(min lambda_min(M), max lambda_max(M)) over q and ``masses``, estimated (p_l over-,
    p_u underestimated)."""
    ends = (min(masses), max(masses))

    def eigs(q):
        dyn = model.dynamics(q, np.zeros(model.n))
        return [np.linalg.eigvalsh(dyn.inertia([m]))[[0, -1]] for m in ends]

    low = _minimise(lambda q: min(e[0] for e in eigs(q)), box, count)
    high = _minimise(lambda q: -max(e[1] for e in eigs(q)), box, count)
    return low, Extreme(-high.value, high.q, high.samples)


def christoffel_tensor(model: NominalModel, q, mass: float) -> np.ndarray:
    """T with T[:, j, i] = C(q, e_i) e_j, so that C(q, v) = T @ v (C is linear in v); the
    Christoffel symbols are symmetric in (i, j), so only j >= i are evaluated."""
    n = model.n
    eye, T = np.eye(n), np.empty((n, n, n))
    for i in range(n):
        cols = model.christoffel(q, eye[i], eye[:, i:], [mass])       # C(q, e_i) e_j, j >= i
        T[:, i:, i] = cols
        T[:, i, i:] = cols
    return T


def _norm_over_directions(T: np.ndarray, rng) -> float:
    """max over unit v of ||T v||_2: the best of DIRECTIONS random v and the basis, refined by
    alternating v with the top singular vectors (u, w) of C(q, v): v = (u^T T_i w)_i / norm."""
    n = T.shape[-1]
    vs = rng.normal(size=(DIRECTIONS, n))
    vs = np.concatenate([np.eye(n), vs / np.linalg.norm(vs, axis=1, keepdims=True)])
    norms = np.linalg.norm(np.einsum("ijk,sk->sij", T, vs), 2, axis=(1, 2))
    v, best = vs[int(np.argmax(norms))], float(norms.max())
    for _ in range(50):
        u, s, wt = np.linalg.svd(T @ v)
        g = np.einsum("i,ijk,j->k", u[:, 0], T, wt[0])       # d(u^T C(q, v) w)/dv
        if not np.linalg.norm(g) > 0:
            break
        v = g / np.linalg.norm(g)
        value = float(np.linalg.norm(T @ v, 2))
        if value <= best * (1 + 1e-15):
            best = max(best, value)
            break
        best = value
    return best


def c_m(model: NominalModel, masses, box, count: int = CM_SAMPLES) -> Extreme:
    """C_M of Property 3, worst over ``masses`` (their extremes), estimated (an
    underestimate)."""
    rng = np.random.default_rng(SEED)
    ends = (min(masses), max(masses))

    def f(q):
        return -max(_norm_over_directions(christoffel_tensor(model, q, m), rng) for m in ends)
    e = _minimise(f, box, count)
    return Extreme(-e.value, e.q, e.samples)
