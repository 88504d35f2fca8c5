"""The MuJoCo-model controller's per-run arithmetic, compiled (numba).

Calugi, Robertsson, Johansson, IROS 2002: the terms of Property 5 (``nominal.AffineDynamics``),
the solve of psi in (64), the regressor of (65), the update (64)-(65) with its robust options
(``model_controller.ModelObserver``) and the law (21) (``model_controller``), for R runs at
once. Each function loops over the runs and, within a run, over the joints in a fixed order:
a run's numbers do not depend on the runs beside it, nor on R. numpy spends a few
microseconds per call whatever the array's size, and a step of the Panda's controller made
about a hundred calls on 7 x 7 arrays; here a step is a handful of calls.

Sums run left to right from the first term, whatever n; no fast-math, so no
reassociation or fused multiply-add: IEEE float64 arithmetic, expression for expression as
the docstrings write it. Every array has the run axis first and is C-contiguous
(``nominal``'s wrappers see to it) but the Batch's own (read-only, or strided).

Each function is compiled for the types its callers give (``_kernel``) when this module is
imported (``lazy.kernels``: by the first controller model from MuJoCo, before any run's clock
starts), and cached on disk beside this file, or in numba's user cache where this directory
is read-only; the first import in an environment compiles (about 5 s, said on stderr), later
ones read the cache. With no writable cache directory at all (set ``NUMBA_CACHE_DIR``) every
process compiles, and says so.
"""

from __future__ import annotations

import math
import sys
import threading

import numba
import numpy as np
from numba import types

_F = {k: types.Array(types.float64, k, "C") for k in (1, 2, 3, 4)}   # float64, C order
_RO2 = types.Array(types.float64, 2, "C", readonly=True)    # a Batch's M and qfrc_bias
_A3 = types.Array(types.float64, 3, "A")                     # a Batch's qpos, qvel per run
_B1, _I2, _f, _i = types.Array(types.boolean, 1, "C"), types.Array(types.int64, 2, "C"), \
    types.float64, types.int64

#: (function, signature) compiled at the end of the module
_PENDING: list = []
#: IEEE semantics (x / 0 is inf or NaN, as numpy's)
_OPTIONS = dict(error_model="numpy", nogil=True)


def _kernel(*argtypes):
    """Compile the function for ``argtypes`` (returning nothing) when the module is loaded,
    from the cache on disk where it holds it."""
    def make(fn):
        try:
            d = numba.njit(cache=True, **_OPTIONS)(fn)
        except RuntimeError as exc:        # "cannot cache function ...: no locator available"
            if not str(exc).startswith("cannot cache"):
                raise
            d = numba.njit(**_OPTIONS)(fn)
        _PENDING.append((d, numba.void(*argtypes)))
        return d
    return make


#: s: loading the kernels takes longer than this only when numba compiles them (nothing
#: cached, or a cache it finds stale: another numba, an edited kernels.py); a load from the
#: cache takes about 0.4 s
SAY_AFTER = 2.0


def _compile() -> None:
    """Compile every kernel (numba reads the cached ones), saying on stderr when that takes a
    while: at once where nothing can be cached, else once the load has taken ``SAY_AFTER``."""
    cached = [getattr(d, "_cache", None) for d, _ in _PENDING]
    timer = None
    if any(c is None or type(c).__name__ == "NullCache" for c in cached):
        print("robobs: numba finds no writable cache directory for robobs/kernels.py (set "
              "NUMBA_CACHE_DIR): compiling the controller's arithmetic in this process "
              "(about 5 s)", file=sys.stderr)
    else:
        timer = threading.Timer(SAY_AFTER, print, ("robobs: compiling the controller's "
                                                   "arithmetic (numba; once per installation, "
                                                   "about 5 s)",), {"file": sys.stderr})
        timer.daemon = True
        timer.start()
    try:
        for d, signature in _PENDING:
            d.compile(signature)
    finally:
        if timer is not None:
            timer.cancel()


