"""The closed loop: plant, sensor and controller, one control step at a time, for a batch of
runs at once (``Loop``; a single run, ``run``, is a batch of one; ``lockstep.run_batch`` many).

At control step i (t = i * Delta, from the integer index; i = 0..N, N = duration / Delta):

1. the sensor turns the true q(i) into the measurement y(i);
2. the controller (observer (64)-(65), then law (21)) computes tau(i) from t, y(i) and the
   reference at step i; it forms psi(i), phi(i) for step i + 1;
3. every signal of step i is logged (ground truth goes to the log only);
4. unless i = N, the plant holds tau(i - k) over [t, t + Delta) for ``physics_substeps`` steps
   (k = ``plant.actuation_delay_steps``, 0 by default; zero torque while i < k).

A run stops at the first non-finite or runaway value, or MuJoCo warning, and reports it.
Ctrl-C (SIGINT) stops it between two control steps: the recording is closed (outcome
``interrupted``) and ``RunInterrupted`` is raised.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib.metadata
import json
import math
import signal
import threading
import time as wallclock
import warnings
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from . import __version__, lazy, nominal, reference
from .analysis import lyapunov
from .arm import SingularMatrixError, finite, within
from .controllers import BUILT_IN, built_in, is_oracle, make_controller
from .controllers import kind as controller_kind
from .controllers.drive import OneByOne
from .controllers.interface import closed_form
from .controllers.plugin import ControllerFailure, from_object
from .plant import UNKNOWN, ActuationDelay, MujocoPlant, Plants, captured_warnings
from .recording import CHUNK_STEPS, PER_BODY, SIGNALS, Event, Recorder, step_time, step_times
from .readback import unit_for
from .scenario import MIN_AUTO_SUBSTEPS, Controller, Scenario, check_made_with
from .sensor import PositionSensor


#: controller types given ground truth (marked as oracle baselines everywhere): the
#: registry's oracles (``robobs.controllers``)
ORACLES = tuple(k.name for k in built_in() if k.oracle)


#: indices into SIGNALS of what the loop itself collects each step, in its row's order: the
#: plant's, the sensor's and the torques, then the controller's (``controllers.drive``: its
#: ``signals`` in this order, then a user controller's own). The reference comes from its
#: precomputed arrays, V of (30) from the analysis, truth/theta from the payload's mass.
_ROW = tuple([path for path, _ in SIGNALS].index(path) for path in (
    "truth/q", "truth/qdot", "truth/payload_mass", "sensor/q", "control/tau",
    "control/tau_applied", "observer/qdot_hat", "observer/theta_hat", "control/z1",
    "control/z2"))


class Outcome(enum.Enum):
    COMPLETED = "completed"
    DIVERGED = "diverged"


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) stopped a run between two control steps; no ``Result`` is returned.

    Raised after the recording, if any, was closed: footer written, outcome ``interrupted``,
    left at ``recording`` = ``OUT.rrd.partial`` (the output path only ever holds finished
    runs). A ``KeyboardInterrupt``, so Ctrl-C still stops a caller's loop over runs.
    ``steps`` whole steps were run, the last at ``time`` s (``time`` is None for none).
    """

    def __init__(self, steps: int, time: float | None, recording: Path | None):
        super().__init__(f"interrupted after {steps} steps")
        self.steps, self.time, self.recording = steps, time, recording


class _Interrupts:
    """While entered (in the main thread, if SIGINT has Python's default handler), Ctrl-C sets
    ``requested`` instead of raising, so the loop stops at a step boundary with its signals
    and recording whole. A process that ignores SIGINT keeps ignoring it."""

    def __enter__(self):
        self.requested, self._old = False, None
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.requested = True

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


@dataclass(frozen=True)
class Result:
    """A finished (or diverged) run: every recorded signal as an array, keyed by its path.

    ``result["truth/q"]`` has shape (steps, joints); one-value signals (``truth/payload_mass``,
    ``observer/theta_hat``) have shape (steps, 1). A diverged run holds the steps before the
    failure only.
    """

    scenario: Scenario
    time: np.ndarray                      # s, (steps,)
    signals: dict[str, np.ndarray]
    outcome: Outcome
    diverged_at: float | None = None      # s, time of the first bad value
    reason: str = ""
    events: tuple[Event, ...] = ()
    wall_time: float = 0.0                # s, the loop with its analysis and recording
    recording: Path | None = field(default=None)
    #: diverged because its controller failed: a plug-in's step raised or broke the contract
    #: (``plugin.ControllerFailure``), not the closed loop (a sweep's row is ``error``)
    controller_failed: bool = False

    def __getitem__(self, path: str) -> np.ndarray:
        return self.signals[path]

    def keys(self):
        return self.signals.keys()

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        simulated = self.time[-1] if len(self.time) else 0.0
        return simulated / self.wall_time if self.wall_time > 0 else math.inf


