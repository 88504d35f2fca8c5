"""How the loop drives controllers over a batch of runs (``runner.Loop``): one batch controller
in lockstep (``InLockstep`` for the closed form of (38), ``ModelInLockstep`` for the MuJoCo-model
controller, also for a single run of it: ``runner.alone``), or each run's own controller one
at a time (``OneByOne``: the baselines, plug-ins, a single closed-form run). All three offer
the loop one interface, ``step(i, y, live, active, truth)`` giving tau as (joints, runs),
then ``singular`` (run: the exception that stopped its step, an ``arm.SingularMatrixError``
or a plug-in's ``plugin.ControllerFailure``), ``signals`` (arrays (width, runs) whose rows,
one array after the other, are qdot_hat, theta_hat, z1, z2 and a user controller's own
signals), ``largest`` and ``definite()`` (a bool array); ``layout`` names the user
controller's signals ((path, width), in order).
"""

from __future__ import annotations

import numpy as np

from ..arm import SingularMatrixError
from .interface import ReferenceSample
from .plugin import ControllerFailure

#: a batch controller records no signals of its own
_NONE = ()


class InLockstep:
    """A batch controller (one lane per run, ``BatchObserverBackstepping``) as the loop drives
    it: ``step(i, y, live, active, truth)`` (``live``: the runs still going, ``active`` the
    same as a mask) gives tau (joints, runs); after it ``singular`` (run:
    ``SingularMatrixError``), ``signals`` (qdot_hat, theta_hat, z1, z2 as (width, runs)),
    ``largest`` (the largest estimate per run) and ``definite()`` (M_hat(y) positive
    definite, per run). Stopped runs' lanes hold anything."""

    def __init__(self, controller, trajectories, steps):
        self.controller = c = controller
        runs = len(trajectories)
        # q_d, qdot_d, qddot_d; joint; step; run
        self._ref = ref = np.zeros((3, 2, max(steps), runs))
        for k, t in enumerate(trajectories):
            ref[:, :, :steps[k], k] = np.stack(t).transpose(0, 2, 1)
        self.singular: dict = {}
        self._obs = c.observer
        self.layout, self._extra = _NONE, np.zeros((0, runs))

    def step(self, i: int, y, live, active, truth) -> np.ndarray:
        c, obs, ref = self.controller, self._obs, self._ref
        tau = np.array(c.step(None, tuple(y), ReferenceSample(*(tuple(ref[m, :, i])
                                                                 for m in range(3)))))
        self.singular = _singular(obs, obs.singular, active)
        self.largest = obs.theta_hat
        self.signals = (obs.qdot_hat, (obs.theta_hat,), c.z1, c.z2, self._extra)
        return tau

    def definite(self) -> np.ndarray:
        return self.controller.inertia_definite()


class OneByOne:
    """Controllers that step one run at a time (the baselines, plug-ins, a single closed-form
    run: each run's own ``Controller``) under ``InLockstep``'s interface. An oracle baseline
    gets ground truth through ``truth(k)`` = (qdot, payload_mass) before its step. Every
    run's controller records the same signals of its own (``layout``), if any."""

    def __init__(self, controllers, dts, trajectories, joints: int, estimates: int):
        self.controllers, self.dts = list(controllers), list(dts)
        self.refs = [list(map(ReferenceSample, *(map(tuple, x.tolist()) for x in t)))
                     for t in trajectories]
        self.oracle = [bool(getattr(c, "oracle", False)) for c in self.controllers]
        runs = len(self.controllers)
        layouts = {getattr(c, "layout", _NONE) for c in self.controllers}
        if len(layouts) != 1:
            raise ValueError("a batch's runs must record the same controller signals")
        self.layout = layouts.pop()
        extra = sum(width for _, width in self.layout)
        self._tau = np.full((joints, runs), np.nan)
        self._sig = np.full((3 * joints + estimates + extra, runs), np.nan)
        self._definite = np.ones(runs, dtype=bool)
        self._largest = np.full(runs, np.nan)
        self.signals = (self._sig,)        # its rows: qdot_hat, theta_hat, z1, z2, own
        self._own = tuple(path for path, _ in self.layout)

    def step(self, i: int, y, live, active, truth) -> np.ndarray:
        self.singular = {}
        for k in live:
            c = self.controllers[k]
            if self.oracle[k]:                         # ... and to a marked oracle baseline
                c.observe_truth(*truth(k))
            try:
                self._tau[:, k] = c.step(i * self.dts[k], tuple(y[:, k].tolist()),
                                         self.refs[k][i])
                sig = c.signals()
            except SingularMatrixError as exc:
                self.singular[k] = exc
                self._largest[k] = max(c.signals()["observer/theta_hat"], key=abs)
                continue
            except ControllerFailure as exc:           # a user controller's: the message
                self.singular[k] = exc
                continue
            theta = sig["observer/theta_hat"]
            # the largest estimate
            self._largest[k] = theta[0] if len(theta) == 1 else max(theta, key=abs)
            row = [*sig["observer/qdot_hat"], *theta, *sig["control/z1"], *sig["control/z2"]]
            for path in self._own:
                row += sig[path]
            self._sig[:, k] = row
            self._definite[k] = c.inertia_definite()
        self.largest = self._largest
        return self._tau

    def definite(self) -> np.ndarray:
        return self._definite


class ModelInLockstep(InLockstep):
    """``model_controller.BatchModelObserverBackstepping`` (the MuJoCo-model controller over
    a batch, the run axis first) under ``InLockstep``'s interface."""

    def __init__(self, controller, trajectories, steps):
        self.controller = controller
        joints = trajectories[0][0].shape[1]
        self._ref = ref = np.zeros((3, max(steps), len(trajectories), joints))  # step, run
        for k, t in enumerate(trajectories):
            ref[:, :steps[k], k] = np.stack(t)
        self.singular = {}
        self.layout, self._extra = _NONE, np.zeros((0, len(trajectories)))

    def step(self, i: int, y, live, active, truth) -> np.ndarray:
        c, ref = self.controller, self._ref
        tau = c.step(None, y.T, ReferenceSample(ref[0, i], ref[1, i], ref[2, i]))
        obs = c.observer
        self.singular = _singular(obs, c.singular, active)
        theta = obs.theta_hat
        self.largest = theta[:, 0] if theta.shape[1] == 1 else \
            np.array([max(row, key=abs) for row in theta.tolist()])     # as one run does
        self.signals = (obs.qdot_hat.T, theta.T, c.z1.T, c.z2.T, self._extra)
        return tau.T


def _singular(obs, singular: np.ndarray, active: np.ndarray) -> dict:
    """run: ``SingularMatrixError`` for the active runs whose M_hat(y) was singular."""
    if not singular.any():
        return {}
    return {k: SingularMatrixError(float(obs.det[k]), float(obs.scale[k]))
            for k in np.flatnonzero(singular & active).tolist()}
