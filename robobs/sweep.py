"""Sweeps: many runs of one base scenario over axes of dotted fields, in worker processes.

The sweep file is described in ``FILE_FORMAT`` (which ``robobs sweep --help`` prints).

Every run is a scenario of its own, so its numbers depend on its scenario (and seed) alone:
the same sweep gives the same rows with any number of workers. A run that is invalid,
diverges or fails is a row with that outcome, never a crashed sweep; so is a run lost with a
worker process that died. Rows are appended to ``OUT.partial`` as runs finish; at the end they
are sorted by run index and the file is moved to ``OUT`` in one step (``os.replace``), so
``OUT`` holds either what it held before or a whole sweep. An interrupted sweep leaves its
finished rows, sorted, in ``OUT.partial``.

``find_boundary`` bisects one field for where a run stops meeting a metric threshold.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import itertools
import json
import math
import multiprocessing
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
import os
import signal
import sys
import threading
import time
import traceback
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal, Optional

import numpy as np

from . import lazy, metrics
from .controllers.plugin import Plugin
from .outputs import PartialFile
from .scenario import broadcast  # noqa: F401  (robobs.sweep.broadcast, as before)
from .scenario import JOINTS, CrossFieldError, Scenario, ScenarioError, field_info, \
    load_scenario
from .schema import Parser, excerpt, read_yaml_mapping, setting

#: inspect metrics in the CSV, per joint where they have one value per joint
METRIC_COLUMNS = ("tracking_rms_rad", "tracking_max_rad", "theta_hat_final_kg",
                  "theta_hat_error_kg", "theta_hat_settle_s", "qdot_hat_rms_error_rad_s",
                  "tau_peak_nm", "tau_peak_time_s")

#: what ``find_boundary`` can hold below a threshold (``diverged``: the run completes)
BOUNDARY_METRICS = ("diverged", *METRIC_COLUMNS)

FILE_FORMAT = """\
A sweep file (YAML) runs one base scenario many times, each run with its own values of the
fields named under `axes`:

  base: ../scenarios/paper.yaml   # required: the scenario every run starts from, relative
                                  # to the sweep file
  set: {duration: 10.0}           # optional: dotted fields set in every run (not an axis)
  mode: grid                      # grid (default): every combination of the axes' values;
                                  # random: `samples` runs, each drawing every axis
  samples: 200                    # random mode only: the number of runs (>= 1)
  seed: 0                         # random mode only: the seed of the draws (default 0)
  axes:                           # required: dotted field -> its values
    sensor.delay_steps: [0, 1, 2, 3]   # grid: a list of values
    sensor.noise_std: [0.0, 0.001]     # one number for a per-joint field: every joint
    seed: [0, 1, 2]                    # the scenario's seed is an axis like any other