def run(scenario: Scenario, recording: str | Path | None = None, *, plant=None,
        overrides: dict | None = None, controller=None) -> Result:
    """Run ``scenario`` and return its ``Result``; write an ``.rrd`` file if ``recording``.

    ``controller``: an object that meets the plug-in contract (``controllers.plugin``:
    ``step(t, y, ref)``, optionally ``signals()``) to run instead of the scenario's
    controller, as it is (give a fresh one per run: it keeps its state); the run's scenario
    records it as ``controller.type`` ``module:ClassName``.

    The recording is written at ``recording + ".partial"`` and renamed onto ``recording`` when
    the run completes or diverges (see ``recording``). ``overrides``: the ``--set`` fields the
    scenario was made with (``load_scenario(path, overrides)``), recorded as provenance (run
    property ``overrides``, JSON); they are not applied here, and overrides the scenario does
    not hold are refused (ValueError, ``scenario.check_made_with``). Ctrl-C raises
    ``RunInterrupted`` (a ``KeyboardInterrupt``) once the recording is closed.

    ``plant`` replaces the MuJoCo plant (e.g. ``ode_plant.ODEPlant`` for the reference run);
    it must offer what ``plant.MujocoPlant`` does: ``measure()``, ``truth_state()``,
    ``step(tau)``, ``applied(tau)``, ``payload_mass``, ``set_payload_mass(m)`` and
    ``joint_names``; optionally ``limits``, ``collides`` (with ``model`` and ``data``) and
    ``notes``, the joint limits, contacts and start events the run reports (``MujocoPlant``;
    ``notes`` are (text, level) pairs, level "INFO" or "WARN").

    Raises ``ScenarioError`` if the model cannot be used and ``RecordingError`` if the
    recording cannot be written (or another process is writing it); nothing is written then.
    MuJoCo's own warning printout is captured for the run (the plant reports what it means).
    """
    if overrides:
        check_made_with(scenario, overrides)
    with captured_warnings(), _Interrupts() as interrupts:
        return _run(scenario, recording, plant, overrides or {}, interrupts, controller)


def _run(scenario: Scenario, recording, plant, overrides: dict, interrupts,
         controller=None) -> Result:
    plant = MujocoPlant(scenario) if plant is None else plant
    if controller is not None:                       # a user's object, from Python
        scenario = dataclasses.replace(scenario, controller=from_object(
            controller, len(scenario.plant.q0), tuple(plant.joint_names),
            scenario.control_period, scenario.plant.model))
    loop = Loop([scenario], Plants([plant]), alone)  # before the recording: bad input first
    recorder = None
    if recording is not None:
        recorder = Recorder(recording, name=scenario.name, scenario_yaml=scenario.to_yaml(),
                            model_path=scenario.plant.model, joint_names=plant.joint_names,
                            run_info=_run_info(scenario, plant, overrides,
                                               controller is not None),
                            payload_body=scenario.plant.payload_body,
                            unknown_bodies=tuple(getattr(scenario.controller, "unknown_bodies",
                                                         None) or ()),
                            own=loop.controller.layout)
        loop.record(recorder)
    if controller is not None:                       # it runs now: its state will change
        _note_reuse(controller, loop)
    start = wallclock.perf_counter()
    loop.advance(interrupts)
    done, log = loop.done[0], loop.logs[0]
    if loop.stopped:
        last = float(log.time[done - 1]) if done else None
        if recorder:
            recorder.write(log.time, log.buf, done)
            recorder.close({"outcome": "interrupted", "reason": "interrupted (SIGINT) after "
                            + (f"t = {last:.2f} s" if done else "no step")}, finished=False)
        raise RunInterrupted(done, last, recorder.partial if recorder else None)
    outcome, diverged_at, reason = loop.ending(0)
    if recorder:
        recorder.write(log.time, log.buf, done)
        recorder.close({"outcome": outcome.value, "diverged_at": diverged_at,
                        "reason": reason, "controller_failed": loop.controller_failed(0),
                        **getattr(plant, "physics_properties", dict)()})
    wall = wallclock.perf_counter() - start      # the loop, the analysis and the recording
    if interrupts.requested:                     # Ctrl-C after the last step: still honoured
        raise KeyboardInterrupt
    return Result(scenario, log.time[:done], log.signals(done), outcome, diverged_at, reason,
                  tuple(loop.events[0]), wall, Path(recording) if recording is not None else None,
                  loop.controller_failed(0))


