"""The MuJoCo-model controller over a batch of runs (``BatchModelObserverBackstepping``, issue
11 item 5): every run's numbers equal the same run made alone (``ModelObserverBackstepping``,
the batch form with R = 1; ``robobs.run`` drives a single run by the batch form over a batch
of one, tests/test_loop_model_batch.py), bit for bit, whatever the number of runs beside it
and their order; runs differ in gains, K per joint, Gamma, initial estimates, adaptation
options, sensor noise and their true payloads (so in everything they measure)."""

import numpy as np
import pytest

import robobs
from robobs.arm import SingularMatrixError
from robobs.controllers import ReferenceSample
from robobs.model_controller import BatchModelObserverBackstepping, ModelObserverBackstepping
from robobs.nominal import solve, solve_many
from robobs.plant import captured_warnings

from conftest import ROOT

SCENARIOS = ROOT / "scenarios"


def _paper_runs(count: int) -> list:
    """``count`` paper runs on the controller's MuJoCo model, each different."""
    rng = np.random.default_rng(11)
    runs = []
    for k in range(count):
        u = lambda lo, hi, size=None: np.round(rng.uniform(lo, hi, size), 3).tolist()
        overrides = {
            "controller.known": None, "duration": 1.0, "seed": k,
            "controller.K": u(3.5, 6, 2), "controller.C1": u(1.5, 2.5, 2),
            "controller.C2": u(1.5, 2.5, 2),
            "controller.d": u(0.8, 1.5, 4), "controller.Gamma": u(0.0, 0.3),
            "controller.theta_hat0": u(0.2, 2.0), "controller.qdot_hat0": u(-1, 1, 2),
            "plant.payload_mass": u(0.5, 3.0), "sensor.noise_std": u(0, 1e-3, 2),
        }
        if k % 3 == 1:
            overrides["controller.adaptation.sigma"] = u(0.1, 1.0)
        if k % 4 == 2:
            overrides["controller.adaptation.dead_zone"] = 1e-3
        if k % 5 == 3:
            theta0 = overrides["controller.theta_hat0"]
            overrides["controller.adaptation.theta_bounds"] = [theta0 - 0.1, theta0 + 0.4]
        runs.append(robobs.load_scenario(SCENARIOS / "paper.yaml", overrides))
    return runs


def _two_mass_runs(count: int) -> list:
    """Runs with two unknown bodies (p = 2, n = 3): Gamma and bounds per body."""
    return [robobs.load_scenario(SCENARIOS / "planar_3link_two_masses.yaml", {
        "duration": 0.5, "seed": k, "controller.Gamma": [0.1 + 0.05 * k, 0.2],
        "controller.theta_hat0": [0.5 + 0.1 * k, 0.7], "controller.K": [5 + k, 5, 4],
        "plant.payload_mass": 1.0 + 0.25 * k, "sensor.noise_std": 1e-4 * k,
        "controller.adaptation.theta_bounds": ([[0.2, 3.0], [0.1, 1.0 + 0.2 * k]] if k % 2
                                               else None)})
            for k in range(count)]


def _alone(scenarios):
    """Each scenario run alone by the runner: (its result, the steps it made)."""
    out = []
    for s in scenarios:
        r = robobs.run(s)
        assert r.outcome.value == "completed", r.reason
        out.append(r)
    return out


def _replay(results, order, nthread=1):
    """The batch controller on the runs ``order`` of ``results``, fed each run's measurements
    and reference as the runner fed them; its outputs per step, (steps, R, ...) each."""
    chosen = [results[k] for k in order]
    c = BatchModelObserverBackstepping([r.scenario.controller for r in chosen],
                                       [r.scenario.control_period for r in chosen], nthread)
    got = {key: [] for key in ("control/tau", "observer/qdot_hat", "observer/theta_hat",
                               "control/z1", "control/z2", "definite")}
    for i in range(len(chosen[0].time)):
        y = np.array([r["sensor/q"][i] for r in chosen])
        ref = ReferenceSample(*(np.array([r[f"reference/{f}"][i] for r in chosen])
                                for f in ("q", "qdot", "qddot")))
        tau = c.step(None, y, ref)
        assert not c.singular.any()
        got["definite"].append(c.inertia_definite())
        for key, value in (("control/tau", tau), ("observer/qdot_hat", c.observer.qdot_hat),
                           ("observer/theta_hat", c.observer.theta_hat),
                           ("control/z1", c.z1), ("control/z2", c.z2)):
            assert value.shape[0] == len(order)
            got[key].append(value.copy())
    return {key: np.array(v) for key, v in got.items()}


