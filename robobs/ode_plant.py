"""An independent reference plant: eq. (38) integrated by scipy, MuJoCo nowhere in sight.

The closed-form dynamics of ``arm.TwoLinkArm`` with the true payload, advanced over each control
period under the held torque by an adaptive high-order Runge-Kutta method (DOP853) at tight
tolerances. It offers the plant interface of ``plant.MujocoPlant``, so the same loop, sensor
and controller run against it; comparing the two runs measures the MuJoCo plant's error.

Needs scipy (the ``test`` extra).
"""

from __future__ import annotations

import numpy as np

from .arm import TwoLinkArm
from .plant import Truth
from .scenario import Scenario


class ODEPlant:
    """The arm of eq. (38) with point masses m1, m2 and lengths l1, l2, integrated by scipy."""

    integrator = "scipy DOP853"
    joint_names = ("shoulder_joint", "elbow_joint")

    def __init__(self, scenario: Scenario, *, m1: float, l1: float, l2: float, g: float = 9.81,
                 rtol: float = 1e-12, atol: float = 1e-13):
        self.arm = TwoLinkArm(m1=m1, l1=l1, l2=l2, g=g)
        self.m2 = scenario.plant.payload_mass
        self.dt, self.rtol, self.atol = scenario.control_period, rtol, atol
        self.t = 0.0
        self.x = np.concatenate([scenario.plant.q0, scenario.plant.qdot0]).astype(float)

    def measure(self) -> tuple[float, float]:
        return float(self.x[0]), float(self.x[1])

    @property
    def payload_mass(self) -> float:
        return self.m2

    def truth(self) -> Truth:
        return Truth(self.x[:2].copy(), self.x[2:].copy(), self.m2)

    def applied(self, tau) -> tuple[float, float]:
        return tuple(tau)

    def set_payload_mass(self, mass: float) -> None:
        self.m2 = float(mass)

    def truth_state(self) -> tuple[list[float], list[float]]:
        return self.x[:2].tolist(), self.x[2:].tolist()

    def step(self, tau) -> None:
        from scipy.integrate import solve_ivp

        tau = np.array(tau, dtype=float)

        def f(_t, x):
            return np.concatenate([x[2:], self.arm.forward(x[:2], x[2:], tau, self.m2)])

        sol = solve_ivp(f, (0.0, self.dt), self.x, method="DOP853", rtol=self.rtol,
                        atol=self.atol)
        if not sol.success:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        self.x = sol.y[:, -1]