@_kernel(_RO2, _RO2, _I2, _i, _F[4])
def terms(M, bias, dense, P, T):
    """T (r, P, n + 1, n) of ``nominal.AffineDynamics`` from a Batch's evaluations: M (sims,
    nC) MuJoCo's sparse M (CSR values), bias (sims, n) ``qfrc_bias``, simulation s P + k at
    parameter point k of run s; ``dense`` (n, n) the index + 1 of each dense entry in M's
    values (0: a structural zero). Points k >= 1 become per kg: T[k] - T[0]."""
    r, n = T.shape[0], T.shape[3]
    for s in range(r):
        for k in range(P):
            row = s * P + k
            for i in range(n):
                for j in range(n):
                    idx = dense[i, j]
                    T[s, k, i, j] = M[row, idx - 1] if idx > 0 else 0.0
                T[s, k, n, i] = bias[row, i]
        for k in range(1, P):
            for i in range(n + 1):
                for j in range(n):
                    T[s, k, i, j] = T[s, k, i, j] - T[s, 0, i, j]


@_kernel(_F[4], _F[2], _f, _F[3], _F[2])
def at(T, theta, base, M, b):
    """M (r, n, n) and b (r, n): [M; b] = T[0] + sum_k (theta_k - base) T[k + 1], k in
    order (``AffineDynamics.at``)."""
    r, P, n = T.shape[0], T.shape[1], T.shape[3]
    for s in range(r):
        for i in range(n + 1):
            for j in range(n):
                h = T[s, 0, i, j]
                for k in range(P - 1):
                    h = h + (theta[s, k] - base) * T[s, k + 1, i, j]
                if i < n:
                    M[s, i, j] = h
                else:
                    b[s, j] = h


@_kernel(_F[4], _F[2], _F[3])
def regressor(T, a, phi):
    """phi (r, n, p), column k = M_k a + b_k (``AffineDynamics.regressor``): row i of it is
    sum_j a_j M_k[j, i] + b_k[i], j in order (M_k is symmetric)."""
    r, P, n = T.shape[0], T.shape[1], T.shape[3]
    for s in range(r):
        for k in range(P - 1):
            for i in range(n):
                acc = a[s, 0] * T[s, k + 1, 0, i]
                for j in range(1, n):
                    acc = acc + a[s, j] * T[s, k + 1, j, i]
                phi[s, i, k] = acc + T[s, k + 1, n, i]


@_kernel(_F[3], _F[2], _f, _F[2], _B1, _F[1])
def solve(M, rhs, rcond, x, singular, scale):
    """x = M^-1 rhs for each run, M (r, n, n), rhs (r, n); ``singular`` (r,) where the
    Frobenius condition number ||M||_F ||M^-1||_F is not below 1 / rcond (``nominal.solve``),
    ``scale`` (r,) = ||M||_F^2. M^-1 by Gauss-Jordan elimination with partial pivoting; an
    exactly singular M gives inf or NaN in it, and so ``singular``."""
    r, n = M.shape[0], M.shape[1]
    A = np.empty((n, 2 * n))
    for s in range(r):
        sq = 0.0
        for i in range(n):
            for j in range(n):
                A[i, j] = M[s, i, j]
                A[i, n + j] = 1.0 if i == j else 0.0
                sq = sq + M[s, i, j] * M[s, i, j]
        for c in range(n):
            best, piv = abs(A[c, c]), c
            for i in range(c + 1, n):
                if abs(A[i, c]) > best:
                    best, piv = abs(A[i, c]), i
            if piv != c:
                for j in range(2 * n):
                    A[c, j], A[piv, j] = A[piv, j], A[c, j]
            d = A[c, c]
            for j in range(2 * n):
                A[c, j] = A[c, j] / d
            for i in range(n):
                if i != c:
                    f = A[i, c]
                    for j in range(2 * n):
                        A[i, j] = A[i, j] - f * A[c, j]
        inv_sq = 0.0
        for i in range(n):
            acc = A[i, n] * rhs[s, 0]
            for j in range(n):
                inv_sq = inv_sq + A[i, n + j] * A[i, n + j]
                if j > 0:
                    acc = acc + A[i, n + j] * rhs[s, j]
            x[s, i] = acc
        scale[s] = sq
        singular[s] = not (sq * inv_sq * rcond * rcond < 1.0)


