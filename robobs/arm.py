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

The arm has two joints, so the equations are written out per component on Python floats, as
the paper prints them: for 2x2 matrices that is several times faster than numpy. ``Trig``
holds the sines and cosines of one configuration so they are computed once per control step.
The numpy-facing methods (``inertia``, ``coriolis``, ...) wrap the same component formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .schema import setting


@dataclass(frozen=True)
class Known:
    """Plant parameters the controller knows (everything but the payload m2)."""

    m1: float = setting("kg, tip mass of link 1", check="positive")
    l1: float = setting("m, length of link 1", check="positive")
    l2: float = setting("m, length of link 2", check="positive")
    g: float = setting("m/s^2, gravitational acceleration", check="positive")


class Trig(NamedTuple):
    """cos q1, cos q2, sin q2, cos(q1 + q2) of one configuration q."""

    c1: float
    c2: float
    s2: float
    c12: float

    @classmethod
    def of(cls, q1: float, q2: float) -> "Trig":
        return cls(math.cos(q1), math.cos(q2), math.sin(q2), math.cos(q1 + q2))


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

    # -- component formulas (floats) -------------------------------------------------------

    def mass_matrix(self, t: Trig, m2: float) -> tuple[float, float, float]:
        """(M11, M12, M22) of M(q), eq. (38); M_hat(q) of (40) when ``m2`` is theta_hat."""
        l1, l2 = self.l1, self.l2
        m22 = m2 * l2 * l2
        h = m2 * l1 * l2 * t.c2                 # 2.0 * h: the bits of 2.0 * m2 * l1 * l2 * c2
        return m22 + 2.0 * h + (self.m1 + m2) * l1 * l1, m22 + h, m22

    def coriolis_terms(self, t: Trig, v1: float, v2: float, m2: float) -> tuple[float, float]:
        """The vector C(q, v) v of eq. (38); C_hat(q, v) v of (41) when ``m2`` is theta_hat."""
        h = m2 * self.l1 * self.l2 * t.s2
        return -h * (2.0 * v1 * v2 + v2 * v2), h * v1 * v1

    def gravity_terms(self, t: Trig, m2: float) -> tuple[float, float]:
        """G(q) of eq. (38); G_hat(q) of (42) when ``m2`` is theta_hat."""
        g2 = m2 * self.l2 * self.g * t.c12
        return g2 + (self.m1 + m2) * self.l1 * self.g * t.c1, g2

    def bias(self, t: Trig, v1: float, v2: float, m2: float) -> tuple[float, float]:
        """C(q, v) v + G(q)."""
        h1, h2 = self.coriolis_terms(t, v1, v2, m2)
        g1, g2 = self.gravity_terms(t, m2)
        return h1 + g1, h2 + g2

    def regressor_terms(self, t: Trig, v1: float, v2: float, a1: float,
                        a2: float) -> tuple[float, float]:
        """phi(q, v, a) of section 6 (Property 5): the column that multiplies theta = m2.

        With ``v`` = v_hat and ``a`` = psi this is phi(q, x1_hat, psi) of the observer (65).
        """
        l1, l2, g = self.l1, self.l2, self.g
        k = l1 * l2
        # the terms both rows share, each computed once (2.0 * x has the bits of 2.0 * k ...)
        ll, kc, ks, g2 = l2 * l2, k * t.c2, k * t.s2, l2 * g * t.c12
        m12 = ll + kc                                                   # M12 / m2
        return ((ll + 2.0 * kc + l1 * l1) * a1 + m12 * a2
                - (2.0 * (ks * v1 * v2) + ks * v2 * v2) + (g2 + l1 * g * t.c1),
                m12 * a1 + ll * a2 + ks * v1 * v1 + g2)

    def acceleration(self, t: Trig, v1: float, v2: float, tau1: float, tau2: float,
                     m2: float) -> tuple[float, float]:
        """M^-1 (tau - C v - G), eq. (4); psi of (6) when ``m2`` is theta_hat.

        Raises ``SingularMatrixError`` where M is numerically singular.
        """
        a, b, d = self.mass_matrix(t, m2)
        b1, b2 = self.bias(t, v1, v2, m2)
        return solve2(a, b, d, tau1 - b1, tau2 - b2)

    # -- numpy conveniences --------------------------------------------------------------

    def inertia(self, q, m2: float) -> np.ndarray:
        """M(q) as a 2x2 array."""
        m11, m12, m22 = self.mass_matrix(Trig.of(q[0], q[1]), m2)
        return np.array([[m11, m12], [m12, m22]])

    def coriolis(self, q, v, m2: float) -> np.ndarray:
        """The vector C(q, v) v."""
        return np.array(self.coriolis_terms(Trig.of(q[0], q[1]), v[0], v[1], m2))

    def gravity(self, q, m2: float) -> np.ndarray:
        """G(q)."""
        return np.array(self.gravity_terms(Trig.of(q[0], q[1]), m2))

    def regressor(self, q, v, a) -> np.ndarray:
        """phi(q, v, a) as an array."""
        return np.array(self.regressor_terms(Trig.of(q[0], q[1]), v[0], v[1], a[0], a[1]))

    def regressor0(self, q, a) -> np.ndarray:
        """phi_0(q, v, a) of Property 5: the part of the dynamics that does not scale with m2."""
        return np.array([self.m1 * self.l1 * (self.l1 * a[0] + self.g * math.cos(q[0])), 0.0])

    def inertia_det(self, q, m2: float) -> float:
        """det M(q) = l1^2 l2^2 m2 (m1 + m2 sin^2 q2), from eq. (38).

        M_hat(q) is singular where theta_hat = 0 or theta_hat = -m1 / sin^2 q2.
        """
        s2 = math.sin(q[1])
        return (self.l1 * self.l2) ** 2 * m2 * (self.m1 + m2 * s2 * s2)

    def forward(self, q, v, tau, m2: float) -> np.ndarray:
        """M^-1 (tau - C v - G) as an array."""
        return np.array(self.acceleration(Trig.of(q[0], q[1]), v[0], v[1], tau[0], tau[1], m2))


