"""The MuJoCo-model controller over a batch in the one loop: every run equals the run alone."""

import pytest

import robobs
from robobs import lockstep, model_controller

from conftest import ROOT, assert_same_run

SCENARIOS = ROOT / "scenarios"

pytestmark = pytest.mark.skipif(not hasattr(model_controller, "BatchModelObserverBackstepping"),
                                reason="needs model_controller.BatchModelObserverBackstepping")

MODEL_RUNS = [
    ("paper.yaml", {"duration": 2.0, "controller.known": None}),
    ("paper.yaml", {"duration": 2.0, "controller.known": None,
                    "events": [{"time": 1.0, "payload_mass": 3.0}]}),         # an event
    ("saturation.yaml", {"duration": 2.0, "controller.known": None}),           # saturation
    ("noise_high_projection.yaml", {"duration": 3.0, "controller.known": None}),
    ("paper.yaml", {"duration": 2.0, "controller.known": None, "controller.K": [8.0, 3.0],
                    "sensor.noise_std": [1e-3, 2e-3], "seed": 3}),
    ("paper.yaml", {"duration": 2.0, "controller.known": None,
                    "divergence.max_theta_hat": 1.0}),                          # diverges
]


@pytest.mark.parametrize("substeps", [2, "auto"])
def test_the_model_controller_batch_equals_the_runs_one_by_one(substeps):
    scenarios = [robobs.load_scenario(SCENARIOS / name, {"physics_substeps": substeps, **o})
                 for name, o in MODEL_RUNS]
    assert all(map(lockstep.model_batchable, scenarios))
    built = []
    original = model_controller.BatchModelObserverBackstepping

    class Spy(original):
        def __init__(self, specs, dts, *a, **k):
            super().__init__(specs, dts, *a, **k)
            built.append(len(specs))

    model_controller.BatchModelObserverBackstepping = Spy
    try:
        batch = lockstep.run_batch(scenarios)
    finally:
        model_controller.BatchModelObserverBackstepping = original
    assert len(scenarios) in built                     # one controller for the whole batch
    single = [robobs.run(s) for s in scenarios]
    assert [r.outcome.value for r in single].count("diverged") == 1
    for a, b in zip(batch, single):
        assert_same_run(a, b)


def test_a_single_run_driven_by_the_batch_form_equals_its_own_controller(monkeypatch):
    """``runner.run`` drives a single MuJoCo-model run by the batch form (``runner.alone``,
    ``drive.ModelInLockstep`` over a batch of one); the run made by its own one-run
    controller (``ModelObserverBackstepping`` through ``drive.OneByOne``) is the same run,
    bit for bit, divergence included."""
    from robobs import runner
    from robobs.controllers import drive

    scenarios = [robobs.load_scenario(SCENARIOS / name, {"physics_substeps": 2, **o})
                 for name, o in MODEL_RUNS]
    driven = []
    real = runner.alone

    def spy(*args):
        driver = real(*args)
        driven.append(type(driver))
        return driver

    monkeypatch.setattr(runner, "alone", spy)
    batch_form = [robobs.run(s) for s in scenarios]
    assert driven == [drive.ModelInLockstep] * len(scenarios)
    monkeypatch.setattr(runner, "alone", lambda *args: None)        # each run's own
    for s, a in zip(scenarios, batch_form):
        assert_same_run(a, robobs.run(s))
