"""Every scenario accurate: ``physics_substeps: auto`` (``robobs.error_control``) against the
independent scipy integration of eq. (38) (``robobs.ode_plant``).

A family of scenarios made from scenarios/paper.yaml by changing only gains, payload,
estimates, events or the reference, several of which a fixed 2 substeps integrates to 1e-5 rad
or worse, must agree with the reference to 1e-6 rad in q and 1e-6 kg in theta_hat at every
step with the default settings. Durations are cut to the part with the strongest transients.
Besides it, seeded random scenarios of the same kind (tests/random_scenarios.py), at the
paper's full 20 s.
"""

import dataclasses
import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import robobs
from robobs import cli, lockstep
from robobs import sweep as sw
from robobs.error_control import BUDGET, StepDoubling
from robobs.ode_plant import ODEPlant
from robobs.plant import MujocoPlant
from robobs.runner import _run_info

from conftest import PAPER, ROOT
from random_scenarios import BAR, conditioned, random_overrides, verdict

TOLERANCE = 1e-14   # rad, the default plant.tolerance

#: name: (overrides of paper.yaml, duration s). Measured with the default settings (auto,
#: tolerance 1e-14): every member within 5e-12 of the reference; at a fixed 2 substeps 10 of
#: them miss the bar, by up to 140x (the comments: the fixed-2 error, and the largest torque)
FAMILY = {
    "observer_gain_2x": ({"controller.K": [10.0, 10.0]}, 10.0),                 # 5.7e-5, 4679 Nm
    "damping_gains_2x": ({"controller.d": [2.0, 2.0, 2.0, 2.0]}, 5.0),          # 3.8e-6
    "position_gain_3x": ({"controller.C1": [6.0, 6.0]}, 5.0),                   # 2.0e-6
    "velocity_gains_3x": ({"controller.C2": [6.0, 6.0],
                           "controller.d": [2.0, 2.0, 2.0, 2.0]}, 5.0),         # 5.3e-6
    "weak_gains": ({"controller.C1": [0.5, 0.5], "controller.C2": [0.5, 0.5],
                    "controller.K": [1.0, 1.0]}, 10.0),
    "per_joint_gains": ({"controller.C1": [6.0, 2.0], "controller.C2": [2.0, 6.0],
                         "controller.K": [5.0, 10.0]}, 5.0),                    # 4.4e-6
    "adaptation_gain_10x": ({"controller.Gamma": 1.0}, 5.0),                    # 9.1e-7
    "estimate_high": ({"controller.theta_hat0": 8.0, "plant.payload_mass": 0.5}, 5.0),  # 1.9e-5
    "estimate_far_high": ({"controller.theta_hat0": 20.0,
                           "plant.payload_mass": 1.0}, 5.0),                    # 1.4e-4, 7463 Nm
    "estimate_far_low": ({"controller.theta_hat0": 0.05, "plant.payload_mass": 20.0}, 5.0),
    "payload_events": ({"controller.theta_hat0": 1.5,
                        "events": [{"time": 5.0, "payload_mass": 15.0},
                                   {"time": 7.0, "payload_mass": 0.5}]}, 8.0),  # 1.4e-4
    "payload_event_strong_gains": ({"controller.K": [10.0, 10.0], "controller.theta_hat0": 1.5,
                                    "events": [{"time": 2.0, "payload_mass": 15.0}]},
                                   5.0),                                        # 2.5e-5
    "sine": ({"reference.type": "sine", "reference.period": 2.0,
              "controller.Gamma": 1.0}, 5.0),                                   # 1.1e-6
    "sine_fast": ({"reference.type": "sine", "reference.period": 1.0,
                   "reference.amplitude": [1.5, -1.5], "controller.C1": [4.0, 4.0]}, 5.0),
    "moving_start": ({"plant.q0": [1.0, -1.0], "plant.qdot0": [2.0, -2.0]}, 5.0),
    "fast_filter": ({"reference.filter_pole": 6.0, "reference.amplitude": [1.5, 1.5]}, 5.0),
}


def _scenario(name: str, **more):
    overrides, duration = FAMILY[name]
    return robobs.load_scenario(PAPER, {**overrides, "duration": duration, **more})


def _reference(scenario, **tolerances):
    return robobs.run(scenario, plant=ODEPlant(scenario, m1=1.0, l1=1.0, l2=1.0, **tolerances))


