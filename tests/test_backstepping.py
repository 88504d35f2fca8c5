"""The control law (21) and its identities."""

import numpy as np
import pytest

from robobs import backstepping
from robobs.arm import TwoLinkArm


def test_paper_gains_give_omega_8_and_d2_64():
    g = backstepping.BacksteppingGains.from_design([2, 2], [2, 2], [1, 1, 1, 1], [5, 5])
    np.testing.assert_array_equal(g.Omega, [8, 8])      # (23)
    np.testing.assert_array_equal(g.D2, [64, 64])       # (24)
    np.testing.assert_array_equal(g.D1, [1, 1])         # (18)


def test_distinct_gains_land_in_the_right_places():
    """d = [1, 2, 3, 4], C1 = [2, 3], K = [5, 6]: D1 = [1, 2], Omega = C1 + D1 + K = [8, 11],
    D2 = [d3 8^2, d4 11^2] = [192, 484] (24)."""
    g = backstepping.BacksteppingGains.from_design([2, 3], [7, 9], [1, 2, 3, 4], [5, 6])
    np.testing.assert_array_equal(g.D1, [1, 2])
    np.testing.assert_array_equal(g.Omega, [8, 11])
    np.testing.assert_array_equal(g.D2, [192, 484])
    np.testing.assert_array_equal(g.C2, [7, 9])


@pytest.mark.parametrize("seed", range(5))
def test_identity_22_follows_from_20_and_21(seed):
    """Put tau of (21) into z2dot of (20): z2dot = -C2 z2 - D2 z2 - z1 + Omega x1_tilde (22).

    Gains are random and different per joint, so swapped or mis-squared gains show; x1 (the true
    velocity) is arbitrary, as in the derivation.
    """
    rng = np.random.default_rng(seed)
    arm = TwoLinkArm(m1=rng.uniform(0.5, 2), l1=rng.uniform(0.5, 1.5), l2=rng.uniform(0.5, 1.5),
                     g=9.81)
    K, C1, C2 = rng.uniform(1, 10, 2), rng.uniform(0.5, 5, 2), rng.uniform(0.5, 5, 2)
    d = rng.uniform(0.2, 3, 4)
    g = backstepping.BacksteppingGains.from_design(C1, C2, d, K)
    for _ in range(20):
        q, v_hat, x1 = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        qd, qdot_d, qddot_d = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-4, 4, 2)
        theta_hat = rng.uniform(0.3, 3)
        tau, z1, z2 = backstepping.torque(arm, g, q, v_hat, theta_hat, qd, qdot_d, qddot_d)
        x1_tilde = x1 - v_hat
        psi = arm.forward(q, v_hat, tau, theta_hat)           # M_hat^-1 (tau - C_hat - G_hat)
        z1dot = x1 - qdot_d                                     # (14)
        z2dot_20 = psi + K * x1_tilde + (C1 + d[:2]) * z1dot - qddot_d   # (20), (6)
        z2dot_22 = -C2 * z2 - g.D2 * z2 - z1 + (C1 + d[:2] + K) * x1_tilde
        np.testing.assert_allclose(z2dot_20, z2dot_22, rtol=1e-10, atol=1e-10)
        # and (19): z1dot = -(C1 + D1) z1 + z2 + x1_tilde
        np.testing.assert_allclose(z1dot, -(C1 + d[:2]) * z1 + z2 + x1_tilde, atol=1e-12)
