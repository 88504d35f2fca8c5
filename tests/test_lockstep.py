"""Lockstep batches: every run's result equals ``runner.run``'s bit for bit, whatever else
shares its batch; sweeps use them and give the rows of one-by-one runs."""

import numpy as np
import pytest

import robobs
from robobs import lockstep, runner, sweep as sw
from robobs.arm import FEW, clip, finite, within

from conftest import PAPER, ROOT, assert_same_run

SCENARIOS = ROOT / "scenarios"

#: one batch mixing every way runs can differ: gains, adaptation options, sensor stages,
#: payload events, torque limits, friction, durations, and every way a run can stop early
MIXED = [
    ("paper.yaml", {"duration": 3.0}),
    ("payload_step.yaml", {}),                                  # a payload event
    ("saturation.yaml", {"duration": 3.0}),                     # saturation events
    ("friction.yaml", {"duration": 2.0}),
    ("noise_high.yaml", {"duration": 4.0}),                     # M_hat indefinite episodes
    ("noise_high_projection.yaml", {"duration": 4.0}),          # theta_bounds
    ("quantization.yaml", {"duration": 2.0}),
    ("paper_delay.yaml", {"duration": 2.0}),
    ("sine.yaml", {"duration": 2.5}),
    ("paper.yaml", {"duration": 2.0, "controller.adaptation.sigma": 0.5,
                    "controller.adaptation.dead_zone": 1e-4, "controller.K": [8.0, 3.0],
                    "controller.Gamma": 0.3, "sensor.noise_std": [1e-3, 2e-3],
                    "sensor.dropout_probability": 0.1, "sensor.outlier_probability": 0.05,
                    "sensor.outlier_magnitude": 0.01, "sensor.bias": [0.01, -0.02]}),
    ("paper.yaml", {"duration": 1.5, "control_period": 0.005, "physics_substeps": 1,
                    "controller.known.m1": 1.2}),
    ("paper.yaml", {"duration": 2.0, "divergence.max_torque": 100.0}),       # at step 0
    ("paper.yaml", {"duration": 2.0, "divergence.max_theta_hat": 1.0}),      # theta_hat
    ("paper.yaml", {"duration": 2.0, "divergence.max_velocity": 0.5}),       # the plant
    ("paper.yaml", {"duration": 2.0, "controller.theta_hat0": 0.0,
                    "controller.Gamma": 0.0}),                               # M_hat singular
    ("paper.yaml", {"duration": 0.3, "seed": 4}),
    ("paper.yaml", {"duration": 1.0, "controller.Gamma": 1e300}),          # theta_hat overflows
]


def _mixed():
    return [robobs.load_scenario(SCENARIOS / name, overrides) for name, overrides in MIXED]


def test_a_mixed_batch_equals_the_runs_one_by_one():
    scenarios = _mixed()
    batch = lockstep.run_batch(scenarios)
    single = [robobs.run(s) for s in scenarios]
    for (name, overrides), a, b in zip(MIXED, batch, single):
        assert_same_run(a, b)
    outcomes = [r.outcome.value for r in single]
    reasons = " | ".join(r.reason for r in single)
    # the batch really holds every kind of ending, and the events worth comparing
    assert outcomes.count("diverged") == 5 and outcomes.count("completed") == len(MIXED) - 5
    for cause in ("max_torque", "max_theta_hat", "max_velocity", "numerically singular"):
        assert cause in reasons
    assert single[-1].reason.startswith("theta_hat -") and single[-1].diverged_at == 0.01
    texts = " | ".join(e.text for r in single for e in r.events)
    for kind in ("payload 1.5 ->", "torque saturated", "not positive definite"):
        assert kind in texts


def test_a_run_does_not_depend_on_its_batch():
    scenarios = _mixed()
    alone = lockstep.run_batch(scenarios[4:5])[0]
    reversed_batch = lockstep.run_batch(scenarios[::-1])
    assert_same_run(alone, reversed_batch[len(scenarios) - 1 - 4])