def _errors(a, b) -> tuple[float, float]:
    """Max over every step of |q - q_ref| (rad) and |theta_hat - ref| (kg)."""
    assert a.outcome is b.outcome is robobs.Outcome.COMPLETED
    assert len(a.time) == len(b.time)
    return (float(np.max(np.abs(a["truth/q"] - b["truth/q"]))),
            float(np.max(np.abs(a["observer/theta_hat"] - b["observer/theta_hat"]))))


_REFERENCES: dict = {}


def _family_reference(name: str):
    if name not in _REFERENCES:
        _REFERENCES[name] = _reference(_scenario(name))
    return _REFERENCES[name]


@pytest.mark.parametrize("name", FAMILY)
def test_the_family_meets_the_bar_with_the_default_settings(name):
    scenario = _scenario(name)
    assert scenario.physics_substeps == "auto" and scenario.plant.tolerance == TOLERANCE
    plant = MujocoPlant(scenario)
    q_err, theta_err = _errors(robobs.run(scenario, plant=plant), _family_reference(name))
    assert q_err < BAR and theta_err < BAR
    info = plant.physics_properties()
    assert info["physics_error_estimate"] <= TOLERANCE
    assert info["physics_check_cost"] < 0.25


def test_the_family_fails_the_bar_at_a_fixed_two_substeps():
    """The family has teeth: today's fixed setting misses the bar on many of its members."""
    missed = {}
    for name in FAMILY:
        fixed = robobs.run(_scenario(name, physics_substeps=2))
        worst = max(_errors(fixed, _family_reference(name)))
        if worst >= BAR:
            missed[name] = worst
    assert len(missed) >= 8, missed
    assert missed["observer_gain_2x"] > 10 * BAR and missed["estimate_far_high"] > 10 * BAR


@pytest.mark.slow
def test_the_reference_is_converged_on_the_strongest_member():
    """Loosening the reference's tolerances 100x moves it far less than the bar, on the
    member with the largest torques."""
    loose = _reference(_scenario("estimate_far_high"), rtol=1e-10, atol=1e-11)
    assert max(_errors(loose, _family_reference("estimate_far_high"))) < 1e-8


#: seeds of tests/random_scenarios.py: 21 of the 60 scenarios complete, the others diverge
RANDOM_SEEDS = range(60)
_RANDOM_REFERENCES: dict = {}


def _random_reference(seed: int):
    if seed not in _RANDOM_REFERENCES:
        _RANDOM_REFERENCES[seed] = _reference(robobs.load_scenario(PAPER, random_overrides(seed)))
    return _RANDOM_REFERENCES[seed]


@pytest.mark.slow
def test_random_paper_scenarios_meet_the_bar_with_the_default_settings():
    """Seeded random scenarios made from paper.yaml by changing only gains (0.3-3x per joint,
    Gamma 0.1-10x), payload (0.2-20 kg), estimates (0-20 kg), events and the reference (sines
    and squares of periods >= 0.5 s): every completed run within the bar at every step of its
    20 s, and every run that diverges does so on both plants within 2 steps, within the bar up
    to 2 steps before (random_scenarios.verdict)."""
    completed = 0
    for seed in RANDOM_SEEDS:
        scenario = robobs.load_scenario(PAPER, random_overrides(seed))
        assert scenario.physics_substeps == "auto" and scenario.plant.tolerance == TOLERANCE
        plant = MujocoPlant(scenario)
        judged = verdict(robobs.run(scenario, plant=plant), _random_reference(seed))
        assert judged["ok"], (seed, judged)
        if judged["kind"] == "completed":
            completed += 1
            assert plant.physics_properties()["physics_check_cost"] <= BUDGET, seed
    assert completed >= 20


@pytest.mark.slow
def test_random_paper_scenarios_fail_the_bar_at_a_fixed_two_substeps():
    """The random family has teeth: a fixed 2 substeps misses the bar on most of its
    completed runs (measured: 19 of 21; the error control as it was before, at its default
    tolerance 1e-7, missed on 4 of them and parted ways on 4 of the diverging ones)."""
    missed, completed = [], 0
    for seed in RANDOM_SEEDS:
        ref = _random_reference(seed)
        if ref.outcome is not robobs.Outcome.COMPLETED:
            continue
        judged = verdict(robobs.run(robobs.load_scenario(
            PAPER, {**random_overrides(seed), "physics_substeps": 2})), ref)
        completed += judged["kind"] == "completed"
        missed += [seed] if not judged["ok"] else []
    assert completed >= 20 and len(missed) >= completed / 2, missed