In random mode an axis is {low: x, high: y} (uniform), {low: m, high: n, integer: true}
or {choices: [a, b, ...]}. Every axis value is checked against its field before the sweep
starts, and a value invalid only with other fields (e.g. a delay longer than the run) with
the other axes' values (a random axis: its bounds or choices): a value invalid in every
combination is refused; a run whose combination of values is invalid is a row with outcome
`invalid`.
"""


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    source: Path
    base: Path
    overrides: dict
    mode: str
    axes: dict
    samples: int = 0
    seed: int = 0
    name: str = field(default="")

    def runs(self) -> list[dict]:
        """The axis values of every run, in run order."""
        if self.mode == "grid":
            keys = list(self.axes)
            return [dict(zip(keys, combo)) for combo in
                    itertools.product(*(self.axes[k] for k in keys))]
        rng = np.random.default_rng(self.seed)
        out = []
        for _ in range(self.samples):
            run = {}
            for key, spec in self.axes.items():   # file order: part of the draw sequence
                if "choices" in spec:
                    run[key] = spec["choices"][int(rng.integers(len(spec["choices"])))]
                elif spec.get("integer"):
                    run[key] = int(rng.integers(spec["low"], spec["high"] + 1))
                else:
                    run[key] = float(rng.uniform(spec["low"], spec["high"]))
            out.append(run)
        return out


@dataclass(frozen=True)
class RandomAxis:
    """An axis in random mode: each run draws its value uniformly from [low, high] (an integer
    with ``integer: true``), or one of ``choices``, each as likely."""

    low: Optional[float] = setting("the field's unit: the least value drawn", default=None)
    high: Optional[float] = setting("the field's unit: the greatest value drawn (>= low)",
                                    default=None)
    integer: bool = setting("draw the integers low..high (low and high whole numbers)",
                            default=False)
    choices: Optional[list] = setting("the values drawn from, instead of low and high",
                                      default=None)

    def check(self, parser: Parser, name: str) -> None:
        """Either choices, or low <= high (whole numbers with integer: true)."""
        bounds = (self.low, self.high)
        if self.choices is not None and (bounds != (None, None) or self.integer):
            parser.fail(name, "give either {choices: [...]} or {low: x, high: y[, integer: "
                              "true]}, not both")
        whole = not self.integer or all(x is None or x.is_integer() for x in bounds)
        if self.choices is None and (None in bounds or not self.low <= self.high or not whole):
            parser.fail(name, "must be {low: x, high: y[, integer: true]} (x <= y, integers "
                              "with integer: true) or {choices: [...]} in random mode")

    def plain(self) -> dict:
        """As ``Sweep.axes`` holds it: {"choices": [...]}, or {"low", "high"[, "integer"]}
        (integers with ``integer``)."""
        if self.choices is not None:
            return {"choices": self.choices}
        if self.integer:
            return {"low": int(self.low), "high": int(self.high), "integer": True}
        return {"low": self.low, "high": self.high}


@dataclass(frozen=True, kw_only=True)
class SweepFile:
    """A sweep file: one base scenario run many times, each run with its own values of the
    fields named under axes.

    As written (``FILE_FORMAT``), read by the scenario's engine (``schema.Parser``);
    ``load_sweep`` checks what its fields rule out together."""

    base: Path = setting("the scenario every run starts from, relative to the sweep file")
    set: Optional[dict[str, Any]] = setting("dotted fields set in every run (not an axis)",
                                            default=None)
    mode: Literal["grid", "random"] = setting("grid: every combination of the axes' values; "
                                              "random: samples runs, each drawing every axis",
                                              default="grid")
    samples: Optional[int] = setting("random mode only: the number of runs", check="at least 1",
                                     default=None)
    seed: int = setting("random mode only: the seed of the draws", check="nonnegative",
                        default=0)
    axes: dict[str, typing.Union[list, RandomAxis]] = setting(
        "dotted field -> its values: a list of them (grid mode) or a random axis (random mode)")


def load_sweep(path: str | Path, extra: dict | None = None) -> Sweep:
    """Read and check a sweep file; ``ScenarioError`` (one line) on anything wrong. A scenario
    file (no ``axes``) is accepted as a sweep of one run, for ``find_boundary``. ``extra``: the
    ``--set`` fields, over the file's ``set``; neither may also be an axis (the axis would
    override it). The base with ``set`` and ``extra`` must be a valid scenario, and so must it
    be with each value of each axis (``_check_axis``)."""
    path = Path(path)
    raw = read_yaml_mapping(path, "the file must be a mapping (a sweep or a scenario)")
    label = str(path)
    typo = next((k for k in raw if "axes" not in raw and isinstance(k, str)
                 and difflib.get_close_matches(k, ["axes"], cutoff=0.75)), None)
    if typo is not None:       # a sweep file whose axes are misspelt, not a scenario
        raise ScenarioError(f"{label}: {excerpt(typo)}: unknown field; did you mean axes? (a "
                            f"sweep file's fields: base, set, mode, samples, seed, axes)")
    if "axes" not in raw:      # a plain scenario
        _build(path, dict(extra or {}))
        return Sweep(path, path, dict(extra or {}), "grid", {}, name=path.stem)
    parser = Parser(label, path.parent, set())
    f = parser.build(SweepFile, raw, "")
    overrides, axes = f.set or {}, f.axes
    if not axes:
        parser.fail("axes", "must be a mapping of dotted fields to values")
    for key, spec in axes.items():
        where = f"axes.{key}"
        try:
            field_info(key)
        except KeyError:
            # a user controller's fields are its own: its values are checked as every axis's
            # are, by loading the scenario (_check_axis), against the plug-in's settings if any
            if not (key.startswith("controller.") and _plugin_base(f.base, f.set, extra)):
                parser.fail(where, "no such scenario field")
        other = next((a for a in axes if a != key and _overlap(key, a)), None)
        if other is not None:
            parser.fail(where, f"overlaps the axis {other} (one sets what the other does); "
                               f"give it one way")
        if f.mode == "grid" and not isinstance(spec, list):
            parser.fail(where, "must be a non-empty list of values in grid mode")
        if f.mode == "random" and isinstance(spec, list):
            parser.fail(where, "must be {low: x, high: y[, integer: true]} (x <= y, integers "
                               "with integer: true) or {choices: [...]} in random mode")
        if isinstance(spec, RandomAxis):
            spec.check(parser, where)
    if f.mode == "random" and f.samples is None:
        parser.fail("samples", "required in random mode: the number of runs, an integer >= 1")
    if f.mode == "grid" and f.samples is not None:
        parser.fail("samples", "only in random mode (a grid runs every combination of its "
                               "axes); give mode: random, or leave samples out")
    for where, fields in (("set.", overrides), ("--set ", extra or {})):
        for key in fields:
            axis = next((a for a in axes if _overlap(str(key), a)), None)
            if axis is not None:
                parser.fail(f"{where}{key}", f"is also the axis {axis}, which would override "
                                             f"it in every run; give it one way")
    overrides = {**overrides, **(extra or {})}
    axes = {k: v if isinstance(v, list) else v.plain() for k, v in axes.items()}
    _build(f.base, overrides)
    for key in axes:
        _check_axis(label, f.base, overrides, key, axes)
    return Sweep(path, f.base, overrides, f.mode, axes, f.samples or 0, f.seed, name=path.stem)


def _plugin_base(base: Path, overrides: dict | None, extra: dict | None) -> bool:
    """Whether the sweep's base scenario runs a user controller (``controllers.Plugin``)."""
    return isinstance(_build(base, {**(overrides or {}), **(extra or {})}).controller, Plugin)