#: the objects handed to ``run(controller=...)`` that have run in this process, by identity
#: (a dataclass is unhashable, and equal objects are not the same object), each entry dropped
#: when its object is collected (so that a new object at the same address is new)
_RAN: dict[int, weakref.finalize] = {}


def _note_reuse(controller, loop) -> None:
    """A controller object that runs a second time starts from the state its last run left
    (its observer, its estimates): a warning, and a WARN event at step 0 of the run. An object
    that cannot be weakly referenced (``__slots__`` without ``__weakref__``) is not followed."""
    key = id(controller)
    if key in _RAN and _RAN[key].alive:
        text = (f"this controller object ({type(controller).__name__}) has run before: it "
                f"starts from the state its last run left (give run() a new one per run)")
        loop.event(0, 0, text, "WARN")
        warnings.warn(f"robobs.run: {text}", RuntimeWarning, stacklevel=4)
        return
    try:
        _RAN[key] = weakref.finalize(controller, _RAN.pop, key, None)
    except TypeError:
        return
    _RAN[key].atexit = False


def alone(scenarios, dts, trajectories, steps):
    """The batch controller that drives a single run where its type has one that is faster
    than the run's own (``controllers.Kind.alone``), else None (``OneByOne``)."""
    spec = scenarios[0].controller
    drive = controller_kind(spec.type).alone if spec.type in BUILT_IN else None
    return drive(scenarios, dts, trajectories, steps) if drive else None


#: the loop keeps the rows of this many steps of every run, then moves them into the logs
WINDOW = 10 * CHUNK_STEPS


class NoInterrupts:
    """For a loop that Ctrl-C stops by ``KeyboardInterrupt`` (a batch): never requested."""

    requested = False