#: random scenarios that missed the bar at the tolerance before (3e-12): seed 697 by 3.1e-5 kg
#: in theta_hat. Its closed loop amplifies local errors ~1e7-fold (its theta_hat error is
#: 6e6 to 1.2e7 times the tolerance at tolerances from 1e-9 to 1e-14), 60 times more than
#: any other of the 380 completed runs of seeds 0:900
MISSED_SEEDS = (697,)


@pytest.mark.parametrize("seed", MISSED_SEEDS)
def test_random_scenarios_that_missed_the_bar_meet_it_with_the_default_settings(seed):
    """Within the bar at every step of its 20 s with the defaults (measured: 3e-8 rad, 1.2e-7
    kg); at 100 times the default tolerance it misses it (measured: 1.1e-5 kg): the test has
    teeth, and the default tolerance is not far below what this run needs."""
    ref = _random_reference(seed)
    scenario = robobs.load_scenario(PAPER, random_overrides(seed))
    assert scenario.physics_substeps == "auto" and scenario.plant.tolerance == TOLERANCE
    plant = MujocoPlant(scenario)
    judged = verdict(robobs.run(scenario, plant=plant), ref)
    assert judged["kind"] == "completed" and judged["ok"], judged
    assert plant.physics_properties()["physics_check_cost"] <= BUDGET
    looser = robobs.load_scenario(PAPER, {**random_overrides(seed),
                                          "plant.tolerance": 100 * TOLERANCE})
    judged = verdict(robobs.run(looser), ref)
    assert judged["kind"] == "completed" and not judged["ok"], judged


@pytest.mark.slow
@pytest.mark.parametrize("seed", MISSED_SEEDS)
def test_the_reference_is_converged_where_a_random_scenario_missed(seed):
    """The miss was MuJoCo's, not the reference's: the reference moves by far less than the
    bar when its tolerances are tightened tenfold (measured: 1.5e-8 kg), so the run is judged
    (not ill-conditioned) -- though loosening them 100-fold moves it by half the bar (measured:
    5.1e-7 kg, where the strongest family member moves by less than 1e-8): this loop is very
    sensitive, not ill-posed."""
    scenario = robobs.load_scenario(PAPER, random_overrides(seed))
    ref = _random_reference(seed)
    tight = _reference(scenario, rtol=1e-13, atol=1e-14)
    assert max(_errors(tight, ref)) < BAR / 10
    loose = _reference(scenario, rtol=1e-10, atol=1e-11)
    assert BAR / 10 < max(_errors(loose, tight)) < BAR


@pytest.mark.slow
def test_a_diverging_run_is_judged_only_where_its_reference_is_converged():
    """Random scenario 64 diverges at step 974 on every plant. Two steps before, the default
    reference (rtol 1e-12) is 9e-6 kg from the same at rtol 1e-13 (measured), while MuJoCo
    (auto) is within 4.5e-7 of the latter: against the former it "parts ways", a miss that is
    the reference's. The benchmark's verdict calls it ill-conditioned (the reference not good
    to a tenth of the bar), as it does a completed run whose reference is not converged."""
    scenario = robobs.load_scenario(PAPER, random_overrides(64))
    ref = _random_reference(64)
    tight = _reference(scenario, rtol=1e-13, atol=1e-14)
    assert not conditioned(ref, tight) and conditioned(ref, ref)
    run = robobs.run(scenario)
    judged = verdict(run, ref, conditioned(ref, tight))
    assert (judged["kind"], judged["ref_kind"], judged["ok"]) == ("ill-conditioned", "diverged",
                                                                  True)
    assert max(judged["q_err"], judged["theta_err"]) > BAR          # as the record shows
    judged = verdict(run, tight)
    assert judged["kind"] == "diverged" and judged["ok"], judged    # the tight one: agreed


def _one_period(scenario, q, qdot, tau, substeps: int | None = None) -> MujocoPlant:
    """A plant of ``scenario`` after one period from (q, qdot) under ``tau``; for auto, from
    ``substeps`` (default: where auto starts)."""
    plant = MujocoPlant(scenario)
    plant.data.qpos[:], plant.data.qvel[:] = q, qdot
    mujoco.mj_forward(plant.model, plant.data)
    if substeps is not None:
        plant.error_control.substeps = substeps
    plant.step(tau)
    return plant


