"""Lockstep: a batch of runs advanced together, step by step (kept for its name: the loop is
``runner.Loop``, written once for a batch of runs, a single run being a batch of one).

The runs of a sweep do the same arithmetic on different numbers. ``run_batch`` advances the
observer (64)-(65) and the law (21) of all of them at once (``controller.InLockstep``:
``ObserverBackstepping.step`` itself on numpy arrays holding one value per run) and their
plants in one ``mujoco.batch.Batch`` (``plant.BatchPlant``). Numpy's float64 arithmetic is IEEE
arithmetic, as Python's floats are, the formulas are evaluated in the same order, the sines and
cosines come from the same ``math`` functions and the Batch is bit-identical to one MjData per
run, so every run's numbers equal ``runner.run``'s bit for bit (tested).
"""

from .controller import BatchObserverBackstepping, _clip  # noqa: F401
from .runner import MAX_RUN_STEPS, MIN_BATCH, batchable, batches, run_batch  # noqa: F401
