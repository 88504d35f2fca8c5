"""Lockstep: a batch of runs of the paper's controller advanced together, step by step.

The runs of a sweep do the same arithmetic on different numbers. ``run_batch`` gives every run
its own plant (MuJoCo) and measurement chain, as ``runner.run`` does, but advances the
observer (64)-(65) and the law (21) of all of them at once: ``ObserverBackstepping.step``
itself, on numpy arrays that hold one value per run. Numpy's float64 arithmetic is IEEE
arithmetic, as Python's floats are, the formulas are evaluated in the same order, and the sines
and cosines come from the same ``math`` functions, so every run's numbers equal
``runner.run``'s bit for bit (tested). Python's cost per control step is then paid once per
batch instead of once per run.

The loop below is ``runner._run`` with the controller's half over arrays; it shares the
runner's log table and messages. It serves the observer-backstepping controller without a
recording (what sweeps run); anything else goes through ``runner.run``.
"""

from __future__ import annotations

import math
import time as wallclock

import numpy as np

from . import reference
from .arm import SINGULAR_RCOND, SingularMatrixError, Trig, TwoLinkArm
from .backstepping import BacksteppingGains, BacksteppingLaw
from .controller import ObserverBackstepping, ReferenceSample
from .observer import AdaptiveObserver
from .plant import MujocoPlant, PlantError, captured_warnings
from .recording import step_time
from .runner import (Diverged, Event, Result, Table, definite_text, ending, payload_text,
                     saturation_text, step_failure, velocity_reason)
from .scenario import Controller, Scenario
from .sensor import PositionSensor

#: below this many runs a batch costs more than the runs one by one (numpy's fixed cost per
#: operation against Python's per float)
MIN_BATCH = 16
#: a batch holds every signal of all its runs at once, and runs until its longest run ends:
#: at most this many runs x steps of the longest (about 80 MB; 64 runs of the 20 s paper run)
MAX_RUN_STEPS = 64 * 2001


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
    """Whether ``run_batch`` can run ``scenario``: the observer-backstepping controller with
    the closed form of (38) (``known``), on a two-joint arm."""
    return (isinstance(scenario.controller, Controller) and scenario.controller.known is not None
            and scenario.controller.model is None and len(scenario.plant.q0) == 2)


def _column(values) -> np.ndarray:
    return np.array([float(v) for v in values])


def _clip(x, lo, hi):
    """Python's ``min(max(x, lo), hi)`` element by element, signed zeros and NaN included
    (``np.maximum`` and ``np.minimum`` differ from it on both)."""
    x = np.where(lo > x, lo, x)
    return np.where(hi < x, hi, x)


class _Observer(AdaptiveObserver):
    """``AdaptiveObserver`` with one value per run in every number; ``update`` and
    ``remember`` are inherited. The branches of (65)'s robust options become masks, and a
    singular M_hat(y) marks its run instead of raising."""

    def __init__(self, arm: TwoLinkArm, specs, dts):
        self.arm, self.dt = arm, _column(dts)
        self.Gamma = _column(s.Gamma for s in specs)
        self.K1, self.K2 = (_column(s.K[j] for s in specs) for j in range(2))
        self.v1, self.v2 = (_column(s.qdot_hat0[j] for s in specs) for j in range(2))
        self.theta_hat0 = _column(s.theta_hat0 for s in specs)
        self.theta_hat = self.theta_hat0.copy()
        bounds = [s.adaptation.theta_bounds for s in specs]
        self.bounded = np.array([b is not None for b in bounds])
        self.lo, self.hi = (_column(b[j] if b is not None else 0.0 for b in bounds)
                            for j in range(2))
        self.sigma = _column(s.adaptation.sigma for s in specs)
        self.dead_zone = _column(s.adaptation.dead_zone for s in specs)
        self._y = None
        zero = np.zeros(len(specs))
        self._psi = self._phi = (zero, zero)
        self.singular = np.zeros(len(specs), dtype=bool)
        self.det = self.scale = zero

    def _adapted(self, e1, e2):
        """``AdaptiveObserver._adapted`` with its branches as masks, expression for expression."""
        phi1, phi2 = self._phi
        theta = self.theta_hat
        step = theta + self.Gamma * (phi1 * e1 + phi2 * e2)                                # (65)
        if self.dead_zone.any():           # (a zero dead zone never holds back an update)
            step = np.where((np.abs(e1) < self.dead_zone) & (np.abs(e2) < self.dead_zone),
                            theta, step)
        theta = step
        if self.sigma.any():
            theta = np.where(self.sigma != 0,
                             theta - self.dt * self.sigma * (self.theta_hat - self.theta_hat0),
                             theta)
        if self.bounded.any():
            theta = np.where(self.bounded, _clip(theta, self.lo, self.hi), theta)
        return theta

    def _solve(self, a, b, d, r1, r2):
        """``arm.solve2`` over the batch: a singular M_hat(y) marks its run instead of raising."""
        det = a * d - b * b
        scale = a * a + 2.0 * b * b + d * d
        self.singular = ~(np.abs(det) > SINGULAR_RCOND * scale)
        self.det, self.scale = det, scale
        return (d * r1 - b * r2) / det, (a * r2 - b * r1) / det