def test_the_estimate_is_the_local_error_of_the_period():
    """From states of a violent start (7000 Nm) and of its end, the estimate (n // 2 against
    n substeps) of one period's error at n = 2..32 substeps equals its true error (against
    scipy at rtol 1e-13) within 10 % wherever that error is below 1e-8, where the tolerance
    is decided (measured: within 4 %), and within a factor 2 everywhere (measured: 0.77 to
    1.66, at errors of 1e-6 to 3e-5); and the step kept is the n-substep one, bit for bit."""
    base = _scenario("estimate_far_high", duration=0.5)
    ref = _reference(base)
    dt = base.control_period
    for k in (0, 2, 5, 10, 30):
        q, qdot, tau = ref["truth/q"][k], ref["truth/qdot"][k], tuple(ref["control/tau"][k])
        exact = ODEPlant(base, m1=1.0, l1=1.0, l2=1.0, rtol=1e-13, atol=1e-15)
        exact.x = np.concatenate([q, qdot])
        exact.step(tau)
        for n in (2, 4, 8, 16, 32):
            fixed = _one_period(_scenario("estimate_far_high", physics_substeps=n), q, qdot, tau)
            q_, qdot_ = (np.array(x) for x in fixed.truth_state())
            true = max(np.max(np.abs(q_ - exact.x[:2])), dt * np.max(np.abs(qdot_ - exact.x[2:])))
            auto = _one_period(_scenario("estimate_far_high", **{"plant.tolerance": 1.0}),
                               q, qdot, tau, substeps=n)    # a tolerance that never rejects
            assert auto.error_control.checks == 1 and auto.error_control.taken == n
            assert auto.truth_state() == fixed.truth_state(), (k, n)
            ratio = auto.error_control.error_estimate / true
            assert (0.9 < ratio < 1.1) if true < 1e-8 else (0.5 < ratio < 2), (k, n, true, ratio)


def test_the_tolerance_sets_the_error_of_q_and_theta_hat():
    """Each 100x tighter tolerance: at most 100^(1/4) x 1.5 times the substeps, and errors in
    q and in theta_hat at least 20x smaller, within 10 times the tolerance (measured:
    5.6e-8 / 5.7e-8, 3.3e-10 / 3.3e-10, 5.5e-12 / 2.6e-12 at 1e-8, 1e-10, 1e-12)."""
    ref = _family_reference("estimate_far_high")
    previous = None
    for tol in (1e-8, 1e-10, 1e-12):
        scenario = _scenario("estimate_far_high", **{"plant.tolerance": tol})
        plant = MujocoPlant(scenario)
        errs = _errors(robobs.run(scenario, plant=plant), ref)
        info = plant.physics_properties()
        assert max(errs) < 10 * tol and info["physics_error_estimate"] <= tol
        if previous is not None:
            assert info["physics_substeps_taken"] <= 1.5 * 100 ** 0.25 * previous[0]
            assert errs[0] < previous[1][0] / 20 and errs[1] < previous[1][1] / 20
        previous = info["physics_substeps_taken"], errs


def test_n_follows_the_error_down_as_well_as_up():
    """n rises in the violent start and falls back to a few once the transient is over: the
    run takes a tenth of the substeps its largest n would at every period (measured: 27469 of
    299500, 3 substeps at the end)."""
    scenario = _scenario("estimate_far_high")
    plant = MujocoPlant(scenario)
    robobs.run(scenario, plant=plant)
    info = plant.physics_properties()
    assert info["physics_substeps_max"] > 100 and info["physics_substeps_final"] <= 4
    assert info["physics_substeps_taken"] < info["physics_substeps_max"] * (scenario.steps - 1) / 5


def test_a_payload_change_is_checked_at_the_next_period():
    """The dynamics jump when the payload does: the period after a change is checked, whatever
    else would check it. Two plants step alike; the second is told of a payload change (to the
    same mass, so that the physics stays the same) before a period the first does not check:
    the second checks it, and the period ends in the same state."""
    scenario = _scenario("payload_events")

    def checked(change_at=None) -> tuple[list[bool], list]:
        plant, done, states = MujocoPlant(scenario), [], []
        for k in range(60):
            if k == change_at:
                plant.set_payload_mass(scenario.plant.payload_mass)
            before = plant.error_control.checks
            plant.step((10.0, 2.0))
            done.append(plant.error_control.checks > before)
            states.append(plant.truth_state())
        return done, states

    plain, plain_states = checked()
    at = next(k for k in range(20, 60) if not plain[k])
    told, told_states = checked(change_at=at)
    assert told[:at] == plain[:at] and told[at] and not plain[at]
    assert told_states[:at + 1] == plain_states[:at + 1]   # the check changed nothing


