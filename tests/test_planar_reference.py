"""The planar three-link closed loop against an independent reference integration (issue 11
acceptance): the same controller (its model from MuJoCo) and sensor, the plant replaced by the
point-mass Jacobian dynamics of ``test_arms.planar_point_masses`` (first principles, no MuJoCo)
integrated by scipy's DOP853 at tight tolerances, the idea of ``robobs.ode_plant`` for eq. (38).
"""

import numpy as np
import pytest

import robobs
from robobs.plant import Truth

from conftest import ROOT
from test_arms import PLANAR_L, PLANAR_M, planar_point_masses

PLANAR = ROOT / "scenarios" / "planar_3link.yaml"


class PlanarODEPlant:
    """Point masses m at the tips of massless planar links l (relative angles from the
    horizontal), M(q) qddot + bias(q, qdot) = tau, integrated by scipy over each period."""

    integrator = "scipy DOP853"
    joint_names = ("shoulder_joint", "elbow_joint", "wrist_joint")

    def __init__(self, scenario, rtol=1e-12, atol=1e-13):
        self.m = PLANAR_M.copy()
        self.m[-1] = scenario.plant.payload_mass
        self.dt, self.rtol, self.atol = scenario.control_period, rtol, atol
        self.x = np.concatenate([scenario.plant.q0, scenario.plant.qdot0]).astype(float)

    def measure(self):
        return tuple(self.x[:3].tolist())

    @property
    def payload_mass(self):
        return float(self.m[-1])

    def set_payload_mass(self, mass):
        self.m[-1] = float(mass)

    def truth(self):
        return Truth(self.x[:3].copy(), self.x[3:].copy(), self.payload_mass)

    def truth_state(self):
        return self.x[:3].tolist(), self.x[3:].tolist()

    def applied(self, tau):
        return tuple(tau)

    def step(self, tau):
        from scipy.integrate import solve_ivp

        tau = np.array(tau, dtype=float)

        def f(_t, x):
            M, bias = planar_point_masses(x[:3], x[3:], m=self.m, l=PLANAR_L)
            return np.concatenate([x[3:], np.linalg.solve(M, tau - bias)])

        sol = solve_ivp(f, (0.0, self.dt), self.x, method="DOP853", rtol=self.rtol,
                        atol=self.atol)
        assert sol.success, sol.message
        self.x = sol.y[:, -1]


@pytest.fixture(scope="module")
def planar_runs():
    s = robobs.load_scenario(PLANAR)
    return s, robobs.run(s), robobs.run(s, plant=PlanarODEPlant(s))


def test_mujoco_matches_the_reference_over_the_planar_3link_scenario(planar_runs):
    _, a, b = planar_runs
    assert a.outcome is b.outcome is robobs.Outcome.COMPLETED
    assert len(a.time) == len(b.time) == 2001
    assert np.max(np.abs(a["truth/q"] - b["truth/q"])) < 1e-6                        # rad
    assert np.max(np.abs(a["observer/theta_hat"] - b["observer/theta_hat"])) < 1e-6  # kg


@pytest.mark.slow
def test_the_planar_reference_itself_is_converged(planar_runs):
    """Loosening the reference's tolerances 100x moves it by far less than the 1e-6 bar."""
    s, _, b = planar_runs
    loose = robobs.run(s, plant=PlanarODEPlant(s, rtol=1e-10, atol=1e-11))
    assert np.max(np.abs(loose["truth/q"] - b["truth/q"])) < 1e-8