class _Law(BacksteppingLaw):
    """``BacksteppingLaw`` with one gain per run."""

    def __init__(self, arm: TwoLinkArm, gains: list[BacksteppingGains]):
        self.arm, self.gains = arm, gains
        self._a = tuple(_column(g.C1[j] + g.D1[j] for g in gains) for j in range(2))
        self._b = tuple(_column(g.C2[j] + g.D2[j] for g in gains) for j in range(2))


class BatchObserverBackstepping(ObserverBackstepping):
    """``ObserverBackstepping`` over a batch: ``step`` is inherited, every number an array.

    These classes set, in their own ``__init__``, every attribute their parents' set (as
    arrays): an attribute added there must be added here too (the lockstep tests fail
    otherwise)."""

    def __init__(self, specs: list[Controller], dts: list[float]):
        self.arm = TwoLinkArm(*(_column(getattr(s.known, f) for s in specs)
                                for f in ("m1", "l1", "l2", "g")))
        self.gains = [BacksteppingGains.from_design(s.C1, s.C2, s.d, s.K) for s in specs]
        self.law = _Law(self.arm, self.gains)
        self.observer = _Observer(self.arm, specs, dts)
        self.z1 = self.z2 = (0.0, 0.0)
        self._mass = (1.0, 0.0, 1.0)

    @staticmethod
    def _trig(y1, y2) -> Trig:
        """``Trig.of`` per run, with the same ``math`` functions."""
        return Trig(*(np.array(list(map(f, x.tolist())))
                      for f, x in ((math.cos, y1), (math.cos, y2), (math.sin, y2),
                                   (math.cos, y1 + y2))))

    def inertia_definite(self) -> np.ndarray:
        m11, m12, m22 = self._mass
        return (m11 > 0) & (m11 * m22 - m12 * m12 > 0)


def run_batch(scenarios: list[Scenario]) -> list[Result]:
    """Run every scenario (each ``batchable``) in lockstep; their results, in order, equal
    ``runner.run``'s. ``wall_time`` is each run's share of the batch."""
    with captured_warnings():
        return _run_batch(list(scenarios))