def _check_axis(label: str, base: Path, overrides: dict, key: str, axes: dict) -> None:
    """``ScenarioError`` if a value of the axis ``key`` (``_axis_values``) is invalid in every
    run it would be in: ``base`` with ``overrides`` and that value fails the scenario's own
    validation (``load_scenario``), and, if it fails only in combination with other fields
    (``scenario.CrossFieldError``, e.g. a delay longer than the run), with every combination of
    the other axes' values too (``_combinations``; with more than ``COMBINATIONS`` of them it is
    left to the runs), the reason given being the first combination's error about the field
    the error with ``base`` is about (the value's own). A value valid in some combination is
    left to the runs: the others are rows with outcome ``invalid``. (A value valid with
    ``base`` is not tried in combinations.)"""
    others = {k: v for k, v in axes.items() if k != key}
    for value in _axis_values(axes[key]):
        exc = _value_error(base, overrides, key, value)
        if exc is None:
            continue
        where = ""
        if isinstance(exc, CrossFieldError) and others:
            combos, errors = _combinations(others), []
            for combo in combos or ():
                errors.append(_value_error(base, {**overrides, **combo}, key, value))
                if errors[-1] is None:
                    break
            if combos is None or not all(errors):
                continue
            exc = next((e for e in errors if _field(e, base)[0] == _field(exc, base)[0]), exc)
            where = " in every combination with the other axes"
        raise ScenarioError(f"{label}: axes.{key}: {_cell(value)} is invalid{where} "
                            f"({_why(exc, base, key)})")


#: the most combinations of other axes' values ``_check_axis`` tries for one value
COMBINATIONS = 256


def _axis_values(spec: Any) -> list:
    """The values of an axis to check: a grid list, or a random axis's choices or its bounds
    (as drawn: integers with ``integer: true``, else floats)."""
    if isinstance(spec, list):
        return spec
    if "choices" in spec:
        return spec["choices"]
    kind = int if spec.get("integer") else float
    return [kind(spec["low"]), kind(spec["high"])]


def _combinations(axes: dict) -> list[dict] | None:
    """Every combination of the ``_axis_values`` of ``axes``, or None if there are more than
    ``COMBINATIONS``."""
    values = [_axis_values(spec) for spec in axes.values()]
    if math.prod(len(v) for v in values) > COMBINATIONS:
        return None
    return [dict(zip(axes, combo)) for combo in itertools.product(*values)]


def _value_error(base: Path, overrides: dict, key: str, value: Any) -> ScenarioError | None:
    """The error of the scenario ``base`` with ``overrides`` and ``key = value`` (the scenario's
    own validation, through ``load_scenario``), or None if that scenario is valid."""
    try:
        _build(base, {**overrides, key: value})
    except ScenarioError as exc:
        return exc
    return None


def _why(exc: ScenarioError, base: Path, key: str) -> str:
    """A scenario error without the file's name, and without the field if it is ``key`` (or
    without its "(from --set)" if it is within ``key``: the value came from elsewhere)."""
    text = str(exc).removeprefix(f"{base}: ")
    name, rest = _field(exc, base)
    if name == key:
        return rest
    return f"{name}: {rest}" if _overlap(name.split("[", 1)[0], key) else text


def _field(exc: ScenarioError, base: Path) -> tuple[str, str]:
    """The field a scenario error of ``base`` names (without "(from --set)"), and the rest."""
    name, _, rest = str(exc).removeprefix(f"{base}: ").partition(": ")
    return name.removesuffix(" (from --set)"), rest


