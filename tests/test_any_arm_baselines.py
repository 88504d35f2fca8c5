"""The baselines and ``robobs check`` on any arm (issue 11, item 4): the n-joint baselines on the
controller's MuJoCo model track on the three-link arm and the Panda, and equal the two-link
closed forms of eq. (38); compare-controllers and check run on planar_3link.yaml."""

import subprocess
import sys

import numpy as np
import pytest
import yaml

import robobs
from robobs import metrics
from robobs.baselines import DEFAULTS_N
from robobs.cli import _baseline_block

from conftest import PAPER, ROOT
from test_controller import ORACLE, ORACLE_FREE

PLANAR = ROOT / "scenarios" / "planar_3link.yaml"
PANDA = ROOT / "mjcf" / "panda" / "panda.xml"
PANDA_HOME = [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]
BASELINES = ("pd_gravity", "erlic_lu_pd", "computed_torque_true_velocity")


def _panda(tmp_path):
    """An inline Panda scenario: 2 kg unknown payload, the paper's observer gains, a 0.3 rad
    square about the home keyframe (q0) on every joint."""
    raw = {"name": "panda", "duration": 20.0, "control_period": 0.01, "physics_substeps": 2,
           "plant": {"model": str(PANDA), "payload_mass": 2.0},
           "controller": {"type": "observer_backstepping", "K": 5, "Gamma": 0.1, "C1": 2,
                          "C2": 2, "d": 1, "qdot_hat0": 0, "theta_hat0": 0.7},
           "reference": {"type": "square", "amplitude": 0.3, "period": 10.0,
                         "filter_pole": 2.0, "offset": PANDA_HOME, "start": PANDA_HOME}}
    path = tmp_path / "panda.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


#: measured RMS tracking error over t >= 2 s, worst joint (rad): planar_3link / Panda
#: pd_gravity 0.502 / 0.072 (its nominal 0.7 kg payload leaves a gravity offset), erlic_lu_pd
#: 0.357 / 0.030, the oracle 0.0011 / 0.0004; the bounds leave about 20 % above them
RMS_BOUND = {("planar", "pd_gravity"): 0.6, ("planar", "erlic_lu_pd"): 0.45,
             ("planar", "computed_torque_true_velocity"): 2e-3,
             ("panda", "pd_gravity"): 0.09, ("panda", "erlic_lu_pd"): 0.04,
             ("panda", "computed_torque_true_velocity"): 1e-3}


@pytest.mark.parametrize("arm", ["planar", "panda"])
@pytest.mark.parametrize("kind", BASELINES)
def test_each_baseline_tracks_on_every_arm(arm, kind, tmp_path):
    """The block compare-controllers builds (``DEFAULTS_N`` plus the scenario controller's
    model and estimates) runs to the end and tracks within the measured bound; erlic_lu_pd's
    observer finds the payload (within 2 % at the end), the oracle is handed it."""
    path = PLANAR if arm == "planar" else _panda(tmp_path)
    base = robobs.load_scenario(path)
    own = base.to_dict()["controller"]
    block = _baseline_block(kind, own, DEFAULTS_N)
    s = robobs.load_scenario(path, {"controller": block})
    assert s.controller.type == kind and s.controller.model == base.plant.model
    r = robobs.run(s)
    n = len(base.plant.q0)
    assert r.outcome.value == "completed" and r["control/tau"].shape == (s.steps, n)
    rms = metrics.tracking_rms(r.time, r.signals, after=2.0)
    assert np.all(rms < RMS_BOUND[arm, kind]), rms
    theta = r["observer/theta_hat"][-1, 0]
    truth = base.plant.payload_mass
    if kind == "erlic_lu_pd":
        assert abs(theta - truth) < 0.02 * truth                 # 1.49999 kg, 1.9989 kg
    elif kind == "computed_torque_true_velocity":
        assert theta == truth
        np.testing.assert_array_equal(r["observer/qdot_hat"], r["truth/qdot"])
    else:
        assert theta == own["theta_hat0"]                        # its nominal payload


@pytest.mark.parametrize("spec, overrides", [
    (ORACLE_FREE["pd_gravity"], {}),
    (ORACLE_FREE["erlic_lu_pd"], {}),
    (ORACLE, {}),
    (ORACLE_FREE["pd_gravity"], {"sensor.noise_std": [1e-3, 2e-3]}),
    (ORACLE_FREE["erlic_lu_pd"], {"sensor.noise_std": [1e-3, 2e-3],
                                  "controller.adaptation.sigma": 0.5}),
    (ORACLE, {"events": [{"time": 5.0, "payload_mass": 3.0}]}),
])
def test_the_n_joint_baselines_equal_the_closed_forms_on_the_two_link_arm(spec, overrides):
    """Without ``known`` a baseline runs on the controller's MuJoCo model of the paper's MJCF:
    tau, v_hat, theta_hat and q agree with the closed form of eq. (38) to 1e-9 of each
    signal's peak at every step (measured: 8e-15)."""
    closed = robobs.load_scenario(PAPER, {"controller": spec, **overrides})
    model = robobs.load_scenario(PAPER, {"controller": {**spec, "known": None}, **overrides})
    assert closed.controller.model is None and model.controller.known is None
    assert model.controller.model == closed.plant.model
    a, b = robobs.run(closed), robobs.run(model)
    assert a.outcome == b.outcome and len(a.time) == len(b.time) == closed.steps
    for key in ("control/tau", "observer/qdot_hat", "observer/theta_hat", "truth/q"):
        peak = np.abs(a[key]).max(axis=0)
        assert np.all(np.abs(a[key] - b[key]) <= 1e-9 * peak), key
    assert [e.text for e in a.events] == [e.text for e in b.events]


def test_compare_controllers_runs_all_four_on_planar_3link(tmp_path):
    kinds = ["observer_backstepping", *BASELINES]
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "compare-controllers", str(PLANAR),
                        "--controllers", ",".join(kinds), "--set", "duration=4.0", "-o",
                        str(tmp_path)], capture_output=True, text=True, cwd=tmp_path,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith("planar_3link: 4 controllers")
    rows = {line.split()[0]: line for line in lines[2:6]}
    assert sorted(rows) == sorted(kinds)
    assert rows["computed_torque_true_velocity"].split()[1:3] == ["(ORACLE)", "completed"]
    recordings = lines[6].removeprefix("  recordings: ").split(", ")
    for kind in kinds:
        assert "completed" in rows[kind]
        out = next(r for r in recordings if f"planar_3link_{kind}" in r)
        assert robobs.read_recording(out)["truth/q"].shape == (401, 3)
    # three joints: three RMS errors per row (the oracle's, first: it sorts best)
    assert lines[2].split()[0] == "computed_torque_true_velocity"
    assert len(lines[2].split("completed")[1].split(",")) >= 3
