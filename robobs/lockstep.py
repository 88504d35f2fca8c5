"""Lockstep: a batch of runs advanced together, step by step, in the one loop
(``runner.Loop``, written once for a batch of runs; a single run is a batch of one).

The runs of a sweep do the same arithmetic on different numbers. ``run_batch`` advances the
observer (64)-(65) and the law (21) of all of them at once (``controller.InLockstep``:
``controllers.observer_backstepping.ObserverBackstepping.step`` itself on numpy arrays holding
one value per run) and their
plants in one ``mujoco.batch.Batch`` (``plant.BatchPlant``). Numpy's float64 arithmetic is IEEE
arithmetic, as Python's floats are, the formulas are evaluated in the same order, the sines and
cosines come from the same ``math`` functions and the Batch is bit-identical to one MjData per
run, so every run's numbers equal ``runner.run``'s bit for bit (tested).
"""

from __future__ import annotations

import time as wallclock

from . import controllers
from .plant import BatchPlant, MujocoPlant, Plants, captured_warnings
from .runner import Loop, NoInterrupts, Result, truth_theta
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
    """Whether ``run_batch`` advances ``scenario`` in lockstep with its batch: its controller
    type has a batch form that takes it (``controllers.Kind.batchable``: the
    observer-backstepping controller, on the closed form of (38) with two joints or on a
    MuJoCo ``model``)."""
    spec = scenario.controller
    return spec.type in controllers.BUILT_IN and \
        controllers.kind(spec.type).batchable(spec, len(scenario.plant.q0))


#: kept for callers of the name: a batch of MuJoCo-model controllers is ``batchable`` too
model_batchable = batchable


def _controller(scenarios: list[Scenario], dts, trajectories, steps):
    """The batch controller that serves every run of ``scenarios`` (their type's
    ``Kind.lockstep``), or None (each run steps its own)."""
    types = {s.controller.type for s in scenarios}
    if len(types) != 1 or not types <= set(controllers.BUILT_IN):
        return None
    make = controllers.kind(types.pop()).lockstep
    return make(scenarios, dts, trajectories, steps) if make else None


def run_batch(scenarios: list[Scenario], threads: int = 1, *, analysis: bool = True
              ) -> list[Result]:
    """Run every scenario in the one loop (``runner.Loop``) over the batch; their results, in
    order, equal ``runner.run``'s bit for bit, whatever the batch. Runs of one MJCF with a
    fixed number of substeps share one ``mujoco.batch.Batch`` (``threads`` C threads); a batch
    controller serves them where one serves every run (``_controller``), else each steps its
    own. Runs of different arms (joints), numbers of estimates or controller types advance in
    separate loops, one after the other. No recording; ``wall_time`` is each run's share of
    its loop. ``analysis=False``: ``analysis/lyapunov`` is not computed (NaN), every other
    signal is the same (a sweep's rows do not read V, which costs the MuJoCo-model controller
    p + 1 evaluations of M per step)."""
    scenarios = list(scenarios)
    groups: dict[tuple, list[int]] = {}
    for k, s in enumerate(scenarios):
        key = (len(s.plant.q0), len(truth_theta(s)), s.controller.type)
        groups.setdefault(key, []).append(k)
    results: list = [None] * len(scenarios)
    for ids in groups.values():
        for k, result in zip(ids, _run_loop([scenarios[k] for k in ids], threads, analysis)):
            results[k] = result
    return results


def _run_loop(scenarios: list[Scenario], threads: int, analysis: bool) -> list[Result]:
    """``run_batch`` of runs that one loop takes: one arm, as many estimates, one type."""
    with captured_warnings() as warnings:
        plants = [MujocoPlant(s) for s in scenarios]
        physics = BatchPlant(plants, warnings, threads) if BatchPlant.takes(plants) \
            else Plants(plants)
        loop = Loop(scenarios, physics, _controller, analysis)
        start = wallclock.perf_counter()
        loop.advance(NoInterrupts())
        results = []
        for k, s in enumerate(scenarios):
            done, log = loop.done[k], loop.logs[k]
            outcome, diverged_at, reason = loop.ending(k)
            results.append(((s, log.time[:done], log.signals(done), outcome, diverged_at,
                             reason, tuple(loop.events[k])), loop.controller_failed(k)))
        wall = (wallclock.perf_counter() - start) / len(scenarios)   # the loop and the analysis
        return [Result(*r, wall, controller_failed=failed) for r, failed in results]
