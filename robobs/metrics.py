"""Figures of merit, computed from the recorded signals (a run's result or a file read back).

``summarize`` gives the set that ``robobs inspect`` prints and ``--json`` emits; every key is
documented in docs/cli.md and docs/recording.md. All of them are recomputed from the per-step signals, never cached.

Step response (``step_response``): the response of the TRUE angle ``truth/q`` to each jump of
the command r(t) (the square's flips, and the jump at t = 0 from the filter's start q_d(0) to
r(0) of a step or square command), measured against r itself, not the filtered reference q_d
(F(s) of (44) is critically damped: q_d never overshoots, so q - q_d hides nothing of the
filter and measures the tracking, while q against r is the step response a user asks for).
Effort (``torque_rms``, ``torque_total_variation``): of the commanded torque ``control/tau``
over the whole run.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

#: theta_hat counts as settled inside this relative band around the true payload
SETTLE_BAND = 0.02

#: a joint's step response counts as settled inside this band around the command, relative to
#: the command step |J| (the 2 % band)
STEP_BAND = 0.02

#: command types whose steps ``step_response`` measures (others, sine and file: null)
STEP_COMMANDS = ("step", "square")

#: the step-response and effort keys of ``summarize`` that the sweep CSV holds, and which of
#: them have one value per joint
SWEEP_KEYS = ("payload_true_kg", "step_flips", "step_overshoot_pct", "step_settling_s",
              "tau_rms_nm", "tau_total_variation_nm")
PER_JOINT_KEYS = frozenset({"step_overshoot_pct", "step_settling_s", "tau_rms_nm",
                            "tau_total_variation_nm"})


def window(time: np.ndarray, after: float) -> slice:
    """The samples t >= ``after`` of the windowed metrics (the times ascend: a slice of the
    last ones); none where that is a single instant (a run that ends at ``after``): their
    metrics are then n/a, as for a run that ends before it (and as an ``--after`` at the run's
    end is refused)."""
    first = int(np.searchsorted(time, after - 1e-9))
    return slice(first, None) if len(time) - first > 1 else slice(0, 0)


def _error(signals: Mapping[str, np.ndarray], a: str, b: str, keep: slice) -> np.ndarray:
    return signals[a][keep] - signals[b][keep]


def tracking_rms(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0):
    """RMS of the true tracking error q - q_d per joint over t >= ``after`` (rad)."""
    return _rms(_error(signals, "truth/q", "reference/q", window(time, after)))


def tracking_max(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0):
    """max |q - q_d| per joint over t >= ``after`` (rad)."""
    err = np.abs(_error(signals, "truth/q", "reference/q", window(time, after)))
    return err.max(axis=0) if len(err) else np.full(err.shape[1], np.nan)


def velocity_estimate_rms(time, signals, after: float = 2.0):
    """RMS of qdot_hat - qdot per joint over t >= ``after`` (rad/s)."""
    return _rms(_error(signals, "observer/qdot_hat", "truth/qdot", window(time, after)))


def peak_torque(time: np.ndarray, signals: Mapping[str, np.ndarray]):
    """(max |tau| per joint (Nm), the time of each peak (s))."""
    tau = np.abs(signals["control/tau"])
    if not len(tau):
        return np.full(tau.shape[1], np.nan), np.full(tau.shape[1], np.nan)
    k = np.argmax(tau, axis=0)
    return tau[k, np.arange(tau.shape[1])], time[k]


def torque_rms(signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """sqrt(mean_i tau_i^2) per joint of the commanded torque over every step (Nm)."""
    return _rms(signals["control/tau"])


def torque_total_variation(signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """sum_i |tau_{i+1} - tau_i| per joint of the commanded torque over the run (Nm): how much
    the controller moves its torque (chatter from noise, a jump at a flip), 0 for one step."""
    tau = signals["control/tau"]
    return np.abs(np.diff(tau, axis=0)).sum(axis=0)


def command_jumps(command: np.ndarray, start: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The command's steps: [(i, jump)] with i the step index where r changes and jump the
    change r(t_i) - r(t_{i-1}) per joint, rad; the first is at i = 0 from ``start`` = q_d(0)
    (the filter's rest state) to r(0), kept if some joint jumps."""
    before = np.vstack([np.asarray(start, dtype=float)[None, :], command[:-1]])
    jumps = command - before
    return [(int(i), jumps[i]) for i in np.nonzero((jumps != 0).any(axis=1))[0]]