class Loop:
    """The closed loop over a batch of runs (a single run is a batch of one), each advanced as
    the module's docstring says. The physics (``plant.Plants`` or one ``plant.BatchPlant``),
    the controllers (``lockstep(scenarios, dts, trajectories, steps)``: a batch controller
    serving every run, ``controller.InLockstep``'s interface, or None: each run's own through
    ``controller.OneByOne``), the sensor chains (per run; a run without
    stages measures q itself), events and checks all hold one lane per run; every run's
    numbers are those of the run alone, since nothing mixes lanes. ``analysis=False`` leaves
    V of (30) out (NaN; a sweep's rows do not read it). ``record``: the recording
    of run 0 (single runs only)."""

    def __init__(self, scenarios: list[Scenario], physics, lockstep=None, analysis: bool = True):
        self.scenarios, self.physics, self.recorder = scenarios, physics, None
        runs = len(scenarios)
        self.dts = [s.control_period for s in scenarios]
        self.steps = [s.steps for s in scenarios]
        joints = {len(s.plant.q0) for s in scenarios}
        if len(joints) != 1:
            raise ValueError("a batch's runs must have the same number of joints")
        self.joints = joints.pop()
        trajectories = [reference.trajectory(s.reference, s.control_period, s.steps)
                        for s in scenarios]
        estimates = {len(truth_theta(s)) for s in scenarios}
        controller = lockstep and lockstep(scenarios, self.dts, trajectories, self.steps)
        if controller is None:
            if len(estimates) != 1:
                raise ValueError("a batch's runs must estimate as many parameters")
            controller = OneByOne([make_controller(s.controller, s.control_period)
                                   for s in scenarios], self.dts, trajectories, self.joints,
                                  estimates.pop())
        self.controller = controller
        self.logs = [Table(s, t, controller.layout, analysis)
                     for s, t in zip(scenarios, trajectories)]
        self.sensors = [PositionSensor(s.sensor, s.seed) for s in scenarios]
        self.delay = ActuationDelay([s.plant.actuation_delay_steps for s in scenarios],
                                    self.joints)
        self.events: list[list[Event]] = [[] for _ in range(runs)]
        self.done, self.failure = [0] * runs, [None] * runs
        self.stopped = False
        self.store, self._first = None, 0     # rows of steps [_first, _first + WINDOW)
        for k, s in enumerate(scenarios):
            self.event(k, 0, f"run started: {s.name}")
            for text, level in getattr(physics.plants[k], "notes", ()):   # what the plant
                self.event(k, 0, text, level)                               # did, and lacks

    def record(self, recorder) -> None:
        """Record run 0 into ``recorder``, the events so far included."""
        self.recorder = recorder
        for e in self.events[0]:
            recorder.event(e.step, e.time, e.text, e.level)

    def event(self, k: int, step: int, text: str, level: str = "INFO") -> None:
        self.events[k].append(Event(step, step_time(step, self.dts[k]), text, level))
        if self.recorder and k == 0:
            self.recorder.event(step, step_time(step, self.dts[k]), text, level)

    def _flush(self, upto: int) -> None:
        """Every run's log up to step ``upto`` (or its end) from the window of rows."""
        if self.store is not None:
            first = self._first
            for k, log in enumerate(self.logs):
                log.fill(self.store[:, :, k], upto if self._active[k] else self.done[k], first)

    def controller_failed(self, k: int) -> bool:
        """Whether run k stopped because its controller failed (``Result.controller_failed``)."""
        return getattr(self.failure[k], "controller", False)

    def ending(self, k: int):
        control = getattr(self.physics.plants[k], "error_control", None)
        missed = control.missed() if control is not None and self.failure[k] is None else None
        if missed:                                      # a completed run's, at its last row
            self.event(k, max(self.done[k] - 1, 0), missed, "WARN")
        return ending(self.failure[k], self.dts[k], lambda *a: self.event(k, *a))

    def advance(self, interrupts) -> None:
        """Every run from step 0 to its end, its divergence or Ctrl-C (``interrupts``)."""
        with np.errstate(all="ignore"):            # stopped runs' lanes may fill with NaN
            self._advance(interrupts)
        self._flush(max(self.steps))

    def _advance(self, interrupts) -> None:
        scenarios, physics, controller = self.scenarios, self.physics, self.controller
        runs, dts, steps, event = len(scenarios), self.dts, self.steps, self.event
        joint_names = [p.joint_names for p in physics.plants]
        pending = [sorted(s.events, key=lambda e: e.time) for s in scenarios]   # by time
        with_events = [k for k in range(runs) if pending[k]]
        staged = [k for k in range(runs) if self.sensors[k].stages]
        bounds = [s.divergence for s in scenarios]
        max_tau = np.array([b.max_torque for b in bounds])
        max_theta = np.array([b.max_theta_hat for b in bounds])
        max_v = np.array([b.max_velocity for b in bounds])[:, None]
        # one comparison per step for all runs; the lanes only when it fails
        min_tau, min_theta, min_v = (float(x.min()) for x in (max_tau, max_theta, max_v))
        payload = np.array([physics.payload_mass(k) for k in range(runs)])
        saturated = np.zeros((self.joints, runs), dtype=bool)
        any_saturated = False
        definite = np.ones(runs, dtype=bool)
        was_definite = definite.tobytes()      # the same as bytes: one comparison per step
        self._active = active = np.ones(runs, dtype=bool)
        live = list(range(runs))                   # runs still going, in order
        ends: dict[int, list[int]] = {}            # step: the runs whose last step it is
        for k, n in enumerate(steps):
            ends.setdefault(n - 1, []).append(k)
        recorder, log0, done, failure = self.recorder, self.logs[0], self.done, self.failure
        limited = physics.limited
        watch = Unmodelled(physics, dts, joint_names) if getattr(physics, "watched", False) \
            else None

        def truth(k: int):                         # ground truth, for an oracle baseline only
            return physics.qdot[k].tolist(), physics.payload_mass(k)

        def stop(k: int, exc: Diverged | None, steps_done: int) -> None:
            failure[k], done[k] = exc, steps_done
            active[k] = False
            live.remove(k)
            if watch is not None:                    # what stopped acting before its hold,
                at = max(0, min(watch.last, steps_done - 1))   # at a step of the run's rows
                for text, level in watch.ended(k):
                    event(k, at, text, level)

        for i in range(max(steps)):
            if interrupts.requested:                 # Ctrl-C: stop before step i
                self.stopped = True
                for k in list(live):
                    stop(k, None, i)
                break
            if watch is not None:                    # unknown to the controller: the state
                for k, text, level in watch.update(i, active):   # step i starts from (q0 may
                    event(k, i, text, level)                      # be at a limit already)
            for k in with_events:                    # unknown to the controller
                dt = dts[k]
                while active[k] and pending[k] and pending[k][0].time <= i * dt + 1e-9 * dt:
                    change = pending[k].pop(0)
                    event(k, i, payload_text(physics.payload_mass(k), change.payload_mass),
                          "WARN")
                    physics.set_payload_mass(k, change.payload_mass)
                    payload[k] = physics.payload_mass(k)
            y = physics.measure().T                  # (joints, runs), a new array
            for k in staged:
                if active[k]:
                    y[:, k] = self.sensors[k].measure(y[:, k].tolist())
            tau = controller.step(i, y, live, active, truth)
            theta_hat = controller.largest
            for k, exc in controller.singular.items():
                stop(k, Diverged(i, step_failure(exc, None, float(theta_hat[k]), bounds[k]),
                                 isinstance(exc, ControllerFailure)), i)
            if not (within(tau, min_tau) and within(theta_hat, min_theta, nan=True)):
                bad = active & ~(np.all(np.abs(tau) <= max_tau, axis=0)
                                 & ~(np.abs(theta_hat) > max_theta))  # a NaN: no estimate
                for k in np.flatnonzero(bad).tolist():
                    stop(k, Diverged(i, step_failure(None, tau[:, k].tolist(),
                                                     float(theta_hat[k]), bounds[k])), i)
            command = self.delay.delayed(i, tau)     # what reaches the plant in period i
            applied = physics.applied(command) if limited else command
            parts = (physics.q.T, physics.qdot.T, payload[None], y, tau, applied,
                     *controller.signals)                                # the _ROW order
            if self.store is None:
                width = sum(len(x) for x in parts)
                self.store = np.full((min(max(steps), WINDOW), width, runs), np.nan)
            np.concatenate(parts, out=self.store[i - self._first])
            if limited and (any_saturated or (applied != command).any()):   # saturation
                # starts or ends: an event
                changed = (applied != command) != saturated
                for k, j in zip(*np.nonzero((changed & active).T)):
                    saturated[j, k] = not saturated[j, k]
                    event(k, i, saturation_text(joint_names[k][j], saturated[j, k],
                                                float(applied[j, k]), float(command[j, k]),
                                                unit_for("Nm", joint_units(physics, k)[j])),
                          "WARN")
                any_saturated = bool(saturated.any())
            now_definite = controller.definite()
            if now_definite.tobytes() != was_definite:        # (bool arrays: one byte each)
                for k in np.flatnonzero(active & (now_definite != definite)).tolist():
                    definite[k] = not definite[k]
                    event(k, i, *definite_text(definite[k], self.store[
                        i - self._first, log0.in_row["observer/theta_hat"], k].tolist()))
                was_definite = definite.tobytes()
            if recorder and active[0] and recorder.due(i + 1):      # its chunks, or live ones
                log0.fill(self.store[:, :, 0], i + 1, self._first)
                recorder.write(log0.time, log0.buf, i + 1)
            for k in ends.get(i, ()):                # a run's last step: no period after it
                if active[k]:
                    stop(k, None, i + 1)
            if not live:
                break
            for k, why in physics.step(live, command):
                stop(k, Diverged(i + 1, why), i + 1)
            q, qdot = physics.q, physics.qdot
            if not (within(qdot, min_v) and finite(q)):
                ids = np.array(live, dtype=np.intp)
                bad = ~(np.all(np.abs(qdot[ids]) <= max_v[ids], axis=1)
                        & np.all(np.isfinite(q[ids]), axis=1))
                for k in ids[bad].tolist():
                    stop(k, Diverged(i + 1, velocity_reason(qdot[k].tolist(),
                                                             float(max_v[k, 0]))), i + 1)
            if i + 1 - self._first == WINDOW:       # the window is full: into the logs
                self._flush(i + 1)
                self._first = i + 1


