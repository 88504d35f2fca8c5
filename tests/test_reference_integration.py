"""MuJoCo against an independent high-accuracy integration of eq. (38) (scipy DOP853).

Both plants run under the same discrete controller and sensor; only the physics differs.
"""

import numpy as np
import pytest

import robobs
from robobs.ode_plant import ODEPlant


def test_mujoco_matches_the_reference_over_the_paper_scenario(paper_run, paper_reference_run):
    a, b = paper_run, paper_reference_run
    assert a.outcome is b.outcome is robobs.Outcome.COMPLETED
    assert len(a.time) == len(b.time) == 2001
    assert np.max(np.abs(a["truth/q"] - b["truth/q"])) < 1e-6            # rad
    assert np.max(np.abs(a["observer/theta_hat"] - b["observer/theta_hat"])) < 1e-6  # kg


@pytest.mark.slow
def test_the_reference_itself_is_converged(paper_scenario, paper_reference_run):
    """Loosening the reference's tolerances 100x moves it by far less than the 1e-6 bar."""
    loose = robobs.run(paper_scenario, plant=ODEPlant(paper_scenario, m1=1.0, l1=1.0, l2=1.0,
                                                      rtol=1e-10, atol=1e-11))
    assert np.max(np.abs(loose["truth/q"] - paper_reference_run["truth/q"])) < 1e-8


def test_rk4_error_shrinks_at_fourth_order(paper_scenario, paper_reference_run):
    """Halving the MuJoCo step divides the error by about 16: the comparison measures the
    integrator, not a shared bug (over the first 2 s, the transient with the largest torques)."""
    errs = []
    for substeps in (1, 2):
        s = robobs.load_scenario(paper_scenario.source,
                                 {"duration": 2.0, "physics_substeps": substeps})
        r = robobs.run(s)
        errs.append(np.max(np.abs(r["truth/q"] - paper_reference_run["truth/q"][:201])))
    assert 10 < errs[0] / errs[1] < 25
