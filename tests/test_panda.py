"""The shipped Panda scenarios: scenarios/panda.yaml (an unknown 2 kg payload at the flange)
and its robustness variant scenarios/panda_payload_step.yaml (2 -> 3 kg at 10 s, unannounced)
converge: theta_hat within 2 % of the true payload (ground truth, the plant's) over the last
5 s, with every torque inside the Panda's limits (nothing saturates), and the seven joints are
recorded as seven columns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import robobs

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
LIMITS = np.array([87, 87, 87, 87, 12, 12, 12.0])    # Nm, the Panda's joint torque limits


@pytest.mark.parametrize("name, truth", [("panda", 2.0), ("panda_payload_step", 3.0)])
def test_the_panda_scenarios_converge_within_the_torque_limits(name, truth):
    s = robobs.load_scenario(SCENARIOS / f"{name}.yaml")
    assert s.plant.torque_limit == tuple(LIMITS)
    r = robobs.run(s)
    assert r.outcome.value == "completed"
    late = r.time >= s.duration - 5.0
    theta, mass = r["observer/theta_hat"][:, 0], np.ravel(r["truth/payload_mass"])
    assert np.all(mass[late] == truth)
    # measured: within 2 % from 1.33 s (panda) and 11.25 s (the step at 10 s)
    assert np.all(np.abs(theta[late] - truth) <= 0.02 * truth)
    tau = r["control/tau"]
    assert tau.shape == (len(r.time), 7)
    np.testing.assert_array_equal(tau, r["control/tau_applied"])     # never saturated
    assert np.all(np.abs(tau).max(axis=0) < LIMITS)
    # the command moves every joint: each joint's tracking error is small against its swing
    q, qd = r["truth/q"], r["reference/q"]
    assert np.all(np.ptp(q, axis=0) > 0.5)
    assert np.all(np.abs(q - qd)[late].max(axis=0) < 0.02)


def test_a_panda_recording_has_seven_columns(tmp_path):
    out = tmp_path / "panda.rrd"
    robobs.run(robobs.load_scenario(SCENARIOS / "panda.yaml", {"duration": 0.5}), out)
    rec = robobs.read_recording(out)
    for path in ("truth/q", "sensor/q", "reference/q", "observer/qdot_hat", "control/tau"):
        assert rec[path].shape == (51, 7), path
