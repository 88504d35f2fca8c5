"""``robobs.kernels`` (the MuJoCo-model controller's compiled arithmetic) against numpy,
written here from the equations: the terms of Property 5 at theta, the regressor, the solve of
psi in (64) with its singularity test and the law (21) (the Cholesky test of M_hat against
eigenvalues: tests/test_model_batch.py; (65) with its options: tests/test_unknown_bodies.py
and the model controller against the closed form, tests/test_any_arm.py). Where the
kernel and the expression add in the same order, the bits must agree (no fused multiply-add,
no reassociation); the solve, by another algorithm, to rounding."""

import numpy as np
import pytest

from robobs import kernels
from robobs.arm import SINGULAR_RCOND


def _terms(rng, r, p, n):
    T = rng.normal(size=(r, p + 1, n + 1, n))
    T[:, :, :n] = T[:, :, :n] + np.swapaxes(T[:, :, :n], -1, -2)        # symmetric M parts
    return T


@pytest.mark.parametrize("p,n", [(1, 2), (1, 7), (2, 3), (3, 7)])
def test_at_and_regressor_are_the_expressions_bit_for_bit(p, n):
    rng = np.random.default_rng(n + 10 * p)
    r = 50
    T, theta, a = _terms(rng, r, p, n), rng.normal(size=(r, p)), rng.normal(size=(r, n))
    H = T[:, 0]
    for k in range(p):                            # [M; b] = T0 + sum_k (theta_k - 1) T_k
        H = H + (theta[:, k] - 1.0)[:, None, None] * T[:, k + 1]
    M, b = np.empty((r, n, n)), np.empty((r, n))
    kernels.at(T, theta, 1.0, M, b)
    np.testing.assert_array_equal(M, H[:, :n])
    np.testing.assert_array_equal(b, H[:, n])
    phi = np.empty((r, n, p))
    kernels.regressor(T, a, phi)
    for k in range(p):                            # column k = M_k a + b_k, summed j = 0..n-1
        col = a[:, 0, None] * T[:, k + 1, 0]
        for j in range(1, n):
            col = col + a[:, j, None] * T[:, k + 1, j]
        np.testing.assert_array_equal(phi[:, :, k], col + T[:, k + 1, n])
        np.testing.assert_allclose(phi[:, :, k], np.einsum("rij,rj->ri", T[:, k + 1, :n], a)
                                   + T[:, k + 1, n], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_solve_against_lapack_and_its_singularity_test(n):
    rng = np.random.default_rng(n)
    r = 400
    A = rng.normal(size=(r, n, n))
    M = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(n)
    M[: r // 2] = A[: r // 2]                     # general (pivoting) matrices too
    rhs = rng.normal(size=(r, n))
    x, singular, scale = np.empty((r, n)), np.empty(r, dtype=bool), np.empty(r)
    kernels.solve(M, rhs, SINGULAR_RCOND, x, singular, scale)
    cond = np.linalg.cond(M, "fro")
    clear = cond < 1e8
    assert clear.sum() > 0.9 * r
    np.testing.assert_allclose(x[clear], np.linalg.solve(M[clear], rhs[clear][..., None])[..., 0],
                               rtol=1e-12 * 1e8, atol=1e-9)
    np.testing.assert_allclose(scale, (M * M).sum(axis=(1, 2)), rtol=1e-14)
    assert not singular[clear].any()
    # singular: rank one less than n (n > 1), exactly zero, NaN; and one near the threshold
    bad = np.repeat(np.eye(n)[None], 4, axis=0)
    if n > 1:
        bad[0, -1] = bad[0, 0]                   # two equal rows
    bad[1] = 0.0
    bad[2, 0, 0] = np.nan
    bad[3, 0, 0] = 1e-13                         # condition number about 1e13 > 1e12 (n > 1)
    xs, sing, sc = np.empty((4, n)), np.empty(4, dtype=bool), np.empty(4)
    kernels.solve(bad, np.ones((4, n)), SINGULAR_RCOND, xs, sing, sc)
    assert sing[1:3].all() and sing[[0, 3]].tolist() == [n > 1, n > 1]
    ok = np.eye(n)[None].copy()
    ok[0, 0, 0] = 1e-11                          # about 1e11 < 1e12: not singular
    kernels.solve(ok, np.ones((1, n)), SINGULAR_RCOND, xs[:1], sing[:1], sc[:1])
    assert not sing[0] and xs[0, 0] == pytest.approx(1e11)


def test_the_law_is_21_bit_for_bit():
    rng = np.random.default_rng(3)
    r, n = 20, 7
    a, b = rng.uniform(1, 5, (2, r, n))
    y, v, qd, qdot_d, qddot_d = rng.normal(size=(5, r, n))
    M, bias = rng.normal(size=(r, n, n)), rng.normal(size=(r, n))
    z1, z2, tau = np.empty((3, r, n))
    kernels.backstepping(a, b, y, v, qd, qdot_d, qddot_d, M, bias, z1, z2, tau)
    e1 = y - qd                                                         # (14)
    e2 = v - (-a * e1 + qdot_d)                                         # (15), (17)
    w = -(-a * a * e1 + a * e2 - qddot_d + b * e2 + e1)                 # (21)
    np.testing.assert_array_equal(z1, e1)
    np.testing.assert_array_equal(z2, e2)
    acc = M[:, :, 0] * w[:, None, 0]
    for j in range(1, n):
        acc = acc + M[:, :, j] * w[:, None, j]
    np.testing.assert_array_equal(tau, acc + bias)


def test_every_caller_gives_the_declared_types():
    """Each kernel is compiled for one signature when the module loads (``_kernel``); the
    controllers, the baselines on their own MuJoCo model, a batch with every robust option of
    (65) and the helpers give exactly those types, so nothing is compiled again during a run
    (a second signature is a caller whose arrays drifted: read-only, strided, another dtype)."""
    import robobs
    from robobs import lockstep
    from robobs.model_controller import adapted, definite

    from conftest import ROOT

    paper = ROOT / "scenarios" / "paper.yaml"
    short = {"duration": 0.1}
    robobs.run(robobs.load_scenario(ROOT / "scenarios" / "panda.yaml", short))
    robobs.run(robobs.load_scenario(ROOT / "scenarios" / "planar_3link_two_masses.yaml", short))
    for controller in (
            {"type": "erlic_lu_pd", "known": None, "K": [5, 5], "Gamma": 0.1, "Kp": [100, 50],
             "Kd": [20, 10], "qdot_hat0": [1, 1], "theta_hat0": 0.7},
            {"type": "pd_gravity", "known": None, "Kp": [100, 50], "Kd": [20, 10],
             "velocity_filter": 50, "gravity_payload": 0.7},
            {"type": "computed_torque_true_velocity", "known": None, "Kp": [100, 100],
             "Kd": [20, 20]}):
        robobs.run(robobs.load_scenario(paper, {**short, "controller": controller}))
    options = {"controller.known": None, "physics_substeps": 2,
               "controller.adaptation.theta_bounds": [-5, 5],
               "controller.adaptation.sigma": 0.1, "controller.adaptation.dead_zone": 1e-3}
    lockstep.run_batch([robobs.load_scenario(paper, {**short, **options, "seed": k})
                        for k in range(lockstep.MIN_BATCH)])
    phi = np.ones((3, 4))[:, ::2]                                      # strided
    adapted(np.zeros(2), np.zeros(2), phi, np.ones(3), 0.1, 0.01, 0.2, 0.0, None)
    adapted(np.zeros(1), 0.0, phi[:, :1], np.ones(3), 0.1, 0.01, 0.0, 0.1, (-1.0, 1.0))
    definite(np.broadcast_to(np.eye(3), (2, 3, 3)))
    assert {d.py_func.__name__: len(d.signatures) for d, _ in kernels._PENDING} == \
        {d.py_func.__name__: 1 for d, _ in kernels._PENDING}


def test_without_a_writable_cache_the_kernels_compile_in_the_process_and_say_so():
    """numba raises at decoration when it finds no directory to cache in (the package's and
    its user cache both read-only): the kernels are then compiled without a cache, with one
    line on stderr naming NUMBA_CACHE_DIR, and work."""
    import subprocess
    import sys

    from conftest import ROOT

    code = (
        "import numba\n"
        "real = numba.njit\n"
        "def njit(*a, cache=False, **k):\n"
        "    if cache:\n"
        "        raise RuntimeError(\"cannot cache function 'f': no locator available for "
        "file 'kernels.py'\")\n"
        "    return real(*a, **k)\n"
        "numba.njit = njit\n"
        "import numpy as np\n"
        "from robobs import kernels\n"
        "out = np.empty(1, dtype=bool)\n"
        "kernels.definite(np.eye(2)[None].copy(), out)\n"
        "print(bool(out[0]))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"
    assert done.stderr.strip().splitlines() == [
        "robobs: numba finds no writable cache directory for robobs/kernels.py (set "
        "NUMBA_CACHE_DIR): compiling the controller's arithmetic in this process (about 5 s)"]


def test_a_load_that_compiles_says_so_once_and_a_cached_one_is_silent(tmp_path):
    """With a cache directory of its own (``NUMBA_CACHE_DIR``, empty), the first process
    compiles the kernels and says so on stderr (the line comes from the load's duration, so a
    cache numba finds stale says it too); the next process reads the cache and says
    nothing."""
    import os
    import subprocess
    import sys

    from conftest import ROOT

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    code = "import robobs.kernels"
    first, second = (subprocess.run([sys.executable, "-c", code], capture_output=True,
                                    text=True, cwd=ROOT, env=env, timeout=300)
                     for _ in range(2))
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    assert first.stderr.splitlines() == ["robobs: compiling the controller's arithmetic "
                                         "(numba; once per installation, about 5 s)"]
    assert second.stderr == ""
    assert any(tmp_path.rglob("*.nbi"))                      # numba's index, in that directory