def _overlap(a: str, b: str) -> bool:
    """Whether the dotted fields ``a`` and ``b`` are the same field or one holds the other
    (``controller.K`` holds ``controller.K[3]``)."""
    return a == b or a.startswith((b + ".", b + "[")) or b.startswith((a + ".", a + "["))


# -- running -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    index: int
    base: str
    overrides: dict
    axis_values: dict
    recording: str | None = None


def run_job(job: Job, scenario: "Scenario | None" = None) -> dict:
    """One run of a sweep, as a CSV row (in a worker process); ``scenario``: the job's
    scenario if it is built already."""
    from .runner import run

    made = {**job.overrides, **job.axis_values}        # a recording's provenance: its fields
    try:
        result = run(_scenario(job) if scenario is None else scenario, recording=job.recording,
                     overrides=made if job.recording else None)
    except ScenarioError as exc:
        return {**_head(job), "outcome": "invalid", "reason": str(exc).split(": ", 1)[-1]}
    except Exception as exc:  # a failed run is a row, never a crashed sweep
        return {**_head(job), "outcome": "error", "reason": f"{type(exc).__name__}: {exc}"}
    return _row(job, result)


def run_batch_jobs(jobs: list[Job]) -> list[dict]:
    """The rows of ``jobs`` (in a worker process). The runs ``lockstep`` can take advance
    together in batches of similar length (``lockstep.batches``) of at least
    ``lockstep.MIN_BATCH`` runs; the others run one by one through ``run_job``."""
    from . import lockstep

    together, rows = [], []
    for job in jobs:
        try:
            scenario = _scenario(job)
        except Exception:
            rows.append(run_job(job))                 # it makes the row of a run that fails
            continue
        if job.recording is None and lockstep.batchable(scenario):
            together.append((job, scenario))
        else:
            rows.append(run_job(job, scenario))
    for batch in lockstep.batches(together, key=lambda pair: pair[1].steps):
        if len(batch) < lockstep.MIN_BATCH:
            rows += [run_job(job, scenario) for job, scenario in batch]
            continue
        try:
            results = lockstep.run_batch([scenario for _, scenario in batch],
                                         analysis=False)      # a row holds no V of (30)
        except Exception as exc:  # e.g. a model MuJoCo cannot load: each run says so alone
            if not isinstance(exc, ScenarioError):
                where = traceback.extract_tb(exc.__traceback__)[-1]
                print(f"robobs: a lockstep batch failed ({type(exc).__name__}: {exc}, at "
                      f"{where.filename}:{where.lineno}); running its {len(batch)} runs one "
                      f"by one", file=sys.stderr)
            rows += [run_job(job, scenario) for job, scenario in batch]
            continue
        rows += [_row(job, result) for (job, _), result in zip(batch, results)]
    return rows


def _scenario(job: Job):
    return _build(job.base, {**job.overrides, **job.axis_values})


def _build(base: str | Path, overrides: dict) -> Scenario:
    """The scenario ``base`` with ``overrides`` (one number for a per-joint field means every
    joint of the plant's model: the schema's own rule)."""
    return load_scenario(base, overrides)


def _head(job: Job) -> dict[str, Any]:
    return {"run": job.index, **{k: _cell(v) for k, v in job.axis_values.items()}}


def _row(job: Job, result) -> dict:
    """The CSV row of a run; ``wall_s`` is its loop with the analysis (``Result.wall_time``;
    in a lockstep batch, its share of the batch's). A run whose controller failed (a plug-in's
    step raised or broke the contract) is an ``error``: it gave no result, as the sweep's exit
    status says (its reason and diverged_at_s say where)."""
    outcome = "error" if result.controller_failed else result.outcome.value
    row = {**_head(job), "outcome": outcome, "diverged_at_s": result.diverged_at,
           "reason": result.reason or None, "wall_s": round(result.wall_time, 4),
           **episodes(result.events)}
    if result.outcome.value == "completed":
        summary = metrics.summarize(result.time, result.signals,
                                    reference=result.scenario.reference)
        for key in METRIC_COLUMNS + metrics.SWEEP_KEYS:
            value = summary[key]
            if isinstance(value, list):
                row.update({f"{key}[{j}]": v for j, v in enumerate(value)})
            else:
                row[key] = value
    return row


#: the columns that count what acted in the plant but not in the controller's model
EPISODE_COLUMNS = ("limit_episodes", "contact_episodes")


def episodes(events) -> dict[str, int]:
    """How often a joint reached its range limit, and contacts started to act on the arm, in a
    run (its warnings that start such an episode, ``runner.Unmodelled``): a sweep's rows say
    which runs the MJCF's limits or contacts touched."""
    from .runner import episode_kind

    kinds = [episode_kind(e) for e in events]
    return {"limit_episodes": kinds.count("limit"), "contact_episodes": kinds.count("contact")}