@_kernel(_F[3], _B1)
def definite(M, out):
    """out (r,): whether each symmetric M (r, n, n) is positive definite, by Cholesky: every
    pivot positive (a NaN one is not)."""
    r, n = M.shape[0], M.shape[1]
    L = np.empty((n, n))
    for s in range(r):
        ok = True
        for j in range(n):
            d = M[s, j, j]
            for k in range(j):
                d = d - L[j, k] * L[j, k]
            if not d > 0.0:
                ok = False
                break
            L[j, j] = math.sqrt(d)
            for i in range(j + 1, n):
                e = M[s, i, j]
                for k in range(j):
                    e = e - L[i, k] * L[j, k]
                L[i, j] = e / L[j, j]
        out[s] = ok


@_kernel(_F[2], _F[2], _F[3], _F[2], _F[2], _F[1], _F[1], _F[1], _F[2], _F[2], _B1,
         _F[2])
def adapt(theta, theta0, phi, e, Gamma, dt, sigma, dead_zone, lo, hi, options, out):
    """theta_hat(i) by (65) with its robust options into ``out`` (r, p), from theta_hat(i-1)
    (r, p), step i-1's phi (r, n, p) and the innovation e (r, n), e = dt v_hat(i-1) - (y(i) -
    y(i-1)); Gamma (r, p) the diagonal of Gamma, theta0 (r, p), dt, sigma, dead_zone (r,),
    lo, hi (r, p); ``options``: whether any run has the dead zone, sigma, bounds on.

    theta_k + Gamma_k sum_j phi[j, k] e_j, j in order; no step while every |e_j| < dead_zone
    (theta_k + 0.0); minus dt sigma (theta_k - theta0_k) where sigma != 0; then projected
    onto [lo_k, hi_k] as ``arm.clip``: min(max(x, lo), hi), NaN included."""
    r, n, p = e.shape[0], e.shape[1], theta.shape[1]
    dead_on, sigma_on, bounds_on = options[0], options[1], options[2]
    for s in range(r):
        moving = True
        if dead_on:
            moving = False
            for j in range(n):
                if not abs(e[s, j]) < dead_zone[s]:
                    moving = True
        for k in range(p):
            acc = phi[s, 0, k] * e[s, 0]
            for j in range(1, n):
                acc = acc + phi[s, j, k] * e[s, j]
            x = theta[s, k] + (Gamma[s, k] * acc if moving else 0.0)
            if sigma_on and sigma[s] != 0:
                x = x - dt[s] * sigma[s] * (theta[s, k] - theta0[s, k])
            if bounds_on:
                if lo[s, k] > x:
                    x = lo[s, k]
                if hi[s, k] < x:
                    x = hi[s, k]
            out[s, k] = x


@_kernel(_F[2], _F[2], _F[2], _F[2], _F[2], _F[2], _F[3], _F[2], _F[1], _F[2], _F[1],
         _F[1], _F[2], _F[2], _B1, _F[2], _F[2])
def observe(y, y_prev, v, theta, theta0, psi, phi, K, dt, Gamma, sigma, dead_zone, lo, hi,
            options, v_out, theta_out):
    """v_hat(i) (64) into ``v_out`` (r, n) and theta_hat(i) (65, ``adapt``) into
    ``theta_out``, from y(i) (r, n), y(i-1), v_hat(i-1), theta_hat(i-1) and step i-1's psi
    (r, n) and phi (r, n, p); K (r, n). v_hat(i) = (1 - dt K) v_hat(i-1) + dt psi + K dy, dy
    = y(i) - y(i-1)."""
    r, n = y.shape[0], y.shape[1]
    e, dy = np.empty((r, n)), np.empty((r, n))
    for s in range(r):
        for j in range(n):
            dy[s, j] = y[s, j] - y_prev[s, j]
            e[s, j] = dt[s] * v[s, j] - dy[s, j]
    adapt(theta, theta0, phi, e, Gamma, dt, sigma, dead_zone, lo, hi, options, theta_out)
    for s in range(r):
        for j in range(n):
            v_out[s, j] = (1.0 - dt[s] * K[s, j]) * v[s, j] + dt[s] * psi[s, j] \
                + K[s, j] * dy[s, j]


