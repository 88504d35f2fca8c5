"""Lockstep: a batch of runs advanced together, step by step, in the one loop
(``runner.Loop``, written once for a batch of runs; a single run is a batch of one).

The runs of a sweep do the same arithmetic on different numbers. ``run_batch`` advances the
observer (64)-(65) and the law (21) of all of them at once (``controller.InLockstep``:
``ObserverBackstepping.step`` itself on numpy arrays holding one value per run) and their
plants in one ``mujoco.batch.Batch`` (``plant.BatchPlant``). Numpy's float64 arithmetic is IEEE
arithmetic, as Python's floats are, the formulas are evaluated in the same order, the sines and
cosines come from the same ``math`` functions and the Batch is bit-identical to one MjData per
run, so every run's numbers equal ``runner.run``'s bit for bit (tested).
"""

from __future__ import annotations

import time as wallclock

from .controller import BatchObserverBackstepping, InLockstep, ModelInLockstep, _clip  # noqa: F401
from .controller import batchable as controller_batchable
from .plant import BatchPlant, MujocoPlant, Plants, captured_warnings
from .runner import Loop, NoInterrupts, Result
from .scenario import Scenario


#: below this many runs a batch costs more than the runs one by one (numpy's fixed cost per
#: operation against Python's per float)
MIN_BATCH = 16
#: a batch holds every signal of all its runs at once, and runs until its longest run ends:
#: at most this many runs x steps of the longest (about 80 MB; 128 runs of the 20 s paper run)
MAX_RUN_STEPS = 128 * 2001
def batches(items: list, key) -> list[list]:
    """``items`` (``key``: an item's steps) sorted by length and cut into batches of at most
    ``MAX_RUN_STEPS`` runs x steps of the batch's longest run."""
    out: list[list] = []
    for item in sorted(items, key=key):              # stable: equal lengths keep their order
        if not out or (len(out[-1]) + 1) * key(item) > MAX_RUN_STEPS:
            out.append([])
        out[-1].append(item)
    return out


def batchable(scenario: Scenario) -> bool:
    """Whether ``run_batch`` advances ``scenario`` in lockstep with its batch: the
    observer-backstepping controller with the closed form of (38) (``known``), on a two-joint
    arm (``controller.BatchObserverBackstepping``)."""
    return controller_batchable(scenario.controller, len(scenario.plant.q0))


def model_batchable(scenario: Scenario) -> bool:
    """Whether ``run_batch`` can advance ``scenario`` with the MuJoCo-model controller over a
    batch (``model_controller.BatchModelObserverBackstepping``, where it exists): the
    observer-backstepping controller with a ``model``."""
    from . import model_controller

    spec = scenario.controller
    return (hasattr(model_controller, "BatchModelObserverBackstepping")
            and spec.type == "observer_backstepping" and getattr(spec, "model", None) is not None)


def _controller(scenarios: list[Scenario], dts, trajectories, steps):
    """The batch controller that serves every run of ``scenarios``, or None (each run steps
    its own): the closed form's, or the MuJoCo-model controller's for runs of one model."""
    specs = [s.controller for s in scenarios]
    if all(map(batchable, scenarios)):
        return InLockstep(BatchObserverBackstepping(specs, dts), trajectories, steps)
    if all(map(model_batchable, scenarios)) and len({
            (s.model, tuple(s.unknown_bodies or (s.payload_body,))) for s in specs}) == 1:
        from .model_controller import BatchModelObserverBackstepping
        return ModelInLockstep(BatchModelObserverBackstepping(specs, dts), trajectories, steps)
    return None


def run_batch(scenarios: list[Scenario], threads: int = 1) -> list[Result]:
    """Run every scenario in the one loop (``runner.Loop``) over the batch; their results, in
    order, equal ``runner.run``'s bit for bit, whatever the batch. Runs of one MJCF with a
    fixed number of substeps share one ``mujoco.batch.Batch`` (``threads`` C threads); a batch
    controller serves them where one serves every run (``_controller``), else each steps its
    own. No recording; ``wall_time`` is each run's share of the batch."""
    with captured_warnings() as warnings:
        scenarios = list(scenarios)
        if not scenarios:
            return []
        plants = [MujocoPlant(s) for s in scenarios]
        physics = BatchPlant(plants, warnings, threads) if BatchPlant.takes(plants) \
            else Plants(plants)
        loop = Loop(scenarios, physics, _controller)
        start = wallclock.perf_counter()
        loop.advance(NoInterrupts())
        results = []
        for k, s in enumerate(scenarios):
            done, log = loop.done[k], loop.logs[k]
            outcome, diverged_at, reason = loop.ending(k)
            results.append((s, log.time[:done], log.signals(done), outcome, diverged_at,
                            reason, tuple(loop.events[k])))
        wall = (wallclock.perf_counter() - start) / len(scenarios)   # the loop and the analysis
        return [Result(*r, wall) for r in results]