@pytest.mark.parametrize("model", [False, True], ids=["closed form", "MuJoCo model"])
def test_a_batch_without_the_analysis_differs_only_in_v(model):
    """``analysis=False`` (what a sweep asks for) leaves V of (30) NaN and every other signal,
    the outcome and the events as they are with it."""
    extra = {"duration": 1.0, **({"controller.known": None} if model else {})}
    scenarios = [robobs.load_scenario(PAPER, {**extra, "plant.payload_mass": m})
                 for m in (1.5, 2.5)]
    full = lockstep.run_batch(scenarios)
    bare = lockstep.run_batch(scenarios, analysis=False)
    for a, b in zip(full, bare):
        assert np.isfinite(a["analysis/lyapunov"]).all()
        assert np.isnan(b["analysis/lyapunov"]).all()
        assert (a.outcome, a.events) == (b.outcome, b.events)
        for key in a.keys():
            if key != "analysis/lyapunov":
                assert a[key].tobytes() == b[key].tobytes(), key


def test_only_the_observer_backstepping_controller_is_batchable():
    assert lockstep.batchable(robobs.load_scenario(PAPER))
    pd = robobs.load_scenario(PAPER, {"controller": {"type": "pd_gravity",
                                                     "known": {"m1": 1, "l1": 1, "l2": 1,
                                                               "g": 9.81},
                                                     "Kp": [50, 20], "Kd": [10, 5],
                                                     "velocity_filter": 50}})
    assert not lockstep.batchable(pd)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_sweep_in_lockstep_gives_the_rows_of_runs_one_by_one(tmp_path, workers):
    """64 runs make lockstep batches (each batch's rows share its wall_s: each run's share);
    every row, metrics included, equals ``run_job``'s, which runs through ``runner.run``."""
    spec = sw.Sweep(PAPER, PAPER, {"duration": 0.5}, "grid",
                    {"controller.Gamma": [0.05, 0.1, 0.2, 0.4], "seed": list(range(16)),
                     "sensor.noise_std": [1e-3]})
    batches = sw._batches(list(range(64)), workers)
    assert min(len(b) for b in batches) >= lockstep.MIN_BATCH
    rows = sw.run_sweep(spec, tmp_path / "s.csv", workers=workers)
    assert len({row["wall_s"] for row in rows}) <= len(batches)
    jobs = [sw.Job(k, str(PAPER), spec.overrides, values) for k, values in enumerate(spec.runs())]
    for row, job in zip(rows, jobs):
        single = sw.run_job(job)
        assert {k: v for k, v in row.items() if k != "wall_s"} == \
            {k: v for k, v in single.items() if k != "wall_s"}
    assert len({row["theta_hat_final_kg"] for row in rows}) == 64     # 64 different runs


def test_clip_is_pythons_min_max_to_the_bit():
    values = [-0.0, 0.0, 1.0, -1.0, 2.5, -2.5, np.inf, -np.inf, np.nan]
    for lo in (-0.0, 0.0, -1.0):
        for hi in (0.0, -0.0, 1.0):
            x = np.array(values)
            got = clip(x, lo, hi)
            want = [min(max(v, lo), hi) for v in values]
            assert [repr(float(g)) for g in got] == [repr(w) for w in want]


def test_the_loops_bound_tests_mean_what_they_say_on_both_sides_of_few():
    """``within`` and ``finite`` test lists up to ``FEW`` entries and numpy above: either way
    the verdict of their definitions, NaN and inf included, at the bound itself too."""
    rng = np.random.default_rng(7)
    specials = np.array([np.nan, np.inf, -np.inf, 2.0, -2.0, 1e308, -0.0])
    for size in (1, 2, 7, FEW, FEW + 1, 200):
        for shape in ((size, 1), (1, size)):
            for trial in range(60):
                x = rng.uniform(-2.0, 2.0, size)
                if trial % 2:      # a few special values in random places
                    at = rng.integers(0, size, rng.integers(1, 3))
                    x[at] = rng.choice(specials, len(at))
                x = x.reshape(shape)
                a = np.abs(x)
                assert within(x, 2.0) == bool(np.all(a <= 2.0))            # NaN fails
                assert within(x, 2.0, nan=True) == bool(not np.any(a > 2.0))  # NaN left out
                if not np.any(np.abs(x) == 1e308):  # (two of them overflow the sum: a gate)
                    with np.errstate(invalid="ignore"):   # inf - inf, as in the loop
                        assert finite(x) == bool(np.all(np.isfinite(x)))