@_kernel(*[_F[2]] * 7, _F[3], *[_F[2]] * 4)
def backstepping(a, b, y, v, qd, qdot_d, qddot_d, M, bias, z1, z2, tau):
    """The law (21) for each run: z1 = y - q_d (14), z2 = v_hat - (-a z1 + qdot_d) (15), (17);
    w = -(-a a z1 + a z2 - qddot_d + b z2 + z1); tau = M_hat w + bias, the sum over j in
    order; ``a`` = diag(C1 + D1), ``b`` = diag(C2 + D2), every array (r, n) but M (r, n, n)."""
    r, n = y.shape[0], y.shape[1]
    w = np.empty(n)
    for s in range(r):
        for j in range(n):
            e1 = y[s, j] - qd[s, j]
            e2 = v[s, j] - (-a[s, j] * e1 + qdot_d[s, j])
            z1[s, j], z2[s, j] = e1, e2
            w[j] = -(-a[s, j] * a[s, j] * e1 + a[s, j] * e2 - qddot_d[s, j] + b[s, j] * e2 + e1)
        for i in range(n):
            acc = M[s, i, 0] * w[0]
            for j in range(1, n):
                acc = acc + M[s, i, j] * w[j]
            tau[s, i] = acc + bias[s, i]


@_kernel(_F[4], _F[3], _F[2], _f, _F[2], _F[3], _B1, _F[1])
def remember(T, M, rhs, rcond, psi, phi, singular, scale):
    """psi(i) = M_hat^-1 (tau - C_hat v_hat - G_hat) of (64) (``solve``, rhs = tau - bias)
    and phi(i) of (65) at it (``regressor``), into ``psi`` (r, n) and ``phi`` (r, n, p)."""
    solve(M, rhs, rcond, psi, singular, scale)
    regressor(T, psi, phi)


@_kernel(_RO2, _RO2, _I2, _i, _F[2], _f, *[_F[2]] * 7, _f, _F[4], _F[3], *[_F[2]] * 5,
         _F[3], _B1, _F[1], _B1)
def law(M_sparse, bias_rows, dense, P, theta, base, a, b, y, v, qd, qdot_d, qddot_d, rcond,
        T, M, bias, z1, z2, tau, psi, phi, singular, scale, positive):
    """One step of the MuJoCo-model controller after the observer's update and the model's
    evaluation, each step of it the function above that writes it: the terms T (``terms``),
    M_hat and the bias at theta_hat (``at``), the law (21) (``backstepping``), psi and phi
    (``remember``) and whether M_hat is positive definite (``definite``, into ``positive``)."""
    terms(M_sparse, bias_rows, dense, P, T)
    at(T, theta, base, M, bias)
    backstepping(a, b, y, v, qd, qdot_d, qddot_d, M, bias, z1, z2, tau)
    remember(T, M, tau - bias, rcond, psi, phi, singular, scale)
    definite(M, positive)


@_kernel(_F[2], _F[2], _A3, _A3)
def spread(q, v, qpos, qvel):
    """State s (q (r, n), v (r, n) or (1, n): the same for every state) into each of its
    p + 1 simulations, qpos and qvel (runs, p + 1, n), r <= runs."""
    r, P, n = q.shape[0], qpos.shape[1], q.shape[1]
    for s in range(r):
        w = s if v.shape[0] > 1 else 0
        for k in range(P):
            for j in range(n):
                qpos[s, k, j] = q[s, j]
                qvel[s, k, j] = v[w, j]


_compile()