def _definite(result) -> np.ndarray:
    """Per step, whether M_hat(y) was positive definite in a run, from the runner's events."""
    out = np.ones(len(result.time), dtype=bool)
    for e in result.events:
        if e.text.startswith("M_hat(q) is not positive definite"):
            out[e.step:] = False
        elif e.text.startswith("M_hat(q) is positive definite again"):
            out[e.step:] = True
    return out


def _assert_alone(results, order, got):
    for lane, k in enumerate(order):
        for key, values in got.items():
            want = _definite(results[k]) if key == "definite" else results[k][key]
            np.testing.assert_array_equal(values[:, lane], want, err_msg=key)


@pytest.fixture(scope="module")
def paper_alone():
    return _alone(_paper_runs(17))


@pytest.mark.parametrize("order", [
    [0], [5], [16, 2, 9],
    list(np.random.default_rng(3).permutation(17)),             # 17, shuffled
    list(range(17)),
])
def test_every_run_equals_the_run_alone_bit_for_bit(paper_alone, order):
    """Paper runs with different gains, K per joint, Gamma, estimates, sigma, dead zone,
    bounds, noise and payloads, R = 1, 3 and 17 in shuffled orders: tau, v_hat, theta_hat, z1
    and z2 of every run at every step equal the runner's single run exactly."""
    _assert_alone(paper_alone, order, _replay(paper_alone, order))


def test_two_unknown_bodies_equal_the_runs_alone_bit_for_bit():
    """p = 2 on the three-link arm (n = 3; the 3 x 3 sums of the singularity test go through
    numpy's unrolled summation): per-body Gamma and bounds, R = 1 and 5 reversed, two
    threads in the nominal model's Batch."""
    alone = _alone(_two_mass_runs(5))
    _assert_alone(alone, [2], _replay(alone, [2]))
    _assert_alone(alone, [4, 3, 2, 1, 0], _replay(alone, [4, 3, 2, 1, 0], nthread=2))


def test_the_panda_runs_equal_the_runs_alone_bit_for_bit():
    """n = 7 (49-entry sums, 28-entry sparse M): three Panda runs, alone and together."""
    alone = _alone([robobs.load_scenario(SCENARIOS / "panda.yaml", {
        "duration": 0.2, "seed": k, "controller.theta_hat0": 0.5 + k,
        "controller.Gamma": 0.1 * (k + 1), "plant.payload_mass": 1.0 + k}) for k in range(3)])
    _assert_alone(alone, [1, 2, 0], _replay(alone, [1, 2, 0]))


def test_a_stopped_run_does_not_reach_the_others(paper_alone):
    """A lane fed NaN from step 30 on (a run that ended) is marked singular there and fills
    with NaN; the other runs stay bit-identical to their runs alone."""
    order = [3, 7, 11]
    chosen = [paper_alone[k] for k in order]
    c = BatchModelObserverBackstepping([r.scenario.controller for r in chosen],
                                       [r.scenario.control_period for r in chosen])
    # MuJoCo warns of the NaN lane's qpos: caught here as robobs.run catches it (else MuJoCo
    # prints it and writes MUJOCO_LOG.TXT into the working directory)
    with np.errstate(all="ignore"), captured_warnings() as warnings:
        for i in range(len(chosen[0].time)):
            y = np.array([r["sensor/q"][i] for r in chosen])
            if i >= 30:
                y[1] = np.nan
            ref = ReferenceSample(*(np.array([r[f"reference/{f}"][i] for r in chosen])
                                    for f in ("q", "qdot", "qddot")))
            tau = c.step(None, y, ref)
            assert c.singular.tolist() == [False, i >= 30, False]
            definite = c.inertia_definite()
            assert definite[1] == (i < 30)                  # a NaN M_hat is not definite
            assert definite[[0, 2]].tolist() == [_definite(r)[i] for r in chosen[::2]]
            for lane in (0, 2):
                np.testing.assert_array_equal(tau[lane], chosen[lane]["control/tau"][i])
                np.testing.assert_array_equal(c.observer.theta_hat[lane],
                                              chosen[lane]["observer/theta_hat"][i])
    assert np.isnan(tau[1]).all() and np.isnan(c.observer.det[1])
    assert warnings and all("QPOS" in w for w in warnings)


def _singular_theta(model, q):
    """The payload mass at which the two-link M_hat(q) is singular: det(M_a + t (M_b - M_a))
    = 0 with M at 1 and 2 kg, a quadratic in t, written out."""
    dyn = model.dynamics(q, np.zeros(2))
    A, B = dyn.inertia([1.0]), dyn.inertia([2.0]) - dyn.inertia([1.0])
    c2 = B[0, 0] * B[1, 1] - B[0, 1] ** 2
    c1 = A[0, 0] * B[1, 1] + B[0, 0] * A[1, 1] - 2 * A[0, 1] * B[0, 1]
    c0 = np.linalg.det(A)
    roots = np.roots([c2, c1, c0]) if c2 != 0 else np.array([-c0 / c1])
    return 1.0 + float(np.real(roots[np.isreal(roots)][0]))