def largest(x: np.ndarray) -> float:
    """The largest entry of ``x`` (NaN if it holds one): ``x.max()`` without its Python-level
    wrapper, a noticeable part of a loop step's or a control period's cost."""
    return np.maximum.reduce(x, axis=None)


#: up to this many entries, ``within`` and ``finite`` test a list: its min, max and sum cost
#: less than numpy's reductions (their setup dominates, measured); above it, numpy's
FEW = 24


def within(x: np.ndarray, bound: float, *, nan: bool = False) -> bool:
    """Whether every entry of ``x`` lies in [-bound, bound]; a NaN entry fails it, or with
    ``nan`` is left out. The loop's test of each step's numbers, for all runs at once."""
    if x.size > FEW:
        a = np.abs(x)
        return not np.fmax.reduce(a, axis=None) > bound if nan else largest(a) <= bound
    values = x.ravel().tolist()
    if nan:
        values = [v for v in values if v == v]
        if not values:
            return True
    elif math.isnan(sum(values)):      # a NaN (or inf - inf) makes the sum NaN
        return False
    return -bound <= min(values) and max(values) <= bound


def finite(x: np.ndarray) -> bool:
    """Whether no entry of ``x`` is NaN or infinite (or so large that the sum overflows:
    a gate, the caller tests the entries when it fails)."""
    return math.isfinite(np.add.reduce(x, axis=None) if x.size > FEW else
                         sum(x.ravel().tolist()))


def clip(x, lo, hi):
    """Python's ``min(max(x, lo), hi)`` element by element on arrays, signed zeros and NaN
    included (``np.maximum`` and ``np.minimum`` differ from it on both): the projection of
    (65) over a batch, the torque limits of the plants."""
    x = np.where(lo > x, lo, x)
    return np.where(hi < x, hi, x)


def solve2(a: float, b: float, d: float, r1: float, r2: float) -> tuple[float, float]:
    """x = [[a, b], [b, d]]^-1 (r1, r2) by Cramer's rule; raises ``SingularMatrixError``."""
    det = a * d - b * b
    scale = a * a + 2.0 * b * b + d * d
    if not abs(det) > SINGULAR_RCOND * scale:
        raise SingularMatrixError(det, scale)
    return (d * r1 - b * r2) / det, (a * r2 - b * r1) / det


#: A 2x2 matrix counts as numerically singular when |det| <= SINGULAR_RCOND * ||a||_F^2, i.e. its
#: condition number exceeds about 1e12: a solve would lose all but ~4 of its 16 digits.
SINGULAR_RCOND = 1e-12


class SingularMatrixError(ArithmeticError):
    """A 2x2 solve met a numerically singular matrix."""

    def __init__(self, det: float, scale: float):
        super().__init__(f"matrix is numerically singular (det {det:.3g}, |M|_F^2 {scale:.3g})")
        self.det = det