def _cell(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def columns(sweep_axes: list[str], joints: int = JOINTS) -> list[str]:
    """The CSV header: the run, its axis values, its outcome and the metrics, the per-joint
    ones one column per joint of the base scenario's arm."""
    per_joint = {"tracking_rms_rad", "tracking_max_rad", "qdot_hat_rms_error_rad_s",
                 "tau_peak_nm", "tau_peak_time_s"}
    cols = ["run", *sweep_axes, "outcome", "diverged_at_s", "reason", "wall_s"]
    for key in METRIC_COLUMNS + metrics.SWEEP_KEYS:
        cols += ([f"{key}[{j}]" for j in range(joints)] if key in per_joint | metrics.PER_JOINT_KEYS
                 else [key])
    return cols + list(EPISODE_COLUMNS)


def run_jobs(jobs: list[Job], workers: int, on_row: Callable[[dict], None], *,
             kernels: bool = False) -> None:
    """Run ``jobs`` on ``workers`` processes, calling ``on_row`` as each batch finishes. A batch
    that fails as a whole (a worker that dies, say) gives rows with outcome ``error``. On an
    exception here (Ctrl-C, say) the workers are ended at once, their batches unfinished.
    ``kernels``: the runs' controllers have a model from MuJoCo, whose compiled arithmetic
    (``robobs.kernels``) this process loads before it forks the workers.

    A worker that dies breaks the pool: the executor then stops the other workers while this
    process may still be writing work to them. That write fails with EPIPE (``SIGPIPE`` is
    ignored, as Python sets it; with ``SIG_DFL`` it would kill this process instead), which
    the executor ignores: never set ``SIGPIPE`` to ``SIG_DFL`` in a process that runs this."""
    batches = _batches(jobs, workers)
    if workers <= 1 or len(batches) <= 1:
        for batch in batches:
            try:
                rows = run_batch_jobs(batch)
            except Exception as exc:  # a failed batch is rows, never a crashed sweep
                rows = _failed(batch, f"{type(exc).__name__}: {exc}")
            for row in rows:
                on_row(row)
        return
    from .runner import _Interrupts

    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    if ctx.get_start_method() == "fork" and any(job.recording for job in jobs):
        lazy.rerun.load()         # once here, not once per worker: they record
    if ctx.get_start_method() == "fork" and kernels:
        lazy.kernels.load()       # compiled (or read from the cache) once here, not per worker
    pool = ProcessPoolExecutor(min(workers, len(batches)), mp_context=ctx,
                               initializer=_worker_start, initargs=(os.getpid(),))
    # Ctrl-C only sets ``interrupts.requested`` here, seen between waits: raised inside the
    # executor's code, a KeyboardInterrupt could leave a future's lock held by this thread,
    # and the executor's thread, which takes that lock to fail the future, would wait for it
    # forever (and so would ``shutdown``).
    with _Interrupts() as interrupts:
        try:
            with _sigint_blocked():   # the workers start with it blocked (``_worker_start``)
                futures = {pool.submit(run_batch_jobs, batch): batch for batch in batches}
            pending = set(futures)
            while pending and not interrupts.requested:
                done, pending = wait(pending, timeout=WAKE, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: futures[f][0].index):
                    try:
                        rows = future.result()
                    except BrokenProcessPool:  # a worker died hard (a crash in native code)
                        rows = _failed(futures[future], "a worker process died during the run")
                    except Exception as exc:   # e.g. rows that could not be sent back
                        rows = _failed(futures[future], f"{type(exc).__name__}: {exc}")
                    for row in rows:
                        on_row(row)
            if interrupts.requested:
                raise KeyboardInterrupt
        except BaseException:  # Ctrl-C, or rows that cannot be written: the running batches
            _terminate(pool)   # end now (``shutdown`` alone would wait for them and drop rows)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _compiled(scenario: Scenario) -> bool:
    """Whether ``scenario``'s controller has a model from MuJoCo, whose arithmetic is
    ``robobs.kernels`` (``run_jobs``' ``kernels``)."""
    return getattr(scenario.controller, "model", None) is not None


#: the fields whose value decides whether a run's controller has a model from MuJoCo
MODEL_FIELDS = ("controller", "controller.type", "controller.known", "controller.model")


def _any_compiled(sweep: Sweep, base: Scenario, jobs: list[Job]) -> bool:
    """``_compiled`` for some run of the sweep: the base's runs, or where an axis sets one of
    ``MODEL_FIELDS`` (e.g. ``controller.known: [null]``), the first run that has such a
    model, one run per value of those axes (a run whose scenario fails is its row's
    business); an axis over gains cannot give one, and costs nothing here."""
    if _compiled(base):
        return True
    keys = [key for key in sweep.axes if key in MODEL_FIELDS]
    seen = set()
    for job in jobs if keys else ():
        values = repr([job.axis_values.get(key) for key in keys])
        if values in seen:
            continue
        seen.add(values)
        try:
            if _compiled(_scenario(job)):
                return True
        except Exception:
            continue
    return False


#: s, the longest ``run_jobs`` waits for a batch before it looks for a Ctrl-C
WAKE = 0.1


def _terminate(pool: ProcessPoolExecutor) -> None:
    """End the workers of ``pool`` now (SIGTERM), their batches unfinished, and wait until they
    are gone; the executor then finds its pool broken and fails what is left. (Python 3.14's
    ``ProcessPoolExecutor.terminate_workers``.)"""
    processes = list((pool._processes or {}).values())
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()
    # A worker stopped between the header and the body of its result (``multiprocessing``
    # writes a large one in two writes) left a message that can never end, which the
    # executor's thread may be reading; with the workers gone, this process holds the only
    # writer of that pipe: closed, the read ends (EOF) and the thread ends the pool.
    if pool._result_queue is not None:
        pool._result_queue._writer.close()


@contextlib.contextmanager
def _sigint_blocked():
    """SIGINT held pending in this thread, and in the processes it starts meanwhile, until the
    end of the block (where a Ctrl-C that came meanwhile is raised)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def _failed(batch: list[Job], reason: str) -> list[dict]:
    return [{**_head(job), "outcome": "error", "reason": reason} for job in batch]


def _worker_start(parent: int) -> None:
    """In each worker process: ``SIGPIPE`` ignored, as Python sets it (whatever the parent
    set); ``SIGINT`` ignored (a Ctrl-C at a terminal reaches the whole process group: the
    sweep's process stops the workers, which would otherwise each print a traceback), then
    unblocked (``_sigint_blocked``); and an end to the worker once the sweep's process is
    gone (killed, say), which would otherwise leave it waiting for work forever."""
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    threading.Thread(target=_exit_without, args=(parent,), daemon=True).start()


def _exit_without(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


#: the most runs a worker advances in lockstep (the loop's fixed cost per step is shared by
#: the batch's runs; ``lockstep.MAX_RUN_STEPS`` caps long runs)
BATCH = 128


def _batches(jobs: list[Job], workers: int) -> list[list[Job]]:
    """Jobs in batches of up to ``BATCH``, one per worker where they fit (the loop's cost per
    step is shared by a batch's runs, so fewer, larger batches cost less: docs/performance.md);
    single jobs where batches would be too small for lockstep to pay."""
    from .lockstep import MIN_BATCH

    size = min(BATCH, math.ceil(len(jobs) / max(workers, 1)))
    size = size if size >= MIN_BATCH else 1
    return [jobs[k:k + size] for k in range(0, len(jobs), size)]


def run_sweep(sweep: Sweep, out: str | Path, workers: int | None = None,
              recordings: str | Path | None = None, progress: "Progress | None" = None, *,
              executor: str = "local", address: str | None = None) -> list[dict]:
    """Run every run of ``sweep`` into the CSV ``out``, on ``executor``: ``local``
    (``run_jobs``, this machine's process pool) or ``ray`` (``ray_executor.run_jobs``, Ray
    tasks; ``address``, a running cluster). Rows are appended to
    ``outputs.partial_path(out)`` as they finish (locked: a second sweep given the same
    output is refused); at the end they are sorted by run and written onto ``out`` in one
    step. On an exception (``KeyboardInterrupt`` included) the rows finished so far are left
    sorted in the partial file and ``out`` is untouched. Ray is reached before anything is
    written: a cluster out of reach leaves no file."""
    workers = workers or os.cpu_count() or 1
    out, recordings = Path(out), None if recordings is None else Path(recordings)
    runs = sweep.runs()
    if recordings is not None:
        recordings.mkdir(parents=True, exist_ok=True)
    jobs = [Job(k, str(sweep.base), sweep.overrides, values,
                str(recordings / f"{sweep.name}_{k:05d}.rrd") if recordings else None)
            for k, values in enumerate(runs)]
    base = _build(sweep.base, sweep.overrides)
    cols = columns(list(sweep.axes), len(base.plant.q0))
    rows: list[dict] = []
    session = contextlib.nullcontext()
    if executor == "ray":
        from . import ray_executor
        session = ray_executor.session(workers, address)
    with session as started:           # Ray joined or started before anything is written
        part = PartialFile(out, "the sweep's CSV", mkdir=True)   # locked: one writer of out
        try:
            with open(part.path, "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
                writer.writeheader()

                def on_row(row: dict) -> None:
                    rows.append(row)
                    writer.writerow(row)
                    f.flush()
                    if progress:
                        progress.update(len(rows), row)

                if executor == "ray":
                    ray_executor.run_jobs(jobs, workers, on_row, started)
                else:
                    run_jobs(jobs, workers, on_row, kernels=_any_compiled(sweep, base, jobs))
        except BaseException:
            rows.sort(key=lambda r: r["run"])
            if progress:               # an interrupt between a row's append and its progress
                progress.done = len(rows)  # update: the count said is the count the file holds
            try:
                _write_sorted(part.path, cols, rows)
            except OSError:            # the unsorted rows stay: the first error is the one to see
                pass
            part.release()
            raise
    rows.sort(key=lambda r: r["run"])
    _write_sorted(out, cols, rows)
    part.discard()
    return rows


def _write_sorted(out: Path, cols: list[str], rows: list[dict]) -> None:
    tmp = out.with_name(out.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, out)


class Progress:
    """A one-line progress bar with rate and ETA on stderr (a line per 10 % if not a tty,
    from the first 10 %: rows come back a batch at a time, and a rate from the first row alone
    said nothing)."""

    def __init__(self, total: int, stream=None, width: int = 30):
        stream = sys.stderr if stream is None else stream     # the one of now (not of import)
        self.total, self.stream, self.width = total, stream, width
        self.start, self.failed, self.done, self._last_decile = time.monotonic(), 0, 0, -1
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def update(self, done: int, row: dict) -> None:
        self.done = done
        self.failed += row.get("outcome") != "completed"
        elapsed = time.monotonic() - self.start
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else math.inf
        filled = int(self.width * done / self.total)
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] {done}/{self.total} runs, "
                f"{rate:.1f} runs/s, ETA {eta:.0f} s, {self.failed} not completed")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done == self.total else ""))
        elif 0 < done * 10 // self.total != self._last_decile or done == self.total:
            self._last_decile = done * 10 // self.total
            self.stream.write(line + "\n")
        self.stream.flush()


# -- boundary search -----------------------------------------------------------------------

@dataclass(frozen=True)
class Boundary:
    """The bracket of a field's switch: the values either side that pass and fail."""

    field: str
    metric: str
    threshold: float | None
    passing: Any                 # the probed value nearest the switch that meets the threshold
    failing: Any                 # the probed value nearest it that does not
    probes: tuple[dict, ...]     # every run made, as rows (field value, outcome, metric)
    found: bool
    message: str = ""


def metric_value(row: dict, metric: str) -> float:
    """A row's value of ``metric``: the max over joints for per-joint metrics, |.| for the
    theta_hat error; inf for a run that did not complete."""
    if row.get("outcome") != "completed":
        return math.inf
    if metric == "diverged":
        return 0.0
    values = [v for k, v in row.items() if k == metric or k.startswith(metric + "[")]
    if not values:
        raise KeyError(metric)
    values = [math.inf if v is None else abs(v) if metric == "theta_hat_error_kg" else v
              for v in values]
    return max(values)


def boundary_field(name: str) -> type:
    """``int`` or ``float``: the numbers ``find_boundary`` probes for the field ``name`` (one
    number for a per-joint field: every joint); ``ScenarioError`` for a field that does not
    exist or does not hold a number."""
    try:
        hint, meta = field_info(name)
    except KeyError:
        raise ScenarioError(f"--find-boundary {name}: no such scenario field") from None
    options = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is typing.Union and len(options) == 1:      # Optional[X]
        hint = options[0]
    elif typing.get_origin(hint) is typing.Union and int in options:       # an int or "auto"
        hint = int
    if hint == tuple[float, ...]:
        hint = float
    if hint not in (int, float):
        raise ScenarioError(f"--find-boundary {name}: not a numeric field ({meta['unit']}); "
                            f"the search needs a field that holds a number")
    return hint


def probe_result(probe: dict, metric: str) -> str:
    """What a probe gave: its outcome and why for a run that did not complete, else the
    metric's value."""
    if probe["outcome"] != "completed":
        return probe["outcome"] + (f": {probe['reason']}" if probe["reason"] else "")
    if metric == "diverged":
        return "completed"
    held = f"|{metric}|" if metric == "theta_hat_error_kg" else metric    # (metric_value)
    return f"completed, {held} = {probe['metric']:.4g}"


#: the metrics measured after the settling time, and that time (s): ``inspect``'s default
WINDOWED = ("tracking_rms_rad", "tracking_max_rad", "qdot_hat_rms_error_rad_s")
WINDOW_AFTER = 2.0


def find_boundary(sweep: Sweep, field_name: str, lo: float, hi: float, metric: str = "diverged",
                  threshold: float | None = None, workers: int | None = None,
                  tol: float | None = None, on_probe: Callable[[dict], None] | None = None
                  ) -> Boundary:
    """Bracket where ``field_name`` stops meeting ``metric <= threshold`` (or stops completing,
    for ``metric = diverged``), between ``lo`` and ``hi`` where one passes and the other fails
    (either way round: passing at ``hi`` and failing at ``lo`` finds the least value that
    passes).

    Each round probes ``workers`` points spread over the current bracket in parallel (bisection
    for one worker), until the bracket is one apart (integer fields) or below ``tol``. The
    field must hold a number (``boundary_field``; integer fields are probed at integers, from
    integer ends), must not be among the sweep's fields set in every run, the range must be
    finite with ``lo < hi``, ``tol`` (if given) finite and > 0, and both ends must make valid
    scenarios: ``ScenarioError`` otherwise, saying why.
    """
    integer = boundary_field(field_name) is int
    for key in sweep.overrides:
        if _overlap(str(key), field_name):
            raise ScenarioError(f"--set {key}: is the field --find-boundary searches "
                                f"({field_name}), which would override it; give it one way")
    workers = max(1, workers or os.cpu_count() or 1)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ScenarioError(f"--find-boundary {field_name}: the range must be finite with LO < "
                            f"HI, got [{lo:g}, {hi:g}]")
    if tol is not None and not (math.isfinite(tol) and tol > 0):
        raise ScenarioError(f"--tol: must be a finite number > 0, got {tol:g}")
    if integer and not (float(lo).is_integer() and float(hi).is_integer()):
        raise ScenarioError(f"--find-boundary {field_name}: holds an integer, so the range must "
                            f"be integers, got [{lo:g}, {hi:g}]")
    tol = tol if tol is not None else (1 if integer else (hi - lo) * 1e-3)
    if integer:
        tol = max(tol, 1)
        lo, hi = int(lo), int(hi)
    for end in (lo, hi):
        exc = _value_error(sweep.base, sweep.overrides, field_name, end)
        if exc is not None:
            raise ScenarioError(f"--find-boundary {field_name}: the range end {end:g} is invalid "
                                f"({_why(exc, sweep.base, field_name)})")
    base = _build(sweep.base, sweep.overrides)
    duration, compiled = base.duration, _compiled(base)
    if metric in WINDOWED and duration <= WINDOW_AFTER:
        raise ScenarioError(f"--metric {metric}: measured over t >= {WINDOW_AFTER:g} s, which "
                            f"a {duration:g} s run does not reach past; give a longer duration")
    probes: list[dict] = []

    def evaluate(values: list) -> list[bool]:
        jobs = [Job(len(probes) + k, str(sweep.base), sweep.overrides, {field_name: v})
                for k, v in enumerate(values)]
        rows: dict[int, dict] = {}
        run_jobs(jobs, workers, lambda r: rows.__setitem__(r["run"], r), kernels=compiled)
        out = []
        for job in jobs:
            row = rows[job.index]
            value = metric_value(row, metric)
            ok = value <= (threshold if threshold is not None else math.inf) and \
                row.get("outcome") == "completed"
            probes.append({"value": job.axis_values[field_name], "outcome": row["outcome"],
                           "metric": value, "passes": ok, "reason": row.get("reason")})
            if on_probe:
                on_probe(probes[-1])
            out.append(ok)
        return out

    ok_lo, ok_hi = evaluate([lo, hi])
    if ok_lo == ok_hi:
        why = (f"it passes at {field_name} = {lo} and at {hi}" if ok_lo else
               f"it already fails at {field_name} = {lo} ({probe_result(probes[0], metric)}) "
               f"and at {hi} ({probe_result(probes[1], metric)})")
        return Boundary(field_name, metric, threshold, lo if ok_lo else None, None,
                        tuple(probes), False, f"no boundary in [{lo}, {hi}]: {why}")
    while hi - lo > tol:
        if integer:
            inner = sorted(set(np.linspace(lo, hi, workers + 2)[1:-1].round().astype(int))
                           - {lo, hi})
            points = [int(p) for p in inner] or [(lo + hi) // 2]
        else:
            points = [float(p) for p in np.linspace(lo, hi, workers + 2)[1:-1]]
        points = [p for p in points if lo < p < hi]
        if not points:          # the bracket cannot be split any further (adjacent values)
            break
        passes = evaluate(points)
        for p, ok in zip(points, passes):
            if ok == ok_lo:         # on lo's side of the switch
                lo = p
            else:
                hi = p
                break
    passing, failing = (lo, hi) if ok_lo else (hi, lo)
    return Boundary(field_name, metric, threshold, passing, failing, tuple(probes), True)