def test_the_choice_is_recorded_in_the_run_properties(tmp_path):
    scenario = _scenario("estimate_far_high", duration=1.0)
    out, fixed = tmp_path / "strong.rrd", tmp_path / "fixed.rrd"
    robobs.run(dataclasses.replace(scenario, physics_substeps=3), recording=fixed)
    robobs.run(scenario, recording=out)    # after a fixed run in the same process: same types
    plant = MujocoPlant(scenario)
    robobs.run(scenario, plant=plant)
    info = robobs.read_recording(out).run_info
    assert info["physics_error_control"] == "auto" and info["physics_tolerance"] == TOLERANCE
    assert info["physics_substeps"] == 2                  # where auto starts
    fixed_info = robobs.read_recording(fixed).run_info
    assert fixed_info["physics_substeps"] == 3 and fixed_info["physics_error_control"] == "off"
    assert info["physics_timestep"] == 0.005              # where auto starts
    expected = plant.physics_properties()
    for key, value in expected.items():
        assert info[key] == value, key
    assert info["physics_substeps_max"] == 599 and info["physics_substeps_final"] == 178
    assert info["physics_error_estimate"] <= TOLERANCE and info["physics_checks_rejected"] > 0
    assert info["physics_substeps_checking"] / info["physics_substeps_taken"] == \
        info["physics_check_cost"] < 0.25