# -- a run's log, and the loop's messages -----------------------------------------------------

class Table:
    """One run's signals: ``buf[path]`` (steps, width) for each of SIGNALS, then a user
    controller's own (``layout``: (path, width) of each, ``controller/<name>``), each its own
    array so that ``signals`` hands a completed run's out without a copy, and a caller that
    keeps one signal keeps no other. Rows not filled yet hold NaN, and V of (30) if
    ``analysis`` is False."""

    def __init__(self, scenario: Scenario, trajectory, layout=(), analysis: bool = True):
        n, joints = scenario.steps, len(scenario.plant.q0)
        #: per unknown body, its true mass (None: the payload, ``truth/payload_mass``)
        self._truth_theta = truth_theta(scenario)
        widths = [len(self._truth_theta) if path in PER_BODY else width or joints
                  for path, width in SIGNALS] + [width for _, width in layout]
        self.time = step_times(n, scenario.control_period)      # whole ns: t[35] == 0.35
        paths = [path for path, _ in (*SIGNALS, *layout)]
        self.buf = {path: np.full((n, width), np.nan) for path, width in zip(paths, widths)}
        # the loop's row: the _ROW signals, then the user controller's own, side by side
        order = [*_ROW, *range(len(SIGNALS), len(paths))]
        edges = np.cumsum([0] + [widths[k] for k in order]).tolist()
        #: path: where the signal lies in the loop's row
        self.in_row = {paths[k]: slice(a, b) for k, a, b in zip(order, edges[:-1], edges[1:])}
        self._reference = tuple(zip(("reference/q", "reference/qdot", "reference/qddot"),
                                    trajectory))
        self._spec = spec = scenario.controller if analysis else None   # None: V is NaN
        model = getattr(spec, "model", None)       # the controller's MuJoCo model, or eq. (38)
        self._arm = None if not isinstance(spec, Controller) else \
            nominal.shared(model, (spec.payload_body,)) if model is not None else \
            closed_form(spec)                                     # V of (30) needs it
        self.done = 0

    def fill(self, rows, upto: int, first: int = 0) -> None:
        """Rows [filled so far, upto): the loop's ``rows`` (per step the _ROW signals, from
        step ``first`` on), the reference from its precomputed arrays, and V of (30) from
        ground truth."""
        lo = self.done
        if upto <= lo:
            return
        block = rows[lo - first:upto - first]
        for path, where in self.in_row.items():
            self.buf[path][lo:upto] = block[:, where]
        for path, values in self._reference:
            self.buf[path][lo:upto] = values[lo:upto]
        for k, mass in enumerate(self._truth_theta):
            self.buf["truth/theta"][lo:upto, k] = \
                self.buf["truth/payload_mass"][lo:upto, 0] if mass is None else mass
        self.buf["analysis/lyapunov"][lo:upto, 0] = lyapunov(self._spec, self._arm, self.buf,
                                                             lo, upto)
        self.done = upto

    def signals(self, upto: int) -> dict[str, np.ndarray]:
        """Rows [0, upto) of every signal: the arrays themselves when they are full (the loop
        writes no more), copies of the rows when the run stopped early (the rest is freed)."""
        return {path: values if upto == len(values) else values[:upto].copy()
                for path, values in self.buf.items()}