def test_batches_are_cut_by_runs_times_the_longest_run():
    per = lockstep.MAX_RUN_STEPS // 2001              # 20 s runs in a batch
    steps = [60001] + [2001] * (per + 6) + [lockstep.MAX_RUN_STEPS // 2 + 1, 5]
    cut = lockstep.batches(list(range(len(steps))), key=lambda k: steps[k])
    assert [[steps[k] for k in b] for b in cut] == \
        [[5] + [2001] * (per - 1), [2001] * 7, [60001],
         [lockstep.MAX_RUN_STEPS // 2 + 1]]                            # by length, then cut
    assert sorted(sum(cut, [])) == list(range(len(steps)))
    assert all(len(b) * max(steps[k] for k in b) <= lockstep.MAX_RUN_STEPS
               for b in cut if len(b) > 1)
    assert [len(b) for b in lockstep.batches([2001] * (2 * per), key=int)] == [per, per]


#: runs whose MuJoCo physics warns: a bad qvel (the state is reset) and a bad control
WARNING_RUNS = [
    ("paper.yaml", {"duration": 1.0, "controller.Gamma": 1e6, "divergence.max_torque": 1e300,
                    "divergence.max_theta_hat": 1e300, "divergence.max_velocity": 1e300}),
    ("paper.yaml", {"duration": 1.0, "controller.K": [1e6, 1e6], "divergence.max_torque": 1e300,
                    "divergence.max_theta_hat": 1e300, "divergence.max_velocity": 1e300}),
]


def test_one_mujoco_batch_steps_a_batch_and_equals_the_runs_one_by_one(monkeypatch):
    """With fixed substeps every plant of the mixed batch (payload events, torque limits,
    friction, another timestep and substeps, every ending, MuJoCo warnings) is stepped in one
    ``mujoco.batch.Batch``, on 1 or 2 threads: the results equal the runs made alone, and the
    plants' own ``step`` runs only in the periods in which MuJoCo warned (for every run then
    going: at most two periods of all runs)."""
    from robobs.plant import BatchPlant, MujocoPlant

    scenarios = [robobs.load_scenario(SCENARIOS / name, {"physics_substeps": 2, **overrides})
                 for name, overrides in MIXED + WARNING_RUNS]
    assert max(s.steps for s in scenarios) > 2 * runner.WINDOW   # rows pass the loop's window
    single = [robobs.run(s) for s in scenarios]
    assert [r.reason.split(" (")[0] for r in single[-2:]] == \
        ["MuJoCo found a bad qvel and reset the state", "MuJoCo rejected a bad control"]
    assert BatchPlant.takes([MujocoPlant(s) for s in scenarios])
    steps = []
    original = MujocoPlant.step
    monkeypatch.setattr(MujocoPlant, "step", lambda self, tau: steps.append(1) or
                        original(self, tau))
    for threads in (1, 2):
        steps.clear()
        batch = lockstep.run_batch(scenarios, threads=threads)
        assert 2 <= len(steps) <= 2 * len(scenarios)   # one warning period per warning run
        for a, b in zip(batch, single):
            assert_same_run(a, b)


def test_identical_plants_share_a_model_until_an_event_changes_one(monkeypatch):
    """Plants whose models are byte-identical share one model in the ``Batch`` (the first
    of them); a payload event gives its run its own model and never reaches the runs that
    shared it, whichever of them came first: each run equals the run alone."""
    from mujoco import batch as mjbatch

    distinct = []
    original = mjbatch.Batch.set_models
    monkeypatch.setattr(mjbatch.Batch, "set_models", lambda self, models: distinct.append(
        len({id(m) for m in models})) or original(self, models))
    fixed = {"physics_substeps": 2, "duration": 7.0}
    step = robobs.load_scenario(SCENARIOS / "payload_step.yaml",
                                {**fixed, "events": [{"time": 6.0, "payload_mass": 3.0}]})
    paper = robobs.load_scenario(PAPER, fixed)
    single = [robobs.run(s) for s in (step, paper)]
    for order in ((0, 1), (1, 0)):
        distinct.clear()
        batch = lockstep.run_batch([(step, paper)[k] for k in order])
        assert distinct == [1, 2]             # shared, then apart from the event on
        for k, result in zip(order, batch):
            assert_same_run(result, single[k])


def test_a_run_without_an_estimate_is_still_bounded_and_hides_no_other_runs_estimate(tmp_path):
    """The loop's bound checks: a plug-in has no theta_hat (NaN), which passes
    divergence.max_theta_hat (as in the per-run check) but lets no torque past
    divergence.max_torque, and in a batch hides no other run's theta_hat beyond its bound."""
    import yaml

    path = tmp_path / "pd.yaml"
    path.write_text(yaml.safe_dump({"base": str(PAPER), "duration": 1.0, "controller": {
        "type": "plugin_examples:DictPD", "kp": 100.0, "kd": 10.0}}))
    free = robobs.run(robobs.load_scenario(path))
    assert free.outcome.value == "completed"
    assert np.isnan(free["observer/theta_hat"]).all()
    peak = np.abs(free["control/tau"]).max(axis=1)
    limit = 0.5 * peak.max()
    first = int(np.argmax(peak > limit))                      # the first step beyond it
    limited = robobs.run(robobs.load_scenario(path, {"divergence.max_torque": limit}))
    assert limited.outcome.value == "diverged" and "divergence.max_torque" in limited.reason
    assert limited.diverged_at == free.time[first]
    adaptive = robobs.load_scenario(PAPER, {"duration": 1.0, "divergence.max_theta_hat": 1.0})
    batch = lockstep.run_batch([robobs.load_scenario(path), adaptive])   # each its own step
    for a, s in zip(batch, (free, robobs.run(adaptive))):
        assert_same_run(a, s)
    assert batch[1].outcome.value == "diverged" and "divergence.max_theta_hat" in batch[1].reason


def test_a_batch_of_different_arms_equals_the_runs_alone():
    """run_batch of runs of different arms, numbers of estimates and controllers (the paper
    arm, the Panda, the planar arm with two unknown masses, a baseline): each loop takes the
    runs it can, and every result, in order, is the run alone's, bit for bit."""
    scen = ROOT / "scenarios"
    scenarios = [robobs.load_scenario(p, {"duration": 0.3, **extra}) for p, extra in (
        (PAPER, {}), (scen / "panda.yaml", {}), (scen / "planar_3link_two_masses.yaml", {}),
        (PAPER, {"seed": 3, "sensor.noise_std": 0.001}), (scen / "panda.yaml", {"seed": 1}),
        (PAPER, {"controller": {"type": "pd_gravity", "known": {"m1": 1.0, "l1": 1.0,
                                "l2": 1.0, "g": 9.81}, "Kp": [100.0, 50.0],
                                "Kd": [20.0, 10.0], "velocity_filter": 50.0}}))]
    batch = lockstep.run_batch(scenarios)
    assert [r.scenario for r in batch] == scenarios
    for s, r in zip(scenarios, batch):
        assert_same_run(r, robobs.run(s))


def test_a_results_signals_are_arrays_of_their_own():
    """A completed run's signals are the log's own arrays (no copy), a stopped run's copies of
    its rows: no two share memory, and keeping one keeps nothing else (a diverged run used to
    hold every signal's rows for the whole duration)."""
    import itertools

    done = robobs.run(robobs.load_scenario(PAPER, {"duration": 1.0}))
    stopped = robobs.run(robobs.load_scenario(PAPER, {"divergence.max_theta_hat": 1.2}))
    assert stopped.outcome.value == "diverged" and len(stopped.time) < 100
    for r in (done, stopped):
        for a, b in itertools.combinations(r.signals.values(), 2):
            assert not np.shares_memory(a, b)
        for x in r.signals.values():
            assert x.flags.c_contiguous and len(x) == len(r.time)
            assert x.base is None or x.base.nbytes == x.nbytes


def test_arms_of_one_size_whose_mujoco_data_differ_run_in_batches_of_their_own(tmp_path):
    """An MJCF like the paper's but with its own ``<size memory>`` (another arena) has the
    same joints, bodies and sensors, yet its MjData has another layout: ``mjb_setModels``
    would refuse it, so the loop steps each plant by itself, and each run equals the run alone."""
    from robobs.plant import BatchPlant, MujocoPlant

    arm = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
    text = arm.read_text()
    assert "<size memory" not in text
    big = tmp_path / "big.xml"
    big.write_text(text.replace('<mujoco model="two_link_arm">',
                                '<mujoco model="two_link_arm">\n  <size memory="20M"/>', 1))
    fixed = {"physics_substeps": 2, "duration": 0.5}
    scenarios = [robobs.load_scenario(PAPER, fixed),
                 robobs.load_scenario(PAPER, {**fixed, "plant.model": str(big)})]
    plants = [MujocoPlant(s) for s in scenarios]
    assert plants[0].model.narena != plants[1].model.narena
    assert plants[0].model.nbody == plants[1].model.nbody
    assert not BatchPlant.takes(plants)
    assert BatchPlant.takes(plants[:1] + [MujocoPlant(scenarios[0])])
    for a, b in zip(lockstep.run_batch(scenarios, threads=2), map(robobs.run, scenarios)):
        assert_same_run(a, b)


@pytest.mark.parametrize("name", ["paper.yaml", "saturation.yaml", "planar_3link.yaml",
                                  "panda.yaml"])
def test_a_plant_a_batch_steps_makes_no_data_and_starts_where_its_data_would(name):
    """Making a plant's MjData costs more than a tenth of a 2 s run's physics: the Batch steps
    a plant without it, from the state the data would start from (reset data at q0, qdot0,
    forwarded), and the plant makes it only when asked (here: to step alone, the same
    numbers). The scratch data that mj_setConst needs is shared by models of one layout
    and is safe when plants are made in several threads (the same models as made in turn)."""
    import concurrent.futures

    from robobs.plant import BatchPlant, MujocoPlant, _model_bytes

    s = robobs.load_scenario(SCENARIOS / name, {"physics_substeps": 2, "duration": 2.0})
    lazy, eager = MujocoPlant(s), MujocoPlant(s)
    assert eager.data is not None and lazy._data is None
    assert lazy.truth_state() == eager.truth_state()
    for field, value in eager.start_state().items():
        np.testing.assert_array_equal(lazy.start_state()[field], value, err_msg=field)
    physics = BatchPlant([lazy, MujocoPlant(s)], [], threads=1)
    tau = np.zeros((len(s.plant.q0), 2))
    for _ in range(20):
        physics.step([0, 1], tau)
        eager.step(tau[:, 0])
    assert lazy._data is None
    np.testing.assert_array_equal(physics.q[0], eager.data.qpos)
    masses = [0.5 + 0.25 * k for k in range(8)]

    def made(mass):
        return _model_bytes(MujocoPlant(robobs.load_scenario(
            SCENARIOS / name, {"plant.payload_mass": mass})).model)

    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        assert list(pool.map(made, masses)) == [made(m) for m in masses]
