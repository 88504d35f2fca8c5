"""The observer-backstepping control law, eqs. (15)-(24).

Calugi, Robertsson, Johansson, IROS 2002, section 5. With z1 = q - q_d (14),
alpha1 = -(C1 + D1) z1 + qdot_d (17) and z2 = v_hat - alpha1 (15):

.. math::

    \\tau = -\\hat M(q)\\big[-(C_1 + D_1)^2 z_1 + (C_1 + D_1) z_2 - \\ddot q_d
            + C_2 z_2 + D_2 z_2 + z_1\\big] + \\hat C(q, \\hat x_1)\\hat x_1 + \\hat G(q)  \\quad (21)

D1 = diag(d_1..d_n) (18), Omega = C1 + D1 + K (23), D2 = diag(d_{n+j} omega_j^T omega_j) with
omega_j^T the rows of Omega (24). Substituting (21) into (20) gives
zdot2 = -C2 z2 - D2 z2 - z1 + Omega x1_tilde (22). All gain matrices are diagonal here, so per
joint j the bracket of (21) is a scalar expression (``desired_acceleration``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arm import Trig, TwoLinkArm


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
        D2 = d[n:] * np.sum(Omega * Omega, axis=1)   # (24): d_{n+j} |row j of Omega|^2
        return cls(C1, C2, D1, D2, np.diag(Omega))


class BacksteppingLaw:
    """tau of (21) per joint, with the gains unpacked to floats once."""

    def __init__(self, arm: TwoLinkArm, gains: BacksteppingGains):
        self.arm, self.gains = arm, gains
        self._a = tuple(float(x) for x in gains.C1 + gains.D1)   # C1 + D1
        self._b = tuple(float(x) for x in gains.C2 + gains.D2)   # C2 + D2

    def errors(self, j: int, y: float, qdot_hat: float, qd: float, qdot_d: float):
        """(z1, z2) of joint j: z1 = q - q_d (14), z2 = v_hat - alpha1 (15), alpha1 of (17)."""
        z1 = y - qd
        return z1, qdot_hat - (-self._a[j] * z1 + qdot_d)

    def desired_acceleration(self, j: int, z1: float, z2: float, qddot_d: float) -> float:
        """Minus the bracket of (21): what M_hat^-1 (tau - C_hat v_hat - G_hat) must equal."""
        a = self._a[j]
        return -(-a * a * z1 + a * z2 - qddot_d + self._b[j] * z2 + z1)

    @staticmethod
    def torque(mass, bias, w1: float, w2: float) -> tuple[float, float]:
        """tau = M_hat w + C_hat v_hat + G_hat, (21), for the desired accelerations w, with
        ``mass`` = (M11, M12, M22) of M_hat and ``bias`` = C_hat v_hat + G_hat."""
        (m11, m12, m22), (b1, b2) = mass, bias
        return m11 * w1 + m12 * w2 + b1, m12 * w1 + m22 * w2 + b2


def torque(arm: TwoLinkArm, g: BacksteppingGains, y, qdot_hat, theta_hat, qd, qdot_d,
           qddot_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tau of (21) with z1, z2 as arrays, from the measurement y and the observer's estimates."""
    law = BacksteppingLaw(arm, g)
    z = [law.errors(j, y[j], qdot_hat[j], qd[j], qdot_d[j]) for j in range(2)]
    w = [law.desired_acceleration(j, z[j][0], z[j][1], qddot_d[j]) for j in range(2)]
    trig = Trig.of(y[0], y[1])
    tau = law.torque(arm.mass_matrix(trig, theta_hat),
                     arm.bias(trig, qdot_hat[0], qdot_hat[1], theta_hat), w[0], w[1])
    return np.array(tau), np.array([z[0][0], z[1][0]]), np.array([z[0][1], z[1][1]])