def step_response(time: np.ndarray, signals: Mapping[str, np.ndarray], command: np.ndarray | None,
                  band: float = STEP_BAND) -> dict:
    """Overshoot and settling time of ``truth/q`` per joint, the worst over the command's steps.

    For each step at t_k (``command_jumps``) with jump J = r(t_k) - r(t_k^-) of a joint (steps
    where that joint's J = 0 do not count for it), over its segment t_k <= t < t_{k+1} (the next
    step, or the end of the recording; the last step is left out if the recording holds fewer
    samples after it than between the two steps before it: the run ended, or diverged, before
    its segment did, e.g. the flip at t = 20 s that ends a 20 s run of the paper's square):

    - overshoot = max(0, max_t sign(J) (q(t) - r(t_k))) / |J|, in percent;
    - settling time = t_s - t_k, with t_s the first sample time from which
      |q - r(t_k)| <= ``band`` |J| holds to the end of the segment; None if the last sample of
      the segment is outside the band (it did not settle before the next step or the end).

    Per joint: the largest overshoot, and the largest settling time (None if any step did not
    settle) over the steps; None for a joint without a step. ``command`` is r at each sample,
    shape (steps, joints); None (a sine or file command: no step to measure) gives None for
    every joint and ``step_flips`` 0.
    """
    joints = signals["truth/q"].shape[1]
    none = {"step_flips": 0, "step_overshoot_pct": [None] * joints,
            "step_settling_s": [None] * joints}
    if command is None or not len(time):
        return none
    q = signals["truth/q"]
    steps = command_jumps(command, signals["reference/q"][0])
    ends = [i for i, _ in steps[1:]] + [len(time)]
    if len(steps) > 1 and ends[-1] - steps[-1][0] < steps[-1][0] - steps[-2][0]:
        steps, ends = steps[:-1], ends[:-1]          # its segment cut short by the end
    over: list[list[float]] = [[] for _ in range(joints)]
    settle: list[list[float | None]] = [[] for _ in range(joints)]
    for (i, jump), end in zip(steps, ends):
        for j in np.nonzero(jump)[0]:
            err = q[i:end, j] - command[i, j]
            over[j].append(max(0.0, float(np.max(np.sign(jump[j]) * err))) / abs(jump[j]) * 100)
            outside = ~(np.abs(err) <= band * abs(jump[j]))           # NaN: outside
            if outside[-1]:
                settle[j].append(None)
            else:
                last = np.nonzero(outside)[0]
                first_in = i + (last[-1] + 1 if len(last) else 0)
                settle[j].append(round(float(time[first_in] - time[i]), 9))
    return {
        "step_flips": len(steps),
        "step_overshoot_pct": [_number(max(o)) if o else None for o in over],
        "step_settling_s": [None if not s or None in s else max(s) for s in settle],
    }


def step_command(time: np.ndarray, reference: Mapping | None) -> np.ndarray | None:
    """r at each of ``time`` for a step or square ``reference`` (the scenario's reference block
    as plain data, ``Scenario.to_dict()["reference"]``, or the ``Reference`` itself), through
    ``reference.command``; None for any other command type (sine, file) or no reference."""
    from . import reference as ref
    from .scenario import Reference

    kind = reference.get("type") if isinstance(reference, Mapping) else getattr(reference,
                                                                                "type", None)
    if kind not in STEP_COMMANDS:
        return None
    spec = reference
    if isinstance(reference, Mapping):
        spec = Reference(**{k: tuple(v) if isinstance(v, list) else v
                            for k, v in reference.items()})
    return ref.command(spec, time)


