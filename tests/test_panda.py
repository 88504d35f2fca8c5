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


def test_a_panda_recording_draws_every_geom_in_its_mjcf_colour(tmp_path):
    """A static entity per geom of mjcf/panda/panda.xml below its body, in the geom's rgba
    (the payload's, drawn per step at its mass, only in the ghost)."""
    from test_any_arm import _static_geoms

    from robobs.world import _GHOST_RGBA, ArmScene

    out = tmp_path / "panda.rrd"
    robobs.run(robobs.load_scenario(SCENARIOS / "panda.yaml", {"duration": 0.1}), out)
    geoms = _static_geoms(out)
    scene = ArmScene(SCENARIOS.parent / "mjcf" / "panda" / "panda.xml")
    m = scene.model
    drawn = 0
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        assert b != 0 and m.geom_matid[g] < 0
        entity = f"{scene.path[b]}/{m.geom(g).name or g}"
        ghost = geoms.pop(f"/world/ghost/{entity}")
        assert _colour(ghost) == _GHOST_RGBA, entity
        if b == scene.payload_body:
            continue
        drawn += 1
        assert _colour(geoms.pop(f"/world/arm/{entity}")) == [
            round(255 * c) for c in m.geom_rgba[g]], entity
    assert drawn == m.ngeom - 1 and geoms == {}


def _colour(row):
    (colour,) = [row[n] for n in row if n.endswith(":colors")]
    return colour