def truth_theta(scenario: Scenario) -> list[float | None]:
    """The true mass (kg) of each unknown body (``controller.unknown_bodies``): the plant
    MJCF's; None for the plant's payload, whose mass is ``plant.payload_mass`` and the events.
    Controllers without unknown bodies estimate the payload alone: [None]."""
    from .plant import compiled_mjcf

    spec, plant = scenario.controller, scenario.plant
    bodies = getattr(spec, "unknown_bodies", None) if getattr(spec, "model", None) else None
    if not bodies or tuple(bodies) == (plant.payload_body,):
        return [None]
    m = compiled_mjcf(plant.model, "plant.model")
    return [None if b == plant.payload_body else float(m.body(b).mass[0]) for b in bodies]


class Diverged(Exception):
    """Why and at which step a run stopped; ``controller``: its controller failed
    (``plugin.ControllerFailure``), not the closed loop."""

    def __init__(self, step: int, reason: str, controller: bool = False):
        super().__init__(reason)
        self.step, self.reason, self.controller = step, reason, controller


def ending(failure: Diverged | None, dt: float, event) -> tuple[Outcome, float | None, str]:
    """(outcome, diverged_at, reason); a divergence is logged as the last event (an event has
    its time already: the text does not repeat it)."""
    if failure is None:
        return Outcome.COMPLETED, None, ""
    diverged_at = step_time(failure.step, dt)
    event(failure.step, f"diverged: {failure.reason}", "ERROR")
    return Outcome.DIVERGED, diverged_at, failure.reason


def payload_text(old: float, new: float) -> str:
    return f"payload {old:g} -> {new:g} kg"


def joint_units(physics, k: int | None = None) -> tuple[str, ...]:
    """Each joint's unit, rad (a hinge) or m (a slide), of ``physics`` (a plant, or run k of a
    batch's ``Plants``): ``MujocoPlant.joint_units``; rad for a plant without them."""
    plant = physics if k is None else physics.plants[k]
    return getattr(plant, "joint_units", ("rad",) * len(plant.joint_names))


def saturation_text(joint: str, saturated: bool, applied: float, tau: float,
                    unit: str = "Nm") -> str:
    """``unit``: Nm, or N for a slide joint's force."""
    return (f"{joint} torque saturated at {applied:.4g} {unit} (commanded {tau:.4g})"
            if saturated else f"{joint} torque back within its limit")


