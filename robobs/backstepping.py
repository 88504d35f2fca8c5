"""The observer-backstepping control law, eqs. (15)-(24).

Calugi, Robertsson, Johansson, IROS 2002, section 5. With z1 = q - q_d (14),
alpha1 = -(C1 + D1) z1 + qdot_d (17) and z2 = v_hat - alpha1 (15):

.. math::

    \\tau = -\\hat M(q)\\big[-(C_1 + D_1)^2 z_1 + (C_1 + D_1) z_2 - \\ddot q_d
            + C_2 z_2 + D_2 z_2 + z_1\\big] + \\hat C(q, \\hat x_1)\\hat x_1 + \\hat G(q)  \\quad (21)

D1 = diag(d_1..d_n) (18), Omega = C1 + D1 + K (23), D2 = diag(d_{n+j} omega_j^T omega_j) with
omega_j^T the rows of Omega (24). Substituting (21) into (20) gives
zdot2 = -C2 z2 - D2 z2 - z1 + Omega x1_tilde (22). All gain matrices are diagonal here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arm import TwoLinkArm


@dataclass(frozen=True)
class BacksteppingGains:
    """Diagonals of C1, C2, D1, D2 and Omega, from the scenario's C1, C2, d and K."""

    C1: np.ndarray
    C2: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    Omega: np.ndarray

    @classmethod
    def from_design(cls, C1, C2, d, K) -> "BacksteppingGains":
        C1, C2, d, K = (np.asarray(x, dtype=float) for x in (C1, C2, d, K))
        n = C1.size
        D1 = d[:n]                                   # (18)
        Omega = np.diag(C1 + D1 + K)                 # (23), diagonal gains
        D2 = d[n:] * np.sum(Omega * Omega, axis=1)  # (24): d_{n+j} |row j of Omega|^2
        return cls(C1, C2, D1, D2, np.diag(Omega))


def errors(g: BacksteppingGains, y, qdot_hat, qd, qdot_d) -> tuple[np.ndarray, np.ndarray]:
    """z1 = q - q_d (14) and z2 = v_hat - alpha1 (15), alpha1 from (17)."""
    z1 = y - qd
    alpha1 = -(g.C1 + g.D1) * z1 + qdot_d
    return z1, qdot_hat - alpha1


def desired_acceleration(g: BacksteppingGains, z1, z2, qddot_d) -> np.ndarray:
    """The bracket of (21) with its sign: what M_hat^-1 (tau - C_hat v_hat - G_hat) must equal."""
    c1d1 = g.C1 + g.D1
    return -(-c1d1 * c1d1 * z1 + c1d1 * z2 - qddot_d + (g.C2 + g.D2) * z2 + z1)


def torque(arm: TwoLinkArm, g: BacksteppingGains, y, qdot_hat, theta_hat, qd, qdot_d,
           qddot_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tau of (21) with z1, z2, from the measurement y and the observer's estimates."""
    z1, z2 = errors(g, y, qdot_hat, qd, qdot_d)
    tau = (arm.inertia(y, theta_hat) @ desired_acceleration(g, z1, z2, qddot_d)
           + arm.coriolis(y, qdot_hat, theta_hat) + arm.gravity(y, theta_hat))
    return tau, z1, z2
