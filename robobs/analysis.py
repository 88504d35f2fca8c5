"""Quantities of the paper's stability analysis, computed from ground truth for the recording.

The Lyapunov function (30) of the closed loop (section 5),

.. math::

    V = \\tfrac12\\big(z^T z + \\tilde x_1^T M(q)\\tilde x_1 + \\tilde\\theta^T\\Gamma^{-1}\\tilde\\theta\\big),

with z1 = q - q_d, z2 = v_hat - alpha1(q) from the true q, x1_tilde = qdot - v_hat,
theta_tilde = m2 - theta_hat (one entry per unknown body: ``truth/theta`` - theta_hat) and M(q)
with the true payload. The theorem's certificate is that V
decreases; the recording's ``analysis/lyapunov`` shows whether it does. It is defined for the
observer-backstepping controller only (other controllers have no z2): NaN for them. With
Gamma = 0 (the non-adaptive scheme) theta_hat is constant and the parameter term is left out.
"""

from __future__ import annotations

import numpy as np

from .nominal import NominalModel
from .controllers.observer_backstepping import Controller


def lyapunov(spec, known_arm, signals: dict, lo: int, hi: int) -> np.ndarray:
    """V of (30) for rows [lo, hi) of the recorded signals; ``known_arm``: the controller's
    model with the true payload in it, the closed form of (38) (``arm.TwoLinkArm``) or a
    ``nominal.NominalModel`` (n joints)."""
    if not isinstance(spec, Controller):
        return np.full(hi - lo, np.nan)
    q, qdot = signals["truth/q"][lo:hi], signals["truth/qdot"][lo:hi]
    m2 = signals["truth/payload_mass"][lo:hi, 0]
    qd, qdot_d = signals["reference/q"][lo:hi], signals["reference/qdot"][lo:hi]
    v_hat, theta_hat = signals["observer/qdot_hat"][lo:hi], signals["observer/theta_hat"][lo:hi]
    n = q.shape[1]
    a = np.asarray(spec.C1) + np.asarray(spec.d[:n])          # C1 + D1
    z1 = q - qd
    z2 = v_hat - (-a * z1 + qdot_d)
    e = qdot - v_hat
    arm = known_arm
    if isinstance(arm, NominalModel):                         # x1_tilde^T M(q) x1_tilde
        M = arm.inertias(q, m2[:, None])                      # (steps, n, n)
        quad = np.array([e[i] @ M[i] @ e[i] for i in range(len(q))]).reshape(len(q))
    else:
        c2 = np.cos(q[:, 1])
        m22 = m2 * arm.l2 ** 2
        m12 = m22 + m2 * arm.l1 * arm.l2 * c2
        m11 = m22 + 2 * m2 * arm.l1 * arm.l2 * c2 + (arm.m1 + m2) * arm.l1 ** 2   # eq. (38)
        quad = m11 * e[:, 0] ** 2 + 2 * m12 * e[:, 0] * e[:, 1] + m22 * e[:, 1] ** 2
    if theta_hat.shape[1] == 1:                               # the payload alone
        theta_term = (m2 - theta_hat[:, 0]) ** 2 / spec.Gamma if spec.Gamma > 0 else 0.0
    else:                                                     # diagonal Gamma, p bodies
        gamma = np.broadcast_to(np.asarray(spec.Gamma, dtype=float), theta_hat.shape[1:])
        tilde = signals["truth/theta"][lo:hi] - theta_hat
        theta_term = (tilde ** 2 / np.where(gamma > 0, gamma, np.inf)).sum(axis=1)
    return 0.5 * ((z1 ** 2).sum(axis=1) + (z2 ** 2).sum(axis=1) + quad + theta_term)