#: seconds a joint limit or contacts must stay off before the event that says they are: a
#: bouncing contact or a chattering limit is one episode, not an event per control period
UNMODELLED_HOLD = 0.1
#: how the events of ``Unmodelled`` start and end (``episode_end`` reads them back)
AT_LIMIT, OFF_LIMIT = " at its range limit ", " off its range limit since t = "
CONTACTS_ON, CONTACTS_OFF = "contacts act on the arm", "no contact acts on the arm since t = "


class Unmodelled:
    """The events of what acts in the plant but not in the controller's model: a joint's
    range limit or contacts (``Plants.acting``) start to act (WARN, at once), and stop (INFO,
    once they have stayed off for ``UNMODELLED_HOLD`` s, or the run ends, naming when they
    stopped)."""

    def __init__(self, physics, dts, joint_names):
        self.physics, self.dts, self.names = physics, dts, joint_names
        runs, joints = len(dts), len(joint_names[0])
        self._hold = np.array([max(1, round(UNMODELLED_HOLD / dt)) for dt in dts])
        self._on = np.zeros((joints + 1, runs), dtype=bool)       # reported as acting
        self._seen = np.zeros((joints + 1, runs), dtype=np.int64)  # the last step it acted
        self._any_on = False
        #: the last step ``update`` looked at (every run going then)
        self.last = 0

    def update(self, step: int, active: np.ndarray) -> list[tuple[int, str, str]]:
        """The events at ``step`` (the state after the period before it), (run, text, level)."""
        self.last = step
        now = self.physics.acting()
        if now is None:                                 # nothing acts
            if not self._any_on:
                return []
            now = np.zeros_like(self._on)
        self._seen[now] = step
        starts = now & ~self._on & active
        ends = ~now & self._on & active & (step - self._seen >= self._hold)
        if not (starts.any() or ends.any()):
            return []
        out = []
        for j, k in zip(*np.nonzero(starts | ends)):
            out.append((int(k), *self._toggle(int(k), int(j))))
        return out

    def ended(self, k: int) -> list[tuple[str, str]]:
        """Run k stops: the end events of what stopped acting within its hold before."""
        off = self._on[:, k] & (self._seen[:, k] < self.last)
        return [self._toggle(k, int(j)) for j in np.flatnonzero(off)]

    def _toggle(self, k: int, j: int) -> tuple[str, str]:
        self._on[j, k] = on = not self._on[j, k]
        self._any_on = bool(self._on.any())
        joints, physics = self.names[k], self.physics
        since = f"{step_time(int(self._seen[j, k]) + 1, self.dts[k]):.10g} s"
        if j == len(joints):
            if not on:
                return f"{CONTACTS_OFF}{since}", "INFO"
            pairs = physics.colliding(k)              # at the state the event reports
            which = f": {', '.join(pairs)}" if pairs else ""
            return f"{CONTACTS_ON} (the MJCF's geoms collide{which}), {UNKNOWN}", "WARN"
        if not on:
            return f"{joints[j]}{OFF_LIMIT}{since}", "INFO"
        unit = joint_units(physics, k)[j]
        return (f"{joints[j]}{AT_LIMIT}{physics.limit(k, j):.6g} {unit} (q = "
                f"{float(physics.measure()[k, j]):.6g} {unit}), {UNKNOWN}", "WARN")


def episode_kind(event) -> str | None:
    """Which episode a warning starts: "definite" (M_hat(q) is not positive definite),
    "limit" (a joint at its range limit), "contact" (contacts on the arm); None for any other
    event."""
    if event.level != "WARN":
        return None
    if event.text.startswith(NOT_DEFINITE):
        return "definite"
    if AT_LIMIT in event.text:
        return "limit"
    return "contact" if event.text.startswith(CONTACTS_ON) else None


def episode_end(events, k: int):
    """For a warning that starts an episode, events[k] (``episode_kind``): the time it ends,
    s, or None if it lasts to the end of the run; False for any other event."""
    kind, text = episode_kind(events[k]), events[k].text
    if kind is None:
        return False
    if kind == "definite":
        again = next((e for e in events[k + 1:] if e.text == DEFINITE_AGAIN), None)
        return again.time if again else None
    end = text.split(AT_LIMIT)[0] + OFF_LIMIT if kind == "limit" else CONTACTS_OFF
    off = next((e for e in events[k + 1:] if e.text.startswith(end)), None)
    return float(off.text[len(end):-2]) if off else None


