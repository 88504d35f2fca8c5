"""The closed loop: plant, sensor and controller, one control step at a time.

At control step i (t = i * Delta, from the integer index; i = 0..N, N = duration / Delta):

1. the sensor turns the true q(i) into the measurement y(i);
2. the controller (observer (64)-(65), then law (21)) computes tau(i) from t, y(i) and the
   reference at step i; it forms psi(i), phi(i) for step i + 1;
3. every signal of step i is logged (ground truth goes to the log only);
4. unless i = N, the plant holds tau(i) over [t, t + Delta) for ``physics_substeps`` steps.

A run stops at the first non-finite or runaway value, or MuJoCo warning, and reports it.
Ctrl-C (SIGINT) stops it between two control steps: the recording is closed (outcome
``interrupted``) and ``RunInterrupted`` is raised.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import signal
import threading
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import rerun

from . import __version__, reference
from .analysis import lyapunov
from .arm import SingularMatrixError, TwoLinkArm
from .controller import ReferenceSample, make_controller
from .nominal import NominalModel
from .plant import MujocoPlant, PlantError, captured_warnings
from .recording import CHUNK_STEPS, PER_BODY, SIGNALS, Recorder, step_time, step_times
from .scenario import MIN_AUTO_SUBSTEPS, Scenario
from .sensor import PositionSensor


#: controller types given ground truth (marked as oracle baselines everywhere)
ORACLES = ("computed_torque_true_velocity",)


#: indices into SIGNALS of what the loop itself collects each step, in its tuple's order (the
#: reference comes from its precomputed arrays, V of (30) from the analysis)
_ROW = tuple(k for k, (path, _) in enumerate(SIGNALS)
             if not path.startswith("reference/")
             and path not in ("analysis/lyapunov", "truth/theta"))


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
class Event:
    step: int
    time: float   # s
    text: str
    level: str = "INFO"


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
        overrides: dict | None = None) -> Result:
    """Run ``scenario`` and return its ``Result``; write an ``.rrd`` file if ``recording``.

    The recording is written at ``recording + ".partial"`` and renamed onto ``recording`` when
    the run completes or diverges (see ``recording``). ``overrides``: the ``--set`` fields the
    scenario was made with, recorded as provenance (run property ``overrides``, JSON). Ctrl-C
    raises ``RunInterrupted`` (a ``KeyboardInterrupt``) once the recording is closed.

    ``plant`` replaces the MuJoCo plant (e.g. ``ode_plant.ODEPlant`` for the reference run);
    it must offer what ``plant.MujocoPlant`` does: ``measure()``, ``truth_state()``,
    ``step(tau)``, ``applied(tau)``, ``payload_mass``, ``set_payload_mass(m)`` and
    ``joint_names``.

    Raises ``ScenarioError`` if the model cannot be used and ``RecordingError`` if the
    recording cannot be written (or another process is writing it); nothing is written then.
    MuJoCo's own warning printout is captured for the run (the plant reports what it means).
    """
    with captured_warnings(), _Interrupts() as interrupts:
        return _run(scenario, recording, plant, overrides or {}, interrupts)


def _run(scenario: Scenario, recording, plant, overrides: dict, interrupts) -> Result:
    dt, n = scenario.control_period, scenario.steps
    plant = MujocoPlant(scenario) if plant is None else plant
    sensor = PositionSensor(scenario.sensor, scenario.seed)
    controller = make_controller(scenario.controller, dt)
    qd, qdot_d, qddot_d = trajectory = reference.trajectory(scenario.reference, dt, n)
    log = Table(scenario, trajectory)
    recorder = None
    if recording is not None:
        recorder = Recorder(recording, name=scenario.name, scenario_yaml=scenario.to_yaml(),
                            model_path=scenario.plant.model, joint_names=plant.joint_names,
                            run_info=_run_info(scenario, plant, overrides),
                            payload_body=scenario.plant.payload_body,
                            unknown_bodies=tuple(getattr(scenario.controller, "unknown_bodies",
                                                         None) or ()))
    events: list[Event] = []

    def event(step: int, text: str, level: str = "INFO") -> None:
        events.append(Event(step, step_time(step, dt), text, level))
        if recorder:
            recorder.event(step, step_time(step, dt), text, level)

    event(0, f"run started: {scenario.name}")
    for text in getattr(plant, "notes", ()):        # what the plant did to its model
        event(0, text)
    refs = list(map(ReferenceSample, *(map(tuple, x.tolist()) for x in trajectory)))
    bounds = scenario.divergence
    max_tau, max_theta, max_v = bounds.max_torque, bounds.max_theta_hat, bounds.max_velocity
    pending = sorted(scenario.events, key=lambda e: e.time)   # payload changes, by time
    saturated = [False] * len(plant.joint_names)
    oracle = bool(getattr(controller, "oracle", False))
    rows: list[tuple] = []        # per step, the signals the loop itself collects (_ROW order)
    definite, done, failure, stopped = True, 0, None, False
    q, qdot = plant.truth_state()                    # ground truth: to the log only ...
    start = wallclock.perf_counter()
    try:
        for i in range(n):
            if interrupts.requested:                 # Ctrl-C: stop before step i
                stopped = True
                break
            while pending and pending[0].time <= i * dt + 1e-9 * dt:   # unknown to the controller
                change = pending.pop(0)
                event(i, payload_text(plant.payload_mass, change.payload_mass), "WARN")
                plant.set_payload_mass(change.payload_mass)
            y = sensor.measure(plant.measure())
            ref = refs[i]
            if oracle:                                   # ... and to a marked oracle baseline
                controller.observe_truth(qdot, plant.payload_mass)
            try:
                tau = controller.step(i * dt, y, ref)
            except SingularMatrixError as exc:
                theta_hat = max(controller.signals()["observer/theta_hat"], key=abs)
                raise Diverged(i, step_failure(exc, None, theta_hat, bounds)) from None
            sig = controller.signals()
            theta_hat = max(sig["observer/theta_hat"], key=abs)    # the largest estimate
            if not all(abs(t) <= max_tau for t in tau) or \
                    abs(theta_hat) > max_theta:   # a NaN theta_hat: a controller without one
                raise Diverged(i, step_failure(None, tau, theta_hat, bounds))
            applied = plant.applied(tau)
            rows.append((*q, *qdot, plant.payload_mass, *y, *sig["observer/qdot_hat"],
                         *sig["observer/theta_hat"],
                         *tau, *applied, *sig["control/z1"], *sig["control/z2"]))   # _ROW order
            if applied != tau or any(saturated):       # saturation starts or ends: an event
                for j, name in enumerate(plant.joint_names):
                    if (applied[j] != tau[j]) != saturated[j]:
                        saturated[j] = not saturated[j]
                        event(i, saturation_text(name, saturated[j], applied[j], tau[j]), "WARN")
            done = i + 1
            if controller.inertia_definite() != definite:
                definite = not definite
                event(i, *definite_text(definite, theta_hat))
            if recorder and recorder.due(done):     # paces a realtime run (recording.Live)
                log.fill(rows, done)
                recorder.write(log.time, log.buf, done)
            if i == n - 1:
                break
            try:
                plant.step(tau)
            except PlantError as exc:
                raise Diverged(i + 1, str(exc)) from None
            q, qdot = plant.truth_state()
            if not (all(abs(v) <= max_v for v in qdot) and all(map(math.isfinite, q))):
                raise Diverged(i + 1, velocity_reason(qdot, max_v))
    except Diverged as exc:
        failure = exc
    log.fill(rows, done)
    if stopped:
        last = float(log.time[done - 1]) if done else None
        if recorder:
            recorder.write(log.time, log.buf, done)
            recorder.close({"outcome": "interrupted", "reason": "interrupted (SIGINT) after "
                            + (f"t = {last:.2f} s" if done else "no step")}, finished=False)
        raise RunInterrupted(done, last, recorder.partial if recorder else None)
    outcome, diverged_at, reason = ending(failure, dt, event)
    if recorder:
        recorder.write(log.time, log.buf, done)
        recorder.close({"outcome": outcome.value, "diverged_at": diverged_at,
                        "reason": reason, **getattr(plant, "physics_properties", dict)()})
    wall = wallclock.perf_counter() - start      # the loop, the analysis and the recording
    if interrupts.requested:                     # Ctrl-C after the last step: still honoured
        raise KeyboardInterrupt
    return Result(scenario, log.time[:done], log.signals(done), outcome, diverged_at, reason,
                  tuple(events), wall, Path(recording) if recording is not None else None)


# -- what the loop and its lockstep twin (``lockstep``) share -------------------------------

class Table:
    """One run's signals, a row per step with every signal of SIGNALS side by side;
    ``buf[path]`` are its columns. Rows not filled yet hold NaN."""

    def __init__(self, scenario: Scenario, trajectory):
        n, joints = scenario.steps, len(scenario.plant.q0)
        #: per unknown body, its true mass (None: the payload, ``truth/payload_mass``)
        self._truth_theta = truth_theta(scenario)
        widths = [len(self._truth_theta) if path in PER_BODY else width or joints
                  for path, width in SIGNALS]
        edges = np.cumsum([0] + widths)
        self.time = step_times(n, scenario.control_period)      # whole ns: t[35] == 0.35
        self.table = np.full((n, sum(widths)), np.nan)
        self.buf = {path: self.table[:, a:b]
                    for (path, _), a, b in zip(SIGNALS, edges[:-1], edges[1:])}
        self._row_cols = np.concatenate([np.arange(edges[k], edges[k + 1]) for k in _ROW])
        self._reference = tuple(zip(("reference/q", "reference/qdot", "reference/qddot"),
                                    trajectory))
        self._spec = spec = scenario.controller
        model = getattr(spec, "model", None)       # the controller's MuJoCo model, or eq. (38)
        self._arm = NominalModel(model, (spec.payload_body,)) if model is not None else \
            TwoLinkArm(**dataclasses.asdict(spec.known))
        self.done = 0

    def fill(self, rows, upto: int) -> None:
        """Rows [filled so far, upto): the loop's ``rows`` (per step the _ROW signals), the
        reference from its precomputed arrays, and V of (30) from ground truth."""
        lo = self.done
        if upto <= lo:
            return
        self.table[lo:upto, self._row_cols] = rows[lo:upto]
        for path, values in self._reference:
            self.buf[path][lo:upto] = values[lo:upto]
        for k, mass in enumerate(self._truth_theta):
            self.buf["truth/theta"][lo:upto, k] = \
                self.buf["truth/payload_mass"][lo:upto, 0] if mass is None else mass
        self.buf["analysis/lyapunov"][lo:upto, 0] = lyapunov(self._spec, self._arm, self.buf,
                                                             lo, upto)
        self.done = upto

    def signals(self, upto: int) -> dict[str, np.ndarray]:
        return {path: np.ascontiguousarray(values[:upto]) for path, values in self.buf.items()}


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
    def __init__(self, step: int, reason: str):
        super().__init__(reason)
        self.step, self.reason = step, reason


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


def saturation_text(joint: str, saturated: bool, applied: float, tau: float) -> str:
    return (f"{joint} torque saturated at {applied:.4g} Nm (commanded {tau:.4g})" if saturated
            else f"{joint} torque back within its limit")


def definite_text(definite: bool, theta_hat: float) -> tuple[str, str]:
    """(text, level) of the event when M_hat(q) turns positive definite or stops being so."""
    if definite:
        return "M_hat(q) is positive definite again", "INFO"
    return f"M_hat(q) is not positive definite (theta_hat = {theta_hat:.4g} kg)", "WARN"


def step_failure(singular: SingularMatrixError | None, tau, theta_hat: float,
                 bounds) -> str:
    """Why a control step stops the run, in the order the loop checks: a numerically singular
    M_hat (reported as the estimate's divergence when theta_hat is beyond its bound, which
    makes M_hat so), then the torque, then theta_hat (``bounds``: ``scenario.divergence``)."""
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


def _run_info(scenario: Scenario, plant, overrides: dict | None = None) -> dict:
    auto = scenario.physics_substeps == "auto"
    return {"robobs_version": __version__, "mujoco_version": mujoco.__version__,
            "rerun_version": rerun.__version__, "seed": scenario.seed,
            "integrator": getattr(plant, "integrator", type(plant).__name__),
            "control_period": scenario.control_period,
            "physics_timestep": scenario.physics_timestep,
            # one type per property whatever the run (Rerun drops a property whose type
            # changes within a process): the substeps it starts with, and whether it chooses
            "physics_substeps": auto and MIN_AUTO_SUBSTEPS or scenario.physics_substeps,
            "physics_error_control": "auto" if auto else "off",
            **({"physics_tolerance": scenario.plant.tolerance} if auto else {}),
            "controller": scenario.controller.type,
            "oracle": scenario.controller.type in ORACLES,
            "overrides": json.dumps(overrides or {}, default=str)}


def _fmt(x: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.ravel(x)) + "]"
