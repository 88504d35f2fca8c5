"""plant.actuation_delay_steps: the torque computed at step i reaches the plant from step i + k
(zero before), checked against the recording's own torques, an open-loop replay on a raw
MuJoCo model, the runs alone against the runs in batches and sweeps, and the closed loop's
known limit (the boundary search)."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

import robobs
from robobs import lockstep, metrics, stability, sweep as sw
from robobs.plant import BatchPlant, MujocoPlant

from conftest import PAPER, ROOT, assert_same_run

SATURATION = ROOT / "scenarios" / "saturation.yaml"


def test_no_delay_is_the_run_without_the_field():
    """k = 0 spelled out equals a scenario that does not name the field, bit for bit, with a
    torque limit too (the applied torque is then the clipped command of the same step)."""
    for path in (PAPER, SATURATION):
        plain = robobs.load_scenario(path, {"duration": 2.0})
        zero = robobs.load_scenario(path, {"duration": 2.0, "plant.actuation_delay_steps": 0})
        assert plain.plant.actuation_delay_steps == 0 and "actuation_delay_steps: 0" in \
            zero.to_yaml()
        a, b = robobs.run(plain), robobs.run(zero)
        assert_same_run(a, b)
    limit = 50.0
    np.testing.assert_array_equal(b["control/tau_applied"],
                                  np.clip(b["control/tau"], -limit, limit))


@pytest.mark.parametrize("k", [1, 3, 17])
def test_the_applied_torque_is_the_clipped_command_of_k_steps_before(tmp_path, k):
    """applied[i] = clip(tau[i - k]) and applied[:k] = 0, in the returned and the recorded run;
    the saturation events follow the applied torque: the 314 Nm start saturates at step k,
    saying what reached the drive."""
    s = robobs.load_scenario(SATURATION, {"duration": 3.0, "plant.actuation_delay_steps": k})
    out = tmp_path / "run.rrd"
    r = robobs.run(s, out)
    tau, applied = r["control/tau"], r["control/tau_applied"]
    assert r.outcome.value == "completed" and len(tau) == 301
    np.testing.assert_array_equal(applied[:k], 0.0)
    np.testing.assert_array_equal(applied[k:], np.clip(tau[:-k], -50.0, 50.0))
    assert np.abs(tau[0]).max() > 300           # the start that saturates
    rec = robobs.read_recording(out)
    for path in ("control/tau", "control/tau_applied", "truth/q"):
        np.testing.assert_array_equal(rec[path], r[path], err_msg=path)
    saturated = [e for e in r.events if "torque saturated" in e.text]
    assert saturated[0].step == k
    assert f"(commanded {tau[0, 0]:.4g})" in saturated[0].text
    for e in r.events:                          # every start and end is one of applied != tau(i-k)
        if "torque" in e.text and ("saturated" in e.text or "back within" in e.text):
            assert e.step >= k


@pytest.mark.parametrize("path, k", [(PAPER, 4), (SATURATION, 2)])
def test_a_raw_mujoco_model_driven_open_loop_by_the_applied_torques_gives_the_runs_motion(path, k):
    """The recorded applied torque is what the plant got: a fresh MjData of the MJCF itself
    (no force range, no robobs), stepped 2 substeps per period with each period's applied
    torque, retraces truth/q and truth/qdot."""
    s = robobs.load_scenario(path, {"duration": 3.0, "physics_substeps": 2,
                                    "plant.actuation_delay_steps": k})
    r = robobs.run(s)
    m = mujoco.MjModel.from_xml_path(str(s.plant.model))
    m.opt.timestep = s.control_period / 2
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.body("payload").mass[0] == \
        s.plant.payload_mass
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = s.plant.q0, s.plant.qdot0
    applied, q, qdot = r["control/tau_applied"], r["truth/q"], r["truth/qdot"]
    for i in range(len(applied) - 1):
        d.ctrl[:] = applied[i]
        mujoco.mj_step(m, d, 2)
        np.testing.assert_allclose(d.qpos, q[i + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.qvel, qdot[i + 1], rtol=0, atol=1e-12)


def _delayed(k: int, seed: int, **extra):
    return robobs.load_scenario(PAPER, {"duration": 1.0, "physics_substeps": 2, "seed": seed,
                                        "sensor.noise_std": [1e-3, 1e-3],
                                        "plant.actuation_delay_steps": k, **extra})


def test_a_run_in_a_batch_equals_the_run_alone():
    """One MuJoCo batch and one lockstep controller over runs of different delays (and a torque
    limit): every run as ``robobs.run`` gives it."""
    scenarios = [_delayed(k, seed) for k in (0, 1, 2, 5, 9) for seed in range(4)]
    scenarios[3] = _delayed(3, 3, **{"plant.torque_limit": [20.0, 20.0]})
    assert lockstep.batchable(scenarios[0])
    assert BatchPlant.takes([MujocoPlant(s) for s in scenarios])
    batch = lockstep.run_batch(scenarios)
    for s, b in zip(scenarios, batch):
        assert_same_run(robobs.run(s), b)
    assert any("torque saturated" in e.text for e in batch[3].events)
    reversed_batch = lockstep.run_batch(scenarios[::-1])
    for a, b in zip(batch, reversed_batch[::-1]):
        assert_same_run(a, b)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_sweep_over_the_delay_gives_the_rows_of_the_runs_one_by_one(tmp_path, workers):
    """64 runs: lockstep batches of 16 or more on either number of workers (each batch one
    MuJoCo batch of runs of different delays); every row equals ``run_job``'s (``runner.run``)."""
    spec = sw.Sweep(PAPER, PAPER, {"duration": 0.5, "physics_substeps": 2}, "grid",
                    {"seed": list(range(16)), "plant.actuation_delay_steps": [0, 1, 3, 8],
                     "sensor.noise_std": [1e-3]})
    assert min(len(b) for b in sw._batches(list(range(64)), workers)) >= lockstep.MIN_BATCH
    rows = sw.run_sweep(spec, tmp_path / "s.csv", workers=workers)
    jobs = [sw.Job(k, str(PAPER), spec.overrides, values) for k, values in enumerate(spec.runs())]
    for row, job in zip(rows, jobs):
        single = sw.run_job(job)
        assert {k: v for k, v in row.items() if k != "wall_s"} == \
            {k: v for k, v in single.items() if k != "wall_s"}
    assert {row["plant.actuation_delay_steps"] for row in rows} == {0, 1, 3, 8}
    assert len({row["theta_hat_final_kg"] for row in rows}) == 64


