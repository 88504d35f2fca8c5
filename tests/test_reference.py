"""The reference generator of eq. (44): exact discretisation and command timing."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from robobs import reference
from robobs.scenario import Reference

SQUARE = Reference(type="square", amplitude=(1.0, -0.5), filter_pole=2.0, period=10.0)


@pytest.mark.parametrize("a, dt", [(2.0, 0.01), (7.5, 0.003), (0.3, 0.1)])
def test_filter_matrices_are_the_exact_zero_order_hold(a, dt):
    A = np.array([[0, 1], [-a * a, -2 * a]])
    B = np.array([[0], [a * a]])
    aug = expm(np.block([[A, B], [np.zeros((1, 3))]]) * dt)
    ad, bd = reference.filter_matrices(a, dt)
    np.testing.assert_allclose(ad, aug[:2, :2], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(bd, aug[:2, 2], rtol=1e-12, atol=1e-14)


def test_square_flips_exactly_on_its_half_periods():
    t = np.arange(2001) * 0.01
    r = reference.command(SQUARE, t)
    assert r[499, 0] == 1.0 and r[500, 0] == -1.0      # at t = 5 s it is already -amplitude
    assert r[999, 0] == -1.0 and r[1000, 0] == 1.0
    assert r[1500, 1] == 0.5 and r[0, 1] == -0.5
    # the same with a period whose half is not a float-exact multiple of Delta
    odd = Reference(type="square", amplitude=(1.0, 1.0), filter_pole=2.0, period=0.6)
    r = reference.command(odd, np.arange(200) * 0.1)
    assert list(r[:7, 0]) == [1, 1, 1, -1, -1, -1, 1]


def test_trajectory_matches_the_continuous_filter_under_a_held_command():
    dt, n = 0.01, 1201
    qd, qdot_d, qddot_d = reference.trajectory(SQUARE, dt, n)
    r = reference.command(SQUARE, np.arange(n) * dt)
    a = SQUARE.filter_pole
    x = np.zeros(4)
    for i in range(n - 1):
        np.testing.assert_allclose(x[:2], qd[i], atol=1e-10)
        np.testing.assert_allclose(x[2:], qdot_d[i], atol=1e-10)
        f = lambda _t, s, ri=r[i]: np.concatenate([s[2:], a * a * (ri - s[:2]) - 2 * a * s[2:]])
        x = solve_ivp(f, (0, dt), x, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        np.testing.assert_allclose(qddot_d[i], f(0, np.concatenate([qd[i], qdot_d[i]]))[2:],
                                   atol=1e-12)


def test_step_and_sine_commands():
    step = Reference(type="step", amplitude=(0.3, 0.4), filter_pole=2.0, offset=(0.1, 0.0))
    np.testing.assert_array_equal(reference.command(step, np.array([0.0, 3.0])),
                                  [[0.4, 0.4], [0.4, 0.4]])
    sine = Reference(type="sine", amplitude=(1.0, 2.0), filter_pole=2.0, period=4.0)
    np.testing.assert_allclose(reference.command(sine, np.array([1.0])), [[1.0, 2.0]])
    qd, _, _ = reference.trajectory(step, 0.01, 3001)
    np.testing.assert_allclose(qd[-1], [0.4, 0.4], atol=1e-10)   # unit DC gain


def test_the_filter_starts_at_rest_at_start():
    spec = Reference(type="step", amplitude=(0.0, 0.0), filter_pole=2.0, start=(0.5, -0.2))
    qd, qdot_d, qddot_d = reference.trajectory(spec, 0.01, 5)
    np.testing.assert_array_equal(qd[0], [0.5, -0.2])
    np.testing.assert_array_equal(qdot_d[0], [0.0, 0.0])