def settle_time(time, estimate, truth, band: float = SETTLE_BAND):
    """First time from which |estimate - truth| <= band |truth| holds to the end, or None."""
    outside = ~(np.abs(estimate - truth) <= band * np.abs(truth))   # NaN: not settled
    if not len(outside) or outside[-1]:
        return None
    last_out = np.nonzero(outside)[0]
    t = time[last_out[-1] + 1] if len(last_out) else time[0]
    return round(float(t), 9)            # t = i * Delta without its rounding noise


def summarize(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0,
              reference: Mapping | None = None) -> dict:
    """The metrics of ``robobs inspect`` as plain data (JSON keys documented in docs/cli.md);
    ``reference``: the scenario's reference block (``step_command``), for the step response
    (without it, or for a sine or file command, its keys are null)."""
    # the first unknown body (the payload by default; a recording without truth/theta has it)
    theta = signals["observer/theta_hat"][:, 0]
    true = signals.get("truth/theta", signals["truth/payload_mass"])[:, 0]
    peak, when = peak_torque(time, signals)
    final = _number(theta[-1]) if len(theta) else None      # None: no estimate (NaN)
    return {
        "after_s": after,
        "tracking_rms_rad": _list(tracking_rms(time, signals, after)),
        "tracking_max_rad": _list(tracking_max(time, signals, after)),
        "theta_hat_final_kg": final,
        "payload_true_kg": float(true[-1]) if len(true) else None,
        "theta_hat_error_kg": final - float(true[-1]) if final is not None else None,
        "theta_hat_settle_s": settle_time(time, theta, true),
        "qdot_hat_rms_error_rad_s": _list(velocity_estimate_rms(time, signals, after)),
        "tau_peak_nm": _list(peak),
        "tau_peak_time_s": _list(when),
        "tau_rms_nm": _list(torque_rms(signals)),
        "tau_total_variation_nm": _list(torque_total_variation(signals)),
        **step_response(time, signals, step_command(time, reference)),
        **per_body(time, signals),
    }


def per_body(time: np.ndarray, signals: Mapping[str, np.ndarray]) -> dict:
    """theta_hat against the truth for each unknown body (``truth/theta``; a recording without
    it has the payload alone), lists in ``controller.unknown_bodies`` order."""
    theta = signals["observer/theta_hat"]
    true = signals.get("truth/theta", signals["truth/payload_mass"])
    final = [_number(x) for x in theta[-1]] if len(theta) else [None] * theta.shape[1]
    last = [float(x) for x in true[-1]] if len(true) else [None] * true.shape[1]
    return {
        "theta_hat_final_per_body_kg": final,
        "theta_true_per_body_kg": last,
        "theta_hat_error_per_body_kg": [f - t if f is not None and t is not None else None
                                        for f, t in zip(final, last)],
        "theta_hat_settle_per_body_s": [settle_time(time, theta[:, k], true[:, k])
                                        for k in range(theta.shape[1])],
    }


def _rms(err: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(err * err, axis=0)) if len(err) else np.full(err.shape[1], np.nan)


def _list(x: np.ndarray) -> list:
    return [_number(v) for v in x]


def _number(v) -> float | None:
    return float(v) if np.isfinite(v) else None


def common_times(time_a: np.ndarray, time_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(indices into a, indices into b) of the times both hold, matched to the nanosecond (the
    recordings' resolution): runs of different control periods meet where their grids do."""
    ns_a, ns_b = (np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
                  for t in (time_a, time_b))
    _, ia, ib = np.intersect1d(ns_a, ns_b, return_indices=True)
    return ia, ib


def largest_differences(time_a, signals_a, time_b, signals_b) -> dict[str, float | None]:
    """max |a - b| of every signal both recordings hold, at the times both hold (by time, not
    by step index: step i of a run every 10 ms is not step i of one every 5 ms)."""
    ia, ib = common_times(time_a, time_b)
    out = {}
    for path in signals_a:
        if path in signals_b and signals_a[path].shape[1] == signals_b[path].shape[1]:
            d = np.abs(signals_a[path][ia] - signals_b[path][ib])
            out[path] = float(d.max()) if d.size else None
    return out
