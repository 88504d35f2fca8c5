"""A user controller for robobs: PD on a high-gain velocity observer, with gravity compensation
from the controller's own MuJoCo model (a worked example of the plug-in contract,
docs/plugins.md).

The observer (a linear high-gain observer, e.g. Khalil, "Nonlinear Systems", 3rd ed., section
14.5), per joint, with y the measured position held over the control period:

    d/dt q_hat    = v_hat + (2 / epsilon)    (y - q_hat)
    d/dt v_hat    =         (1 / epsilon**2) (y - q_hat)

Its error dynamics have a double pole at -1 / epsilon, so its matrix A = [[-2/e, 1], [-1/e^2,
0]] satisfies (A + I/e)^2 = 0 and the exact zero-order-hold discretisation over dt is

    Phi = exp(A dt) = exp(-dt/e) (I + (A + I/e) dt),    Gam = A^-1 (Phi - I) B,

B = [2/e, 1/e^2]. The law:

    tau = Kp (q_d - y) + Kd (qdot_d - v_hat) + G(y),

G(y) the gravity torque of the controller's model (MuJoCo's qfrc_bias at zero velocity) with
its payload body at ``gravity_payload`` kg (none: no gravity compensation).

Run it (from the repository root):

    pip install -e examples/pd_observer       # or: export PYTHONPATH=examples/pd_observer
    robobs run examples/pd_observer/scenario.yaml
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import mujoco
import numpy as np

from robobs.schema import Vector, setting


@dataclass(frozen=True)
class Settings:
    """PD on a high-gain velocity observer, gravity from the controller's own model."""

    Kp: Vector = setting("Nm/rad per joint, proportional gains", check="nonnegative", length=2,
                         per_joint=True)
    Kd: Vector = setting("Nm s/rad per joint, derivative gains on qdot_d - v_hat",
                         check="nonnegative", length=2, per_joint=True)
    epsilon: float = setting("s, the observer's time scale (a double pole at -1/epsilon)",
                             check="positive")
    gravity_payload: Optional[float] = setting(
        "kg, the payload assumed in the gravity term; none: no gravity compensation",
        check="nonnegative", default=None)
    payload_body: str = setting("the body of the model whose mass is gravity_payload",
                                default="payload")


class PDHighGainObserver:
    """tau = Kp (q_d - y) + Kd (qdot_d - v_hat) + G(y); v_hat from the high-gain observer."""

    settings = Settings            # robobs validates the controller block into it

    def __init__(self, params: Settings, dt: float, context=None):
        n = context.n
        self.Kp, self.Kd = np.array(params.Kp), np.array(params.Kd)
        e = params.epsilon
        A = np.array([[-2.0 / e, 1.0], [-1.0 / e**2, 0.0]])
        B = np.array([2.0 / e, 1.0 / e**2])
        self.Phi = math.exp(-dt / e) * (np.eye(2) + (A + np.eye(2) / e) * dt)
        self.Gam = np.linalg.solve(A, (self.Phi - np.eye(2)) @ B)
        self.x = None                                 # (2, n): q_hat, v_hat per joint
        self.n = n
        self.model, self.data = None, None
        if params.gravity_payload is not None:        # its own copy of its own model
            self.model = mujoco.MjModel.from_xml_path(str(context.model))
            body = self.model.body(params.payload_body)
            body.mass[0] = params.gravity_payload
            self.data = mujoco.MjData(self.model)

    def gravity(self, y: np.ndarray) -> np.ndarray:
        """G(y): the model's bias force at zero velocity."""
        if self.model is None:
            return np.zeros(self.n)
        self.data.qpos[:] = y
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias.copy()

    def step(self, t: float, y, ref) -> list[float]:
        y = np.asarray(y, dtype=float)
        if self.x is None:                            # start at the first measurement, at rest
            self.x = np.stack([y, np.zeros(self.n)])
        v_hat = self.x[1]
        tau = self.Kp * (np.asarray(ref.q) - y) + self.Kd * (np.asarray(ref.qdot) - v_hat) \
            + self.gravity(y)
        self.x = self.Phi @ self.x + np.outer(self.Gam, y)  # to the next step, y held
        self._v = v_hat
        return tau.tolist()

    def signals(self) -> dict[str, list[float]]:
        """The velocity estimate used at this step (NaN before the first)."""
        return {"qdot_hat": getattr(self, "_v", np.full(self.n, np.nan)).tolist()}