#: the start of the warning event when M_hat(q) stops being positive definite, and the text
#: of the event when it is again (``definite_text``)
NOT_DEFINITE, DEFINITE_AGAIN = "M_hat(q) is not positive definite", \
    "M_hat(q) is positive definite again"


def definite_text(definite: bool, theta_hat: list[float]) -> tuple[str, str]:
    """(text, level) of the event when M_hat(q) turns positive definite or stops being so;
    ``theta_hat``: the estimate then, one mass per unknown body."""
    if definite:
        return DEFINITE_AGAIN, "INFO"
    value = f"{theta_hat[0]:.4g}" if len(theta_hat) == 1 else \
        "[" + ", ".join(f"{x:.4g}" for x in theta_hat) + "]"
    return f"{NOT_DEFINITE} (theta_hat = {value} kg)", "WARN"


def step_failure(singular: SingularMatrixError | ControllerFailure | None, tau,
                 theta_hat: float, bounds) -> str:
    """Why a control step stops the run, in the order the loop checks: a user controller's
    failure (its message), a numerically singular M_hat (reported as the estimate's
    divergence when theta_hat is beyond its bound, which makes M_hat so), then the torque,
    then theta_hat (``bounds``: ``scenario.divergence``)."""
    if isinstance(singular, ControllerFailure):
        return str(singular)
    if singular is not None and abs(theta_hat) <= bounds.max_theta_hat:
        return singular_reason(singular)
    if singular is None and not all(abs(t) <= bounds.max_torque for t in tau):
        return torque_reason(tau, bounds.max_torque)
    return theta_reason(theta_hat, bounds.max_theta_hat)


def singular_reason(exc: SingularMatrixError) -> str:
    return f"M_hat(q) is numerically singular ({exc})"


def torque_reason(tau, max_tau: float) -> str:
    return f"torque {_fmt(tau)} Nm {_which(tau, 'divergence.max_torque', max_tau)}"


def theta_reason(theta_hat: float, max_theta: float) -> str:
    return (f"theta_hat {theta_hat:.6g} kg "
            f"{_which([theta_hat], 'divergence.max_theta_hat', max_theta)}")


def velocity_reason(qdot, max_v: float) -> str:
    """Why the state stops the run: a velocity not finite or beyond the bound, else (the loop
    checks q too) joint angles that are not finite."""
    if all(math.isfinite(v) and abs(v) <= max_v for v in qdot):
        return f"the joint angles are not finite (joint velocity {_fmt(qdot)} rad/s)"
    return f"joint velocity {_fmt(qdot)} rad/s {_which(qdot, 'divergence.max_velocity', max_v)}"


def _which(values, bound: str, limit: float) -> str:
    """Which of the two stops happened: a value that is not finite, or one beyond its bound."""
    if not all(math.isfinite(v) for v in values):
        return "is not finite"
    return f"is beyond {bound} = {limit:g}"


def _version(package: str) -> str:
    """An installed package's version, without importing it."""
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _run_info(scenario: Scenario, plant, overrides: dict | None = None,
              controller_object: bool = False) -> dict:
    auto = scenario.physics_substeps == "auto"
    return {"robobs_version": __version__, "mujoco_version": mujoco.__version__,
            "rerun_version": lazy.rerun.__version__, "numpy_version": np.__version__,
            "numba_version": _version("numba"), "seed": scenario.seed,
            "integrator": getattr(plant, "integrator", type(plant).__name__),
            "control_period": scenario.control_period,
            "physics_timestep": scenario.physics_timestep,
            # one type per property whatever the run (Rerun drops a property whose type
            # changes within a process): the substeps it starts with, and whether it chooses
            "physics_substeps": auto and MIN_AUTO_SUBSTEPS or scenario.physics_substeps,
            "physics_error_control": "auto" if auto else "off",
            **({"physics_tolerance": scenario.plant.tolerance} if auto else {}),
            "controller": scenario.controller.type,
            "oracle": is_oracle(scenario.controller.type),
            # the controller was an object handed to run(controller=...), not built from the
            # scenario's settings: ``robobs show`` says so
            "controller_object": controller_object,
            "overrides": json.dumps(overrides or {}, default=str),
            # the plant's joints in its order (the columns of truth/q), as the events name them
            "joint_names": json.dumps(list(plant.joint_names)),
            # each joint's unit: rad for a hinge, m for a slide (torques Nm, forces N)
            "joint_units": json.dumps(list(joint_units(plant)))}


def _fmt(x: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.ravel(x)) + "]"
