"""Closed-form dynamics of the two-link arm, eq. (38).

F. Calugi, A. Robertsson, R. Johansson, "Output Feedback Adaptive Control of Robot Manipulators
Using Observer Backstepping", IEEE/RSJ IROS 2002, pp. 2091-2096, doi:10.1109/IRDS.2002.1041575.

Point masses m1, m2 at the tips of massless links l1, l2 in a vertical plane; q1 is measured from
the horizontal, q2 relative to link 1 (c2 = cos q2, c12 = cos(q1 + q2), ...):

.. math::

    M(q)\\ddot q + C(q, \\dot q)\\dot q + G(q) = \\tau,
    \\qquad
    M(q)\\psi + C(q, \\xi)\\xi + G(q) = \\varphi_0(q, \\xi, \\psi) + \\varphi(q, \\xi, \\psi)\\, m_2.

The same formulas serve two users: the controller evaluates them with the estimate theta_hat in
place of m2 (the hat-quantities (40)-(42); the (2,2) entry of (40) is theta_hat l2^2, the paper's
m2 l2^2 there is a typo), and the independent reference plant (``ode_plant``) with the true m2.
Only the vector C(q, v) v is computed: the matrix printed in (38) is one factorisation of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TwoLinkArm:
    """The parameters of eq. (38) that are known to the controller.

    Parameters
    ----------
    m1 : tip mass of link 1, kg.
    l1, l2 : link lengths, m.
    g : gravitational acceleration, m/s^2.
    """

    m1: float
    l1: float
    l2: float
    g: float

    def inertia(self, q: np.ndarray, m2: float) -> np.ndarray:
        """M(q) of eq. (38) (M_hat(q) of (40) when ``m2`` is theta_hat), 2x2."""
        m1, l1, l2 = self.m1, self.l1, self.l2
        c2 = math.cos(q[1])
        m22 = m2 * l2 * l2
        m12 = m22 + m2 * l1 * l2 * c2
        m11 = m22 + 2.0 * m2 * l1 * l2 * c2 + (m1 + m2) * l1 * l1
        return np.array([[m11, m12], [m12, m22]])

    def coriolis(self, q: np.ndarray, v: np.ndarray, m2: float) -> np.ndarray:
        """The vector C(q, v) v of eq. (38) (C_hat(q, v) v of (41) when ``m2`` is theta_hat)."""
        h = m2 * self.l1 * self.l2 * math.sin(q[1])
        return np.array([-h * (2.0 * v[0] * v[1] + v[1] * v[1]), h * v[0] * v[0]])

    def gravity(self, q: np.ndarray, m2: float) -> np.ndarray:
        """G(q) of eq. (38) (G_hat(q) of (42) when ``m2`` is theta_hat)."""
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        g2 = m2 * self.l2 * self.g * c12
        return np.array([g2 + (self.m1 + m2) * self.l1 * self.g * c1, g2])

    def regressor(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """phi(q, v, a) of section 6 (Property 5): the column that multiplies theta = m2.

        With ``v`` = v_hat and ``a`` = psi this is the regressor phi(q, x1_hat, psi) of the
        observer, eq. (65).
        """
        l1, l2, g = self.l1, self.l2, self.g
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        k = l1 * l2
        return np.array([
            (l2 * l2 + 2.0 * k * c2 + l1 * l1) * a[0] + (l2 * l2 + k * c2) * a[1]
            - (2.0 * k * s2 * v[0] * v[1] + k * s2 * v[1] * v[1])
            + (l2 * g * c12 + l1 * g * c1),
            (l2 * l2 + k * c2) * a[0] + l2 * l2 * a[1] + k * s2 * v[0] * v[0] + l2 * g * c12,
        ])

    def regressor0(self, q: np.ndarray, a: np.ndarray) -> np.ndarray:
        """phi_0(q, v, a) of Property 5: the part of the dynamics that does not scale with m2."""
        return np.array([self.m1 * self.l1 * (self.l1 * a[0] + self.g * math.cos(q[0])), 0.0])

    def inertia_det(self, q: np.ndarray, m2: float) -> float:
        """det M(q) = l1^2 l2^2 m2 (m1 + m2 sin^2 q2), from eq. (38).

        M_hat(q) is singular where theta_hat = 0 or theta_hat = -m1 / sin^2 q2.
        """
        s2 = math.sin(q[1])
        return (self.l1 * self.l2) ** 2 * m2 * (self.m1 + m2 * s2 * s2)

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, m2: float) -> np.ndarray:
        """The acceleration M^-1 (tau - C v - G), eq. (4); psi of (6) when ``m2`` is theta_hat."""
        rhs = tau - self.coriolis(q, v, m2) - self.gravity(q, m2)
        return solve2(self.inertia(q, m2), rhs)


def solve2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = a^-1 b for a 2x2 ``a`` by Cramer's rule; raises ``SingularMatrixError``."""
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    scale = a[0, 0] * a[0, 0] + a[0, 1] * a[0, 1] + a[1, 0] * a[1, 0] + a[1, 1] * a[1, 1]
    if not abs(det) > SINGULAR_RCOND * scale:
        raise SingularMatrixError(det, scale)
    return np.array([a[1, 1] * b[0] - a[0, 1] * b[1], a[0, 0] * b[1] - a[1, 0] * b[0]]) / det


#: A 2x2 matrix counts as numerically singular when |det| <= SINGULAR_RCOND * ||a||_F^2, i.e. its
#: condition number exceeds about 1e12: a solve would lose all but ~4 of its 16 digits.
SINGULAR_RCOND = 1e-12


class SingularMatrixError(ArithmeticError):
    """A 2x2 solve met a numerically singular matrix."""

    def __init__(self, det: float, scale: float):
        super().__init__(f"matrix is numerically singular (det {det:.3g}, |M|_F^2 {scale:.3g})")
        self.det = det