def _run_batch(scenarios: list[Scenario]) -> list[Result]:
    runs = range(len(scenarios))
    dts = [s.control_period for s in scenarios]
    steps = [s.steps for s in scenarios]
    plants = [MujocoPlant(s) for s in scenarios]
    sensors = [PositionSensor(s.sensor, s.seed) for s in scenarios]
    controller = BatchObserverBackstepping([s.controller for s in scenarios], dts)
    trajectories = [reference.trajectory(s.reference, s.control_period, s.steps)
                    for s in scenarios]
    logs = [Table(s, t) for s, t in zip(scenarios, trajectories)]
    ref = np.zeros((3, 2, max(steps), len(scenarios)))   # q_d, qdot_d, qddot_d; joint; step; run
    for k, t in enumerate(trajectories):
        ref[:, :, :steps[k], k] = np.stack(t).transpose(0, 2, 1)
    events: list[list[Event]] = [[] for _ in runs]

    def event(k: int, step: int, text: str, level: str = "INFO") -> None:
        events[k].append(Event(step, step_time(step, dts[k]), text, level))

    for k, s in enumerate(scenarios):
        event(k, 0, f"run started: {s.name}")
        for text in plants[k].notes:
            event(k, 0, text)
    pending = [sorted(s.events, key=lambda e: e.time) for s in scenarios]
    max_tau = _column(s.divergence.max_torque for s in scenarios)
    max_theta = _column(s.divergence.max_theta_hat for s in scenarios)
    max_v = [s.divergence.max_velocity for s in scenarios]
    limit = [_column(p.torque_limit[j] if p.torque_limit else math.inf for p in plants)
             for j in range(2)]
    store = None          # per step, the signals the loop collects (a row each), for every run
    state = [p.truth_state() for p in plants]                     # ground truth: to the log
    q1, q2, v1, v2 = ([st[a][j] for st in state] for a in (0, 1) for j in (0, 1))
    y1, y2 = [0.0] * len(scenarios), [0.0] * len(scenarios)
    payload = [p.payload_mass for p in plants]
    saturated = np.zeros((2, len(scenarios)), dtype=bool)
    definite = np.ones(len(scenarios), dtype=bool)
    done, failure = [0] * len(scenarios), [None] * len(scenarios)
    live = list(runs)                              # runs still going, in order
    active = np.ones(len(scenarios), dtype=bool)

    def stop(k: int, exc: Diverged | None) -> None:
        failure[k] = exc
        live.remove(k)
        active[k] = False

    def measure(k: int, i: int) -> None:
        """Payload changes due at step i, then the measurement y(i) of run k."""
        plant, dt = plants[k], dts[k]
        while pending[k] and pending[k][0].time <= i * dt + 1e-9 * dt:
            change = pending[k].pop(0)
            event(k, i, payload_text(plant.payload_mass, change.payload_mass), "WARN")
            plant.set_payload_mass(change.payload_mass)
            payload[k] = plant.payload_mass
        y1[k], y2[k] = sensors[k].measure(plant.measure())

    for k in runs:
        measure(k, 0)
    start = wallclock.perf_counter()
    with np.errstate(all="ignore"):                # stopped runs' lanes may fill with NaN
        for i in range(max(steps)):
            if not live:
                break
            # -- the controllers of every run at once (stopped runs' lanes are ignored) -----
            y = (np.array(y1), np.array(y2))
            tau = controller.step(None, y, ReferenceSample(*(tuple(ref[m, :, i])
                                                              for m in range(3))))
            obs = controller.observer
            theta_hat = obs.theta_hat
            bad_tau = ~((np.abs(tau[0]) <= max_tau) & (np.abs(tau[1]) <= max_tau))
            bad_theta = np.abs(theta_hat) > max_theta
            for k in np.flatnonzero(active & (obs.singular | bad_tau | bad_theta)).tolist():
                singular = (SingularMatrixError(float(obs.det[k]), float(obs.scale[k]))
                            if obs.singular[k] else None)
                stop(k, Diverged(i, step_failure(singular, (float(tau[0][k]), float(tau[1][k])),
                                                 float(theta_hat[k]), scenarios[k].divergence)))
            applied = [_clip(tau[j], -limit[j], limit[j]) for j in range(2)]   # plant.applied
            row = np.array((q1, q2, v1, v2, payload, *y, *obs.qdot_hat, theta_hat, *tau,
                            *applied, *controller.z1, *controller.z2))   # runner's row order
            if store is None:
                store = np.full((max(steps), *row.shape), np.nan)
            store[i] = row
            changed = np.array([applied[0] != tau[0], applied[1] != tau[1]]) != saturated
            for k, j in zip(*np.nonzero((changed & active).T)):
                saturated[j, k] = not saturated[j, k]
                event(k, i, saturation_text(plants[k].joint_names[j], saturated[j, k],
                                            float(applied[j][k]), float(tau[j][k])), "WARN")
            now_definite = controller.inertia_definite()
            for k in np.flatnonzero(active & (now_definite != definite)).tolist():
                definite[k] = not definite[k]
                event(k, i, *definite_text(definite[k], float(theta_hat[k])))
            # -- each run's plant over the control period, and its next measurement ---------
            tau1, tau2 = tau[0].tolist(), tau[1].tolist()
            for k in list(live):
                done[k] = i + 1
                if i == steps[k] - 1:
                    stop(k, None)
                    continue
                try:
                    plants[k].step((tau1[k], tau2[k]))
                except PlantError as exc:
                    stop(k, Diverged(i + 1, str(exc)))
                    continue
                (q1[k], q2[k]), (v1[k], v2[k]) = q, qdot = plants[k].truth_state()
                if not (abs(qdot[0]) <= max_v[k] and abs(qdot[1]) <= max_v[k]
                        and math.isfinite(q[0]) and math.isfinite(q[1])):
                    stop(k, Diverged(i + 1, velocity_reason(qdot, max_v[k])))
                    continue
                measure(k, i + 1)
    results = []
    for k, s in enumerate(scenarios):
        if store is not None:
            logs[k].fill(store[:, :, k], done[k])
        outcome, diverged_at, reason = ending(failure[k], dts[k],
                                              lambda *a, k=k: event(k, *a))
        results.append((s, logs[k].time[:done[k]], logs[k].signals(done[k]), outcome,
                        diverged_at, reason, tuple(events[k])))
    wall = (wallclock.perf_counter() - start) / len(scenarios)   # the loop and the analysis
    return [Result(*r, wall) for r in results]
