"""The discrete reduced-order adaptive velocity observer, eqs. (64)-(65).

Calugi, Robertsson, Johansson, IROS 2002, Appendix B (after Erlic and Lu, IEEE T-RA 11(2), 1995).
The continuous observer (6)-(7) needs the unmeasured velocity; its implementable discrete
version uses only the measured positions y:

.. math::

    \\hat x_1(i) = (I - \\Delta K)\\hat x_1(i-1) + \\Delta\\psi(i-1) + K[y(i) - y(i-1)]  \\quad (64)

    \\hat\\theta(i) = \\hat\\theta(i-1)
        + \\Gamma\\varphi^T(i-1)[\\Delta\\hat x_1(i-1) - y(i) + y(i-1)]               \\quad (65)

with psi(i-1) = M_hat^-1 (tau - C_hat v_hat - G_hat) and phi(i-1) = phi(q, v_hat, psi), both at
step i-1 with that step's y, v_hat, tau and theta_hat (section 6). K is diagonal; the state is
kept in Python floats, one per joint (see ``arm``).

Robust variants of (65) (``Adaptation``; classic remedies for parameter drift, e.g.
Ioannou and Sun, "Robust Adaptive Control", 1996, ch. 8), with e = Delta v_hat(i-1) - y(i) +
y(i-1) the innovation of (65):

.. math::

    \\hat\\theta(i) = \\mathrm{Proj}_{[lo, hi]}\\Big[\\hat\\theta(i-1)
        + \\Gamma\\varphi^T(i-1)\\, e \\cdot [\\max_j |e_j| \\ge \\delta]
        - \\Delta\\sigma(\\hat\\theta(i-1) - \\hat\\theta_0)\\Big]

(dead zone delta, sigma-modification towards theta_hat0, projection onto the bounds; each off by
default, which is exactly (65)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

from .arm import Trig, TwoLinkArm, solve2
from .schema import Vector, setting


@dataclass(frozen=True)
class Adaptation:
    """The adaptation law for theta_hat: the paper's gradient law (7)/(65) and robust options."""

    law: Literal["gradient"] = setting("the update (65)", default="gradient")
    theta_bounds: Optional[Vector] = setting("kg [lo, hi]: project theta_hat onto this interval; "
                                            "one [lo, hi] per unknown body when there are "
                                            "several", length=2, per_joint=False,
                                            per_body=True, default=None)
    sigma: float = setting("1/s, sigma-modification: leakage of theta_hat towards theta_hat0",
                          check="nonnegative", default=0.0)
    dead_zone: float = setting("rad, no update while |Delta v_hat - (y(i) - y(i-1))| of every "
                              "joint is below this", check="nonnegative", default=0.0)


class AdaptiveObserver:
    """Velocity estimate v_hat (rad/s) and payload estimate theta_hat (kg) from positions."""

    def __init__(self, arm: TwoLinkArm, K, Gamma: float, dt: float, qdot_hat0,
                 theta_hat0: float, adaptation: Adaptation = Adaptation()):
        self.arm, self.dt, self.Gamma = arm, float(dt), float(Gamma)
        self.K1, self.K2 = (float(k) for k in K)
        self.v1, self.v2 = (float(v) for v in qdot_hat0)    # v_hat
        self.theta_hat = self.theta_hat0 = float(theta_hat0)
        self.bounds = adaptation.theta_bounds
        self.sigma, self.dead_zone = adaptation.sigma, adaptation.dead_zone
        self._y = None                                      # y(i-1)
        self._psi = self._phi = (0.0, 0.0)                  # psi(i-1), phi(i-1)

    @property
    def qdot_hat(self) -> tuple[float, float]:
        return self.v1, self.v2

    def update(self, y1: float, y2: float) -> None:
        """Advance v_hat, theta_hat to step i from y(i); step 0 keeps the initial values."""
        if self._y is not None:
            dy1, dy2 = y1 - self._y[0], y2 - self._y[1]
            v1, v2, dt = self.v1, self.v2, self.dt
            psi1, psi2 = self._psi
            self.theta_hat = self._adapted(dt * v1 - dy1, dt * v2 - dy2)                    # (65)
            self.v1 = (1.0 - dt * self.K1) * v1 + dt * psi1 + self.K1 * dy1                   # (64)
            self.v2 = (1.0 - dt * self.K2) * v2 + dt * psi2 + self.K2 * dy2
        self._y = (y1, y2)

    def _adapted(self, e1: float, e2: float) -> float:
        """theta_hat(i) by (65) and its robust options, from the innovation e."""
        phi1, phi2 = self._phi
        theta = self.theta_hat
        if not (abs(e1) < self.dead_zone and abs(e2) < self.dead_zone):
            theta += self.Gamma * (phi1 * e1 + phi2 * e2)                                # (65)
        if self.sigma:
            theta -= self.dt * self.sigma * (self.theta_hat - self.theta_hat0)
        if self.bounds is not None:
            theta = min(max(theta, self.bounds[0]), self.bounds[1])
        return theta

    def remember(self, trig: Trig, tau1: float, tau2: float, mass=None, bias=None) -> None:
        """Form psi(i), phi(i) from this step's y (through ``trig``), v_hat, theta_hat and the
        torque tau(i); ``mass``, ``bias``: M_hat and C_hat v_hat + G_hat at this step, if the
        caller has them already. Raises ``arm.SingularMatrixError`` where M_hat(y) is
        numerically singular.
        """
        v1, v2, th = self.v1, self.v2, self.theta_hat
        (a, b, d) = mass if mass is not None else self.arm.mass_matrix(trig, th)
        b1, b2 = bias if bias is not None else self.arm.bias(trig, v1, v2, th)
        self._psi = psi = self._solve(a, b, d, tau1 - b1, tau2 - b2)     # M_hat^-1 (tau - ...)
        self._phi = self.arm.regressor_terms(trig, v1, v2, psi[0], psi[1])

    _solve = staticmethod(solve2)