def test_delay_degrades_the_paper_run_and_a_long_one_makes_it_diverge():
    """The paper run tracks worse with every period of latency, and diverges from 6 periods
    (60 ms) on: the boundary docs/robustness.md states."""
    rms = {}
    for k in (0, 2, 4, 5):
        r = robobs.run(robobs.load_scenario(PAPER, {"plant.actuation_delay_steps": k}))
        assert r.outcome.value == "completed", (k, r.reason)
        rms[k] = metrics.tracking_rms(r.time, r.signals)
        assert abs(r["observer/theta_hat"][-1, 0] - 1.5) < 0.005       # still converges
    assert np.all(rms[0] < rms[2]) and np.all(rms[2] < rms[4]) and np.all(rms[4] < rms[5])
    assert np.all(rms[5] > 2.5 * rms[0])                                # "about three times"
    late = robobs.run(robobs.load_scenario(PAPER, {"plant.actuation_delay_steps": 6}))
    assert late.outcome.value == "diverged" and "max_torque" in late.reason
    assert 1.0 < late.diverged_at < 2.0                                 # 1.56 s
    b = sw.find_boundary(sw.load_sweep(PAPER), "plant.actuation_delay_steps", 0, 20, workers=2)
    assert b.found and (b.passing, b.failing) == (5, 6)


def test_a_delay_as_long_as_the_run_is_one_line_and_exit_2(tmp_path):
    out = tmp_path / "x.rrd"
    p = subprocess.run([sys.executable, "-m", "robobs.cli", "run", str(PAPER), "-o", str(out),
                        "--set", "duration=1.0", "--set", "plant.actuation_delay_steps=101"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        f"robobs: error: {PAPER}: plant.actuation_delay_steps (from --set): must be less than "
        f"the run's 101 steps, got 101"]
    assert not list(tmp_path.iterdir())
    longest = robobs.run(robobs.load_scenario(PAPER, {"duration": 1.0,
                                                      "plant.actuation_delay_steps": 100}))
    applied = longest["control/tau_applied"]      # the arm falls freely: no torque arrives
    np.testing.assert_array_equal(applied[:100], 0.0)
    np.testing.assert_array_equal(applied[100], longest["control/tau"][0])


def test_robobs_check_says_the_proof_assumes_no_actuation_delay():
    """The check's line holds without a delay and fails with one, and the verdict names it."""
    def line(k):
        s = robobs.load_scenario(PAPER, {"duration": 1.0, "plant.actuation_delay_steps": k})
        return next(c for c in stability.evaluate(s) if c.name == "actuation delay")
    assert line(0).holds is True and line(0).value == "0 steps (0 s)"
    assert line(3).holds is False and line(3).value == "3 steps (0.03 s)"
