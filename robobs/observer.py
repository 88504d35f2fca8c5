"""The discrete reduced-order adaptive velocity observer, eqs. (64)-(65).

Calugi, Robertsson, Johansson, IROS 2002, Appendix B (after Erlic and Lu, IEEE T-RA 11(2), 1995).
The continuous observer (6)-(7) needs the unmeasured velocity; its implementable discrete
version uses only the measured positions y:

.. math::

    \\hat x_1(i) = (I - \\Delta K)\\hat x_1(i-1) + \\Delta\\psi(i-1) + K[y(i) - y(i-1)]  \\quad (64)

    \\hat\\theta(i) = \\hat\\theta(i-1)
        + \\Gamma\\varphi^T(i-1)[\\Delta\\hat x_1(i-1) - y(i) + y(i-1)]               \\quad (65)

with psi(i-1) = M_hat^-1 (tau - C_hat v_hat - G_hat) and phi(i-1) = phi(q, v_hat, psi), both at
step i-1 with that step's y, v_hat, tau and theta_hat (section 6).
"""

from __future__ import annotations

import numpy as np

from .arm import TwoLinkArm


class AdaptiveObserver:
    """Velocity estimate v_hat (rad/s) and payload estimate theta_hat (kg) from positions."""

    def __init__(self, arm: TwoLinkArm, K: np.ndarray, Gamma: float, dt: float,
                 qdot_hat0: np.ndarray, theta_hat0: float):
        self.arm, self.K, self.Gamma, self.dt = arm, np.asarray(K, float), float(Gamma), dt
        self._decay = 1.0 - dt * self.K           # diagonal of (I - Delta K)
        self.qdot_hat = np.array(qdot_hat0, dtype=float)
        self.theta_hat = float(theta_hat0)
        self._y = None                             # y(i-1)
        self._psi = self._phi = None               # psi(i-1), phi(i-1)

    def update(self, y: np.ndarray) -> None:
        """Advance v_hat, theta_hat to step i from y(i); step 0 keeps the initial values."""
        if self._y is not None:
            dy = y - self._y
            v, dt = self.qdot_hat, self.dt
            self.theta_hat += self.Gamma * float(self._phi @ (dt * v - dy))   # (65)
            self.qdot_hat = self._decay * v + dt * self._psi + self.K * dy     # (64)
        self._y = y

    def remember(self, tau: np.ndarray) -> None:
        """Form psi(i), phi(i) from this step's y, v_hat, theta_hat and the torque tau(i).

        Raises ``arm.SingularMatrixError`` where M_hat(y) is numerically singular.
        """
        q, v = self._y, self.qdot_hat
        self._psi = self.arm.forward(q, v, tau, self.theta_hat)
        self._phi = self.arm.regressor(q, v, self._psi)