def test_a_singular_inertia_marks_its_run_and_raises_alone():
    """theta_hat frozen (Gamma = 0) where M_hat(y) is singular: the batch marks that run (the
    message's det and scale set) and goes on with the other; the single run raises
    ``SingularMatrixError`` with the same det and scale."""
    base = robobs.load_scenario(SCENARIOS / "paper.yaml", {"controller.known": None})
    q = np.array([0.3, 0.0])                        # q2 = 0: the arm stretched out
    probe = ModelObserverBackstepping(base.controller, 0.01)
    theta = _singular_theta(probe.model, q)
    assert theta < 0
    bad = robobs.load_scenario(SCENARIOS / "paper.yaml", {
        "controller.known": None, "controller.Gamma": 0.0, "controller.theta_hat0": theta})
    c = BatchModelObserverBackstepping([base.controller, bad.controller], [0.01, 0.01])
    ref = ReferenceSample(np.zeros(2), np.zeros(2), np.zeros(2))
    c.step(None, np.array([q, q]), ref)
    assert c.singular.tolist() == [False, True]
    assert c.inertia_definite().tolist() == [True, False]
    alone = ModelObserverBackstepping(bad.controller, 0.01)
    with pytest.raises(SingularMatrixError) as info:
        alone.step(0.0, q, ref)
    assert info.value.det == c.observer.det[1]
    assert str(info.value) == str(SingularMatrixError(c.observer.det[1], c.observer.scale[1]))
    assert abs(c.observer.det[1]) <= 1e-12 * c.observer.scale[1]


def test_one_batch_takes_one_controller_model():
    a = robobs.load_scenario(SCENARIOS / "paper.yaml", {"controller.known": None})
    b = robobs.load_scenario(SCENARIOS / "planar_3link.yaml")
    with pytest.raises(ValueError, match="one batch takes one controller model"):
        BatchModelObserverBackstepping([a.controller, b.controller], [0.01, 0.01])


def test_solve_many_does_not_depend_on_the_stack():
    """``solve_many`` (``kernels.solve``) against numpy on each matrix alone: x equals
    M^-1 r (1e-12), its scale the squared Frobenius norm, and each run's bits of both are the
    same in a stack of 1, 3 or 40, and for the transposed stack's matrices given contiguous."""
    rng = np.random.default_rng(5)
    for n in (2, 3, 7, 9, 12):
        A = rng.normal(size=(40, n, n)) + 3 * n * np.eye(n)
        x = rng.normal(size=(40, n))
        full = solve_many(A, x)
        At = np.swapaxes(A, -1, -2)
        for a, b in zip(solve_many(At, x), solve_many(np.ascontiguousarray(At), x)):
            assert a.tobytes() == b.tobytes()
        for k in (0, 17, 39):
            one = solve_many(A[k:k + 1], x[k:k + 1])
            pick = slice(k - 1, k + 2) if 0 < k < 39 else [k, 1, 2]
            three = solve_many(A[pick], x[pick])
            lane = 1 if 0 < k < 39 else 0
            for a, b, c in zip(full, one, three):
                assert a[k].tobytes() == b[0].tobytes() == c[lane].tobytes()
            np.testing.assert_allclose(full[0][k], np.linalg.solve(A[k], x[k]), rtol=1e-12)
            assert full[2][k] == pytest.approx(np.linalg.norm(A[k]) ** 2, rel=1e-14)
            np.testing.assert_array_equal(solve(A[k], x[k]), full[0][k])


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_definite_is_the_sign_of_the_smallest_eigenvalue(n):
    """``model_controller.definite`` (read off the Cholesky factor's last diagonal entry)
    against an independent test, the smallest eigenvalue's sign, on symmetric matrices of
    both kinds; a finite matrix with a NaN in its lower triangle (the half Cholesky reads)
    is never definite."""
    from robobs.model_controller import definite

    rng = np.random.default_rng(n)
    A = rng.normal(size=(4000, n, n))
    M = A @ np.swapaxes(A, -1, -2) - rng.uniform(0.0, 1.0, (4000, 1, 1)) * np.eye(n)
    smallest = np.linalg.eigvalsh(M)[:, 0]
    clear = np.abs(smallest) > 1e-9 * np.abs(M).max(axis=(1, 2))   # away from the boundary
    assert 0.1 < (smallest[clear] > 0).mean() < 0.9                  # both kinds present
    np.testing.assert_array_equal(definite(M)[clear], smallest[clear] > 0)
    i, j = rng.integers(0, n, (2, len(M)))
    M[np.arange(len(M)), np.maximum(i, j), np.minimum(i, j)] = np.nan
    assert not definite(M).any()
    assert definite(np.eye(n)) is True