def test_inspect_shows_what_the_error_control_chose(tmp_path, capsys):
    """``inspect`` of an auto run: the substeps at the end and at most, the largest estimate
    and what the checks cost, as recorded; of a fixed run: its substeps, and no error control."""
    scenario = _scenario("estimate_far_high", duration=1.0)
    auto, fixed = tmp_path / "auto.rrd", tmp_path / "fixed.rrd"
    robobs.run(scenario, recording=auto)
    robobs.run(dataclasses.replace(scenario, physics_substeps=3), recording=fixed)
    info = robobs.read_recording(auto).run_info
    assert cli.main(["inspect", str(auto)]) == 0
    out = capsys.readouterr().out
    assert (f"  physics_substeps: auto, tolerance 1e-14 rad: 178 substeps at the end (at most "
            f"599), largest error estimate {info['physics_error_estimate']:.2g} rad, checks "
            f"cost {info['physics_check_cost']:.1%} of the substeps taken\n" in out)
    assert "physics timestep 0.005 s at the start, control period 0.01 s" in out
    assert cli.main(["inspect", str(auto), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["physics_error_control"], d["physics_substeps"], d["physics_tolerance_rad"],
            d["physics_substeps_final"], d["physics_substeps_max"]) == ("auto", 2, TOLERANCE,
                                                                         178, 599)
    assert d["physics_error_estimate_rad"] == info["physics_error_estimate"] <= TOLERANCE
    assert d["physics_check_cost"] == info["physics_check_cost"] < 0.25
    assert cli.main(["inspect", str(fixed)]) == 0
    out = capsys.readouterr().out
    assert "  physics_substeps: 3 per control period (no error control)\n" in out
    assert "physics timestep 0.00333333 s, control period 0.01 s" in out
    assert cli.main(["inspect", str(fixed), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["physics_error_control"], d["physics_substeps"], d["physics_substeps_final"],
            d["physics_error_estimate_rad"], d["physics_check_cost"]) == ("off", 3, None,
                                                                          None, None)


def test_a_number_of_substeps_works_as_before():
    """An integer is the fixed substep count, bit for bit a plain mj_step of that many, with
    no error control and nothing new in the run's properties."""
    scenario = _scenario("estimate_far_high", physics_substeps=3)
    plant = MujocoPlant(scenario)
    assert plant.error_control is None and plant.physics_properties() == {}
    assert "physics_tolerance" not in _run_info(scenario, plant)
    m, d = plant.model, mujoco.MjData(plant.model)
    mujoco.mj_copyData(d, m, plant.data)
    for tau in ((700.0, -300.0), (-50.0, 20.0), (3.0, 1.0)):
        plant.step(tau)
        d.ctrl[:] = tau
        mujoco.mj_step(m, d, 3)
        assert plant.truth_state() == (d.qpos.tolist(), d.qvel.tolist())


def test_the_choice_is_deterministic_and_lockstep_keeps_it():
    """Same scenario, same substeps and numbers, whether run twice or in a lockstep batch
    beside other runs (the choice lives in each run's own plant)."""
    strong = _scenario("estimate_far_high", duration=2.0)
    others = [_scenario("observer_gain_2x", duration=1.0), _scenario("weak_gains", duration=1.5)]
    batch = lockstep.run_batch([others[0], strong, others[1]])
    for scenario, b in zip([others[0], strong, others[1]], batch):
        plants = [MujocoPlant(scenario), MujocoPlant(scenario)]
        runs = [robobs.run(scenario, plant=p) for p in plants]
        assert plants[0].physics_properties() == plants[1].physics_properties()
        if scenario is strong:
            assert plants[0].error_control.largest == 599     # raised during the run, from 2
        for a in (runs[1], b):
            assert a.events == runs[0].events
            for path in runs[0].keys():
                np.testing.assert_array_equal(a[path], runs[0][path], err_msg=path)


def test_checking_costs_under_a_quarter_on_every_shipped_scenario():
    """Counted in substeps: those spent on estimates over those the run kept, on every
    scenario in scenarios/ and on a tolerance so tight that every period wants a check."""
    scenarios = [robobs.load_scenario(p) for p in sorted((ROOT / "scenarios").glob("*.yaml"))]
    scenarios.append(_scenario("estimate_far_high", **{"plant.tolerance": 1e-13}))
    for scenario in scenarios:
        assert scenario.physics_substeps == "auto", scenario.name    # shipped: error control
        plant = MujocoPlant(scenario)
        assert robobs.run(scenario, plant=plant).outcome is robobs.Outcome.COMPLETED
        info = plant.physics_properties()
        assert info["physics_check_cost"] <= BUDGET < 0.25, scenario.name


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_auto_is_refused_for_any_integrator_but_rk4(tmp_path):
    p = _cli("run", str(PAPER), "--set", "plant.integrator=Euler", "--set", "duration=0.1",
             "-o", str(tmp_path / "x.rrd"), cwd=tmp_path)
    assert p.returncode == 2 and not (tmp_path / "x.rrd").exists()
    assert p.stderr.strip().splitlines() == [
        f"robobs: error: {PAPER}: physics_substeps: auto needs plant.integrator RK4 (its error "
        f"estimate is RK4's), got Euler; give a number of substeps instead"]
    # the model's own default integrator counts too
    xml = (ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml").read_text()
    assert 'integrator="RK4"' in xml
    model = tmp_path / "euler_arm.xml"
    model.write_text(xml.replace('integrator="RK4"', 'integrator="Euler"'))
    with pytest.raises(robobs.ScenarioError, match=r"physics_substeps: auto needs the RK4 "
                                                   r"integrator, the model .* uses Euler"):
        robobs.run(robobs.load_scenario(PAPER, {"plant.model": str(model), "duration": 0.1}))
    fixed = robobs.load_scenario(PAPER, {"plant.model": str(model), "duration": 0.1,
                                         "physics_substeps": 10})
    assert robobs.run(fixed).outcome is robobs.Outcome.COMPLETED


@pytest.mark.parametrize("overrides, message", [
    ({"physics_substeps": "fast"},
     "physics_substeps (from --set): must be an integer >= 1 or auto, got the string 'fast'"),
    ({"plant.tolerance": 0}, "plant.tolerance (from --set): must be a number > 0, got 0.0"),
])
def test_bad_settings_are_refused(overrides, message):
    with pytest.raises(robobs.ScenarioError) as exc:
        robobs.load_scenario(PAPER, overrides)
    assert str(exc.value) == f"{PAPER}: {message}"


def test_a_boundary_search_still_probes_physics_substeps_as_an_integer():
    spec = sw.Sweep(PAPER, PAPER, {"duration": 0.2}, "grid", {}, name="substeps")
    found = sw.find_boundary(spec, "physics_substeps", 1, 3, workers=1)
    assert [p["value"] for p in found.probes] == [1, 3]
    assert all(p["outcome"] == "completed" for p in found.probes)


@pytest.mark.parametrize("overrides", [{"duration": 2.0}, {"duration": 0.2}, {"duration": 0.5}])
def test_the_substeps_recorded_are_those_the_periods_took(monkeypatch, overrides):
    """``physics_substeps_max`` and ``_final`` are the largest and the last n the periods
    integrated the run's state with, counted here at MuJoCo's own step (a check's kept pass
    raises n for the unchecked periods after it; the final n is not the next period's, which
    none takes). A zero torque from a plug-in object makes the arm fall freely, as in the
    0.2 s run that reported 21 substeps at the end and at most 20."""
    taken: list = []
    step, advance = StepDoubling.step, StepDoubling._advance

    def counted_step(self, tau):
        taken.append(None)
        step(self, tau)

    def counted_advance(self, d, n):
        if d is self.data:                 # the run's state (a rejected pass is overwritten)
            taken[-1] = n
        advance(self, d, n)

    monkeypatch.setattr(StepDoubling, "step", counted_step)
    monkeypatch.setattr(StepDoubling, "_advance", counted_advance)

    class Zero:
        def step(self, t, y, ref):
            return [0.0, 0.0]

    for controller in (None, Zero()):
        taken.clear()
        scenario = robobs.load_scenario(PAPER, overrides)
        plant = MujocoPlant(scenario)
        robobs.run(scenario, plant=plant, controller=controller)
        info = plant.physics_properties()
        assert len(taken) > 10 and None not in taken
        assert (info["physics_substeps_max"], info["physics_substeps_final"]) == \
            (max(taken), taken[-1])
        assert info["physics_substeps_taken"] == sum(taken)


def test_a_run_that_missed_the_tolerance_says_so_at_its_end(tmp_path, capsys):
    """Coulomb friction's stick-slip takes n to its cap of 1000 substeps within 0.5 s, where
    the estimate stays above the tolerance: the run ends with a warning that says so, alone
    and in a batch, and ``robobs run`` prints it; so does a short paper run, whose last
    periods leave the checks too little budget for the n they ask; a 1 s run has none."""
    from robobs.error_control import MAX_AUTO_SUBSTEPS

    friction = robobs.load_scenario(ROOT / "scenarios" / "friction.yaml", {"duration": 0.5})
    paper = robobs.load_scenario(PAPER, {"duration": 1.0})
    short = robobs.load_scenario(PAPER, {"duration": 0.5})   # its last periods' budget is small
    plant = MujocoPlant(friction)
    result = robobs.run(friction, plant=plant)
    info = plant.physics_properties()
    assert info["physics_error_estimate"] > TOLERANCE
    assert info["physics_substeps_max"] == MAX_AUTO_SUBSTEPS
    text = (f"physics_substeps auto missed plant.tolerance = 1e-14 rad: the largest error "
            f"estimate of a period was {info['physics_error_estimate']:.2g} rad (n was at "
            f"its cap of 1000 substeps; see docs/accuracy.md)")
    last = len(result.time) - 1
    assert (last, "WARN", text) in [(e.step, e.level, e.text) for e in result.events]
    alone = robobs.run(paper)
    assert not any("missed plant.tolerance" in e.text for e in alone.events)
    plant = MujocoPlant(short)
    cut = robobs.run(short, plant=plant)
    estimate = plant.physics_properties()["physics_error_estimate"]
    assert estimate > TOLERANCE and [e.text for e in cut.events if "missed" in e.text] == [
        f"physics_substeps auto missed plant.tolerance = 1e-14 rad: the largest error estimate "
        f"of a period was {estimate:.2g} rad (the checks' budget kept n lower; see "
        f"docs/accuracy.md)"]
    for a, b in zip(lockstep.run_batch([friction, paper, short]), (result, alone, cut)):
        assert a.events == b.events
    # a diverged run says why it stopped, not how accurate its blow-up was
    blown = robobs.load_scenario(PAPER, {"duration": 3.0, "sensor.delay_steps": 25})
    plant = MujocoPlant(blown)
    diverged = robobs.run(blown, plant=plant)
    assert diverged.outcome.value == "diverged"
    assert plant.physics_properties()["physics_error_estimate"] > TOLERANCE
    assert not any("missed plant.tolerance" in e.text for e in diverged.events)
    assert cli.main(["run", str(ROOT / "scenarios" / "friction.yaml"), "--set",
                     "duration=0.5", "-o", str(tmp_path / "f.rrd")]) == 0
    assert f"t = 0.50 s: {text}\n" in capsys.readouterr().out
