"""Control of the MuJoCo plant's integration error by step doubling (``physics_substeps: auto``).

The plant holds each torque over one control period Delta with n RK4 substeps of Delta / n,
n chosen anew for every period. On a sample of the periods (below) the period is also
integrated with m = n // 2 substeps, from the same state, on a scratch ``MjData``. RK4's error
over a period falls as n^-4, so Richardson's estimate of the error of the n-substep result is

.. math::  \\hat e = \\frac{\\max\\big(\\|q_m - q_n\\|_\\infty,\\;
           \\Delta \\, \\|\\dot q_m - \\dot q_n\\|_\\infty\\big)}{(n/m)^4 - 1}  \\quad \\text{(rad)}

(the velocity error counted by the position error it adds over one more period). The result
kept is always the n-substep one, so a check leaves the run's numbers as they were unless it
rejects. ``plant.tolerance`` bounds the estimate:

* above it, the period is integrated again from its start with
  :math:`n' = \\lceil 1.2\\, n (\\hat e / \\mathrm{tol})^{1/4} \\rceil` substeps (at most 8 n at
  a time), until the estimate is within the tolerance;
* within it, the next periods take :math:`\\lceil 1.2\\, n (\\hat e / \\mathrm{tol})^{1/4}
  \\rceil` substeps, at least 2, and at least n / 2 (n falls by half per check at most, and
  only as far as the budget below allows).

It is a bound on the LOCAL error, per control period. The closed loop carries local errors
into the later q and theta_hat and can amplify them by 1e7 (docs/accuracy.md); the plant
cannot see that amplification (the controller is not its business), which is why the default
tolerance, 1e-14 rad, is 1e8 below the 1e-6 bar. Measured on random paper-derived scenario 697
(tests/random_scenarios.py), whose error in theta_hat is 6e6 to 1.2e7 times the tolerance at
every tolerance from 1e-9 to 1e-14: a perturbation of 1e-9 of its state early in the run
grows to 4e-3 in theta_hat; checking every period does not help (the estimate is right, the
loop amplifies what it lets through); a floor of 16 substeps gains a factor 10 only. A fixed
n does better per substep there (its errors are one smooth function of the state, which
largely cancels along the loop; n chosen per period breaks that), but would cost every other
scenario as much: the tolerance it is.

Which periods are checked: the first ``FIRST``, every ``EVERY``-th, the period after a payload
change, any period whose held torque moved by more than ``MOVED`` times the torque of the last
checked period, any whose speed (largest joint velocity) rose by more than ``FASTER`` times, or
whose velocity change over the previous period by more than ``SHARPER`` times, since the last
check, and the period after a check whose estimate was above ``DENSE`` x tolerance and whose
error constant :math:`\\hat e\\, n^4` grew by more than ``GROWING`` times since the check before
(a transient building up is followed period by period). The checks cost substeps: counted,
never timed. Checking (the m-substep integrations and the rejected passes) stays within
``BUDGET`` of the substeps taken so far plus those the next ``AHEAD`` periods (at most the
periods left) take at the current n: a check, or a rejection at the n it asks for, is made
only if it keeps to that, and n falls only as far as keeps to it. Since an unchecked period
never lowers that bound, it holds to the end, when no period is left: a run that completes
spends at most ``BUDGET`` of its substeps on checking. Checks for any reason but the regular
every-``EVERY``-th leave enough of the budget for the regular ones of the ``AHEAD`` periods.
When the budget cannot pay for a rejection, the pass is kept and the next periods take the n
it asked for (the recorded largest estimate then exceeds the tolerance). n is capped at
``MAX_AUTO_SUBSTEPS``. Everything depends on the run's own numbers only: the same scenario
gives the same choice.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .arm import largest

FIRST = 10                  # periods checked at the start of every run
EVERY = 16                  # then every EVERY-th period
MOVED = 1.0                 # a torque change beyond MOVED x the last checked torque: check
FASTER = 1.25               # a speed beyond FASTER x the last checked speed: check
SHARPER = 2.0               # a velocity change per period beyond SHARPER x the last checked one
DENSE = 1 / 16              # an estimate above DENSE x tolerance ...
GROWING = 1.5               # ... whose error constant grew GROWING x: check the next period too
BUDGET = 0.24               # checking substeps / the run's substeps, at most
SAFETY = 1.2                # n is set to SAFETY times what the estimate asks for
GROW = 8                    # a rejected pass raises n by this factor at most
AHEAD = 100                 # periods of the run ahead that checking may borrow from
MIN_AUTO_SUBSTEPS = 2       # n never takes fewer (physics_substeps: auto)
MAX_AUTO_SUBSTEPS = 1000    # n never goes beyond (a run that wants more is flying apart)


def _largest_abs(x) -> float:
    """max_j |x_j| (NaN if x holds one), ``float(np.max(np.abs(x)))``."""
    return float(largest(np.abs(x)))


class StepDoubling:
    """Advances ``data`` over control periods of ``control_period`` s with RK4 substeps whose
    number is chosen by step doubling against ``tolerance`` (rad; see the module docstring).

    ``periods`` is the number of control periods the run will take (for the budget)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, control_period: float,
                 tolerance: float, periods: int):
        self.model, self.data = model, data
        self.control_period, self.tolerance, self.periods = control_period, tolerance, periods
        self.substeps = MIN_AUTO_SUBSTEPS   # n for the next period
        self.largest = MIN_AUTO_SUBSTEPS    # the largest n any period took
        self.last = MIN_AUTO_SUBSTEPS       # the n the last period took
        self.taken = 0              # substeps whose results the run kept
        self.checking = 0           # substeps spent on estimates and rejected passes only
        self.checks = 0             # periods checked
        self.rejected = 0           # passes integrated again with more substeps
        self.error_estimate = 0.0   # rad, largest accepted estimate (at the n then in force)
        self._at_cap = False        # that estimate's n was MAX_AUTO_SUBSTEPS
        self._start = mujoco.MjData(model)
        self._timestep_n = None     # the n whose dt / n the model's timestep holds
        self._coarse = mujoco.MjData(model)
        self._period = 0
        self._changed = False       # the payload changed since the last period
        self._dense = False
        self._constant = 0.0        # error constant e n^4 of the last check
        # what the last check saw: held torque, its max norm, speed, velocity change
        self._torque, self._torque_norm, self._speed, self._sharp = None, 0.0, 0.0, 0.0
        self._previous_qvel = None

    def _advance(self, d: mujoco.MjData, n: int) -> None:
        self._timestep(n)
        mujoco.mj_step(self.model, d, n)

    def _timestep(self, n: int) -> None:
        """The model's timestep: control_period / n (set only when n changes)."""
        if n != self._timestep_n:
            self.model.opt.timestep = self.control_period / n
            self._timestep_n = n

    def _affords(self, cost: float, n: int | None = None, regular: bool = True) -> bool:
        """Whether ``cost`` more checking substeps keep checking within ``BUDGET`` of the
        substeps taken so far and of those the next ``AHEAD`` periods (at most the periods left)
        take at n each (default: the current n); for a check that is not a regular one, with
        the regular ones of those periods paid for."""
        n = self.substeps if n is None else n
        ahead = min(AHEAD, self.periods - self._period)
        reserve = 0.0 if regular else ahead / EVERY * max(1, n // 2)
        return self.checking + cost + reserve <= BUDGET * (self.taken + ahead * n)

    def _estimate(self, n: int, m: int) -> float:
        """Richardson's estimate of the n-substep error: ``data`` (n) against ``_coarse``
        (m), both from the period's start."""
        d, c = self.data, self._coarse
        dq = float(np.max(np.abs(d.qpos - c.qpos)))
        dv = float(np.max(np.abs(d.qvel - c.qvel)))
        err = max(dq, self.control_period * dv) / ((n / m) ** 4 - 1)
        return err if math.isfinite(err) else math.inf

    def _wanted(self, n: int, err: float) -> int:
        """The substeps that bring an error ``err`` at n substeps to about tolerance / 2."""
        if not err < math.inf:
            return GROW * n
        return math.ceil(SAFETY * n * (err / self.tolerance) ** 0.25)

    def _due(self, tau) -> tuple[bool, bool]:
        """(regular, other): whether this period is due a regular check, or one for another
        reason (see the module docstring)."""
        qvel = self.data.qvel
        speed = _largest_abs(qvel)
        sharp = 0.0 if self._previous_qvel is None else \
            _largest_abs(qvel - self._previous_qvel)
        self._previous_qvel = qvel.copy()
        tau = np.array(tau, dtype=float)               # a copy: the caller's may change
        self._now = tau, _largest_abs(tau), speed, sharp
        regular = self._period % EVERY == 0
        moved = self._torque is not None and \
            _largest_abs(tau - self._torque) > MOVED * self._torque_norm
        other = (self._period < FIRST or self._changed or self._dense or moved
                 or speed > FASTER * self._speed or sharp > SHARPER * self._sharp)
        return regular, other

    def changed(self) -> None:
        """The model changed (the payload): check the next period."""
        self._changed = True

    def step(self, tau) -> None:
        """One control period (``data.ctrl`` already holds the torque ``tau``, Nm)."""
        n = self.substeps
        regular, other = self._due(tau)
        m = max(1, n // 2)
        if not ((regular and self._affords(m)) or (other and self._affords(m, regular=False))):
            self._advance(self.data, n)
            self._took(n)
            return
        mm, d = self.model, self.data
        self.checks += 1
        self._torque, self._torque_norm, self._speed, self._sharp = self._now
        self._changed = False
        mujoco.mj_copyData(self._start, mm, d)
        while True:
            m = max(1, n // 2)
            mujoco.mj_copyData(self._coarse, mm, self._start)
            self._advance(self._coarse, m)
            self._advance(d, n)
            self.checking += m
            err = self._estimate(n, m)
            if err <= self.tolerance or n >= MAX_AUTO_SUBSTEPS:
                break
            wanted = min(MAX_AUTO_SUBSTEPS, GROW * n, max(n + 1, self._wanted(n, err)))
            if not self._affords(n + wanted // 2, n=wanted):
                self.substeps = wanted      # keep this pass; later periods use the new n
                break
            self.checking += n              # this pass is thrown away
            self.rejected += 1
            n = self.substeps = wanted
            mujoco.mj_copyData(d, mm, self._start)
        self._took(n)
        if err > self.error_estimate:           # the largest, and whether n was at its cap
            self.error_estimate, self._at_cap = err, n >= MAX_AUTO_SUBSTEPS
        constant = err * n ** 4
        self._dense = err > DENSE * self.tolerance and constant > GROWING * self._constant
        self._constant = constant
        if err <= self.tolerance:
            wanted = min(MAX_AUTO_SUBSTEPS, max(MIN_AUTO_SUBSTEPS, self._wanted(n, err)))
            if wanted >= n:
                self.substeps = wanted
            else:
                lower = max(wanted, math.ceil(n / 2))
                if self._affords(0, n=lower, regular=False):
                    self.substeps = lower
        self._timestep(self.substeps)

    def _took(self, n: int) -> None:
        """A period was taken with n substeps (checked or not: a kept pass's new n is taken
        unchecked by the periods after it)."""
        self.taken += n
        self._period += 1
        self.largest, self.last = max(self.largest, n), n

    def missed(self) -> str | None:
        """The warning a completed run ends with when an accepted error estimate exceeded the
        tolerance (n at its cap, or the checks' budget spent), else None (a run that diverged
        says why it stopped instead: near its blow-up the estimates grow anyway)."""
        if self.error_estimate <= self.tolerance:
            return None
        why = f"n was at its cap of {MAX_AUTO_SUBSTEPS} substeps" if self._at_cap else \
            "the checks' budget kept n lower"
        return (f"physics_substeps auto missed plant.tolerance = {self.tolerance:g} rad: the "
                f"largest error estimate of a period was {self.error_estimate:.2g} rad ({why}; "
                f"see docs/accuracy.md)")

    def properties(self) -> dict:
        """The choice, for the run's recorded properties."""
        return {"physics_substeps_final": self.last,    # not the next n: no period takes it
                "physics_substeps_max": self.largest,
                "physics_error_estimate": self.error_estimate,
                "physics_checks": self.checks,
                "physics_checks_rejected": self.rejected,
                "physics_substeps_taken": self.taken,
                "physics_substeps_checking": self.checking,
                "physics_check_cost": self.checking / self.taken if self.taken else 0.0}
