"""Step-doubling control of the MuJoCo plant's integration error (``physics_substeps: auto``).

The plant holds each torque over one control period Delta with n RK4 substeps of Delta / n.
On a sample of the periods (below) it also integrates the period with n substeps from the same
state on a scratch ``MjData`` and keeps the 2n-substep result as the real step. RK4's error
over a period falls as n^-4, so Richardson's estimate of the n-substep error is

.. math::  \\hat e = \\tfrac{16}{15} \\max\\big(\\|q_n - q_{2n}\\|_\\infty,
           \\; \\Delta \\, \\|\\dot q_n - \\dot q_{2n}\\|_\\infty\\big)  \\quad \\text{(rad)}

(the velocity error counted by the position error it adds over one more period).
``plant.tolerance`` bounds it: when :math:`\\hat e` exceeds the tolerance, n becomes
:math:`\\lceil 1.2\\, n (\\hat e / \\mathrm{tol})^{1/4} \\rceil` for the rest of the run (n only
grows) and the period is integrated again from its start, until the estimate is within the
tolerance. It is a bound on the LOCAL error, per control period; the closed loop can amplify
local errors (by about 10 in strong scenarios: README, "Accuracy").

Which periods are checked: the first ``FIRST`` periods, every ``EVERY``-th period, any period
whose torque is larger (max norm) than on every period checked before, and the period after
a check whose estimate exceeded ``DENSE`` x tolerance (a transient is followed period by period
while it lasts). The checks cost substeps: counted, never timed. A check is made only while
the substeps spent on checking stay within ``BUDGET`` of the substeps the run will take at
least (those taken so far plus the rest of the periods at the current n), so a run that
completes spends at most that fraction extra. n is capped at ``MAX_AUTO_SUBSTEPS``. Everything
depends on the run's own numbers only: the same scenario gives the same choice.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .scenario import MIN_AUTO_SUBSTEPS

FIRST = 10                  # periods checked at the start of every run
EVERY = 8                   # then every EVERY-th period
DENSE = 1 / 16              # an estimate above DENSE * tolerance: check the next period too
BUDGET = 0.2                # checking substeps / the run's substeps, at most
SAFETY = 1.2                # n is raised to SAFETY times what the estimate asks for
MAX_AUTO_SUBSTEPS = 1000    # n never goes beyond (a run that wants more is flying apart)


class StepDoubling:
    """Advances ``data`` over control periods of ``control_period`` s with RK4 substeps whose
    number is chosen by step doubling against ``tolerance`` (rad; see the module docstring).

    ``periods`` is the number of control periods the run will take (for the budget)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, control_period: float,
                 tolerance: float, periods: int):
        self.model, self.data = model, data
        self.control_period, self.tolerance, self.periods = control_period, tolerance, periods
        self.substeps = MIN_AUTO_SUBSTEPS
        self.taken = 0              # substeps whose results the run kept
        self.checking = 0           # substeps spent on estimates only
        self.checks = 0             # periods checked
        self.error_estimate = 0.0   # rad, largest accepted estimate (at the n then in force)
        self._start = mujoco.MjData(model)
        self._coarse = mujoco.MjData(model)
        self._period = 0
        self._dense = False
        self._torque = -1.0         # largest |tau| of the periods checked so far

    def _advance(self, d: mujoco.MjData, n: int) -> None:
        self.model.opt.timestep = self.control_period / n
        mujoco.mj_step(self.model, d, n)

    def _affords(self, cost: int) -> bool:
        least = self.taken + (self.periods - self._period) * self.substeps
        return self.checking + cost <= BUDGET * least

    def _estimate(self) -> float:
        """Richardson's estimate of the n-substep error: ``_coarse`` (n) against ``data``
        (2n), both from the period's start."""
        d, c = self.data, self._coarse
        dq = float(np.max(np.abs(d.qpos - c.qpos)))
        dv = float(np.max(np.abs(d.qvel - c.qvel)))
        err = 16.0 / 15.0 * max(dq, self.control_period * dv)
        return err if math.isfinite(err) else math.inf

    def step(self, torque: float) -> None:
        """One control period (``data.ctrl`` already holds the torque; ``torque``: its max
        norm, Nm)."""
        n = self.substeps
        due = (self._period < FIRST or self._period % EVERY == 0 or self._dense
               or torque > self._torque)
        if not (due and self._affords(n)):
            self._advance(self.data, n)
            self.taken += n
            self._period += 1
            return
        m, d = self.model, self.data
        self.checks += 1
        self._torque = max(self._torque, torque)
        mujoco.mj_copyData(self._start, m, d)
        while True:
            mujoco.mj_copyData(self._coarse, m, self._start)
            self._advance(self._coarse, n)
            self._advance(d, 2 * n)
            err = self._estimate()
            if err <= self.tolerance or n >= MAX_AUTO_SUBSTEPS:
                break
            wanted = SAFETY * n * (err / self.tolerance) ** 0.25 if err < math.inf else 4 * n
            self.substeps = min(MAX_AUTO_SUBSTEPS, max(n + 1, math.ceil(wanted)))
            if not self._affords(3 * n + self.substeps):
                break                       # keep this pass; later periods use the new n
            self.checking += 3 * n          # this pass is thrown away
            n = self.substeps
            mujoco.mj_copyData(d, m, self._start)
        self.checking += n
        self.taken += 2 * n
        self.error_estimate = max(self.error_estimate, err)
        self._dense = not err <= DENSE * self.tolerance
        self._period += 1
        self.model.opt.timestep = self.control_period / self.substeps

    def properties(self) -> dict:
        """The choice, for the run's recorded properties."""
        return {"physics_substeps_final": self.substeps,
                "physics_error_estimate": self.error_estimate,
                "physics_checks": self.checks,
                "physics_substeps_taken": self.taken,
                "physics_substeps_checking": self.checking,
                "physics_check_cost": self.checking / self.taken if self.taken else 0.0}
